"""Fixed-step integration of the twin-tail ODE.

Classic fourth-order Runge-Kutta with a fixed step: a lockstep rig needs a
state exactly at every sample instant, and a fixed step makes a run
bit-reproducible. The forcing (base acceleration, direct force and the held
control force) is evaluated at the stage times, so a sine excitation is
followed exactly inside a step rather than sampled and held.

Accuracy against a tight-tolerance reference (scipy ``solve_ivp``, DOP853,
rtol 1e-12) is measured by ``scripts/integrator_accuracy.py`` and quoted in
the README; :func:`minimum_rate_hz` is the start-up check that refuses a
sample rate the integrator cannot hold.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np

from .model import ModelCoefficients, derivatives
from .parameters import TAILS, PlantParameters

__all__ = ["rk4_step", "integrate", "Trajectory", "stiffest_frequency_rad_s", "minimum_rate_hz"]

#: forcing(t_s) -> (base_accel_g, force_1, force_2), forces in ue/s^2.
Forcing = Callable[[Any], tuple]


def rk4_step(c: ModelCoefficients, t: float, h: float, state: tuple, forcing: Forcing) -> tuple:
    """One RK4 step of length ``h`` s from ``state`` at time ``t`` s."""
    u1, v1, u2, v2 = state
    hh = 0.5 * h
    ab, f1, f2 = forcing(t)
    a1, b1, a2, b2 = derivatives(c, u1, v1, u2, v2, ab, f1, f2)
    ab, f1, f2 = forcing(t + hh)
    c1, d1, c2, d2 = derivatives(c, u1 + hh * a1, v1 + hh * b1, u2 + hh * a2, v2 + hh * b2, ab, f1, f2)
    e1, g1, e2, g2 = derivatives(c, u1 + hh * c1, v1 + hh * d1, u2 + hh * c2, v2 + hh * d2, ab, f1, f2)
    ab, f1, f2 = forcing(t + h)
    p1, q1, p2, q2 = derivatives(c, u1 + h * e1, v1 + h * g1, u2 + h * e2, v2 + h * g2, ab, f1, f2)
    h6 = h / 6.0
    return (
        u1 + h6 * (a1 + 2.0 * c1 + 2.0 * e1 + p1),
        v1 + h6 * (b1 + 2.0 * d1 + 2.0 * g1 + q1),
        u2 + h6 * (a2 + 2.0 * c2 + 2.0 * e2 + p2),
        v2 + h6 * (b2 + 2.0 * d2 + 2.0 * g2 + q2),
    )


@dataclasses.dataclass
class Trajectory:
    """Result of :func:`integrate`.

    Attributes
    ----------
    t_s : (m,) recorded times
    state : (m, 4, ...) recorded ``(u1, v1, u2, v2)``; batch axes follow
    escaped_at_s : float or (n,) array, NaN where the trajectory stayed in the well
    escaped_tail : int or (n,) array, -1 where none escaped, else 0 (right) / 1 (left)
    final_state : (4, ...) state at the end, whatever ``record_every`` was
    """

    t_s: np.ndarray
    state: np.ndarray
    escaped_at_s: Any
    escaped_tail: Any
    final_state: np.ndarray

    @property
    def escaped(self) -> Any:
        """True where the trajectory left the potential well."""
        return ~np.isnan(self.escaped_at_s)


def integrate(
    c: ModelCoefficients,
    state0: tuple,
    t0_s: float,
    duration_s: float,
    step_s: float,
    forcing: Forcing,
    *,
    record_every: int = 1,
    escape_limits_ue: tuple[float, float] = (math.inf, math.inf),
) -> Trajectory:
    """Integrate from ``state0`` for ``duration_s`` with fixed steps, batch or single.

    Components of ``state0`` may be arrays of shape ``(n,)`` (a batch of
    initial conditions and/or of coefficient sets in ``c``). A trajectory that
    passes an escape limit is frozen at its last state inside the limit and
    reported in ``escaped_at_s`` / ``escaped_tail``; it never turns into NaN.
    """
    n_steps = int(round(duration_s / step_s))
    if n_steps < 1 or not math.isclose(n_steps * step_s, duration_s, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(f"duration_s = {duration_s} is not a whole number of steps of {step_s} s")
    if record_every < 1:
        raise ValueError("record_every must be >= 1")
    state = tuple(np.array(x, dtype=float) for x in state0)
    shape = np.broadcast_shapes(*(x.shape for x in state))
    state = tuple(np.broadcast_to(x, shape).copy() for x in state)
    lim1, lim2 = escape_limits_ue
    escaped_at = np.full(shape, np.nan)
    escaped_tail = np.full(shape, -1, dtype=int)
    n_rec = n_steps // record_every + 1
    rec = np.empty((n_rec,) + (4,) + shape)
    rec_t = np.empty(n_rec)
    rec[0] = np.stack(state)
    rec_t[0] = t0_s
    active = np.ones(shape, dtype=bool)
    j = 1
    for i in range(1, n_steps + 1):
        t = t0_s + (i - 1) * step_s
        new = rk4_step(c, t, step_s, state, forcing)
        out_1 = ~(np.abs(new[0]) <= lim1)  # also true for NaN
        out_2 = ~(np.abs(new[2]) <= lim2)
        newly = active & (out_1 | out_2)
        if newly.any():
            escaped_at[newly] = t0_s + i * step_s
            escaped_tail[newly] = np.where(out_1[newly], 0, 1)
            active &= ~newly
        if active.all():
            state = new
        else:
            state = tuple(np.where(active, a, b) for a, b in zip(new, state))
        if i % record_every == 0:
            rec[j] = np.stack(state)
            rec_t[j] = t0_s + i * step_s
            j += 1
    final = np.stack(state)
    if shape == ():
        return Trajectory(rec_t, rec, float(escaped_at), int(escaped_tail), final)
    return Trajectory(rec_t, rec, escaped_at, escaped_tail, final)


def stiffest_frequency_rad_s(params: PlantParameters, max_base_accel_g: float) -> float:
    """Largest linear frequency the integrator meets, rad/s.

    The coupled stiffness matrix [[w1^2+k, -k], [-k, w2^2+k]] plus the largest
    stiffening the parametric term eta u ab can add at the shaker's limit.
    """
    k = params.coupling_per_s2
    s1 = params.right.natural_frequency_rad_s**2 + k
    s2 = params.left.natural_frequency_rad_s**2 + k
    top = 0.5 * (s1 + s2) + math.sqrt(0.25 * (s1 - s2) ** 2 + k * k)
    eta = max(params.tail(n).parametric_gain_per_s2_g for n in TAILS)
    return math.sqrt(top + eta * max_base_accel_g)


#: RK4 is stable on the imaginary axis up to w h = 2 sqrt(2); we keep a margin.
RK4_STABLE_WH = 2.5


def minimum_rate_hz(params: PlantParameters, max_base_accel_g: float) -> float:
    """Lowest integration rate (sample rate x substeps) the model tolerates, Hz.

    Two conditions, the stricter wins:

    * stability: w_max h <= 2.5 (RK4's limit on the imaginary axis is 2.83);
    * fidelity: RK4's artificial damping per step, (w h)^6 / 144 of the
      amplitude, stays below 1 % of the lightest physical damping per step,
      mu_min h. The identified tails are damped at only 0.02 % of critical,
      so a step that is merely stable would swamp their damping.
    """
    w = stiffest_frequency_rad_s(params, max_base_accel_g)
    rate = w / RK4_STABLE_WH
    mu = min(params.tail(n).linear_damping_per_s for n in TAILS)
    if mu > 0.0:
        # (w h)^6 / 144 <= 0.01 mu h  <=>  (w h)^5 <= 1.44 mu / w
        wh = (1.44 * mu / w) ** 0.2
        rate = max(rate, w / wh)
    return rate
