"""Summaries of a study's result table: class fractions, interval coverage with its binomial uncertainty.

ROS-free, pandas only. The command (:mod:`~tail_studies.cli.run_study`) prints them; the tests
and the README use the same functions.

Coverage (:func:`coverage_table`): per plant variant and parameter, over the points (seeds) that were
identified (``status == 'ok'``), the fraction ``p = k / n`` whose 95 % interval contains the true
value, its binomial standard error ``sqrt(p (1 - p) / n)`` and the Wilson 95 % score interval
(exact enough at n of a few hundred and sensible near p = 1, where the normal interval is not), and
``consistent``: 0.95 lies inside that interval. A coverage below it means the interval is too narrow
for the estimator's real scatter (or the estimator is biased: the table's ``mean_z`` is the mean
(estimate - true) / std, ``std_z`` its standard deviation -- 0 and 1 for an honest interval).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["class_fractions", "coverage_table", "wilson_interval", "NOMINAL_COVERAGE"]

#: The identification's intervals are 95 % intervals (estimates.CONFIDENCE).
NOMINAL_COVERAGE = 0.95


def class_fractions(table, column: str = "attractor_class") -> dict:
    """Share of the points in each class, largest first."""
    counts = table[column].value_counts()
    return {str(k): float(v) / len(table) for k, v in counts.items()}


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (centre - half, centre + half)


def coverage_table(table):
    """One row per (plant, parameter): n, covered, coverage, std error, Wilson interval, mean/std of z."""
    import pandas as pd

    ok = table[table["status"] == "ok"]
    keys = ["plant", "parameter"] if "plant" in ok.columns else ["parameter"]
    rows = []
    for key, group in ok.groupby(keys, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        n, k = len(group), int(group["contains"].sum())
        p = k / n
        lo, hi = wilson_interval(k, n)
        z = group["z"].to_numpy(dtype=float)
        rows.append({**dict(zip(keys, key)), "n": n, "covered": k, "coverage": p,
                     "std_error": math.sqrt(p * (1 - p) / n), "wilson_low": lo, "wilson_high": hi,
                     "consistent": bool(lo <= NOMINAL_COVERAGE <= hi), "mean_z": float(np.mean(z)),
                     "std_z": float(np.std(z, ddof=1)) if n > 1 else math.nan,
                     "mean_relative_error": float(np.mean(group["estimate"] / group["true"] - 1.0))})
    out = pd.DataFrame(rows)
    failed = table[table["status"] != "ok"]
    out.attrs["failed_points"] = int(failed["point_id"].nunique()) if len(failed) else 0
    return out
