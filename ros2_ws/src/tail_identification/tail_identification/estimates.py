"""An identified value with its confidence interval, and the two ways this package computes one.

* :func:`least_squares_estimates`: from a converged nonlinear least-squares fit,
  the covariance ``s^2 (J^T J)^-1`` with ``s^2 = SSR / (n - p)`` estimated from
  the residuals themselves (so unmodelled scatter widens the interval instead
  of being ignored), intervals from Student's t with n - p degrees of freedom.
* :func:`delta_method_estimate`: a smooth function of estimated quantities,
  ``std^2 = g^T C g`` with g its gradient and C their covariance, Student's t
  with the degrees of freedom of the fit that gave C.
* :func:`jackknife_estimates`: from repeating an estimate with each of n
  independent records (e.g. hammer hits) left out, the jackknife variance
  ``(n - 1) / n sum (theta_i - mean)^2``, intervals from Student's t with
  n - 1 degrees of freedom.

The confidence level is 95 % unless a caller says otherwise.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import stats

from tail_common.errors import ConfigError

__all__ = ["Estimate", "least_squares_estimates", "delta_method_estimate", "jackknife_estimates", "CONFIDENCE"]

#: Default confidence level of every interval in this package.
CONFIDENCE = 0.95


@dataclasses.dataclass(frozen=True)
class Estimate:
    """``value`` with standard error ``std`` and the two-sided interval [low, high] at ``confidence``."""

    value: float
    std: float
    low: float
    high: float
    confidence: float = CONFIDENCE

    def contains(self, x: float) -> bool:
        """True if ``x`` lies inside the confidence interval."""
        return self.low <= x <= self.high

    def scaled(self, factor: float) -> "Estimate":
        """The same estimate in other units (``factor`` > 0)."""
        return Estimate(self.value * factor, self.std * factor, self.low * factor, self.high * factor,
                        self.confidence)


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence = {confidence!r} is out of range; accepted: > 0 and < 1")


def _interval(value: float, std: float, dof: int, confidence: float) -> Estimate:
    half = float(stats.t.ppf(0.5 + 0.5 * confidence, dof)) * std
    return Estimate(float(value), float(std), float(value - half), float(value + half), confidence)


def least_squares_estimates(values: np.ndarray, jacobian: np.ndarray, residuals: np.ndarray, *,
                            confidence: float = CONFIDENCE, extra_covariance: np.ndarray | None = None,
                            ) -> tuple[list[Estimate], np.ndarray]:
    """Estimates and covariance of a converged least-squares fit.

    Parameters
    ----------
    values : (p,) fitted parameters
    jacobian : (n, p) d residual / d parameter at the solution
    residuals : (n,) residuals at the solution
    extra_covariance : (p, p) added to the fit's covariance (e.g. propagated
        uncertainty of a quantity the fit took as known)

    Raises ConfigError if there are no more residuals than parameters or the
    Jacobian is rank deficient (the data do not determine every parameter).
    """
    _check_confidence(confidence)
    n, p = jacobian.shape
    if n <= p:
        raise ConfigError(f"{n} data values cannot determine {p} parameters with an uncertainty; need more than {p}")
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    if not singular[-1] > 1e-12 * singular[0]:
        raise ConfigError("the data do not determine every parameter (rank-deficient fit); "
                          "widen the sweep or add data")
    # (J^T J)^-1 from the SVD: V diag(1/s^2) V^T, stable for badly scaled columns.
    inverse = (vt.T / singular**2) @ vt
    s2 = float(np.sum(residuals**2)) / (n - p)
    covariance = s2 * inverse
    if extra_covariance is not None:
        covariance = covariance + extra_covariance
    std = np.sqrt(np.diag(covariance))
    return [_interval(v, s, n - p, confidence) for v, s in zip(values, std)], covariance


def delta_method_estimate(value: float, gradient: np.ndarray, covariance: np.ndarray, dof: int, *,
                          confidence: float = CONFIDENCE) -> Estimate:
    """Estimate of ``value = g(theta)`` with gradient ``dg / dtheta`` (p,) and covariance (p, p) of theta."""
    _check_confidence(confidence)
    gradient = np.asarray(gradient, dtype=float)
    variance = float(gradient @ np.asarray(covariance, dtype=float) @ gradient)
    return _interval(value, np.sqrt(max(variance, 0.0)), dof, confidence)


def jackknife_estimates(full: np.ndarray, leave_one_out: np.ndarray, *,
                        confidence: float = CONFIDENCE) -> list[Estimate]:
    """Jackknife estimates from the full-data values (p,) and the (n, p) leave-one-out values."""
    _check_confidence(confidence)
    leave_one_out = np.atleast_2d(np.asarray(leave_one_out, dtype=float))
    n = leave_one_out.shape[0]
    if n < 2:
        raise ConfigError(f"an uncertainty needs at least 2 independent records, got {n}")
    spread = leave_one_out - leave_one_out.mean(axis=0)
    std = np.sqrt((n - 1) / n * np.sum(spread**2, axis=0))
    return [_interval(v, s, n - 1, confidence) for v, s in zip(np.asarray(full, dtype=float), std)]
