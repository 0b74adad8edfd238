"""Identification from a recording through the rig bridge (acceptance check 5 of issue 11), on an explicit clock.

What this covers, in seconds: one identification experiment of the plan -- the right tail alone (left
clamped), a pluck to 10 ue after the sweep and the plan's own 60 s free decay at the plan's 500 Hz with
2 RK4 substeps -- run through the bridge core and the emulated target over loopback UDP
(:class:`tail_rig_bridge.testing.Loop`, stepped one sample period at a time), its rig facts handed to
both by :func:`tail_bringup.emulated_rig.emulated_rig` (what the main job uses), written as a bag with the
bridge's rig description, read back and identified by the pipeline's free-decay step; and the same
experiment on the rig simulator. The decay's clamped frequency W / 2 pi, linear damping mu and quadratic
damping mq must agree between the two (the target emulates the simulator with the same seed: the
difference is the wire's float32 volts) and hold the true values within their 95 % intervals. A 10 s
decay was tried: its W interval then missed the true value (9.25516 +/- 0.00026 Hz against 9.25483 Hz;
the frequency's amplitude drift is not resolved), so the plan's 60 s is kept. The sweep is cut to 4 steps
of 1 s: the decay only needs it to end.

What only the full run covers (``bash scripts/run_main_job.sh --rig emulator``): the three experiments'
sweeps (mq, alpha, eta from the force-response fit, k from the coupled sweep) in real time through the
processes, the recorder keeping up at 500 Hz, and the identified table; README "Rig bridge".
"""

import types

import numpy as np
import pytest

from tail_bringup.emulated_rig import check_round_trip, emulated_rig, through_emulator
from tail_bringup.graph import node_specs
from tail_bringup.graph_spec import GraphSpec, PlantSpec
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, load_plant_parameters
from tail_identification.pipeline import IdentificationRun, identify_clamped
from tail_identification.plan import PlanSettings, clamped_experiment, identification_plan
from tail_identification.testing import experiment_rig, write_run_bag
from tail_model.rig import describe
from tail_model.simulation import simulate
from tail_rig_bridge.calibration import load_calibration
from tail_rig_bridge.emulated_target import NetworkConfig, TargetConfig, _parser, rig_config_of
from tail_rig_bridge.testing import Loop, record_program

PARAMS = load_plant_parameters()
G = 9.80665


def _experiment(decay_s: float = 60.0):
    return clamped_experiment(PARAMS, "right", PlanSettings(sweep_points=4, settle_s=0.5, measure_s=0.5,
                                                            decay_s=decay_s))


def _through_bridge(experiment, network: NetworkConfig = NetworkConfig()):
    """The experiment through bridge core + emulated target: (published samples, loop counters, calibration)."""
    rig = experiment_rig(experiment)
    calibration, options = emulated_rig(rig)
    loop = Loop(calibration=calibration, target_config=TargetConfig(network=network, **options), params=PARAMS)
    try:
        samples = record_program(loop, experiment.program.segments(), round(experiment.duration_s * rig.sample_rate_hz))
        return samples, dict(loop.bridge.counters), calibration
    finally:
        loop.close()


def _bag(path, experiment, samples, calibration):
    """The published samples written as a bag of the bridge (its description, no simulator node)."""
    record = types.SimpleNamespace(
        t_s=np.array([s.t_ns for s in samples]) * 1e-9, strain_ue=np.array([s.strain_ue for s in samples]),
        base_accel_g=np.array([s.base_accel_m_s2 for s in samples]) / G, segments=tuple(experiment.program.segments()),
        rig=calibration.description("sbridgeident"), program=experiment.program, simulated_rig=None,
        true_parameters=None)
    write_run_bag(path, record)
    return path


def test_a_free_decay_recorded_through_the_bridge_identifies_the_tail_as_the_simulator_does(tmp_path):
    experiment = _experiment()
    samples, counters, calibration = _through_bridge(experiment)
    assert counters["lost_samples"] == 0
    bridge = IdentificationRun.from_bag(_bag(tmp_path / "bridge", experiment, samples, calibration))
    assert bridge.rig.source == "rig_bridge" and bridge.clamped_tail == "left" and bridge.true_parameters is None
    rig = experiment_rig(experiment)
    sim = simulate(PARAMS, rig, experiment.program, experiment.duration_s)
    assert np.array_equal(np.round(bridge.t_s * 1e9), np.round(sim.t_s * 1e9))
    assert np.max(np.abs(bridge.strain_ue - sim.strain_ue)) < 1e-4  # (float32 gage volts on the wire)
    simulated = IdentificationRun.from_record("simulated", sim, experiment.program, describe(rig, "ssim"))
    through, lockstep = (identify_clamped(run, with_sweep=False).decay for run in (bridge, simulated))
    true = {"natural_frequency_hz": PARAMS.clamped_frequency_hz("right"),
            "linear_damping_per_s": PARAMS.right.linear_damping_per_s,
            "quadratic_damping_per_ue": PARAMS.right.quadratic_damping_per_ue}
    for name, value in true.items():
        a, b = getattr(through, name), getattr(lockstep, name)
        assert abs(a.value - b.value) < 1e-3 * (b.high - b.low), name
        assert a.contains(value) and b.contains(value), (name, a, value)


def test_samples_lost_between_target_and_bridge_are_a_gap_the_identification_refuses_naming_it(tmp_path):
    experiment = _experiment(decay_s=4.0)
    samples, counters, calibration = _through_bridge(experiment, NetworkConfig(loss=0.002, seed=3))
    k = np.array([s.k for s in samples])
    missing = np.setdiff1d(np.arange(k[0], k[-1] + 1), k)
    assert len(missing) == counters["lost_samples"] > 0  # (the bridge counted what its stamps leave out)
    first = int(missing[0])
    there = int(np.argmax(np.diff(missing) != 1)) + 1 if np.any(np.diff(missing) != 1) else len(missing)
    bag = _bag(tmp_path / "gap", experiment, samples, calibration)
    with pytest.raises(ConfigError) as err:
        IdentificationRun.from_bag(bag)
    text = str(err.value)
    period = 1.0 / calibration.sample_rate_hz
    assert "\n" not in text and f"{len(missing)} samples are missing" in text
    assert f"the first at t = {first * period:.6g} s ({there} sample(s) missing there)" in text
    assert "record the experiment again" in text


def test_every_plan_experiment_reaches_the_emulated_target_and_the_bridge_as_its_rig(tmp_path):
    for experiment in identification_plan(PARAMS):
        rig = experiment_rig(experiment)
        spec = GraphSpec(PlantSpec.from_parameters({**experiment.rig, "wait_for_controllers": "none"}), None,
                         {t: None for t in TAILS})
        emulator = through_emulator(spec, tmp_path / experiment.name)
        specs = {s.name: s for s in node_specs(emulator.with_session())}
        args = _parser().parse_args(list(specs["emulated_target"].arguments))
        options = {k: getattr(args, k) for k in emulator.target}
        calibration = load_calibration(args.calibration)
        assert calibration == load_calibration(specs["rig_bridge"].parameters["calibration_file"])
        assert rig_config_of(calibration, TargetConfig(**options)) == rig, experiment.name
    calibration, options = emulated_rig(rig)
    with pytest.raises(ConfigError, match="initial_strain_ue, initial_velocity_ue_per_s differ"):
        check_round_trip(rig, calibration, {k: v for k, v in options.items() if not k.startswith("initial")})
