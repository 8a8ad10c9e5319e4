"""Upper bounds on the optimal k-view coverage from the greedy oracle (docs/evaluation.md, oracle bounds).

Coverage f(A) = |∪_{c∈A} S_c| over a fixed candidate set is monotone submodular, so the greedy sequence G_k
satisfies f(G_k) ≥ (1 − 1/e)·OPT_k (Nemhauser–Wolsey–Fisher 1978): OPT_k ≤ f(G_k)/(1 − 1/e). With a forced
first view F (the top-down image), greedy on the residual g(A) = f(F ∪ A) − f(F) gives the tighter
OPT_k ≤ f(F) + (f(G_k) − f(F))/(1 − 1/e). The data-dependent (Minoux / Leskovec) bound uses the marginal
gains the oracle computed anyway: for every S ⊇ F, f(F ∪ A) ≤ f(S) + Σ_{a∈A} Δ(a | S), hence
OPT ≤ min_i [f(G_i) + sum of the k largest Δ(c | G_i)].
"""

from __future__ import annotations

import math

import numpy as np

#: The greedy approximation ratio for monotone submodular maximisation under a cardinality constraint.
GREEDY_RATIO = 1.0 - 1.0 / math.e


def greedy_bound(curve: np.ndarray, cap: float = 1.0, base: float | None = None) -> np.ndarray:
    """Upper bound on the optimal coverage for each entry of a greedy coverage curve (K,).

    Without `base`: min(f(G_k)/(1 − 1/e), cap), the issue's "greedy/(1 − 1/e)" bound (cap = 1 for
    coverage fractions, |GT voxels| for counts). With `base` = f(F), the coverage of a forced first view
    F included in every entry: f(F) + (f(G_k) − f(F))/(1 − 1/e), capped."""
    f = np.asarray(curve, dtype=np.float64)
    bound = f / GREEDY_RATIO if base is None else base + (f - base) / GREEDY_RATIO
    return np.minimum(bound, cap)


def online_bound(values: np.ndarray, gains: list[np.ndarray], k: int, cap: float = np.inf) -> float:
    """min_i [values[i] + sum of the k largest gains[i]]: an upper bound on the best coverage reachable by
    adding k candidates to the forced views.

    values (I,): f(G_i) of greedy prefixes (each containing the forced views); gains: per prefix, the
    marginal gains Δ(c | G_i) of all candidates (any order; unreachable candidates left out)."""
    if len(values) != len(gains) or len(values) == 0:
        raise ValueError("online_bound: need one gain vector per greedy prefix, at least one prefix")
    best = np.inf
    for f, g in zip(values, gains, strict=True):
        g = np.sort(np.asarray(g, dtype=np.float64))[::-1]
        best = min(best, float(f) + float(np.clip(g[:k], 0.0, None).sum()))
    return min(best, cap)
