"""Funnel weed (identity unknown): a vase-shaped rosette herb whose sheathing leaf bases nest into
a funnel, with upright lanceolate to oblanceolate blades."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import grid_faces
from sempnbv_cli.plants.phyllotaxis import golden_azimuths
from sempnbv_cli.plants.stems import taper, tube

#: Stations across each leaf (odd: the midrib is the middle one).
_NV = 17
#: Leaf area (one side, m²) of the test specimen; its crown stem adds ≈ 0.001 m² to the 0.078 m².
_TEST_LEAF_AREA_M2 = 0.077


def _area_m2(v: np.ndarray, f: np.ndarray) -> float:
    """One-sided area of a triangle mesh (m²)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def _smooth_interp(u: np.ndarray, knots: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Piecewise smoothstep interpolation through (knots, values): C¹ at every knot."""
    i = np.clip(np.searchsorted(knots, u, side="right") - 1, 0, len(knots) - 2)
    t = np.clip((u - knots[i]) / (knots[i + 1] - knots[i]), 0.0, 1.0)
    return values[i] + (values[i + 1] - values[i]) * t * t * (3 - 2 * t)


def _leaf(length_m: float, width_m: float, azimuth: float, base_radius_m: float, shape: dict,
          nu: int) -> tuple[np.ndarray, np.ndarray]:
    """One leaf as a (nu × _NV) grid: a midrib in the vertical plane of `azimuth` that leaves the
    funnel nearly upright and bends out to the blade angle, and a cross-section that is a circular
    arc wrapped around the plant axis in the sheath and opens to a shallow channel in the blade."""
    u = np.linspace(0.0, 1.0, nu)
    u_s = shape["sheath_frac"]
    # midrib angle from vertical: upright sheath, then the blade inclination, then a gentle arch
    ease = np.clip(u / (u_s + 0.12), 0.0, 1.0)
    theta = shape["sheath_tilt"] + (shape["blade_tilt"] - shape["sheath_tilt"]) * ease**2 * (3 - 2 * ease)
    theta = theta + shape["arch"] * np.clip((u - u_s) / (1 - u_s), 0.0, 1.0) ** 2
    c, s = np.cos(azimuth), np.sin(azimuth)
    d = np.stack([np.sin(theta) * c, np.sin(theta) * s, np.cos(theta)], axis=1)
    mid = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (d[1:] + d[:-1]), axis=0) * length_m / (nu - 1)])
    mid += [base_radius_m * c, base_radius_m * s, 0.004]
    lateral = np.array([-s, c, 0.0])
    inward = np.cross(d, lateral)  # adaxial side: towards the axis / upwards

    knots = np.array([0.0, u_s, u_s + 0.5 * (shape["peak"] - u_s), shape["peak"], 0.88, 1.0])
    half_w = _smooth_interp(u, knots, np.array([shape["sheath_w"], shape["neck_w"], 0.9, 1.0, 0.5, 0.0]))
    half_w = 0.5 * width_m * np.maximum(half_w, 0.01)
    # arc half-angle: wraps the axis in the sheath, a shallow channel in the blade
    beta = _smooth_interp(u, np.array([0.0, u_s, u_s + 0.15, 1.0]),
                          np.array([shape["wrap"], 0.8 * shape["wrap"], shape["channel"], 0.15]))
    v = np.linspace(-1.0, 1.0, _NV)
    arc = beta[:, None] * v[None, :]  # angle along the cross-section arc
    sl = half_w[:, None] * v[None, :]  # arc length from the midrib
    # lateral = sin(a)/κ, inward = (1 − cos a)/κ with κ = β / half_w, written without dividing by β
    lat_off = sl * np.sinc(arc / np.pi)
    in_off = sl * np.sin(0.5 * arc) * np.sinc(arc / (2 * np.pi))
    pts = (mid[:, None, :] + lat_off[..., None] * lateral[None, None, :]
           + in_off[..., None] * inward[:, None, :])
    return pts.reshape(-1, 3), grid_faces(nu, _NV)


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Funnel weed: 8–20 golden-angle leaves 15–35 cm, sheathing bases nested into a funnel,
    blades 15–40° from vertical; no flowers."""
    if test_model:
        n_leaves, length_max_m, width_frac = 11, 0.34, 0.14
    else:
        n_leaves = int(rng.integers(8, 21))
        length_max_m = rng.uniform(0.3, 0.37)
        # leaf width from a sampled area relative to the test specimen (area ∝ leaves · length ·
        # width), so that crowded rosettes get narrower leaves rather than an outsized area
        area_factor = rng.uniform(0.6, 2.0)
        width_frac = float(np.clip(0.14 * area_factor * (11 / n_leaves) * (0.34 / length_max_m) ** 2,
                                   0.08, 0.2))
    nu = int(np.clip(np.ceil(22000 / (n_leaves * 2 * (_NV - 1))) + 1, 24, 90))
    az = golden_azimuths(n_leaves, rng.uniform(0, 2 * np.pi), np.radians(8.0), rng)
    # first leaves are the oldest: outermost, longest and most inclined; the youngest stand upright
    age = np.linspace(1.0, 0.0, n_leaves)
    oblanceolate = rng.uniform(0.4, 0.68)
    leaves = []
    for k in range(n_leaves):
        length_m = length_max_m * (0.72 + 0.28 * age[k] ** 0.7) * rng.uniform(0.94, 1.04)
        shape = dict(
            sheath_frac=rng.uniform(0.12, 0.2),
            sheath_tilt=np.radians(rng.uniform(2, 8)),
            blade_tilt=np.radians(11 + 14 * age[k] + rng.uniform(-3, 3)),
            arch=np.radians(rng.uniform(3, 9) + 9 * age[k]),
            peak=float(np.clip(oblanceolate + rng.uniform(-0.06, 0.06), 0.35, 0.72)),
            sheath_w=rng.uniform(0.45, 0.6),
            neck_w=rng.uniform(0.65, 0.8),
            wrap=rng.uniform(1.7, 2.3),
            channel=rng.uniform(0.35, 0.8),
        )
        # older (outer) sheaths sit further from the axis, enclosing the younger ones
        base_r = 0.004 + 0.012 * age[k]
        leaves.append((length_m, length_m * width_frac, az[k], base_r, shape))

    def leaf_meshes(width_scale: float) -> list[tuple[np.ndarray, np.ndarray]]:
        return [_leaf(L, w * width_scale, a, r, sh, nu) for L, w, a, r, sh in leaves]

    meshes = leaf_meshes(1.0)
    if test_model:
        # pin the test specimen's area against the random shape details: area ∝ leaf width
        area = sum(_area_m2(v, f) for v, f in meshes)
        meshes = leaf_meshes(_TEST_LEAF_AREA_M2 / area)
    b = MeshBuilder()
    # short crown (rhizome neck) from which the sheaths arise, hidden inside the funnel
    crown = np.array([[0.0, 0.0, 0.002], [0.0, 0.0, 0.02]])
    cv, cf = tube(crown, taper(2, 0.007, 0.004), sides=10)
    b.add(cv, cf, STEM)
    for v, f in meshes:
        b.add(v, f, LEAF)
    return b
