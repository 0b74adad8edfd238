"""Floquet multipliers of linear periodic systems z' = A(t) z: the monodromy matrix over one period.

The stability of a periodic response of the full ODE is that of its variational equations,
a linear system with T-periodic coefficients. Its monodromy matrix M (the state transition
over one period) has the Floquet multipliers mu as eigenvalues; the response is stable when
every |mu| < 1. The Floquet exponents ``log(mu) / T`` (complex logarithm, 1/s) play the part
of the Jacobian's eigenvalues of an equilibrium: stable when every real part is negative, a
real multiplier through +1 is a fold or branch point, through -1 a period doubling, a complex
pair through the unit circle a Neimark-Sacker (secondary Hopf) bifurcation, where a
periodically modulated (quasi-periodic) response starts.

:func:`monodromy` integrates the variational equations with the fourth-order Magnus method
(two Gauss-Legendre nodes per step): per step the propagator is
``exp(h/2 (A1 + A2) + sqrt(3) h^2 / 12 [A2, A1])``, every step's exponential at once (a
Taylor series, the steps being short) and the product by pairwise reduction, so that a whole
period costs a few dozen vectorised operations instead of a loop over steps. The error is
O(h^4) per period; :func:`gauss_nodes` gives the sampling instants of A.
"""

from __future__ import annotations

import math

import numpy as np


__all__ = ["gauss_nodes", "monodromy", "exponents"]

_GAUSS = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)


def gauss_nodes(period: float, steps: int) -> np.ndarray:
    """Sampling instants of A for :func:`monodromy`: shape (steps, 2), in the units of ``period``."""
    h = period / steps
    start = h * np.arange(steps)
    return start[:, None] + h * np.array(_GAUSS)[None, :]


def _expm_small(omega: np.ndarray, order: int = 7) -> np.ndarray:
    """exp of a stack of small matrices (norm well below 1): Taylor series, scaled and squared if needed."""
    norm = float(np.abs(omega).sum(axis=-1).max()) if omega.size else 0.0
    squarings = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    a = omega / (2.0 ** squarings)
    out = np.broadcast_to(np.eye(omega.shape[-1]), omega.shape).copy()
    term = out.copy()
    for k in range(1, order + 1):
        term = term @ a / k
        out += term
    for _ in range(squarings):
        out = out @ out
    return out


def monodromy(a_nodes: np.ndarray, period: float) -> np.ndarray:
    """Monodromy matrix of z' = A(t) z over one period from A at :func:`gauss_nodes`.

    Parameters
    ----------
    a_nodes : (steps, 2, n, n) A at the two Gauss nodes of every step (or (..., steps, 2, n, n)
        for a batch of systems)
    period : the period, in the time unit of A

    Returns
    -------
    (n, n) (or (..., n, n)) state transition matrix from t = 0 to t = period.
    """
    a_nodes = np.asarray(a_nodes, dtype=float)
    steps = a_nodes.shape[-4]
    h = period / steps
    a1, a2 = a_nodes[..., 0, :, :], a_nodes[..., 1, :, :]
    omega = 0.5 * h * (a1 + a2) + (math.sqrt(3.0) / 12.0) * h * h * (a2 @ a1 - a1 @ a2)
    props = _expm_small(omega)
    # Product P_{s-1} ... P_1 P_0 by pairwise reduction along the step axis (later steps on the left).
    while props.shape[-3] > 1:
        if props.shape[-3] % 2:
            eye = np.broadcast_to(np.eye(props.shape[-1]), props[..., :1, :, :].shape)
            props = np.concatenate([props, eye], axis=-3)
        props = props[..., 1::2, :, :] @ props[..., 0::2, :, :]
    return props[..., 0, :, :]


def exponents(monodromy_matrix: np.ndarray, period_s: float) -> np.ndarray:
    """Floquet exponents log(mu) / T (1/s, complex logarithm) of a monodromy matrix, sorted by real part.

    A multiplier 0 (never for these damped oscillators) would give -inf.
    """
    mu = np.linalg.eigvals(monodromy_matrix)
    with np.errstate(divide="ignore"):
        out = np.log(mu.astype(complex)) / period_s
    return out[np.argsort(-out.real, kind="stable")]
