"""A one-hidden-layer perceptron in numpy: forward pass, backpropagation, per-sample Jacobian.

The dissertation's networks (ch. 4) are small multilayer perceptrons with
hyperbolic-tangent squashing functions: the emulator is 5-5-1, the
neurocontroller 2-5-1. Both are an :class:`MLP`::

    a = W1 x + b1            (n_hidden,)      x: (n_inputs,) scaled inputs
    h = tanh(a)
    z = W2 h + b2            (n_outputs,)
    y = z  or  tanh(z)       output activation 'linear' or 'tanh'

All weights live in one flat float64 vector ``theta`` (the order of
:attr:`MLP.shapes`: W1 row-major, b1, W2 row-major, b2) so that optimizers,
finite-difference checks and weight files see one array. Every method takes a
batch: ``x`` has shape (batch, n_inputs) and outputs have shape
(batch, n_outputs).

Choices (where the dissertation is silent): the emulator's output is linear (its target,
the scaled strain, reaches +/-1, where a tanh output would have to
saturate), the neurocontroller's output is tanh (its voltage is bounded like
the DSP's output stage); initial weights are uniform in +/- 1/sqrt(fan_in)
from a seeded generator (:meth:`MLP.initial_parameters`); the
neurocontroller's biases are then held at zero (an odd network, see
:mod:`tail_analysis.neural_training.training`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["OUTPUT_ACTIVATIONS", "MLP", "Scaling"]

#: Output activations a network may use.
OUTPUT_ACTIVATIONS = ("linear", "tanh")


@dataclasses.dataclass(frozen=True)
class Scaling:
    """Physical signal -> network units: ``x_net = x / scale`` (the dissertation's "largest element" scaling).

    Attributes
    ----------
    strain_scale_ue : strain that maps to 1, ue (the largest |strain| of the training data)
    voltage_scale_v : voltage that maps to 1, V (the largest |voltage| of the training input)
    """

    strain_scale_ue: float
    voltage_scale_v: float

    def __post_init__(self) -> None:
        for name in ("strain_scale_ue", "voltage_scale_v"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"scaling {name} = {value!r} must be a finite number > 0")
            object.__setattr__(self, name, float(value))


@dataclasses.dataclass(frozen=True)
class MLP:
    """Architecture of a one-hidden-layer tanh perceptron; the weights are passed as ``theta``."""

    n_inputs: int
    n_hidden: int
    n_outputs: int = 1
    output_activation: str = "linear"

    def __post_init__(self) -> None:
        for name in ("n_inputs", "n_hidden", "n_outputs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"MLP {name} = {value!r} must be an integer >= 1")
        if self.output_activation not in OUTPUT_ACTIVATIONS:
            raise ValueError(f"MLP output_activation = {self.output_activation!r}; accepted: "
                             + ", ".join(OUTPUT_ACTIVATIONS))

    # -- parameter layout -----------------------------------------------------------------
    @property
    def shapes(self) -> tuple[tuple[int, ...], ...]:
        """Shapes of W1, b1, W2, b2 in ``theta`` order."""
        return ((self.n_hidden, self.n_inputs), (self.n_hidden,), (self.n_outputs, self.n_hidden), (self.n_outputs,))

    @property
    def n_parameters(self) -> int:
        """Length of ``theta``."""
        return sum(int(np.prod(s)) for s in self.shapes)

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Views W1, b1, W2, b2 of ``theta`` (no copy)."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n_parameters,):
            raise ValueError(f"theta has shape {theta.shape}; this {self.describe()} network needs "
                             f"({self.n_parameters},)")
        out = []
        start = 0
        for shape in self.shapes:
            size = int(np.prod(shape))
            out.append(theta[start:start + size].reshape(shape))
            start += size
        return tuple(out)

    def describe(self) -> str:
        """``'5-5-1'``."""
        return f"{self.n_inputs}-{self.n_hidden}-{self.n_outputs}"

    def initial_parameters(self, rng: np.random.Generator) -> np.ndarray:
        """Seeded initial weights: uniform in +/- 1/sqrt(fan_in), biases included."""
        parts = []
        for (weights, biases), fan_in in zip((self.shapes[0:2], self.shapes[2:4]), (self.n_inputs, self.n_hidden)):
            bound = 1.0 / np.sqrt(fan_in)
            parts.append(rng.uniform(-bound, bound, size=int(np.prod(weights)) + biases[0]))
        return np.concatenate(parts)

    # -- passes -----------------------------------------------------------------------------
    def forward(self, theta: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs ``y`` (batch, n_outputs) and hidden activations ``h`` (batch, n_hidden) for inputs ``x``."""
        w1, b1, w2, b2 = self.unpack(theta)
        h = np.tanh(x @ w1.T + b1)
        z = h @ w2.T + b2
        return (np.tanh(z) if self.output_activation == "tanh" else z), h

    def __call__(self, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Outputs (batch, n_outputs)."""
        return self.forward(theta, x)[0]

    def backward(self, theta: np.ndarray, x: np.ndarray, y: np.ndarray, h: np.ndarray,
                 grad_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Backpropagation of an output cotangent.

        Given the forward pass (``y``, ``h`` for inputs ``x``) and
        ``grad_y`` = dL/dy (batch, n_outputs), returns dL/dtheta summed over
        the batch (n_parameters,) and dL/dx (batch, n_inputs).
        """
        w1, _, w2, _ = self.unpack(theta)
        grad_z = grad_y * (1.0 - y * y) if self.output_activation == "tanh" else grad_y
        grad_w2 = grad_z.T @ h
        grad_b2 = grad_z.sum(axis=0)
        grad_a = (grad_z @ w2) * (1.0 - h * h)
        grad_w1 = grad_a.T @ x
        grad_b1 = grad_a.sum(axis=0)
        grad_theta = np.concatenate([grad_w1.ravel(), grad_b1, grad_w2.ravel(), grad_b2])
        return grad_theta, grad_a @ w1

    def derivatives(self, theta: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Output and its per-sample derivatives, for a single-output network, in one pass.

        Returns ``y`` (batch,), ``dy/dtheta`` (batch, n_parameters) -- the rows
        backpropagation gives for each sample alone, what Levenberg-Marquardt
        needs -- and ``dy/dx`` (batch, n_inputs).
        """
        if self.n_outputs != 1:
            raise ValueError("derivatives are defined for a single-output network")
        w1, _, w2, _ = self.unpack(theta)
        y, h = self.forward(theta, x)
        d_z = (1.0 - y * y) if self.output_activation == "tanh" else np.ones_like(y)
        d_a = d_z * w2[0] * (1.0 - h * h)  # (batch, n_hidden)
        d_w1 = d_a[:, :, None] * x[:, None, :]
        d_theta = np.concatenate([d_w1.reshape(len(x), -1), d_a, d_z * h, d_z], axis=1)
        return y[:, 0], d_theta, d_a @ w1
