"""Even index subsampling, the one rule that planners and datasets use to keep a share of their rows or points."""

import numpy as np
import pytest

from sempnbv_cli.geometry.pointsets import even_indices


@pytest.mark.parametrize("n", [0, 1, 5, 12])
def test_all_indices_when_there_are_no_more_than_asked_for(n):
    assert np.array_equal(even_indices(n, 12), np.arange(n))
    assert even_indices(n, 12).dtype == np.int64


@pytest.mark.parametrize(("n", "m"), [(13, 12), (100, 7), (6000, 800), (80, 2), (1001, 1000)])
def test_even_spread_from_first_to_last(n, m):
    idx = even_indices(n, m)
    assert len(idx) == m and idx[0] == 0 and idx[-1] == n - 1
    gaps = np.diff(idx)
    step = (n - 1) / (m - 1)
    # every gap is the ideal step rounded down or up, so no part of the range is over- or under-sampled
    assert gaps.min() >= np.floor(step) and gaps.max() <= np.ceil(step)


def test_none_asked_for():
    assert len(even_indices(10, 0)) == 0
