"""Branching skeletons: space colonisation, Weber-Penn recursion, pipe-model radii, chains and the
batched tube sweep."""

import numpy as np
import pytest

from sempnbv_cli.geometry.types import STEM
from sempnbv_cli.plants import branching as br
from sempnbv_cli.plants.stems import bezier, tube


def _ball_points(rng, n=600, radius=0.15, centre=(0.0, 0.0, 0.25)):
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.asarray(centre) + radius * u * rng.uniform(0, 1, n)[:, None] ** (1 / 3)


@pytest.fixture(scope="module")
def sc_skeleton():
    rng = np.random.default_rng(3)
    att = _ball_points(rng)
    skel = br.space_colonization(rng, att, roots=np.zeros(3), step_m=0.02, influence_m=0.08,
                                 kill_m=0.03)
    return att, skel


def test_space_colonization_grows_trunk_then_fills_crown(sc_skeleton):
    att, skel = sc_skeleton
    assert skel.n_nodes > 100
    assert np.all(skel.parents < np.arange(skel.n_nodes))
    assert skel.parents[0] == -1 and np.sum(skel.parents < 0) == 1
    # every segment is one growth step long
    seg = skel.segment_lengths()[1:]
    np.testing.assert_allclose(seg, 0.02, rtol=1e-9)
    # the trunk rises straight up until the crown (bottom at z = 0.10) is within influence
    first = skel.positions[: 4]
    np.testing.assert_allclose(first[:, :2], 0.0, atol=1e-12)
    # the crown is filled: nearly every attraction point has a node within the kill distance
    d = np.linalg.norm(att[:, None, :] - skel.positions[None, :, :], axis=2).min(axis=1)
    assert np.mean(d < 0.03) > 0.95
    # and the skeleton stays inside the envelope (plus one step)
    crown = skel.positions[skel.positions[:, 2] > 0.1]
    assert np.linalg.norm(crown - [0, 0, 0.25], axis=1).max() < 0.15 + 0.02 + 1e-9


def test_space_colonization_several_roots_and_determinism():
    att = _ball_points(np.random.default_rng(0))
    roots = np.array([[0.01, 0.0, 0.0], [-0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    a = br.space_colonization(np.random.default_rng(5), att, roots, 0.02, 0.08, 0.03)
    b = br.space_colonization(np.random.default_rng(5), att, roots, 0.02, 0.08, 0.03)
    assert np.sum(a.parents < 0) == 3
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.parents, b.parents)


def test_pipe_model_radius_rule(sc_skeleton):
    _, skel = sc_skeleton
    for e in (2.0, 3.0):
        r = br.pipe_radii(skel, tip_radius_m=0.001, exponent=e)
        sums = np.zeros(skel.n_nodes)
        np.add.at(sums, skel.parents[1:], r[1:] ** e)
        inner = skel.n_children() > 0
        np.testing.assert_allclose(r[inner] ** e, sums[inner], rtol=1e-9)
        np.testing.assert_allclose(r[skel.tips()], 0.001)
        assert r[0] == pytest.approx(0.001 * len(skel.tips()) ** (1 / e))


def test_chains_cover_every_segment_once_with_orders(sc_skeleton):
    _, skel = sc_skeleton
    chains = skel.chains()
    seen = np.concatenate([c.nodes[1:] for c in chains])
    assert sorted(seen.tolist()) == list(range(1, skel.n_nodes))
    chain_of = {}
    for k, c in enumerate(chains):
        assert np.all(skel.parents[c.nodes[1:]] == c.nodes[:-1])  # consecutive nodes are linked
        for n in c.nodes[1:]:
            chain_of[int(n)] = k
    for c in chains:
        if c.order == 0:
            assert skel.parents[c.nodes[0]] < 0
        else:  # a lateral starts on its parent branch and is one order higher
            assert chains[chain_of[int(c.nodes[0])]].order == c.order - 1
    # the main axis follows the child carrying the most tips: the trunk chain reaches a tip
    tips = skel.tip_counts()
    trunk = next(c for c in chains if c.order == 0)
    assert skel.n_children()[trunk.nodes[-1]] == 0
    assert np.all(np.diff(tips[trunk.nodes]) <= 0)
    assert max(c.order for c in chains) >= 2


def test_recursive_branching_counts_and_orders():
    rng = np.random.default_rng(1)
    trunk = br.BranchLevel(segments=10, curve_rad=0.1, tropism_rad=0.0)
    levels = [br.BranchLevel(n_children=(3, 3), start_frac=(0.3, 0.9), segments=6),
              br.BranchLevel(n_children=(2, 2), start_frac=(0.2, 0.9), segments=4)]
    bases = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0]])
    dirs = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]])
    skel, orders = br.recursive_branching(rng, bases, dirs, np.array([0.4, 0.3]), trunk, levels)
    n1, n2 = 2 * 3, 2 * 3 * 2
    assert np.bincount(orders).tolist() == [2, n1, n2]
    assert skel.n_nodes == 2 + 2 * 10 + n1 * 6 + n2 * 4
    chains = skel.chains()
    assert sorted(c.order for c in chains) == sorted(orders.tolist())
    # axis lengths are as asked (turtle steps of length/segments)
    trunk0 = next(c for c in chains if c.order == 0 and c.nodes[0] == 0)
    seg = np.linalg.norm(np.diff(skel.positions[trunk0.nodes], axis=0), axis=1)
    assert seg.sum() == pytest.approx(0.4)
    # laterals leave the parent at the requested down-angle range
    for c in chains:
        if c.order == 1:
            p = c.nodes[0]
            parent_dir = skel.positions[p + 1] - skel.positions[skel.parents[p]]
            child_dir = skel.positions[c.nodes[1]] - skel.positions[p]
            cosang = parent_dir @ child_dir / np.linalg.norm(parent_dir) / np.linalg.norm(child_dir)
            assert 0.5 < np.arccos(np.clip(cosang, -1, 1)) < 1.0


def test_sweep_matches_shared_tube_and_keeps_organs():
    p1 = bezier(np.array([[0, 0, 0], [0.1, 0, 0.1], [0.1, 0.2, 0.2], [0, 0.1, 0.3]]), 15)
    p2 = bezier(np.array([[0, 0, 0], [0, 0, 0.1], [0.1, 0.2, 0.2]]), 7)
    r1, r2 = np.linspace(0.005, 0.0005, 15), np.linspace(0.003, 0.0012, 7)
    mesh = br.sweep_chains([p1, p2], [r1, r2], sides=8)
    v1, f1 = tube(p1, r1, sides=8, cap_end=False)
    v2, f2 = tube(p2, r2, sides=8, cap_end=False)
    np.testing.assert_allclose(mesh.vertices, np.concatenate([v1, v2]), atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, np.concatenate([f1, f2 + len(v1)]))
    assert set(mesh.face_labels.tolist()) == {STEM}
    assert np.bincount(mesh.face_organ).tolist() == [len(f1), len(f2)]
    # radii below the 1 mm floor are clamped
    ring = mesh.vertices[14 * 8:15 * 8] - p1[-1]
    np.testing.assert_allclose(np.linalg.norm(ring, axis=1), 0.001, rtol=1e-5)


def test_frames_from_dirs_are_rotations():
    rng = np.random.default_rng(2)
    fwd = rng.normal(size=(50, 3))
    fwd[0] = [0.0, 0.0, 1.0]  # parallel to the hint: falls back to another axis
    R = br.frames_from_dirs(fwd, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R[:, :, 0], fwd / np.linalg.norm(fwd, axis=1, keepdims=True))
    assert np.all(R[1:, 2, 2] >= 0)  # z as close to the hint as possible
