import itertools
import math

import numpy as np
import pytest

from sempnbv_cli.eval.bounds import GREEDY_RATIO, greedy_bound, online_bound


def _instance(seed):
    """A random max-coverage instance: 12 candidate sets over 80 elements of skewed sizes."""
    rng = np.random.default_rng(seed)
    return [set(rng.choice(80, size=int(rng.integers(3, 25)), replace=False).tolist()) for _ in range(12)]


def _greedy(sets, first, k):
    chosen, covered, values, gains = [first], set(sets[first]), [len(sets[first])], []
    for _ in range(k):
        g = np.array([len(s - covered) for s in sets])
        gains.append(g)
        best = int(np.argmax(g))
        chosen.append(best)
        covered |= sets[best]
        values.append(len(covered))
    gains.append(np.array([len(s - covered) for s in sets]))
    return values, gains


def _opt(sets, first, k):
    return max(len(sets[first].union(*(sets[i] for i in combo))) for combo in itertools.combinations(range(12), k))


@pytest.mark.parametrize("seed", range(5))
def test_bounds_bracket_the_brute_force_optimum(seed):
    sets, first, n = _instance(seed), 0, 80
    values, gains = _greedy(sets, first, 4)
    for k in range(1, 5):
        opt = _opt(sets, first, k)
        assert values[k] <= opt                                  # greedy is achievable
        assert opt <= greedy_bound(np.array([values[k]]), cap=n)[0] + 1e-9
        assert opt <= greedy_bound(np.array([values[k]]), cap=n, base=values[0])[0] + 1e-9
        assert opt <= online_bound(np.array(values[: k + 1]), gains[: k + 1], k) + 1e-9
        assert values[k] >= GREEDY_RATIO * (opt - values[0]) + values[0] - 1e-9   # the (1 − 1/e) guarantee


def test_greedy_bound_values():
    curve = np.array([0.3, 0.5, 0.7])
    np.testing.assert_allclose(greedy_bound(curve), [0.3 / (1 - 1 / math.e), 0.5 / (1 - 1 / math.e), 1.0])
    assert np.all(greedy_bound(curve) >= curve)
    tight = greedy_bound(curve, base=0.3)
    assert tight[0] == pytest.approx(0.3) and np.all(tight <= greedy_bound(curve) + 1e-12)
    assert online_bound(np.array([5.0, 8.0]), [np.array([3, 1, 2]), np.array([0, 1, 0])], k=2) == 9.0
    with pytest.raises(ValueError):
        online_bound(np.array([1.0]), [], 1)
