"""Independent reference computations for the tests of the model and of the analysis built on it."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from tail_common.parameters import PlantParameters

from .model import ModelCoefficients

__all__ = ["floquet_threshold_g"]


def floquet_threshold_g(params: PlantParameters, frequency_hz: float) -> float:
    """Shaker amplitude (g) at which the trivial response loses stability at ``frequency_hz`` (Floquet).

    An independent reference for tests: the monodromy matrix of the linearised ODE from scipy's DOP853
    (rtol 1e-11) over one period, bisected on its largest multiplier (30 halvings of [0, 5] g).
    """
    c = ModelCoefficients.from_parameters(params)
    w, period = 2 * math.pi * frequency_hz, 1.0 / frequency_hz

    def largest_multiplier(f_g):
        def rhs(t, y):
            u1, v1, u2, v2 = y
            ab = f_g * math.cos(w * t)
            return [v1, (c.eta_1 * ab - c.stiffness_1) * u1 - c.two_mu_1 * v1 + c.coupling * u2,
                    v2, (c.eta_2 * ab - c.stiffness_2) * u2 - c.two_mu_2 * v2 + c.coupling * u1]

        m = np.column_stack([solve_ivp(rhs, (0, period), e, method="DOP853", rtol=1e-11, atol=1e-13).y[:, -1]
                             for e in np.eye(4)])
        return np.abs(np.linalg.eigvals(m)).max()

    lo, hi = 0.0, 5.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if largest_multiplier(mid) > 1.0 else (mid, hi)
    return hi
