"""Gazania (G. rigens): a low clumping rosette of narrow leaves with margins rolled under, and a few
daisy-like heads held just above it on long peduncles."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.plants import flowers, leaves
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.phyllotaxis import golden_azimuths
from sempnbv_cli.plants.stems import bezier, taper, tube
from sempnbv_cli.plants.transforms import make_T, rot_x, rot_y, rot_z

#: Leaf faces per plant: the rosette carries most of the triangle budget.
_LEAF_FACES = 20000


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Gazania rigens: low rosette of narrow leaves, 2–6 daisy heads on 10–20 cm peduncles."""
    if test_model:
        n_leaves, reach_max_m, leaf_w_m = 28, 0.125, 0.0128
        n_heads, head_d_m, ped_len_m = 4, 0.060, 0.15
    else:
        n_leaves = int(rng.integers(15, 41))
        reach_max_m = rng.uniform(0.112, 0.142)
        leaf_w_m = rng.uniform(0.007, 0.018)
        n_heads = int(rng.integers(2, 7))
        head_d_m = rng.uniform(0.042, 0.078)
        ped_len_m = rng.uniform(0.145, 0.2)
    b = MeshBuilder()

    # short crown the leaves and peduncles spring from
    crown_r = rng.uniform(0.008, 0.013)
    crown_h = rng.uniform(0.006, 0.012)
    b.add(*tube(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, crown_h]]), crown_r, sides=16), STEM)

    # a third of the train plants have pinnatisect (lobed) leaves, the rest (and the test
    # specimen) entire
    outline = leaves.lanceolate(peak=0.55 if test_model else rng.uniform(0.45, 0.7), tip_power=1.2)
    if not test_model and rng.random() < 0.33:
        outline = leaves.lobed(outline, int(rng.integers(3, 6)), rng.uniform(0.35, 0.6))
    nv = 4
    nu = max(12, _LEAF_FACES // (n_leaves * 4 * nv) + 1)
    az = golden_azimuths(n_leaves, rng.uniform(0, 2 * np.pi), jitter_rad=0.15, rng=rng)
    # inner (young) leaves are shorter and more upright, outer ones longer and spreading; each
    # leaf's length is set by how far out it should reach, which fixes the clump's width
    age = np.linspace(0.0, 1.0, n_leaves)
    reach_m = reach_max_m * (0.6 + 0.4 * age**0.5) * rng.uniform(0.88, 1.0, n_leaves)
    elev = (1.1 - 0.8 * age**0.8) * rng.uniform(0.85, 1.1, n_leaves)
    for k in range(n_leaves):
        base = np.array([np.cos(az[k]), np.sin(az[k]), 0.0]) * 0.7 * crown_r + [0, 0, 0.6 * crown_h]
        R = rot_z(az[k]) @ rot_y(-elev[k]) @ rot_x(rng.uniform(-0.15, 0.15))
        fold, curl, twist = -rng.uniform(0.35, 0.6), -rng.uniform(0.3, 0.9), rng.uniform(-0.3, 0.3)
        width = leaf_w_m * rng.uniform(0.8, 1.15)
        unit, _ = leaves.blade(1.0, width, outline, nu=8, nv=1, curl=curl)
        length = np.clip((reach_m[k] - 0.7 * crown_r) / np.hypot(*(unit @ R.T)[:, :2].T).max(),
                         0.05, 0.15)
        v, f = leaves.blade(length, width, outline, nu=nu, nv=nv, fold=fold, curl=curl,
                            twist_rad=twist)
        v = v @ R.T + base
        # outer leaves that arch down rest on the soil instead of passing through it
        v[:, 2] = np.maximum(v[:, 2], 0.0015)
        b.add(v, f, LEAF)

    # peduncles: near-vertical, leaning outward a little, heads facing up and slightly out
    ped_az = golden_azimuths(n_heads, rng.uniform(0, 2 * np.pi), jitter_rad=0.4, rng=rng)
    n_rays = int(rng.integers(12, 21))
    head = flowers.capitulum(head_d_m, head_d_m * rng.uniform(0.28, 0.38), n_rays, rng=rng,
                             ray_angle_rad=rng.uniform(1.35, 1.55))
    H = np.zeros((n_heads, 4, 4))
    for i in range(n_heads):
        out = np.array([np.cos(ped_az[i]), np.sin(ped_az[i]), 0.0])
        # the first head is the tallest and most upright: it sets the plant's height
        lean = rng.uniform(0.1, 0.25) if i == 0 else rng.uniform(0.12, 0.45)
        ln = ped_len_m * (1.0 if i == 0 else rng.uniform(0.75, 1.0))
        foot = out * 0.5 * crown_r + [0.0, 0.0, crown_h]
        top = foot + ln * (np.sin(lean) * out + [0.0, 0.0, np.cos(lean)])
        mid = foot + ln * (np.array([0.0, 0.0, 0.5]) + 0.2 * np.sin(lean) * out)
        path = bezier(np.array([foot, mid, top]), 24)
        b.add(*tube(path, taper(24, 0.0022, 0.0016), sides=8, cap_end=False), STEM)
        tilt = lean + rng.uniform(0.0, 0.3)
        axis = np.sin(tilt) * out + [0.0, 0.0, np.cos(tilt)]
        H[i] = make_T(flowers.axis_frame(axis, out) @ rot_z(rng.uniform(0, 2 * np.pi)), top)
    b.add_instances(*head, H, FLOWER)
    return b
