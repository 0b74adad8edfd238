"""Chapter 4 on the TRUE plant: the shipped emulators and neurocontrollers against the simulated rig.

The shipped weight files (``tail_controllers/config/neural_weights_<tail>.json``,
made by ``train_neurocontroller``) are used as the controller node uses
them: ``law:=neural`` in :class:`~tail_controllers.core.TailControllerCore`
(safety layer after the law), run with :func:`tail_model.simulation.simulate`
at the networks' 1 kHz.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tail_analysis.neural_training.data import records_from_run
from tail_analysis.neural_training.reference_decay import oscillator_free_response, reference_decay, running_max
from tail_analysis.neural_training.train_neurocontroller import training_rig, validation_run
from tail_analysis.neural_training.training import emulator_errors
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.signal_fits import harmonic_fit, phase_difference_rad, phase_relation
from tail_controllers.core import make_controllers
from tail_controllers.neural_weights import load_weights, shipped_weights_path
from tail_excitation.programs import PluckEvent, sine_program
from tail_model.simulation import simulate

PLANT = load_plant_parameters()
RIG = training_rig()


def neurocontrollers(reference: str, rig=RIG, **parameters):
    return make_controllers(PLANT, rig, {"law": "neural", "neural.reference": reference, **parameters})


def last_peak_ue(result, seconds: float = 2.0) -> np.ndarray:
    """Largest |strain| of each tail over the last ``seconds``."""
    n = int(round(seconds * RIG.sample_rate_hz))
    return np.max(np.abs(result.strain_ue[-n:]), axis=0)


@pytest.fixture(scope="module")
def weights():
    return {t: load_weights(shipped_weights_path(t), t, RIG.sample_rate_hz) for t in TAILS}


def test_shipped_files_say_how_they_were_made(weights):
    for tail, w in weights.items():
        assert w.training["command"].startswith("train_neurocontroller")
        assert w.training["data"]["amplitude_g"] == 3.5 and w.training["data"]["sample_rate_hz"] == 1000.0
        assert set(w.controllers) == {"zero", "oscillator"}
        assert w.references["oscillator"].damping_ratio == 0.707
        assert w.references["oscillator"].natural_frequency_hz == PLANT.tail(tail).natural_frequency_hz


def test_emulator_predicts_the_proportional_derivative_validation_run(weights):
    """Ch. 4.5: one-step error < 2 %, free run over 2 s within 10 % of the strain range, both tails."""
    run = validation_run(PLANT, RIG, 3.5, 18.0, 200.0)
    for tail in TAILS:
        record = records_from_run(run, "validation", (tail,))[tail]
        assert np.ptp(record.voltage_v) > 10.0  # the PD input is acting
        one_step, free_run = emulator_errors(weights[tail].emulator, record)
        assert one_step < 0.02, (tail, one_step)
        assert free_run < 0.10, (tail, free_run)


@pytest.fixture(scope="module")
def open_loop_3g():
    program = sine_program(3.0, 18.0, plucks=(PluckEvent(0.5, "right", 5.0),))
    return program, simulate(PLANT, RIG, program, 10.0, {})


@pytest.mark.parametrize("reference", ["zero", "oscillator"])
def test_neurocontroller_suppresses_the_3g_parametric_resonance_on_the_true_plant(open_loop_3g, reference):
    program, open_loop = open_loop_3g
    assert open_loop.fault is None
    open_peak = last_peak_ue(open_loop)
    np.testing.assert_allclose(open_peak, [153.0, 466.0], rtol=0.03)  # the main job's open-loop response
    closed = simulate(PLANT, RIG, program, 10.0, neurocontrollers(reference))
    assert closed.fault is None
    ratio = last_peak_ue(closed) / open_peak
    assert np.all(ratio < 0.10), ratio


@pytest.mark.parametrize("pluck_ue", [2.0, 3.0])
def test_oscillator_reference_decay_follows_the_reference_envelope_on_the_true_plant(pluck_ue):
    """The 0.707 reference at 3 g (the shaker on, as the networks are trained and used).

    Switched on 0.1 s after a pluck inside the PZTs' authority, each tail's decay stays within 20 % of the
    reference oscillator's envelope from the same true state, at the instants where the reference is above
    0.5 ue (tail_analysis.neural_training.reference_decay), and then rests at the noise-driven floor, not in
    a limit cycle. With the shaker off the left tail is at the bound (README, Neural-network control).
    """
    cores = lambda: neurocontrollers("oscillator", enabled=False, transfer_time_s=0.0)  # noqa: E731
    for tail, decay in reference_decay(PLANT, RIG, cores, 0.707, 3.0, pluck_ue).items():
        assert pluck_ue - 0.5 < decay.start_amplitude_ue < 4.0, decay.start_amplitude_ue
        assert decay.compared.sum() >= 4, decay.reference_ue
        assert decay.worst_error <= 0.20, (tail, np.round(100 * decay.errors))
        assert decay.residual_ue < 0.5, (tail, decay.residual_ue)


def test_the_reference_decay_measure_is_exact_for_the_oscillator_and_rejects_an_uncontrolled_tail():
    """The measure itself, on the oscillator's own free response and on a tail with the law off."""
    from scipy.integrate import solve_ivp

    t = np.arange(0.0, 0.2, 1e-3)
    w = 2 * math.pi * 9.1
    numeric = solve_ivp(lambda _, x: [x[1], -2 * 0.707 * w * x[1] - w * w * x[0]], (0.0, t[-1]), [3.0, 40.0],
                        method="DOP853", t_eval=t, rtol=1e-11, atol=1e-12).y[0]
    np.testing.assert_allclose(oscillator_free_response(3.0, 40.0, 9.1, 0.707, t), numeric, atol=1e-8)
    envelope = running_max(numeric)
    assert envelope[0] == np.max(np.abs(numeric)) and np.all(np.diff(envelope) <= 0)
    # a tail left uncontrolled (the zero law) barely decays: the measure must reject it
    off = reference_decay(PLANT, RIG, lambda: make_controllers(PLANT, RIG, {"law": "zero", "enabled": False}),
                          0.707, 0.0)
    assert all(d.worst_error > 1.0 for d in off.values()), {t: d.worst_error for t, d in off.items()}


def test_trained_on_the_high_amplitude_solution_it_also_controls_the_lower_amplitude_one():
    """Ch. 4.7 at 17 Hz, 3.2 g: the in-phase lower-amplitude response (165/84 ue) is brought to rest."""
    rig = dataclasses.replace(RIG, initial_strain_ue=(165.0, 85.0))
    program = sine_program(3.2, 17.0)
    open_loop = simulate(PLANT, rig, program, 12.0, {})
    open_peak = last_peak_ue(open_loop)
    np.testing.assert_allclose(open_peak, [165.0, 84.0], rtol=0.05)  # it stays on the in-phase solution
    n = int(2 * RIG.sample_rate_hz)
    fits = [harmonic_fit(open_loop.t_s[-n:], open_loop.strain_ue[-n:, i], 8.5) for i in range(2)]
    assert phase_relation(phase_difference_rad(*fits)) == "in phase"
    closed = simulate(PLANT, rig, program, 12.0, neurocontrollers("zero"))
    assert np.all(last_peak_ue(closed) / open_peak < 0.10), last_peak_ue(closed)


def test_law_refuses_a_weight_file_of_the_other_tail_or_sample_rate(tmp_path):
    with pytest.raises(ConfigError, match="trained at sample rate 1000.0 Hz, the controller runs at 2000 Hz"):
        neurocontrollers("zero", rig=dataclasses.replace(RIG, sample_rate_hz=2000.0))
    left_file = str(shipped_weights_path("left"))
    with pytest.raises(ConfigError, match="is for the left tail, not the right tail"):
        make_controllers(PLANT, RIG, {"law": "neural", "neural.weights_file": left_file}, tails=("right",))
    # a running controller refuses the change and keeps its law and settings
    core = make_controllers(PLANT, RIG, {"law": "cubic_velocity"}, tails=("right",))["right"]
    before = core.law
    with pytest.raises(ConfigError, match="left tail"):
        core.set_parameters({"law": "neural", "neural.weights_file": left_file})
    assert core.law is before and core.settings.law == "cubic_velocity" and not core.transferring


def test_the_safety_layer_acts_after_the_neurocontroller(open_loop_3g):
    program, _ = open_loop_3g
    limit = 50.0
    controllers = make_controllers(PLANT, RIG, {"law": "neural"}, {"safety.voltage_limit_v": limit})
    closed = simulate(PLANT, RIG, program, 3.0, controllers)
    assert np.max(np.abs(closed.voltage_v)) <= limit
    assert math.isclose(np.max(np.abs(closed.voltage_v)), limit)  # the network asked for more
