"""Equilibria of the modulation equations: Newton solve, eigenvalues, classification (appendix A.1).

An equilibrium x* of x' = f(x) is a steady periodic response of the tails
(amplitudes a_i = sqrt(p_i^2 + q_i^2)). Its stability follows from the
eigenvalues of the Jacobian df/dx at x*: all real parts negative -> stable.
Classification follows appendix A.1 with the usual names: sink (stable node),
stable focus (a sink with complex eigenvalues), source / unstable focus (all
real parts positive), saddle (some positive, some negative), and
nonhyperbolic when an eigenvalue sits on the imaginary axis (within
``zero_tolerance`` of the largest eigenvalue's modulus).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tail_common.errors import ConvergenceError

from .modulation import ModulationSystem

__all__ = ["Equilibrium", "classify", "newton", "solve_equilibrium", "analyse"]


@dataclasses.dataclass(frozen=True)
class Equilibrium:
    """A steady state of the modulation equations.

    Attributes
    ----------
    x : (n,) state (p, q per oscillator), ue
    amplitudes_ue : (m,) amplitude per oscillator (tails, then absorbers)
    eigenvalues : (n,) of the Jacobian, 1/s (slow time = time, epsilon = 1)
    stable : all real parts < 0
    kind : classification (see module docstring)
    """

    x: np.ndarray
    amplitudes_ue: np.ndarray
    eigenvalues: np.ndarray
    stable: bool
    kind: str


def classify(eigenvalues: np.ndarray, zero_tolerance: float = 1e-9) -> str:
    """Appendix A.1 type of a fixed point from its Jacobian's eigenvalues."""
    ev = np.asarray(eigenvalues)
    scale = max(1.0, float(np.abs(ev).max(initial=0.0)))
    re = ev.real
    zero = np.abs(re) <= zero_tolerance * scale
    complex_pair = bool((np.abs(ev.imag) > zero_tolerance * scale).any())
    if zero.any():
        return "nonhyperbolic"
    if (re < 0).all():
        return "stable focus" if complex_pair else "stable node"
    if (re > 0).all():
        return "unstable focus" if complex_pair else "unstable node"
    return "saddle"


def newton(fun, jac, x0: np.ndarray, *, tol: float = 1e-10, max_iter: int = 40, scale: float = 1.0,
           stall_limit: int | None = None) -> np.ndarray:
    """Damped Newton iteration for fun(x) = 0 (used for equilibria and for continuation correctors).

    Converged when the step is below ``tol * scale`` and the residual below
    ``tol * scale`` times the Jacobian's norm. The step is halved while the
    residual grows (up to 10 times), which keeps a start far from the root from
    diverging. ``stall_limit``: give up after that many consecutive iterations in which
    no halving decreased the residual (a start stuck near a minimum of |f| that is no
    root; multi-start seeds). Raises :class:`ConvergenceError`.
    """
    x = np.array(x0, dtype=float)
    r = fun(x)
    norm = np.linalg.norm(r)
    stalled = 0
    for _ in range(max_iter):
        J = jac(x)
        if not (np.isfinite(J).all() and np.isfinite(norm)):
            raise ConvergenceError("Newton iteration diverged")
        try:
            dx = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            raise ConvergenceError("singular Jacobian during Newton iteration") from None
        lam = 1.0
        for _ in range(10):
            trial = x + lam * dx
            r_trial = fun(trial)
            n_trial = np.linalg.norm(r_trial)
            if np.isfinite(n_trial) and n_trial <= max(norm, 1e-300) * (1.0 - 1e-4 * lam) + 1e-12 * scale:
                stalled = 0
                break
            lam *= 0.5
        else:
            stalled += 1
            if stall_limit is not None and stalled >= stall_limit:
                raise ConvergenceError(f"Newton stalled at residual {norm:.3g} (no descent along the Newton step)")
        x, r, norm = trial, r_trial, n_trial
        if not np.isfinite(x).all():
            break
        if lam * np.linalg.norm(dx) <= tol * scale and norm <= tol * scale * max(1.0, np.linalg.norm(J)):
            return x
    raise ConvergenceError(f"Newton did not converge in {max_iter} iterations (residual {norm:.3g})")


def analyse(system: ModulationSystem, x: np.ndarray) -> Equilibrium:
    """Eigenvalues, stability and type of a (converged) equilibrium ``x``."""
    x = np.asarray(x, dtype=float)
    ev = np.linalg.eigvals(system.jacobian(x))
    ev = ev[np.lexsort((ev.imag, -ev.real))]
    return Equilibrium(x=x, amplitudes_ue=system.amplitudes(x), eigenvalues=ev, stable=bool((ev.real < 0).all()),
                       kind=classify(ev))


def solve_equilibrium(system: ModulationSystem, x0: np.ndarray, *, tol: float = 1e-10) -> Equilibrium:
    """Newton-solve f(x) = 0 from ``x0`` and analyse the result.

    Raises :class:`ConvergenceError` with a one-line message naming the case and the start.
    """
    x0 = np.asarray(x0, dtype=float)
    scale = max(1.0, float(np.abs(x0).max(initial=0.0)))
    try:
        x = newton(system.rhs, system.jacobian, x0, tol=tol, scale=scale)
    except ConvergenceError as err:
        amps = ", ".join(f"{a:.3g}" for a in system.amplitudes(x0))
        raise ConvergenceError(f"{system.case.case}: no equilibrium found from the start with amplitudes "
                               f"({amps}) ue: {err}") from None
    return analyse(system, x)
