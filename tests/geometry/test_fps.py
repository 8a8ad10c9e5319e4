import numpy as np

from sempnbv_cli.geometry import farthest_point_sampling


def _surface_cloud(n, seed=0):
    rng = np.random.default_rng(seed)
    u, v = rng.random(n), rng.random(n)
    return np.stack([0.2 * u, 0.1 * v, 0.03 * np.sin(6 * u) * np.cos(4 * v)], axis=1).astype(np.float32)


def _min_pairwise(x):
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min()


def test_distinct_indices_and_start():
    x = _surface_cloud(3000)
    idx = farthest_point_sampling(x, 500, start_index=7)
    assert idx.dtype == np.int64 and len(idx) == 500 and idx[0] == 7
    assert len(np.unique(idx)) == 500
    assert len(np.unique(farthest_point_sampling(x[:100], 300))) == 100      # capped at N
    dup = np.repeat(x[:50], 3, axis=0)                                          # duplicated points
    assert len(np.unique(farthest_point_sampling(dup, 150))) == 150


def test_spread_beats_random_subset():
    x = _surface_cloud(4000)
    idx = farthest_point_sampling(x, 400)
    rnd = np.random.default_rng(1).choice(len(x), 400, replace=False)
    assert _min_pairwise(x[idx]) > 3.0 * _min_pairwise(x[rnd])


def test_greedy_farthest_property_against_float64_brute_force():
    x = _surface_cloud(2000, seed=2).astype(np.float64)
    idx = farthest_point_sampling(x, 200)
    md = np.linalg.norm(x - x[idx[0]], axis=1)
    for i in range(1, len(idx)):
        assert md[idx[i]] >= md.max() * (1 - 1e-3) - 1e-7       # the pick is the farthest (float32 rounding)
        md = np.minimum(md, np.linalg.norm(x - x[idx[i]], axis=1))


def test_empty():
    assert len(farthest_point_sampling(np.zeros((0, 3)), 10)) == 0
    assert len(farthest_point_sampling(np.zeros((5, 3)), 0)) == 0


def test_the_picks_run_on_one_blas_thread_whatever_the_callers_setting(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    import sempnbv_cli.geometry.fps as fps

    xyz = np.random.default_rng(3).normal(size=(3000, 3))
    with threadpool_limits(2, user_api="blas"):
        threads = []
        real_dot = np.dot

        def dot(*args, **kwargs):
            if not threads:
                threads.extend(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
            return real_dot(*args, **kwargs)

        monkeypatch.setattr(fps.np, "dot", dot)
        picked = farthest_point_sampling(xyz, 200)
        monkeypatch.setattr(fps.np, "dot", real_dot)
        assert threads and set(threads) == {1}
        assert [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] == [2] * len(threads)
    assert len(set(picked.tolist())) == 200
