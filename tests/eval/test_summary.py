import math

import numpy as np
import pytest

from sempnbv_cli.eval.summary import (
    equivalent_views,
    improvement_pct,
    mean_ci,
    mean_efficiency,
    mean_improvement_pct,
)


def test_mean_ci_t_interval():
    x = np.array([1.0, 2.0, 4.0, 7.0, 11.0])
    ci = mean_ci(x)
    half = 2.7764451051977987 * x.std(ddof=1) / math.sqrt(5)   # t_{0.975, 4}
    assert ci.mean == 5.0 and ci.n == 5
    assert ci.half_width == pytest.approx(half) and ci.low == pytest.approx(5 - half)
    assert mean_ci(np.append(x, np.nan)).mean == 5.0           # NaNs dropped
    assert math.isnan(mean_ci([3.0]).half_width) and mean_ci([3.0]).mean == 3.0
    assert mean_ci([]).n == 0
    # coverage of the interval: ~95 % of samples of size 6 from N(0, 1) contain the true mean
    rng = np.random.default_rng(0)
    hits = [(c.low <= 0 <= c.high) for c in (mean_ci(rng.normal(size=6)) for _ in range(4000))]
    assert abs(np.mean(hits) - 0.95) < 0.015


def test_improvements_are_paired_and_unweighted():
    assert improvement_pct(112.0, 100.0) == pytest.approx(12.0)
    nbv, even = np.array([110.0, 2000.0]), np.array([100.0, 2000.0])
    assert mean_improvement_pct(nbv, even).mean == pytest.approx(5.0)   # mean of 10 % and 0 %, not 0.49 %


def test_mean_efficiency_from_iteration_two():
    records = [{"view": 1, "efficiency_2mm": 1.0}, {"view": 2, "efficiency_2mm": 0.4},
               {"view": 3, "efficiency_2mm": 0.2}]
    assert mean_efficiency(records) == pytest.approx(0.3)
    assert math.isnan(mean_efficiency(records[:1]))


def test_equivalent_views_interpolates():
    views, values = np.array([3, 8, 14, 20, 40]), np.array([50.0, 80.0, 90.0, 95.0, 99.0])
    assert equivalent_views(views, values, 92.5) == pytest.approx(17.0)
    assert equivalent_views(views, values, 80.0) == 8.0
    assert math.isnan(equivalent_views(views, values, 99.5))
