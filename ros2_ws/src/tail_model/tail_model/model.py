"""The two-tail ODE (dissertation eqs 2.1-2.2 / 5.1-5.2 with forcing and control).

State is the tuple ``(u1, v1, u2, v2)``: strain (ue) and strain rate (ue/s) of
the right and left tails. Every function here is written with arithmetic
operators only, so the same code integrates one trajectory with Python floats
(the plant node, fast and bit-reproducible) or a batch with numpy arrays of
shape ``(n,)`` per component (initial-condition or parameter studies).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, tail_index

__all__ = ["ModelCoefficients", "derivatives", "escape_limits_ue"]


@dataclasses.dataclass(frozen=True)
class ModelCoefficients:
    """ODE coefficients in integration form.

    Each field is a float or a numpy array broadcastable against the batch
    (one entry per trajectory for parameter studies).
    ``free_i`` is 1.0 for a free tail and 0.0 for a clamped one.
    """

    stiffness_1: Any  # w1^2 + k, 1/s^2
    stiffness_2: Any
    two_mu_1: Any  # 2 mu1, 1/s
    two_mu_2: Any
    quad_1: Any  # mu3, 1/ue
    quad_2: Any
    cubic_1: Any  # alpha1, 1/(s^2 ue^2)
    cubic_2: Any
    eta_1: Any  # 1/(s^2 g)
    eta_2: Any
    coupling: Any  # k, 1/s^2
    free_1: Any
    free_2: Any

    @classmethod
    def from_parameters(cls, params: PlantParameters, clamped: Sequence[str] = ()) -> "ModelCoefficients":
        """Coefficients of one plant; ``clamped`` lists tails held fixed."""
        for name in clamped:
            tail_index(name)
        r, l, k = params.right, params.left, params.coupling_per_s2
        return cls(
            stiffness_1=r.natural_frequency_rad_s**2 + k,
            stiffness_2=l.natural_frequency_rad_s**2 + k,
            two_mu_1=2.0 * r.linear_damping_per_s,
            two_mu_2=2.0 * l.linear_damping_per_s,
            quad_1=r.quadratic_damping_per_ue,
            quad_2=l.quadratic_damping_per_ue,
            cubic_1=r.cubic_stiffness_per_s2_ue2,
            cubic_2=l.cubic_stiffness_per_s2_ue2,
            eta_1=r.parametric_gain_per_s2_g,
            eta_2=l.parametric_gain_per_s2_g,
            coupling=k,
            free_1=0.0 if "right" in clamped else 1.0,
            free_2=0.0 if "left" in clamped else 1.0,
        )

    @classmethod
    def stack(cls, coefficients: Sequence["ModelCoefficients"]) -> "ModelCoefficients":
        """Batch of plants: each field becomes an array with one entry per plant."""
        return cls(
            **{
                f.name: np.array([getattr(c, f.name) for c in coefficients], dtype=float)
                for f in dataclasses.fields(cls)
            }
        )


def derivatives(c: ModelCoefficients, u1, v1, u2, v2, base_accel_g, force_1, force_2):
    """Right-hand side of the ODE.

    Parameters
    ----------
    c : ModelCoefficients
    u1, v1, u2, v2 : strain (ue) and strain rate (ue/s), floats or arrays
    base_accel_g : ab(t), base acceleration in g
    force_1, force_2 : direct plus control force on each tail, ue/s^2

    Returns
    -------
    (du1, dv1, du2, dv2) in ue/s and ue/s^2.
    """
    acc_1 = (
        (c.eta_1 * base_accel_g - c.stiffness_1 - c.cubic_1 * u1 * u1) * u1
        - c.two_mu_1 * v1
        - c.quad_1 * v1 * abs(v1)
        + c.coupling * u2
        + force_1
    )
    acc_2 = (
        (c.eta_2 * base_accel_g - c.stiffness_2 - c.cubic_2 * u2 * u2) * u2
        - c.two_mu_2 * v2
        - c.quad_2 * v2 * abs(v2)
        + c.coupling * u1
        + force_2
    )
    return v1 * c.free_1, acc_1 * c.free_1, v2 * c.free_2, acc_2 * c.free_2


def escape_limits_ue(params: PlantParameters, margin: float) -> tuple[float, float]:
    """Strain beyond which each tail is declared escaped: ``margin`` times its well edge.

    The well edge is where the restoring force (w^2 + k) u + alpha u^3 of a
    softening tail vanishes; past it the force points outward and the
    trajectory diverges within a few cycles. The margin (> 1) leaves room for
    the instantaneous stiffening of the parametric term and the coupling,
    which can carry a bounded response briefly past the static edge.
    """
    if not margin > 1.0:
        raise ConfigError(f"escape_margin = {margin!r} must be > 1 (multiple of the well edge)")
    return tuple(margin * params.well_edge_ue(name) for name in TAILS)  # type: ignore[return-value]
