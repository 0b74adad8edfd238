"""The rig core: what its force channel reports for short hammer pulses."""

import math

import numpy as np
import pytest

from tail_common.acquisition import BridgeConfig, LowPassConfig
from tail_common.parameters import load_plant_parameters
from tail_excitation.programs import ExcitationProgram, HammerEvent, QuietStep
from tail_model.rig import RigConfig
from tail_model.simulation import simulate


@pytest.mark.parametrize("order", [0, 2])
@pytest.mark.parametrize("pulse_s", [0.0007, 0.002, 0.01])
def test_measured_hammer_pulse_keeps_its_impulse(order, pulse_s):
    peak = 1e5
    program = ExcitationProgram(steps=(QuietStep(1.0),), events=(
        HammerEvent(0.1003, "left", peak, pulse_duration_s=pulse_s),))
    rig = RigConfig(strain_gage=BridgeConfig(noise_rms_v=0.0), accelerometer_noise_rms_g=0.0,
                    acquisition_filter=LowPassConfig(100.0, order))
    result = simulate(load_plant_parameters(), rig, program, 0.5)
    measured = result.excitation_force_ue_per_s2[:, 1].sum() * 0.0005
    # The half-sine's impulse is 2 peak T / pi, whatever the pulse's alignment with the samples.
    assert measured == pytest.approx(2 * peak * pulse_s / math.pi, rel=1e-6)
    assert np.all(result.excitation_force_ue_per_s2[:, 0] == 0.0)
