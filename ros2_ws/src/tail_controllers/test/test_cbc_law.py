"""The cbc law: PD tracking of a Fourier reference in rig time, under the safety layer."""

import math

import numpy as np
import pytest

from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_controllers.core import make_controllers
from tail_controllers.laws import ControlledTail, LawInput, make_law
from tail_controllers.settings import default_settings, with_parameters
from tail_model.rig import RigConfig

PLANT = load_plant_parameters()
TAIL = ControlledTail(2 * math.pi * PLANT.right.natural_frequency_hz, PLANT.right.actuator_gain_ue_per_s2_v, 200.0)
REFERENCE = {"cbc.frequency_hz": 8.8, "cbc.cos_1_ue": 40.0, "cbc.sin_1_ue": -25.0, "cbc.cos_3_ue": 2.0,
             "cbc.sin_5_ue": 0.5, "cbc.proportional_gain_per_s2": 300.0, "cbc.derivative_gain_per_s": 20.0}


def _law(**changes):
    return make_law("cbc", TAIL, with_parameters(default_settings("right", PLANT), {**REFERENCE, **changes}))


def _reference(t):
    w = 2 * math.pi * 8.8
    r = 40 * np.cos(w * t) - 25 * np.sin(w * t) + 2 * np.cos(3 * w * t) + 0.5 * np.sin(5 * w * t)
    rd = w * (-40 * np.sin(w * t) - 25 * np.cos(w * t) - 6 * np.sin(3 * w * t) + 2.5 * np.cos(5 * w * t))
    return r, rd


@pytest.mark.parametrize("t_s", [0.0, 0.0123, 1.7, 123.456])
def test_cbc_force_is_pd_on_the_error_to_the_fourier_reference_in_rig_time(t_s):
    law = _law()
    r, rd = _reference(t_s)
    assert law.reference(t_s) == pytest.approx((r, rd), abs=1e-9)
    # the same reference derivative by a central difference of r (the law's r' is exact, not differenced)
    h = 1e-6
    assert (law.reference(t_s + h)[0] - law.reference(t_s - h)[0]) / (2 * h) == pytest.approx(rd, rel=1e-6)
    u, v = 12.0, -300.0
    force = 300.0 * (r - u) + 20.0 * (rd - v)
    volts = law.step(LawInput(t_s, 0.0005, u, v, None, None))
    assert volts == pytest.approx(force / TAIL.actuator_gain_ue_per_s2_v)
    # on the reference the law does nothing: a non-invasive orbit is one the law leaves alone
    assert law.step(LawInput(t_s, 0.0005, r, rd, None, None)) == pytest.approx(0.0, abs=1e-9)
    assert _law(**{"cbc.derivative_gain_per_s": 40.0}).step(LawInput(t_s, 0.0005, r, rd, None, None)) == \
        pytest.approx(0.0, abs=1e-9)


def test_cbc_gains_and_references_are_checked_parameters():
    base = default_settings("right", PLANT)
    with pytest.raises(ConfigError, match="derivative_gain_per_s"):
        with_parameters(base, {"cbc.derivative_gain_per_s": -1.0})
    with pytest.raises(ConfigError, match="frequency_hz"):
        with_parameters(base, {"cbc.frequency_hz": 0.0})
    assert base.cbc.coefficients_ue() == ((0.0, 0.0),) * 5  # a default cbc law holds the tail at rest


def test_cbc_runs_under_the_safety_layer():
    rig = RigConfig()
    core = make_controllers(PLANT, rig, {"law": "cbc", "transfer_time_s": 0.0, **REFERENCE},
                            {"safety.voltage_limit_v": 5.0}, tails=("right",))["right"]
    # 40 ue of error at Kp = 300 1/s^2 is 120 ue/s^2 = 1.2 V unclipped ...
    small = [core.step(k * 500_000, 0.0) for k in range(40)]
    assert 0.0 < max(abs(v) for v in small) <= 5.0
    # ... a reference far beyond the PZT's authority is held at the limit, never passed on
    core.set_parameters({"cbc.cos_1_ue": 1.0e4})
    big = [core.step((40 + k) * 500_000, 0.0) for k in range(200)]
    assert max(abs(v) for v in big) == pytest.approx(5.0)
