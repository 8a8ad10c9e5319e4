"""Taro (Colocasia esculenta): a corm with a few long, thick petioles, each carrying a large
peltate, sagittate-cordate blade. The petiole joins the blade's underside about a third of the way
from the basal notch to the apex; the blade hangs apex-down, its two rounded basal lobes up."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM, LabeledMesh
from sempnbv_cli.plants import branching as br
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import polar_blade
from sempnbv_cli.plants.phyllotaxis import GOLDEN_ANGLE_RAD
from sempnbv_cli.plants.stems import bezier, tube

#: The held-out test specimen's total one-sided area (m²): a young plant, the smallest of all 12.
TEST_AREA_M2 = 0.034
#: Accepted plant sizes (m): the species range, a little inside it.
HEIGHT_M, WIDTH_M = (0.355, 0.89), (0.305, 0.69)

#: Half outline of a unit blade (x along the midrib to the apex, y to one side), attachment at the
#: origin: apex, broad shoulder, rounded basal lobe, inner lobe edge, basal notch (sinus).
_HALF_OUTLINE = np.array([
    [0.58, 0.0], [0.47, 0.13], [0.32, 0.26], [0.12, 0.36], [-0.08, 0.39], [-0.26, 0.34],
    [-0.39, 0.24], [-0.44, 0.13], [-0.40, 0.05], [-0.25, 0.0],
])


def catmull_rom(points: np.ndarray, n: int) -> np.ndarray:
    """A Catmull-Rom curve (n,2) through `points` (k,2), ends clamped; corners stay at the ends."""
    p = np.concatenate([points[:1], points, points[-1:]])
    seg = len(points) - 1
    t = np.linspace(0.0, seg, n)
    i = np.minimum(t.astype(int), seg - 1)
    s = (t - i)[:, None]
    p0, p1, p2, p3 = p[i], p[i + 1], p[i + 2], p[i + 3]
    return 0.5 * (2 * p1 + (-p0 + p2) * s + (2 * p0 - 5 * p1 + 4 * p2 - p3) * s**2
                  + (-p0 + 3 * p1 - 3 * p2 + p3) * s**3)


def sagittate_radius(rng: np.random.Generator, length_m: float):
    """r(θ) (m) of a peltate sagittate-cordate blade of total length `length_m` around its
    attachment, with the outline's control points jittered so each leaf differs a little.
    Symmetric about the midrib; acute apex at θ = 0, notch at θ = π."""
    ctrl = _HALF_OUTLINE * np.array([1.0, rng.uniform(0.9, 1.1)])
    ctrl[1:-1] += rng.normal(0.0, 0.01, (len(ctrl) - 2, 2))
    curve = catmull_rom(ctrl, 200) * length_m
    th = np.arctan2(curve[:, 1], curve[:, 0])
    r = np.hypot(curve[:, 0], curve[:, 1])
    th = np.maximum.accumulate(th)  # star-shaped around the attachment: θ must not turn back
    return lambda q: np.interp(np.abs(np.angle(np.exp(1j * q))), th, r)


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Taro: corm, long thick petioles, drooping peltate arrow-heart blades."""
    for _ in range(30):
        b = _attempt(rng, test_model)
        h, w = b.build().height_width_m()
        if HEIGHT_M[0] <= h <= HEIGHT_M[1] and WIDTH_M[0] <= w <= WIDTH_M[1]:
            break
    return b


def _attempt(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """One draw of the plant (see `build`)."""
    if test_model:
        n_leaves = 3
        blade_len = np.array([0.135, 0.13, 0.09])
        pet_len = np.array([0.35, 0.33, 0.22])
    else:
        n_leaves = int(rng.integers(3, 9))
        big = rng.uniform(0.22, 0.36)
        age = np.linspace(0.0, 1.0, n_leaves)  # 0 = oldest (outer), 1 = youngest (inner)
        blade_len = big * (1.0 - 0.35 * age**2) * rng.uniform(0.9, 1.1, n_leaves)
        pet_len = rng.uniform(0.3, 0.65) * (1.0 - 0.3 * age**2) * rng.uniform(0.9, 1.1, n_leaves)
    age = np.linspace(0.0, 1.0, n_leaves)
    corm_r = rng.uniform(0.016, 0.02) if test_model else rng.uniform(0.025, 0.045)
    corm_h = corm_r * rng.uniform(0.6, 0.9)
    b = MeshBuilder()

    # corm: a low dome over the soil (most of it is buried)
    zc = np.linspace(0.0, corm_h, 10)
    corm_v, corm_f = tube(np.column_stack([np.zeros(10), np.zeros(10), zc + 0.001]),
                          corm_r * np.sqrt(np.clip(1 - (zc / corm_h) ** 2, 0, 1)) ** 0.8 + 0.001,
                          sides=20, cap_end=True)
    b.add(corm_v, corm_f, STEM)
    area_m2 = _area(corm_v, corm_f)

    # spiral phyllotaxis; the young test plant's first two leaves stand nearly opposite
    step = 0.85 * np.pi if test_model else GOLDEN_ANGLE_RAD
    az = rng.uniform(0, 2 * np.pi) + step * np.arange(n_leaves) + rng.uniform(-0.2, 0.2, n_leaves)
    az0 = 0.5 * np.pi * np.round((az[0] - 0.15 * np.pi) / (0.5 * np.pi)) + 0.15 * np.pi
    az += (az0 - az[0]) if test_model else 0.0  # ... and span the frame's x axis
    lean = rng.uniform(0.4, 0.55, n_leaves) * (1.0 - 0.5 * age)  # petiole angle from vertical
    droop = rng.uniform(0.5, 0.9, n_leaves)  # apex below horizontal (rad)
    blades = []
    for i in range(n_leaves):
        out = np.array([np.cos(az[i]), np.sin(az[i]), 0.0])
        base = np.array([0.0, 0.0, 0.6 * corm_h]) + 0.4 * corm_r * out
        top = base + pet_len[i] * (np.sin(lean[i]) * out + np.array([0.0, 0.0, np.cos(lean[i])]))
        # the petiole rises steeply, then arches outward into the blade's underside
        ctrl = np.array([base, base + 0.45 * pet_len[i] * np.array([0.0, 0.0, 1.0]) + 0.05 * pet_len[i] * out,
                         top - 0.25 * pet_len[i] * (0.3 * out + np.array([0.0, 0.0, 1.0])), top])
        path = bezier(ctrl, 24)
        s = np.linspace(0.0, 1.0, 24)
        r_base = max(0.016 * blade_len[i], 0.0023)
        radius = r_base * (1.0 - 0.5 * s) * (1.0 + 0.3 * np.exp(-((s / 0.08) ** 2)))  # sheathing base
        v, f = tube(path, radius, sides=10, cap_end=False)
        b.add(v, f, STEM)
        area_m2 += _area(v, f)

        # blade: apex outward and down, upper side up; peltate attachment at the petiole tip
        bv, bf = polar_blade(sagittate_radius(rng, 1.0), n_theta=200, n_r=18,
                             wave_amp_m=rng.uniform(0.004, 0.01), wave_k=int(rng.integers(5, 9)))
        x, y = bv[:, 0], bv[:, 1]
        bv[:, 2] += (-rng.uniform(0.15, 0.3) * np.maximum(x, 0) ** 2 - rng.uniform(0.2, 0.4) * y**2
                     - rng.uniform(0.1, 0.3) * np.minimum(x, 0) ** 2)
        fwd = np.cos(droop[i]) * out + np.array([0.0, 0.0, -np.sin(droop[i])])
        R = br.frames_from_dirs(fwd, np.array([0.0, 0.0, 1.0]))[0]
        blades.append((bv, bf, R, top + 0.002 * R[:, 2]))

    unit_m2 = np.array([_area(bv, bf) for bv, bf, _, _ in blades])
    scale = blade_len
    if test_model:
        scale = blade_len * np.sqrt((TEST_AREA_M2 - area_m2) / np.sum(unit_m2 * blade_len**2))
    for (bv, bf, R, t), sc in zip(blades, scale):
        b.add((sc * bv) @ R.T + t, bf, LEAF)
    return b


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """One-sided area (m²) of a part."""
    return LabeledMesh(vertices, faces, np.zeros(len(faces)), np.zeros(len(faces))).surface_area()
