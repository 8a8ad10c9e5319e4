"""Flower builders: sizes, symmetry and organ counts of the reusable label-3 parts."""

import numpy as np
import pytest

from sempnbv_cli.plants import flowers, leaves


def _face_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def _radius(v: np.ndarray) -> np.ndarray:
    return np.hypot(v[:, 0], v[:, 1])


def _surface_points(v: np.ndarray, f: np.ndarray, k: int = 8) -> np.ndarray:
    """Points on a barycentric grid (k per edge) over every face: a dense sampling of the surface."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    w = np.stack([i[keep], j[keep], k - i[keep] - j[keep]], axis=1) / k
    return np.einsum("pk,fkd->fpd", w, v[f]).reshape(-1, 3)


def _n_lobes(v: np.ndarray, f: np.ndarray, frac: float, n_bins: int = 120) -> int:
    """Number of lobes (petal tips) around +z: circular runs of azimuth bins whose farthest
    surface point lies beyond `frac` of the overall largest radius."""
    v = _surface_points(v, f)
    r = _radius(v)
    bins = (np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi) / (2 * np.pi) * n_bins).astype(int)
    r_bin = np.zeros(n_bins)
    np.maximum.at(r_bin, np.minimum(bins, n_bins - 1), r)
    above = r_bin > frac * r.max()
    return int(np.sum(above & ~np.roll(above, 1)))


def _assert_clean(v: np.ndarray, f: np.ndarray) -> None:
    assert np.isfinite(v).all()
    assert f.min() >= 0 and f.max() < len(v)
    assert (_face_areas(v, f) > 1e-10).mean() > 0.99


def test_axis_frames_are_rotations_onto_the_axis():
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(50, 3))
    axes[0] = [0.0, 0.0, 1.0]  # parallel to the default reference
    R = flowers.axis_frames(axes)
    unit = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    np.testing.assert_allclose(R[:, :, 2], unit, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # local +x leans towards world +z wherever the axis is not vertical
    assert (R[1:, 2, 0] >= -1e-12).all()


def test_around_axis_makes_rotated_copies():
    v, f = flowers.petal(0.03, 0.01, leaves.elliptic(), 1.0, 1.3, nu=6, nv=1)
    vv, ff = flowers.around_axis(v, f, 5, phase_rad=0.2)
    assert len(vv) == 5 * len(v) and len(ff) == 5 * len(f)
    tips = vv.reshape(5, len(v), 3)[:, np.argmax(v[:, 0])]
    az = np.arctan2(tips[:, 1], tips[:, 0])
    np.testing.assert_allclose(np.mod(np.diff(az), 2 * np.pi), 2 * np.pi / 5, atol=1e-9)


def test_petal_flat_at_right_angle_and_length_preserved():
    v, f = flowers.petal(0.05, 0.02, leaves.elliptic(), 0.5 * np.pi, 0.5 * np.pi, nu=9, nv=2,
                         base_radius_m=0.01, base_z_m=0.002)
    np.testing.assert_allclose(v[:, 2], 0.002, atol=1e-12)
    assert v[:, 0].max() == pytest.approx(0.06, abs=1e-9)
    # a petal turning from the axis to horizontal keeps its midrib arc length
    v, _ = flowers.petal(0.05, 0.02, leaves.elliptic(), 0.0, 0.5 * np.pi, nu=40, nv=1)
    midrib = v.reshape(40, 3, 3)[:, 1]
    assert np.linalg.norm(np.diff(midrib, axis=0), axis=1).sum() == pytest.approx(0.05, rel=1e-3)
    np.testing.assert_allclose(midrib[-1], [0.05 * 2 / np.pi, 0.0, 0.05 * 2 / np.pi], rtol=2e-3)


def test_floret_has_four_sepals_and_its_diameter():
    v, f = flowers.floret(0.025)
    _assert_clean(v, f)
    assert 2 * _radius(v).max() == pytest.approx(0.025, rel=0.01)
    assert _n_lobes(v, f, 0.8) == 4
    # cupped forward: the rim stands in front of the centre
    assert v[:, 2].min() >= 0.0 and v[_radius(v) > 0.01, 2].mean() > 0.0


def test_mophead_is_a_globe_of_the_requested_florets():
    rng = np.random.default_rng(3)
    n, d = 180, 0.16
    v, f = flowers.mophead(rng, d, n, 0.025)
    fv, ff = flowers.floret(0.025)
    _assert_clean(v, f)
    assert len(f) == n * len(ff) and len(v) == n * len(fv)
    extent = v.max(axis=0) - v.min(axis=0)
    assert extent[0] == pytest.approx(d, rel=0.08) and extent[1] == pytest.approx(d, rel=0.08)
    # the cap's lowest florets sit at the base, most of the globe above it
    assert v[:, 2].min() > -0.15 * d and v[:, 2].max() > 0.6 * d


def test_trumpet_span_tepals_and_stamens():
    span = 0.16
    v, f = flowers.trumpet(span)
    _assert_clean(v, f)
    r = _radius(v)
    assert 2 * r.max() == pytest.approx(span, rel=0.08)
    assert v[:, 2].min() >= -1e-6  # opens forward, along +z
    assert _n_lobes(v, f, 0.8) == 6
    # tube and tepal whorls are 3-fold symmetric about the axis, so only the stamens and
    # style, bowing to the flower's lower side (local −x), move the vertex centroid
    assert v[:, 0].mean() < -1e-3 and abs(v[:, 1].mean()) < 1e-6


def test_nasturtium_petals_and_backward_spur():
    d, spur = 0.05, 0.025
    v, f = flowers.nasturtium(d, spur)
    _assert_clean(v, f)
    front = f[(v[f, 2] > 0.0).all(axis=1)]
    assert 2 * _radius(v[front.ravel()]).max() == pytest.approx(d, rel=0.1)
    assert _n_lobes(v, front, 0.85) == 5
    back = v[v[:, 2] < -0.5 * spur]
    assert len(back) > 0 and v[:, 2].min() == pytest.approx(-0.9 * spur, rel=0.15)
    assert back[:, 0].mean() > 0.0  # the spur curves towards local +x (the upper side)


@pytest.mark.parametrize("n_rays", [12, 20])
def test_capitulum_rays_disc_and_diameter(n_rays):
    d, disc = 0.06, 0.02
    v, f = flowers.capitulum(d, disc, n_rays)  # no rng: evenly spaced rays
    _assert_clean(v, f)
    r = _radius(v)
    assert 2 * r.max() == pytest.approx(d, rel=0.05)
    assert _n_lobes(v, f, 0.9) == n_rays
    jittered, _ = flowers.capitulum(d, disc, n_rays, rng=np.random.default_rng(0))
    assert 2 * _radius(jittered).max() == pytest.approx(d, rel=0.05)
    # the disc is a shallow dome on top of the involucre
    top = v[(r < 0.4 * disc) & (v[:, 2] > 0.005)]
    assert np.ptp(top[:, 2]) < 0.15 * 0.5 * disc
