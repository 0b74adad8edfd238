"""Control-based continuation of the parametric case: the unstable branch leaving the subcritical pitchfork.

The shaker at 17 Hz drives both tails parametrically (response at 8.5 Hz); the trivial response loses
stability at 3.263 g in a subcritical pitchfork, and the nontrivial in-phase branch that leaves it
(left tail about three times the right) is unstable everywhere in reach: an open-loop rig can never sit
on it. The continuation (both tails on the ``cbc`` law, measurement noise on, parameter the left tail's
amplitude) is compared with the full ODE's orbits found by shooting (``periodic_orbits``, Floquet
multipliers), an independent method.
"""

import numpy as np
import pytest

from tail_analysis.cbc_comparison import model_case
from tail_analysis.cbc_simulation import simulate_cbc
from tail_analysis.periodic_orbits import orbit_at_amplitude, orbit_at_forcing, orbit_guess
from tail_common.parameters import TAILS, load_plant_parameters
from tail_controllers.cbc_driver import default_driver_settings
from tail_model.rig import RigConfig

PLANT = load_plant_parameters()
RIG = RigConfig()  # noise on, 100 Hz acquisition filter
SETTINGS = default_driver_settings(PLANT, excitation="parametric", frequency_hz=17.0, tails=("left", "right"),
                                   start_ue=15.0, stop_ue=35.0, step_ue=10.0, initial_forcing_g=3.26, max_step=0.5)
CASE = model_case("parametric", 17.0, (1.0, 1.0), "left", RIG)


@pytest.fixture(scope="module")
def traced():
    run = simulate_cbc(PLANT, RIG, SETTINGS, max_rig_time_s=120.0)
    assert run.fault is None
    models = []
    for p in run.points:
        last = [it for it in p.iterations if it.kind != "gain_check"][-1].measurement
        guess = orbit_guess(CASE, p.forcing_g, [last.response[TAILS.index(t)].coefficients[0] for t in TAILS])
        models.append(orbit_at_amplitude(PLANT, CASE, p.amplitude_ue[1], guess))
    return run, models


def test_the_continuation_traces_the_unstable_parametric_branch_of_the_full_ode(traced):
    run, models = traced
    assert [p.status for p in run.points] == ["accepted"] * 3
    for p, m in zip(run.points, models):
        assert not m.stable  # the open-loop rig cannot stay on any of these orbits
        assert np.max(np.abs(m.multipliers)) > 1.01
        # the shaker amplitude found at the measured left amplitude is the model's ...
        assert abs(p.forcing_g / m.forcing_g - 1.0) < 0.002, (p.amplitude_ue, p.forcing_g, m.forcing_g)
        # ... and so is the right tail's response (about a third of the left's)
        assert abs(p.amplitude_ue[0] / m.amplitude_ue[0] - 1.0) < 0.02
        assert 0.25 < p.amplitude_ue[0] / p.amplitude_ue[1] < 0.4
    for p, m in zip(run.points[1:], models[1:]):
        # amplitude at the measured forcing, on the same unstable branch; not at 15 ue, where F(A) is within
        # 3 mg of the pitchfork's and flat (F_pf - F ~ A^2), so 0.06 % in force is 20 % in amplitude
        at_forcing = orbit_at_forcing(PLANT, CASE, p.forcing_g, m)
        assert not at_forcing.stable
        # (the 2 % from 35 ue; 4 % at 25 ue, where dA/dF is still -1200 ue/g)
        assert abs(p.amplitude_ue[1] / at_forcing.amplitude_ue[1] - 1.0) < (0.02 if p.amplitude_ue[1] > 30 else 0.04)


def test_every_parametric_point_is_non_invasive(traced):
    run, _ = traced
    for p in run.points:
        # below 1 % of the parametric forcing eta F A / 2 on both tails, and unmoved by doubled gains
        assert max(p.fundamental_invasiveness.values()) < 0.01
        assert p.gain_check_change is not None and p.gain_check_change < 2e-3
