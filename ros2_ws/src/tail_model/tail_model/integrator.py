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

from tail_common.parameters import TAILS, PlantParameters

from .model import ModelCoefficients, derivatives

__all__ = ["rk4_step", "integrate", "Trajectory", "Feedback", "stiffest_frequency_rad_s", "minimum_rate_hz"]

#: forcing(t_s) -> (base_accel_g, force_1, force_2), forces in ue/s^2.
Forcing = Callable[[Any], tuple]


class Feedback:
    """Continuous-time control inside the integration (offline closed-loop studies; not the rig's DSP loop).

    A feedback adds ``n_states`` controller states (e.g. absorber filters) to the tails' four
    and a control force on each tail that depends on the state; :func:`integrate` then
    integrates the augmented system with the same RK4 step.
    """

    #: number of controller states appended after (u1, v1, u2, v2)
    n_states: int = 0

    def evaluate(self, strain_ue: np.ndarray, rate_ue_per_s: np.ndarray, states: np.ndarray):
        """Control forces and controller-state derivatives.

        Parameters
        ----------
        strain_ue, rate_ue_per_s : (2, n) tails' u and u' (rows right, left)
        states : (n_states, n) controller states

        Returns
        -------
        (forces (2, n) in ue/s^2, d states / dt (n_states, n))
        """
        raise NotImplementedError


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
    feedback: Feedback | None = None,
) -> Trajectory:
    """Integrate from ``state0`` for ``duration_s`` with fixed steps, batch or single.

    Components of ``state0`` may be arrays of shape ``(n,)`` (a batch of
    initial conditions and/or of coefficient sets in ``c``). A trajectory that
    passes an escape limit is frozen at its last state inside the limit and
    reported in ``escaped_at_s`` / ``escaped_tail``; it never turns into NaN.
    With ``feedback``, ``state0`` also lists the controller states after the
    tails' four, and the recorded state has ``4 + feedback.n_states`` rows.

    A batch (array components) runs the stacked in-place path
    (:func:`_integrate_stacked`); a single trajectory of Python floats runs
    :func:`rk4_step`, the step the rig uses.
    """
    n_steps = int(round(duration_s / step_s))
    if n_steps < 1 or not math.isclose(n_steps * step_s, duration_s, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(f"duration_s = {duration_s} is not a whole number of steps of {step_s} s")
    if record_every < 1:
        raise ValueError("record_every must be >= 1")
    n_extra = 0 if feedback is None else feedback.n_states
    if len(state0) != 4 + n_extra:
        raise ValueError(f"state0 has {len(state0)} components; expected {4 + n_extra} (tails + feedback states)")
    state = tuple(np.array(x, dtype=float) for x in state0)
    shape = np.broadcast_shapes(*(x.shape for x in state))
    if shape != () or feedback is not None:
        return _integrate_stacked(c, state, shape, t0_s, n_steps, step_s, forcing, record_every, escape_limits_ue,
                                  feedback)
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


def _stacked_coefficients(c: ModelCoefficients):
    """Per-tail coefficient columns, shape (2, 1) or (2, n): rows (right, left)."""

    def col(a, b):
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        return np.stack([a, b]).reshape(2, -1)

    return (col(c.stiffness_1, c.stiffness_2), col(c.two_mu_1, c.two_mu_2), col(c.quad_1, c.quad_2),
            col(c.cubic_1, c.cubic_2), col(c.eta_1, c.eta_2), np.asarray(c.coupling, dtype=float).reshape(1, -1),
            col(c.free_1, c.free_2))


def _integrate_stacked(c, state, shape, t0_s, n_steps, step_s, forcing, record_every, escape_limits_ue, feedback):
    """The batch path of :func:`integrate`: RK4 on a stacked (rows, n) state with in-place numpy operations.

    Rows are (u1, u2, v1, v2, controller states...), so each operation of the ODE
    (:func:`tail_model.model.derivatives`, the same arithmetic) acts on both tails of
    every trajectory at once; the RK4 stages reuse preallocated buffers. This does per step
    about a third of the numpy calls of evaluating ``derivatives`` on separate components,
    which is what makes the batch engine fast (benchmarks/batch_engine.py). Results equal the
    single-trajectory path to rounding (tests/test_integrator.py).
    """
    n = int(np.prod(shape)) if shape != () else 1
    n_extra = len(state) - 4
    order = [0, 2, 1, 3] + list(range(4, 4 + n_extra))  # (u1, v1, u2, v2, ...) <-> (u1, u2, v1, v2, ...)
    y = np.stack([np.broadcast_to(state[i], shape).reshape(n) for i in order])
    stiff, two_mu, quad, cubic, eta, coupling, free = _stacked_coefficients(c)
    limits = np.array(escape_limits_ue, dtype=float).reshape(2, 1)
    k1, k2, k3, k4, tmp, previous = (np.empty_like(y) for _ in range(6))
    t1, t2 = np.empty((2, n)), np.empty((2, n))
    h = step_s

    def rhs(t, z, out, t1=t1, t2=t2):
        ab, f1, f2 = forcing(t)
        u, v = z[0:2], z[2:4]
        force = np.stack(np.broadcast_arrays(np.asarray(f1, dtype=float), np.asarray(f2, dtype=float))).reshape(2, -1)
        if feedback is not None:
            control, d_states = feedback.evaluate(u, v, z[4:])
            force = force + control
            out[4:] = d_states
        # acc = (eta ab - stiffness - cubic u^2) u - 2 mu v - quad v |v| + k u_other + force
        np.multiply(u, u, out=t1)
        t1 *= cubic
        np.subtract(eta * np.asarray(ab, dtype=float).reshape(1, -1) - stiff, t1, out=t1)
        t1 *= u
        np.multiply(two_mu, v, out=t2)
        t1 -= t2
        np.abs(v, out=t2)
        t2 *= v
        t2 *= quad
        t1 -= t2
        np.multiply(coupling, u[::-1], out=t2)
        t1 += t2
        t1 += force
        np.multiply(v, free, out=out[0:2])
        np.multiply(t1, free, out=out[2:4])

    escaped_at = np.full(n, np.nan)
    escaped_tail = np.full(n, -1, dtype=int)
    active = np.ones(n, dtype=bool)
    n_rec = n_steps // record_every + 1
    rec = np.empty((n_rec, len(order), n))
    rec_t = np.empty(n_rec)
    rec[0] = y[order]
    rec_t[0] = t0_s
    j = 1
    hh, h6 = 0.5 * h, h / 6.0
    for i in range(1, n_steps + 1):
        t = t0_s + (i - 1) * h
        np.copyto(previous, y)
        rhs(t, y, k1)
        np.multiply(k1, hh, out=tmp)
        tmp += y
        rhs(t + hh, tmp, k2)
        np.multiply(k2, hh, out=tmp)
        tmp += y
        rhs(t + hh, tmp, k3)
        np.multiply(k3, h, out=tmp)
        tmp += y
        rhs(t + h, tmp, k4)
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= h6
        y += k2
        out = ~(np.abs(y[0:2]) <= limits)  # also true for NaN
        newly = active & out.any(axis=0)
        if newly.any():
            escaped_at[newly] = t0_s + i * h
            escaped_tail[newly] = np.where(out[0, newly], 0, 1)
            active &= ~newly
        if not active.all():
            y[:, ~active] = previous[:, ~active]
        if i % record_every == 0:
            rec[j] = y[order]
            rec_t[j] = t0_s + i * h
            j += 1
    final = y[order]
    if shape == ():
        return Trajectory(rec_t, rec[:, :, 0], float(escaped_at[0]), int(escaped_tail[0]), final[:, 0])
    return Trajectory(rec_t, rec.reshape((n_rec, len(order)) + shape), escaped_at.reshape(shape),
                      escaped_tail.reshape(shape), final.reshape((len(order),) + shape))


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
