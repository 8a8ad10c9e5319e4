"""Paddle plant (Kalanchoe luciae): a short thick stem carrying a stacked rosette of thick,
round-obovate succulent paddles in opposite-decussate pairs; old pairs spread near-horizontally at
the bottom, young pairs stand erect and small at the top."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM, LabeledMesh
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import thick_paddle
from sempnbv_cli.plants.phyllotaxis import decussate_azimuths
from sempnbv_cli.plants.stems import taper, tube
from sempnbv_cli.plants.transforms import make_T, rot_y, rot_z

#: The held-out test specimen's total one-sided area (m²), both faces of every paddle counted.
TEST_AREA_M2 = 0.063


def paddle_outline(base_frac: float, peak: float):
    """Round-obovate paddle: a broad clasping base (`base_frac` of the full width), widest at
    `peak` of the length, a rounded apex."""
    def w(u):
        u = np.clip(u, 0.0, 1.0)
        lo = base_frac + (1.0 - base_frac) * np.sin(0.5 * np.pi * np.clip(u / peak, 0, 1))
        hi = np.sqrt(np.clip(1.0 - ((u - peak) / (1.0 - peak)) ** 2, 0.0, 1.0))
        return np.where(u < peak, lo, hi)
    return w


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Paddle plant: thick stem, decussate pairs of thick round paddles stacked into a rosette."""
    if test_model:
        n_pairs, leaf_len_m, stem_bare_m, internode_m, shrink = 5, 0.11, 0.06, 0.016, 0.5
        width_ratio = rng.uniform(0.62, 0.68)
    else:
        n_pairs = int(rng.integers(5, 11))
        leaf_len_m = rng.uniform(0.11, 0.16)
        stem_bare_m = rng.uniform(0.035, 0.075)
        # the top pair's height sets the plant's: spread the pairs up to it
        internode_m = (rng.uniform(0.105, 0.16) - stem_bare_m) / (0.9 * (n_pairs - 1))
        shrink = rng.uniform(0.45, 0.65)
        width_ratio = rng.uniform(0.7, 0.92)
    thickness_m = rng.uniform(0.005, 0.009)
    stem_r_m = rng.uniform(0.007, 0.01)
    outline = paddle_outline(base_frac=rng.uniform(0.3, 0.42), peak=rng.uniform(0.5, 0.62))

    k = np.arange(n_pairs)
    age = k / max(n_pairs - 1, 1)  # 0 = oldest (bottom) pair, 1 = youngest (top)
    z_pair = stem_bare_m + internode_m * k * (1.0 - 0.1 * age)
    size = 1.0 - shrink * age
    elev = np.deg2rad(rng.uniform(2, 8) + rng.uniform(64, 72) * age**0.7)
    # the big bottom pair lies along a frame axis, so the axis-aligned width is the rosette's span
    # (scenes add their own random yaw)
    az0 = 0.5 * np.pi * rng.integers(0, 4) + rng.uniform(-0.1, 0.1)
    az = decussate_azimuths(n_pairs, az0) + rng.uniform(-0.12, 0.12, 2 * n_pairs)

    def leaves(scale: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """All paddles; `scale` resizes every pair but the bottom one, which sets the width."""
        out = []
        for i in range(2 * n_pairs):
            p = i // 2
            length = (scale if p else 1.0) * leaf_len_m * size[p] * rng_len[i]
            v, f = thick_paddle(length, width_ratio * length, thickness_m * (0.7 + 0.3 * size[p]),
                                outline, nu=24, nv=12, cup=cups[i])
            # paddles curve up towards the tip, young ones more (they clasp the bud)
            v[:, 2] += curl[i] * v[:, 0] ** 2 / max(length, 1e-6)
            R = rot_z(az[i]) @ rot_y(-elev[p] - tilt[i])
            base = np.array([0.6 * stem_r_m * np.cos(az[i]), 0.6 * stem_r_m * np.sin(az[i]), z_pair[p]])
            out.append(((make_T(R, base)[:3, :3] @ v.T).T + base, f))
        return out

    # per-leaf random details drawn once, so the area-calibration pass rebuilds the same leaves
    rng_len = rng.uniform(0.92, 1.08, 2 * n_pairs)
    if test_model:
        rng_len[:2] = 1.0  # the bottom pair spans the test specimen's pinned width
    cups = rng.uniform(0.04, 0.12, 2 * n_pairs)
    curl = rng.uniform(0.05, 0.15, 2 * n_pairs) + 0.3 * np.repeat(age, 2)
    tilt = rng.uniform(-0.08, 0.08, 2 * n_pairs)

    stem_top = z_pair[-1] + 0.01
    n_st = 10
    # a slight wobble, none at the base, where the first ring must stay level with the soil
    wobble = rng.uniform(-0.003, 0.003, (n_st, 2)) * np.linspace(0, 1, n_st)[:, None] ** 2
    path = np.column_stack([wobble, np.linspace(0.002, stem_top, n_st)])
    stem_v, stem_f = tube(path, taper(n_st, stem_r_m, 0.65 * stem_r_m), sides=14, cap_end=True)
    stem_m2 = _area(stem_v, stem_f)

    scale = 1.0
    if test_model:
        areas = [_area(v, f) for v, f in leaves(1.0)]
        upper_m2 = sum(areas[2:])
        scale = float(np.sqrt(max(TEST_AREA_M2 - stem_m2 - sum(areas[:2]), 0.2 * upper_m2) / upper_m2))
    b = MeshBuilder()
    b.add(stem_v, stem_f, STEM)
    for v, f in leaves(scale):
        b.add(v, f, LEAF)
    return b


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """One-sided area (m²) of a part."""
    return LabeledMesh(vertices, faces, np.zeros(len(faces)), np.zeros(len(faces))).surface_area()
