"""Control-based continuation on the simulated rig against the model's full-ODE periodic orbits.

The continuation (``tail_controllers.cbc_driver`` with the ``cbc`` law under the safety layer, the
lockstep rig with measurement noise on) traces the right tail's force response at 8.8 Hz through
both folds of its S-curve; every point is compared with the periodic orbit of the uncontrolled ODE
found by shooting (``tail_analysis.periodic_orbits``, an independent method: no feedback, no
averaging), whose Floquet multipliers say whether the open-loop rig could ever sit on it. An open-loop
up/down sweep of the same excitation on the same simulated rig jumps over exactly those points.
"""

import math

import numpy as np
import pytest

from tail_analysis.cbc_comparison import SweepPlan, model_case, open_loop_amplitude_sweep
from tail_analysis.cbc_simulation import simulate_cbc
from tail_analysis.periodic_orbits import orbit_at_amplitude, orbit_at_forcing, orbit_guess
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_controllers.cbc_driver import PRIMARY_S_CURVE, default_driver_settings
from tail_model.rig import RigConfig

PLANT = load_plant_parameters()
RIG = RigConfig()  # measurement noise on (0.19 ue rms strain), the 100 Hz acquisition filter
CASE = model_case("primary", PRIMARY_S_CURVE["frequency_hz"], PRIMARY_S_CURVE["exciter_gain"], "right", RIG)
#: A grid from the lower stable branch through the unstable middle one to the upper stable branch
#: (the model's folds are at 62.9 ue / 1.358 g and 98.5 ue / 0.980 g: README, Control-based continuation).
GRID = dict(PRIMARY_S_CURVE, start_ue=55.0, stop_ue=105.0, step_ue=10.0, initial_forcing_g=1.3)


@pytest.fixture(scope="module")
def traced():
    settings = default_driver_settings(PLANT, **GRID)
    run = simulate_cbc(PLANT, RIG, settings, max_rig_time_s=200.0)
    assert run.fault is None
    models = []
    for p in run.points:
        last = p.iterations[-1].measurement if p.iterations[-1].kind != "gain_check" else \
            p.iterations[-2].measurement
        phasors = [fit.coefficients[0] for fit in last.response]
        models.append(orbit_at_amplitude(PLANT, CASE, p.amplitude_ue[0], orbit_guess(CASE, p.forcing_g, phasors)))
    return run, models


def test_cbc_traces_the_unstable_middle_branch_of_the_full_ode(traced):
    run, models = traced
    assert [p.status for p in run.points] == ["accepted"] * 6
    unstable = [(p, m) for p, m in zip(run.points, models) if not m.stable]
    # 65 .. 95 ue lie between the folds: the uncontrolled rig cannot stay on any of them.
    assert len(unstable) == 4
    for p, m in zip(run.points, models):
        # the forcing the continuation found for the measured amplitude is the model's ...
        assert abs(p.forcing_g / m.forcing_g - 1.0) < 0.005, (p.amplitude_ue, p.forcing_g, m.forcing_g)
        # ... and so is the other tail's response, which the continuation only kept free of control
        assert abs(p.amplitude_ue[1] / m.amplitude_ue[1] - 1.0) < 0.02
    for p, m in unstable:
        # amplitude error at the measured forcing, on the same (unstable) piece of the branch
        at_forcing = orbit_at_forcing(PLANT, CASE, p.forcing_g, m)
        assert not at_forcing.stable
        assert abs(p.amplitude_ue[0] / at_forcing.amplitude_ue[0] - 1.0) < 0.02


def test_every_accepted_point_is_non_invasive(traced):
    run, _ = traced
    for p in run.points:
        # the control's fundamental below 1 % of the excitation force on both controlled tails (issue 14) ...
        assert max(p.fundamental_invasiveness.values()) < 0.01
        # ... and doubling the feedback gains does not move the point
        assert p.gain_check_change is not None and p.gain_check_change < 2e-3
        assert p.iterations[-1].kind == "gain_check"
        assert 0.5 <= p.settle_time_s <= 10.0 and p.window_s[1] - p.window_s[0] == pytest.approx(1.0)


def test_the_open_loop_sweep_jumps_over_the_traced_points(traced):
    run, models = traced
    # lower branch at 0.9 and 1.2 g going up, a jump to the upper branch at 1.5 g, which it keeps at 1.2 g
    # going down, and a jump back at 0.9 g
    rows = open_loop_amplitude_sweep(PLANT, RIG, "primary", CASE.frequency_hz, CASE.exciter_gain,
                                     SweepPlan(0.9, 1.5, 0.3, settle_s=20.0, measure_s=2.0))
    amplitudes = [r.right_amplitude_ue for r in rows]
    up_12, down_12 = amplitudes[1], amplitudes[3]
    assert down_12 > 1.5 * up_12  # hysteresis: two stable responses at 1.2 g
    unstable = [p.amplitude_ue[0] for p, m in zip(run.points, models) if not m.stable]
    low, high = min(unstable), max(unstable)
    assert all(a < low or a > high for a in amplitudes)
    # the sweep's stable points are the model's stable orbits (the shooting against long-time simulation)
    lower = orbit_at_forcing(PLANT, CASE, 1.2, models[0])
    upper = orbit_at_forcing(PLANT, CASE, 1.2, models[-1])
    assert lower.stable and upper.stable
    assert up_12 == pytest.approx(lower.amplitude_ue[0], rel=0.02)
    assert down_12 == pytest.approx(upper.amplitude_ue[0], rel=0.02)


def test_a_point_beyond_the_actuators_authority_is_reported_not_forced():
    limit_v = 2.0
    settings = default_driver_settings(PLANT, **dict(GRID, start_ue=80.0, stop_ue=90.0, initial_forcing_g=1.2),
                                       voltage_limit_v=(limit_v, limit_v))
    run = simulate_cbc(PLANT, RIG, settings, setup_parameters={"safety.voltage_limit_v": limit_v},
                       max_rig_time_s=60.0)
    assert len(run.points) == 1  # on_failure = stop
    point = run.points[0]
    assert point.status == "beyond_authority" and "V limit" in point.reason
    peak = max(max(it.measurement.peak_voltage_v) for it in point.iterations)
    assert limit_v * 0.9 <= peak <= limit_v + 1e-9  # the safety layer held the command at its limit


def test_driver_settings_refuse_bad_values_in_one_line():
    with pytest.raises(ConfigError, match="tails"):
        default_driver_settings(PLANT, **dict(GRID, tails=("right", "right")))
    with pytest.raises(ConfigError, match="max_settle_s"):
        default_driver_settings(PLANT, **dict(GRID, max_settle_s=1.0))
    assert math.isclose(default_driver_settings(PLANT, **GRID).amplitudes_ue()[-1], 105.0)
    assert np.allclose(default_driver_settings(PLANT, **GRID).amplitudes_ue(), [55, 65, 75, 85, 95, 105])
