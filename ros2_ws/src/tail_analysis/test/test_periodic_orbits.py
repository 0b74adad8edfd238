"""Shooting on the full ODE (periodic_orbits) against the exact response and Floquet multipliers of a linear plant.

The nonlinear orbits are checked against long-time simulation of the rig (the open-loop sweep in
``test_cbc.py``) and against the continuation on the simulated rig.
"""

import dataclasses
import math

import numpy as np
import pytest

from tail_analysis.periodic_orbits import ForcedCase, orbit_at_amplitude, settled_orbit, trace_amplitude_branch
from tail_common.parameters import load_plant_parameters

PLANT = load_plant_parameters()
LINEAR = dataclasses.replace(
    PLANT, right=dataclasses.replace(PLANT.right, quadratic_damping_per_ue=0.0, cubic_stiffness_per_s2_ue2=0.0),
    left=dataclasses.replace(PLANT.left, quadratic_damping_per_ue=0.0, cubic_stiffness_per_s2_ue2=0.0))


def _state_matrix(p):
    """x' = M x for x = (u1, v1, u2, v2) of the unforced linear plant (written out here, not taken from the model)."""
    w1, w2, k = (2 * math.pi * p.right.natural_frequency_hz) ** 2, (2 * math.pi * p.left.natural_frequency_hz) ** 2, \
        p.coupling_per_s2
    m1, m2 = p.right.linear_damping_per_s, p.left.linear_damping_per_s
    return np.array([[0, 1, 0, 0], [-(w1 + k), -2 * m1, k, 0], [0, 0, 0, 1], [k, 0, -(w2 + k), -2 * m2]])


@pytest.mark.parametrize("frequency_hz", [8.8, 9.3])
def test_linear_plant_orbit_is_the_exact_steady_response(frequency_hz):
    case = ForcedCase("primary", frequency_hz, (1.0, 0.0), tail="right", steps_per_period=512)
    orbit = orbit_at_amplitude(LINEAR, case, 50.0)
    w = 2 * math.pi * frequency_hz
    m = _state_matrix(LINEAR)
    # u = Re(X exp(i w t)): (i w - M) X = B F K_e, force on v1
    b = np.array([0, LINEAR.exciter_force_ue_per_s2_per_g, 0, 0], dtype=complex)
    x = np.linalg.solve(1j * w * np.eye(4) - m, b)  # per g
    assert orbit.forcing_g == pytest.approx(50.0 / abs(x[0]), rel=1e-6)
    assert orbit.amplitude_ue[1] == pytest.approx(50.0 * abs(x[2]) / abs(x[0]), rel=1e-6)
    # Floquet multipliers of a linear system: exp(lambda T), lambda the state matrix's eigenvalues
    expected = np.exp(np.linalg.eigvals(m) * 2 * math.pi / w)
    assert np.sort(np.abs(orbit.multipliers)) == pytest.approx(np.sort(np.abs(expected)), rel=1e-4)
    assert orbit.stable


def test_linear_branch_has_no_fold_and_force_proportional_to_amplitude():
    case = ForcedCase("primary", 8.8, (1.0, 0.0), tail="right", steps_per_period=256)
    branch = trace_amplitude_branch(LINEAR, case, [20.0, 40.0, 80.0])
    assert not branch.folds and branch.stable.all()
    assert branch.forcing_g / branch.forcing_g[0] == pytest.approx([1.0, 2.0, 4.0], rel=1e-6)


def test_settled_orbit_is_where_the_nonlinear_trajectory_from_rest_goes():
    case = ForcedCase("primary", 8.8, (1.0, 0.0), tail="right", steps_per_period=256)
    settled = settled_orbit(PLANT, case, 0.9, state0=(0.0, 0.0, 0.0, 0.0), settle_periods=400)
    # the same orbit found from the other end: Newton on F at the settled orbit's amplitude, from the linear guess
    by_amplitude = orbit_at_amplitude(PLANT, case, settled.amplitude_ue[0])
    assert settled.stable and by_amplitude.forcing_g == pytest.approx(0.9, rel=1e-8)
    assert np.allclose(settled.state0, by_amplitude.state0, rtol=1e-6, atol=1e-6)
