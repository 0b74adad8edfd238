"""Chapter 4's networks: analytic gradients against central differences, seeded training, weight files.

Gradients are checked component by component against central differences
(step 1e-6) to 1e-6 of the largest component: the MLP's backpropagation
(weights and inputs, both output activations), the per-sample Jacobian
Levenberg-Marquardt uses, the emulator's free-run sensitivities through its
own recurrence, and the neurocontroller's cost gradient backpropagated
through time through the frozen emulator over the horizon.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tail_analysis.neural_training.data import records_from_run
from tail_analysis.neural_training.train_neurocontroller import (
    CONTROLLER_SETTINGS,
    decay_runs,
    train_tail,
    training_rig,
    training_runs,
)
from tail_analysis.neural_training.training import (
    EmulatorSettings,
    InitialStates,
    closed_loop_cost,
    emulator_errors,
    train_emulator,
)
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_controllers.neural_network import MLP, Scaling
from tail_controllers.neural_weights import NeuralWeights, load_weights, save_weights
from tail_controllers.neuro_models import CONTROLLER_NETWORK, EMULATOR_NETWORK, Emulator, emulator_free_run

STEP = 1e-6
RELATIVE = 1e-6


def central_differences(fun, theta: np.ndarray) -> np.ndarray:
    """d fun / d theta (fun returns an array or a scalar) by central differences."""
    columns = []
    for i in range(len(theta)):
        up, down = theta.copy(), theta.copy()
        up[i] += STEP
        down[i] -= STEP
        columns.append((np.asarray(fun(up)) - np.asarray(fun(down))) / (2 * STEP))
    return np.moveaxis(np.array(columns), 0, -1)


def assert_gradient(analytic: np.ndarray, numeric: np.ndarray) -> None:
    error = np.max(np.abs(analytic - numeric))
    largest = np.max(np.abs(numeric))
    assert error <= RELATIVE * largest, f"largest gradient error {error:.3g} of {largest:.3g}"


@pytest.mark.parametrize("network", [EMULATOR_NETWORK, CONTROLLER_NETWORK, MLP(3, 4, 2, "tanh")],
                         ids=lambda n: f"{n.describe()}-{n.output_activation}")
def test_backpropagation_matches_central_differences(network):
    rng = np.random.default_rng(1)
    theta = network.initial_parameters(rng) * 3.0
    x = rng.uniform(-1, 1, (7, network.n_inputs))
    cotangent = rng.normal(size=(7, network.n_outputs))

    def loss(th, xx=x):
        return float(np.sum(cotangent * network(th, xx)))

    y, h = network.forward(theta, x)
    grad_theta, grad_x = network.backward(theta, x, y, h, cotangent)
    assert_gradient(grad_theta, central_differences(loss, theta))
    numeric_x = central_differences(lambda flat: loss(theta, flat.reshape(x.shape)), x.ravel()).reshape(x.shape)
    assert_gradient(grad_x, numeric_x)


@pytest.mark.parametrize("network", [EMULATOR_NETWORK, CONTROLLER_NETWORK], ids=lambda n: n.describe())
def test_per_sample_derivatives_match_central_differences(network):
    rng = np.random.default_rng(2)
    theta = network.initial_parameters(rng) * 3.0
    x = rng.uniform(-1, 1, (5, network.n_inputs))
    y, d_theta, d_x = network.derivatives(theta, x)
    assert_gradient(d_theta, central_differences(lambda th: network(th, x)[:, 0], theta))
    numeric = np.array([central_differences(lambda row: network(theta, row[None])[0, 0], x[b]) for b in range(len(x))])
    assert_gradient(d_x, numeric)
    np.testing.assert_array_equal(y, network(theta, x)[:, 0])


def _emulator_theta(rng) -> np.ndarray:
    """A stable, oscillating emulator-like network: weights of the order trained emulators have."""
    return EMULATOR_NETWORK.initial_parameters(rng)


def test_free_run_sensitivities_match_central_differences():
    rng = np.random.default_rng(3)
    theta = _emulator_theta(rng)
    n = 60
    y = rng.uniform(-0.5, 0.5, (3, n + 3))
    f = rng.uniform(-1, 1, (3, n + 3))
    out, sens = emulator_free_run(theta, y, f, n, sensitivities=True)
    assert np.ptp(out) > 0.01  # the recurrence is exercised, not a constant
    assert_gradient(sens, central_differences(lambda th: emulator_free_run(th, y, f, n)[0], theta))


@pytest.mark.parametrize("effort_weight", [0.0, 0.3])
def test_closed_loop_gradient_through_the_emulator_matches_central_differences(effort_weight):
    """BPTT through controller + frozen emulator over a 40-step horizon."""
    rng = np.random.default_rng(4)
    theta_e = _emulator_theta(rng)
    theta_c = CONTROLLER_NETWORK.initial_parameters(rng) * 2.0
    batch, horizon = 6, 40
    states = InitialStates(rng.uniform(-0.8, 0.8, (batch, 2)), rng.uniform(-0.5, 0.5, (batch, 2)),
                           rng.uniform(0.5, 2.0, batch))
    reference = rng.uniform(-0.3, 0.3, (batch, horizon))
    cost, grad = closed_loop_cost(theta_c, theta_e, states, reference, effort_weight)
    assert_gradient(grad, central_differences(lambda th: closed_loop_cost(th, theta_e, states, reference,
                                                                          effort_weight)[0], theta_c))
    assert cost > 0


# -- seeded training and weight files ------------------------------------------------------------------
REDUCED_EMULATOR = dict(steady_after_s=1.5, steady_windows=2, steady_window_s=0.3, growth_windows=2,
                        growth_window_s=0.1, decay_windows=2, decay_window_s=0.1, iterations=2, restarts=1)
REDUCED_CONTROLLER = dict(initial_states=8, horizon_s=0.02, iterations=4)


@pytest.fixture(scope="module")
def reduced_data():
    """Short runs (2.5 s) of the shipped recipe: training runs at 3.5 g, 18 Hz and a decay run at 0 g."""
    plant = load_plant_parameters()
    runs = training_runs(plant, training_rig(), 3.5, 18.0, 2.5, 200.0, seed=0, plucks=(("right", 5.0), ("left", 5.0)))
    decay = decay_runs(plant, training_rig(), 2.5, seed=0)[0]
    return (plant, [records_from_run(r, f"reduced run {j}", ("right",))["right"] for j, r in enumerate(runs)],
            [records_from_run(decay, "reduced decay run", ("right",))["right"]])


def _reduced_training(reduced_data, seed: int) -> NeuralWeights:
    plant, records, decay = reduced_data
    settings = {k: dataclasses.replace(c, seed=seed, **REDUCED_CONTROLLER) for k, c in CONTROLLER_SETTINGS.items()}
    return train_tail("right", records, plant, EmulatorSettings(seed=seed, **REDUCED_EMULATOR), settings,
                      decay_records=decay)


def test_restarts_keep_the_training_with_the_smallest_validation_error(reduced_data):
    """Restarts from seeds 3, 4, 5: the kept emulator is the single-seed training with the least free-run error."""
    plant, records, decay = reduced_data
    validation = records[1]
    single = {seed: train_emulator(records, EmulatorSettings(seed=seed, **REDUCED_EMULATOR), decay_records=decay)
              for seed in (3, 4, 5)}
    errors = {seed: emulator_errors(fit.emulator, validation, free_run_starts_s=(1.0,), free_run_s=1.0)[1]
              for seed, fit in single.items()}
    assert len(set(errors.values())) == 3  # the seeds give different emulators
    restarted = train_emulator(records, EmulatorSettings(seed=3, **{**REDUCED_EMULATOR, "restarts": 3}),
                               decay_records=decay,
                               validation_error=lambda e: emulator_errors(e, validation, free_run_starts_s=(1.0,),
                                                                          free_run_s=1.0)[1])
    best = min(errors, key=errors.get)
    assert restarted.seed == best
    assert restarted.emulator.theta.tobytes() == single[best].emulator.theta.tobytes()
    assert [seed for seed, _, _ in restarted.restart_errors] == [3, 4, 5]
    assert [error for _, _, error in restarted.restart_errors] == [errors[s] for s in (3, 4, 5)]


def test_linear_start_finds_the_law_that_turns_a_linear_emulator_into_the_reference():
    """Analytic case: the linear start finds the law that makes a linear emulator's loop the reference.

    For an emulator y(k) = a1 y(k-1) + a2 y(k-2) + b f(k) and the reference r(k) = c1 r(k-1) + c2 r(k-2),
    the law f = ((c1 - a1) y(k-1) + (c2 - a2) y(k-2)) / b makes the closed loop the reference exactly; the
    linear start (free-oscillation states, no L-BFGS) must find it.
    """
    from tail_analysis.neural_training.data import TailRecord
    from tail_analysis.neural_training.training import (
        NeurocontrollerTrainingSettings,
        linear_initial_parameters,
        train_controller,
    )
    from tail_controllers.neuro_models import ReferenceModel

    rate, w_t, b = 1000.0, 2 * np.pi * 9.0 / 1000.0, 0.01
    a1, a2 = 2 * np.cos(w_t), -1.0  # an undamped oscillator at 9 Hz
    scaling = Scaling(100.0, 200.0)
    emulator = Emulator(linear_initial_parameters(np.array([b, 0, 0, a1, a2, 0.0]), np.random.default_rng(0)),
                        scaling)
    np.testing.assert_allclose(emulator.input_gains(), [b, 0, 0, a1, a2], rtol=1e-6, atol=1e-12)
    reference = ReferenceModel("oscillator", rate, 9.0, 0.707)
    c1, c2 = reference.coefficients
    record = TailRecord("right", rate, np.zeros(10), np.zeros(10))
    fit = train_controller(emulator, [record], reference,
                           NeurocontrollerTrainingSettings(initial_state_source="free_oscillation", linear_start=True,
                                                           iterations=0, effort_weight=0.0, initial_states=32,
                                                           horizon_s=0.1))
    y = np.array([[1e-3, 0.0], [0.0, 1e-3], [5e-4, -5e-4]])  # network units, inside the linear range of tanh
    f = CONTROLLER_NETWORK(fit.controller.theta, y)[:, 0]
    np.testing.assert_allclose(f, y @ np.array([c1 - a1, c2 - a2]) / b, rtol=2e-3)
    assert fit.final_cost < 1e-6 * fit.reference.response(np.array(0.035), np.array(0.035), 1)[0] ** 2 + 1e-12


def test_seeded_training_is_bit_for_bit_reproducible_and_survives_the_weight_file(reduced_data, tmp_path):
    first = _reduced_training(reduced_data, seed=0)
    second = _reduced_training(reduced_data, seed=0)
    other = _reduced_training(reduced_data, seed=1)
    for kind in ("zero", "oscillator"):
        assert first.controller(kind).theta.tobytes() == second.controller(kind).theta.tobytes()
        assert first.controller(kind).theta.tobytes() != other.controller(kind).theta.tobytes()
    assert first.emulator.theta.tobytes() == second.emulator.theta.tobytes()
    assert first.emulator.theta.tobytes() != other.emulator.theta.tobytes()
    save_weights(tmp_path / "a.json", first)
    save_weights(tmp_path / "b.json", second)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    loaded = load_weights(tmp_path / "a.json", "right", 1000.0, first.scaling)
    assert loaded.emulator.theta.tobytes() == first.emulator.theta.tobytes()
    for kind in ("zero", "oscillator"):
        assert loaded.controller(kind).theta.tobytes() == first.controller(kind).theta.tobytes()
        assert loaded.references[kind] == first.references[kind]
    assert loaded.controller_training["zero"]["final_cost"] <= loaded.controller_training["zero"]["initial_cost"]


def _weights(tail="right", rate=1000.0, scaling=Scaling(400.0, 200.0)) -> NeuralWeights:
    from tail_controllers.neuro_models import Neurocontroller, ReferenceModel

    rng = np.random.default_rng(5)
    return NeuralWeights(tail, rate, Emulator(EMULATOR_NETWORK.initial_parameters(rng), scaling),
                         {"zero": Neurocontroller(CONTROLLER_NETWORK.initial_parameters(rng), scaling)},
                         {"zero": ReferenceModel("zero", rate, 9.0, 0.0)})


@pytest.mark.parametrize("tail, rate, scaling, message", [
    ("left", 1000.0, None, "is for the right tail, not the left tail"),
    ("right", 2000.0, None, "trained at sample rate 1000.0 Hz, the controller runs at 2000 Hz"),
    ("right", 1000.0, Scaling(400.0, 100.0), "has input scaling strain 400 ue, voltage 200 V, expected strain 400 ue, "
                                             "voltage 100 V"),
])
def test_weight_file_for_another_tail_rate_or_scaling_is_refused(tmp_path, tail, rate, scaling, message):
    save_weights(tmp_path / "w.json", _weights())
    with pytest.raises(ConfigError, match=message) as err:
        load_weights(tmp_path / "w.json", tail, rate, scaling)
    assert "\n" not in str(err.value)
    load_weights(tmp_path / "w.json", "right", 1000.0, Scaling(400.0, 200.0))  # the matching request loads


def test_controller_trained_through_another_scaling_or_a_bad_file_is_refused(tmp_path):
    path = tmp_path / "w.json"
    save_weights(path, _weights())
    document = json.loads(path.read_text())
    document["controllers"]["zero"]["scaling"]["strain_scale_ue"] = 500.0
    path.write_text(json.dumps(document))
    with pytest.raises(ConfigError, match="controller 'zero' has input scaling strain 500 ue.*its emulator strain 400"):
        load_weights(path, "right", 1000.0)
    document["version"] = 2
    path.write_text(json.dumps(document))
    with pytest.raises(ConfigError, match="is version 2"):
        load_weights(path, "right", 1000.0)
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="is not JSON"):
        load_weights(path, "right", 1000.0)
    with pytest.raises(ConfigError, match="missing.json does not exist; pass an existing file"):
        load_weights(tmp_path / "missing.json", "right", 1000.0)


def test_records_must_be_complete_and_uniformly_sampled():
    """A bag or live record with a missing command or a gap is refused, not trained on."""
    from types import SimpleNamespace

    t_s = np.arange(10) * 1e-3
    strain = np.ones((10, 2))
    voltage = np.zeros((10, 2))
    records_from_run(SimpleNamespace(t_s=t_s, strain_ue=strain, voltage_v=voltage))  # complete: accepted
    voltage[7, 1] = np.nan
    with pytest.raises(ConfigError, match="left record: voltage sample 7 is nan"):
        records_from_run(SimpleNamespace(t_s=t_s, strain_ue=strain, voltage_v=voltage))
    with pytest.raises(ConfigError, match="not uniformly spaced"):
        records_from_run(SimpleNamespace(t_s=np.delete(t_s, 4), strain_ue=strain[1:], voltage_v=voltage[1:]))
