"""Accuracy of the rig's fixed-step RK4 against a tight-tolerance reference, error vs step.

The reference is scipy's DOP853 at rtol 1e-12 on the same ODE. The case is
the main job's: parametric excitation at 3 g, 18 Hz, from a 5 ue pluck of the
right tail, integrated for 8 s (the response grows to its ~150/460 ue steady
state, strongly nonlinear). Reported: the largest strain error over the run
relative to the largest strain, for several steps, and the observed order.

The quadratic damping mu u'|u'| has a discontinuous second derivative at
u' = 0, so RK4 does not keep a clean 4th order on the full model (the smooth
model without it does; tests/test_integrator.py checks that).

Usage: python scripts/integrator_accuracy.py
"""

import math

import numpy as np
from scipy.integrate import solve_ivp

from tail_common.parameters import load_plant_parameters
from tail_model.integrator import integrate, stiffest_frequency_rad_s
from tail_model.model import ModelCoefficients, derivatives

F_G, F_HZ, DURATION_S = 3.0, 18.0, 8.0
STEPS_S = (0.002, 0.001, 0.0005, 0.00025, 0.000125)


def main() -> None:
    params = load_plant_parameters()
    c = ModelCoefficients.from_parameters(params)
    w_max = stiffest_frequency_rad_s(params, F_G)
    w = 2 * math.pi * F_HZ
    state0 = (5.0, 0.0, 0.0, 0.0)
    t_eval = np.arange(0.0, DURATION_S + 1e-12, 0.002)
    ref = solve_ivp(lambda t, y: derivatives(c, *y, F_G * math.cos(w * t), 0.0, 0.0), (0.0, DURATION_S), state0,
                    method="DOP853", rtol=1e-12, atol=1e-9, t_eval=t_eval).y
    scale = np.abs(ref[[0, 2]]).max()
    print(f"RK4 vs DOP853 (rtol 1e-12): {F_G:g} g at {F_HZ:g} Hz, 5 ue pluck, {DURATION_S:g} s; "
          f"max |strain| {scale:.1f} ue")
    print(f"{'step (ms)':>10} {'w_max h':>8} {'max error (ue)':>15} {'relative':>10} {'order':>6}")
    previous = None
    for h in STEPS_S:
        tr = integrate(c, state0, 0.0, DURATION_S, h, lambda t: (F_G * np.cos(w * t), 0.0, 0.0),
                       record_every=int(round(0.002 / h)))
        err = np.abs(tr.state[:, [0, 2]].T - ref[[0, 2]]).max()
        order = "" if previous is None else f"{math.log2(previous / err):.1f}"
        print(f"{h * 1e3:10.4g} {w_max * h:8.4f} {err:15.3e} {err / scale:10.2e} {order:>6}")
        previous = err


if __name__ == "__main__":
    main()
