"""The networks of chapter 4 in physical units: emulator, neurocontroller, reference models.

* :class:`Emulator` -- the 5-5-1 MLP that predicts a tail's measured strain
  y(k) (ue) from f(k), f(k-1), f(k-2) (actuator volts; f(k) is the voltage
  held over [t_(k-1), t_k), see :mod:`tail_analysis.neural_training.data`) and
  y(k-1), y(k-2). One-step ("series-parallel") prediction feeds it measured
  strains; free-run ("parallel", recursive) prediction feeds it its own.
* :class:`Neurocontroller` -- the 2-5-1 MLP that computes f(k) (V) from
  y(k-1), y(k-2): when the controller answers the strain sample y_j it
  returns ``voltage(y_j, y_(j-1))``, the command held over [t_j, t_(j+1)).
  Its output unit is tanh, so its command is bounded by ``voltage_scale_v``.
* :class:`ReferenceModel` -- the closed-loop response the neurocontroller is
  trained to follow from the state it starts in: ``zero`` (no vibration) or
  ``oscillator``, a free second-order oscillator ``r'' + 2 zeta w r' + w^2 r
  = 0`` (the dissertation: damping ratio 0.707, the tail's natural
  frequency). Its samples follow exactly (the sampled free response of a
  second-order system is an AR(2) recursion)::

      r(k) = a1 r(k-1) + a2 r(k-2),   a1 = 2 exp(-zeta w T) cos(w_d T),
      a2 = -exp(-2 zeta w T),          w_d = w sqrt(1 - zeta^2)

  started from the tail's own last two samples.

Both networks share one :class:`~tail_controllers.neural_network.Scaling`:
strain is divided by ``strain_scale_ue`` and voltage by ``voltage_scale_v``
on the way in, and the outputs are multiplied back.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .neural_network import MLP, Scaling
from .settings import NEURAL_REFERENCES

__all__ = ["EMULATOR_NETWORK", "CONTROLLER_NETWORK", "EMULATOR_INPUTS", "CONTROLLER_INPUTS", "REFERENCE_KINDS",
           "emulator_free_run", "Emulator", "Neurocontroller", "ReferenceModel"]

#: The emulator's architecture (ch. 4.4): 5 inputs, 5 tanh hidden units, one linear output.
EMULATOR_NETWORK = MLP(5, 5, 1, "linear")
#: The neurocontroller's architecture (ch. 4.6): 2 inputs, 5 tanh hidden units, one tanh output.
CONTROLLER_NETWORK = MLP(2, 5, 1, "tanh")
#: Names of the emulator inputs, in order (f in V, y in ue).
EMULATOR_INPUTS = ("f(k)", "f(k-1)", "f(k-2)", "y(k-1)", "y(k-2)")
#: Names of the neurocontroller inputs, in order (ue).
CONTROLLER_INPUTS = ("y(k-1)", "y(k-2)")
#: Reference models the neurocontroller can be trained for (the ``neural.reference`` parameter's choices).
REFERENCE_KINDS = NEURAL_REFERENCES


def emulator_free_run(theta: np.ndarray, y: np.ndarray, f: np.ndarray, n_steps: int,
                      sensitivities: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """Free run of the emulator network over a batch of windows, in network (scaled) units.

    Window b holds ``y[b]`` and ``f[b]`` of length >= n_steps + 3; its first
    three strains are measured (only y[b, 1], y[b, 2] are used: they are
    y(k0-2), y(k0-1)), its voltages are all recorded inputs, and the run
    predicts y[b, 3:3 + n_steps]. Returns the predictions (batch, n_steps)
    and, if ``sensitivities``, their derivatives w.r.t. ``theta``
    (batch, n_steps, n_parameters) by forward propagation through the
    recurrence (dynamic backpropagation)::

        S(k) = dE/dtheta + dE/dy(k-1) S(k-1) + dE/dy(k-2) S(k-2)
    """
    net = EMULATOR_NETWORK
    batch = len(y)
    y1, y2 = y[:, 2].copy(), y[:, 1].copy()
    out = np.empty((batch, n_steps))
    sens = np.empty((batch, n_steps, net.n_parameters)) if sensitivities else None
    s1 = s2 = np.zeros((batch, net.n_parameters))
    for j in range(n_steps):
        k = 3 + j
        x = np.column_stack([f[:, k - 1], f[:, k - 2], f[:, k - 3], y1, y2])
        if sensitivities:
            yk, d_theta, d_x = net.derivatives(theta, x)
            s = d_theta + d_x[:, 3:4] * s1 + d_x[:, 4:5] * s2
            sens[:, j] = s
            s1, s2 = s, s1
        else:
            yk = net(theta, x)[:, 0]
        out[:, j] = yk
        y1, y2 = yk, y1
    return out, sens


def _frozen(theta, network: MLP) -> np.ndarray:
    theta = np.array(theta, dtype=float)
    network.unpack(theta)  # checks the length
    if not np.all(np.isfinite(theta)):
        raise ValueError(f"{network.describe()} network weights must be finite")
    theta.setflags(write=False)
    return theta


@dataclasses.dataclass(frozen=True, eq=False)
class Emulator:
    """A tail's emulator: weights ``theta`` of :data:`EMULATOR_NETWORK` and the scaling."""

    theta: np.ndarray
    scaling: Scaling

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", _frozen(self.theta, EMULATOR_NETWORK))

    def predict(self, f_v: np.ndarray, y_ue: np.ndarray) -> np.ndarray:
        """y(k) in ue from ``f_v`` (batch, 3) = f(k), f(k-1), f(k-2) and ``y_ue`` (batch, 2) = y(k-1), y(k-2)."""
        s = self.scaling
        x = np.column_stack([np.asarray(f_v, float) / s.voltage_scale_v, np.asarray(y_ue, float) / s.strain_scale_ue])
        return EMULATOR_NETWORK(self.theta, x)[:, 0] * s.strain_scale_ue

    def input_gains(self) -> np.ndarray:
        """The small-signal model: dy(k)/d[f(k), f(k-1), f(k-2), y(k-1), y(k-2)] at rest, in network units (5,)."""
        return EMULATOR_NETWORK.derivatives(self.theta, np.zeros((1, EMULATOR_NETWORK.n_inputs)))[2][0]

    def one_step(self, strain_ue: np.ndarray, voltage_v: np.ndarray) -> np.ndarray:
        """One-step predictions of a record's y(k), k = 3 .. n-1, from its measured strain (ue)."""
        y, v = np.asarray(strain_ue, float), np.asarray(voltage_v, float)
        k = np.arange(3, len(y))
        return self.predict(np.column_stack([v[k - 1], v[k - 2], v[k - 3]]), np.column_stack([y[k - 1], y[k - 2]]))

    def free_run(self, strain_ue: np.ndarray, voltage_v: np.ndarray, start: int, n_steps: int) -> np.ndarray:
        """Free-run prediction of y(start) .. y(start + n_steps - 1) (ue).

        Started from the measured y(start-1), y(start-2) and driven by the
        recorded voltages; every later strain input is the emulator's own
        output. ``start`` >= 3.
        """
        y, v = np.asarray(strain_ue, float), np.asarray(voltage_v, float)
        if start < 3 or start + n_steps > len(y):
            raise ValueError(f"free run of {n_steps} steps from sample {start} does not fit a record of {len(y)}")
        s = self.scaling
        windows_y = y[None, start - 3:start + n_steps] / s.strain_scale_ue
        windows_f = v[None, start - 3:start + n_steps] / s.voltage_scale_v
        return emulator_free_run(self.theta, windows_y, windows_f, n_steps)[0][0] * s.strain_scale_ue


@dataclasses.dataclass(frozen=True, eq=False)
class Neurocontroller:
    """A tail's neurocontroller: weights ``theta`` of :data:`CONTROLLER_NETWORK` and the scaling."""

    theta: np.ndarray
    scaling: Scaling

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", _frozen(self.theta, CONTROLLER_NETWORK))
        w1, b1, w2, b2 = CONTROLLER_NETWORK.unpack(self.theta)
        s = self.scaling
        # Plain-float copies with the input scaling folded in: the law evaluates the
        # network once per sample, where numpy's per-call overhead would dominate.
        rows = tuple((float(w1[j, 0]) / s.strain_scale_ue, float(w1[j, 1]) / s.strain_scale_ue, float(b1[j]),
                      float(w2[0, j])) for j in range(CONTROLLER_NETWORK.n_hidden))
        object.__setattr__(self, "_rows", rows)
        object.__setattr__(self, "_bias", float(b2[0]))

    def voltage(self, y1_ue: float, y2_ue: float) -> float:
        """f(k) in V from y(k-1), y(k-2) in ue (scalars): the command answering sample y(k-1)."""
        z = self._bias
        for a, b, c, w in self._rows:
            z += w * math.tanh(a * y1_ue + b * y2_ue + c)
        return self.scaling.voltage_scale_v * math.tanh(z)

    def voltages(self, y1_ue: np.ndarray, y2_ue: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`voltage` over arrays of y(k-1), y(k-2)."""
        s = self.scaling
        x = np.column_stack([np.asarray(y1_ue, float), np.asarray(y2_ue, float)]) / s.strain_scale_ue
        return CONTROLLER_NETWORK(self.theta, x)[:, 0] * s.voltage_scale_v


@dataclasses.dataclass(frozen=True)
class ReferenceModel:
    """The response the closed loop should follow from its current state (module docstring)."""

    kind: str
    sample_rate_hz: float
    natural_frequency_hz: float = 0.0
    damping_ratio: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(f"reference model kind = {self.kind!r}; accepted: {', '.join(REFERENCE_KINDS)}")
        if not self.sample_rate_hz > 0:
            raise ValueError(f"reference model sample_rate_hz = {self.sample_rate_hz!r} must be > 0")
        if self.kind == "oscillator" and not (self.natural_frequency_hz > 0 and 0 < self.damping_ratio < 1):
            raise ValueError("an oscillator reference needs natural_frequency_hz > 0 and 0 < damping_ratio < 1, got "
                             f"{self.natural_frequency_hz!r} and {self.damping_ratio!r}")

    @property
    def coefficients(self) -> tuple[float, float]:
        """(a1, a2) of ``r(k) = a1 r(k-1) + a2 r(k-2)``; (0, 0) for the zero reference."""
        if self.kind == "zero":
            return 0.0, 0.0
        w = 2.0 * math.pi * self.natural_frequency_hz
        t = 1.0 / self.sample_rate_hz
        decay = math.exp(-self.damping_ratio * w * t)
        wd = w * math.sqrt(1.0 - self.damping_ratio ** 2)
        return 2.0 * decay * math.cos(wd * t), -decay * decay

    def response(self, y1: np.ndarray, y2: np.ndarray, n_steps: int) -> np.ndarray:
        """r(k) .. r(k + n_steps - 1) from r(k-1) = y1, r(k-2) = y2 (arrays of equal shape): (..., n_steps)."""
        a1, a2 = self.coefficients
        r1, r2 = np.asarray(y1, float), np.asarray(y2, float)
        out = np.empty(r1.shape + (n_steps,))
        for j in range(n_steps):
            r = a1 * r1 + a2 * r2
            out[..., j] = r
            r1, r2 = r, r1
        return out
