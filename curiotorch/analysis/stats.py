"""Shared statistics of the reports and sweeps: 95 % intervals for means (Student's t) and shares (Wilson).

Used by the sweep's summary (:mod:`curiotorch.ablate`) and by the analysis reports
(:mod:`curiotorch.analysis.fidelity`, ``.memory``, ``.control``, ``.experiments``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["mean_ci", "t975", "welch_diff", "wilson"]

_T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042]


def t975(df: int) -> float:
    """The 97.5 % quantile of Student's t with ``df`` degrees of freedom.

    A table up to 30 degrees of freedom, then the Cornish–Fisher expansion.
    """
    if df < 1:
        return math.nan
    if df <= 30:
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def mean_ci(values: Sequence[float]) -> tuple[float, float, int]:
    """``(mean, half-width of the 95 % t interval, n)`` over the finite values (half-width NaN if n < 2)."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    return float(x.mean()), float(t975(n - 1) * x.std(ddof=1) / math.sqrt(n)), n


def welch_diff(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    """``(mean(a) − mean(b), half-width of its 95 % Welch interval, degrees of freedom)`` over the finite
    values; the Welch–Satterthwaite degrees of freedom are rounded down for the t quantile (NaN half-width
    when either side has fewer than two values or both have no spread)."""
    x, y = (np.asarray(v, float) for v in (a, b))
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return math.nan, math.nan, math.nan
    diff = float(x.mean() - y.mean())
    if x.size < 2 or y.size < 2:
        return diff, math.nan, math.nan
    vx, vy = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    if vx + vy == 0:
        return diff, math.nan, math.nan
    df = (vx + vy) ** 2 / (vx**2 / (x.size - 1) + vy**2 / (y.size - 1))
    return diff, float(t975(int(df)) * math.sqrt(vx + vy)), float(df)


def wilson(k: int, n: int) -> tuple[float, float, float]:
    """``(share, low, high)``: the share k/n with its 95 % Wilson score interval."""
    if n == 0:
        return math.nan, math.nan, math.nan
    z = 1.959964
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, max(0.0, centre - half), min(1.0, centre + half)
