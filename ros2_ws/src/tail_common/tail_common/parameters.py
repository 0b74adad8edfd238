"""Identified parameters of the twin-tail model (dissertation ch. 2; docs/model.md).

Model (right tail i = 1, left tail i = 2; u in microstrain, t in seconds)::

    u1'' + w1^2 u1 + 2 mu1 u1' + a1 u1^3 + mu3 u1'|u1'| + k (u1 - u2)
        = eta1 u1 ab(t) + d1(t) + K1 V1
    u2'' + w2^2 u2 + 2 mu2 u2' + a2 u2^3 + mu4 u2'|u2'| + k (u2 - u1)
        = eta2 u2 ab(t) + d2(t) + K2 V2

``ab`` is the base acceleration in g (shaker, parametric excitation), ``d_i``
the exciter-PZT force in ue/s^2 (direct excitation; the dissertation quotes
it in "g", converted with :attr:`PlantParameters.exciter_force_ue_per_s2_per_g`)
and ``V_i`` the control-PZT voltage in V.

Units were reconstructed (the OCR dropped them; docs/model.md): mu in 1/s, mu3 in
1/ue, alpha in 1/(s^2 ue^2), eta in 1/(s^2 g), k in 1/s^2. ``w_i`` is the ODE
parameter; with the other tail clamped a tail rings at sqrt(w_i^2 + k).

The coupling is k (u1 - u2) as in eqs 2.1-2.2; the dissertation's
multiple-scales equations write eta_i k, which with the identified values
would exceed w_i^2 (docs/model.md), so every derivation in this project uses k.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

from .config import from_mapping, load_document, param, to_mapping, validate, write_document
from .errors import ConfigError

__all__ = [
    "TAILS",
    "tail_index",
    "TailParameters",
    "PlantParameters",
    "load_plant_parameters",
    "write_plant_parameters",
    "default_plant_parameters_path",
]

#: Tail names in model order: index 0 is tail 1 (right), index 1 is tail 2 (left).
TAILS = ("right", "left")


def tail_index(name: str) -> int:
    """0 for ``'right'``, 1 for ``'left'``; :class:`ConfigError` for any other name."""
    try:
        return TAILS.index(name)
    except ValueError:
        raise ConfigError(f"tail {name!r} is unknown; accepted: {', '.join(TAILS)}") from None


@dataclasses.dataclass(frozen=True)
class TailParameters:
    """One tail's first bending mode, in the model units of docs/model.md."""

    natural_frequency_hz: float = param(
        description="w_i / 2 pi, the ODE's linear natural frequency (not the clamped or coupled one)",
        unit="Hz",
        gt=0.0,
    )
    linear_damping_per_s: float = param(
        description="mu_i in the term 2 mu_i u_i' (nonlinear fit of ch. 2.4.3)", unit="1/s", ge=0.0
    )
    quadratic_damping_per_ue: float = param(
        description="mu_3 / mu_4 in the term mu u'|u'| (airflow drag)", unit="1/ue", ge=0.0
    )
    cubic_stiffness_per_s2_ue2: float = param(
        description="alpha_i in the term alpha u^3; negative is softening (the identified tails)",
        unit="1/(s^2 ue^2)",
    )
    parametric_gain_per_s2_g: float = param(
        description="eta_i in the term eta_i u_i ab(t) (base acceleration in g)", unit="1/(s^2 g)", ge=0.0
    )
    actuator_gain_ue_per_s2_v: float = param(
        description="K_i, control force per PZT volt (not reported; see README, Actuator authority)",
        unit="ue/(s^2 V)",
        gt=0.0,
    )

    def __post_init__(self) -> None:
        validate(self)

    @property
    def natural_frequency_rad_s(self) -> float:
        """w_i in rad/s."""
        return 2.0 * math.pi * self.natural_frequency_hz


@dataclasses.dataclass(frozen=True)
class PlantParameters:
    """Both tails, their coupling and the exciter conversion."""

    right: TailParameters = param(description="right tail (tail 1)")
    left: TailParameters = param(description="left tail (tail 2)")
    coupling_per_s2: float = param(description="k in k (u1 - u2), structural + aerodynamic", unit="1/s^2", ge=0.0)
    exciter_force_ue_per_s2_per_g: float = param(
        description=(
            "direct-excitation force per quoted 'g' of the exciter PZTs; the dissertation gives none, "
            "its Fig 5.4 amplitudes (2 g: right ~140 ue, left ~200 ue) imply about 9e3"
        ),
        unit="(ue/s^2)/g",
        gt=0.0,
    )

    def __post_init__(self) -> None:
        validate(self)

    def tail(self, name: str) -> TailParameters:
        """Parameters of tail ``'right'`` or ``'left'``."""
        if name not in TAILS:
            raise ConfigError(f"tail {name!r} is unknown; accepted: {', '.join(TAILS)}")
        return getattr(self, name)

    def clamped_frequency_hz(self, name: str) -> float:
        """Linear frequency of one tail with the other held fixed: sqrt(w_i^2 + k) / 2 pi."""
        w = self.tail(name).natural_frequency_rad_s
        return math.sqrt(w * w + self.coupling_per_s2) / (2.0 * math.pi)

    def well_edge_ue(self, name: str) -> float:
        """Strain at which a softening tail's restoring force (w^2 + k) u + alpha u^3 vanishes.

        Beyond it the potential well has no wall: a trajectory that passes it
        escapes (leaves the model's validity). Infinite for a hardening or
        linear tail.
        """
        p = self.tail(name)
        if p.cubic_stiffness_per_s2_ue2 >= 0.0:
            return math.inf
        w = p.natural_frequency_rad_s
        return math.sqrt((w * w + self.coupling_per_s2) / -p.cubic_stiffness_per_s2_ue2)

    def replace(self, **changes) -> "PlantParameters":
        """Copy with fields changed; tails take a mapping of their own changes."""
        for name in TAILS:
            if isinstance(changes.get(name), dict):
                changes[name] = dataclasses.replace(getattr(self, name), **changes[name])
        return dataclasses.replace(self, **changes)


def default_plant_parameters_path() -> pathlib.Path:
    """The identified parameters shipped with the package (config/plant_params.yaml)."""
    from .resources import config_path

    return config_path("plant_params.yaml")


def load_plant_parameters(path: str | pathlib.Path | None = None) -> PlantParameters:
    """Load a plant parameter file strictly: every field present, none unknown.

    Raises :class:`ConfigError` naming the file and the bad field.
    """
    path = pathlib.Path(path) if path is not None else default_plant_parameters_path()
    try:
        return from_mapping(PlantParameters, load_document(path))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def write_plant_parameters(path: str | pathlib.Path, params: PlantParameters, header: str = "") -> None:
    """Write ``params`` as a file :func:`load_plant_parameters` (and the plant node) reads as is."""
    write_document(path, to_mapping(params), header=header)
