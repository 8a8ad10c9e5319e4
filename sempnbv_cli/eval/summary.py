"""Summary statistics for the reports: mean with a 95 % t-interval over seeds/plants, improvements between
planners, the paper's mean efficiency over iterations 2 … N, and "equivalent even-space views"."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class MeanCI:
    """Sample mean and the two-sided t confidence interval [low, high]; half_width is NaN for n < 2."""

    mean: float
    low: float
    high: float
    half_width: float
    n: int
    confidence: float = 0.95


def mean_ci(values, confidence: float = 0.95) -> MeanCI:
    """Mean and t-interval of the finite values (NaNs are dropped): mean ± t_{(1+c)/2, n−1}·s/√n."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return MeanCI(math.nan, math.nan, math.nan, math.nan, 0, confidence)
    mean = float(x.mean())
    if n < 2:
        return MeanCI(mean, math.nan, math.nan, math.nan, n, confidence)
    half = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return MeanCI(mean, mean - half, mean + half, half, n, confidence)


def improvement_pct(value, baseline):
    """Relative improvement 100·(value − baseline)/baseline (elementwise)."""
    v, b = np.asarray(value, dtype=np.float64), np.asarray(baseline, dtype=np.float64)
    return 100.0 * (v - b) / b


def mean_improvement_pct(values, baselines, confidence: float = 0.95) -> MeanCI:
    """Unweighted mean (and t-interval) of paired per-plant improvements, as in the paper's Table III
    (mean of the per-plant percentages, not the percentage of the means)."""
    return mean_ci(improvement_pct(values, baselines), confidence)


def mean_efficiency(records: list[dict], voxel_suffix: str = "2mm", first_view: int = 2) -> float:
    """Mean per-view efficiency over views ≥ first_view (the paper's "iterations 2–8"), from CoverageTracker
    records."""
    e = [r[f"efficiency_{voxel_suffix}"] for r in records if r["view"] >= first_view]
    return float(np.mean(e)) if e else math.nan


def equivalent_views(views: np.ndarray, values: np.ndarray, target: float) -> float:
    """How many views a baseline needs to reach `target`, interpolating linearly its metric `values` at
    increasing view counts `views` (e.g. even-space at 3 … 40 images); NaN if the target is outside the range.
    The paper's "8 NBV images ≈ 20 even-space images" statement."""
    v, y = np.asarray(views, dtype=np.float64), np.asarray(values, dtype=np.float64)
    order = np.argsort(v)
    v, y = v[order], np.maximum.accumulate(y[order])      # the metric can only grow with more views
    if not y[0] <= target <= y[-1]:
        return math.nan
    i = int(np.searchsorted(y, target, side="left"))
    if i == 0 or y[i] == target:
        return float(v[i])
    return float(v[i - 1] + (target - y[i - 1]) * (v[i] - v[i - 1]) / (y[i] - y[i - 1]))
