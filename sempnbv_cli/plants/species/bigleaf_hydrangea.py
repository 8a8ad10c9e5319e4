"""Bigleaf hydrangea (Hydrangea macrophylla): upright canes from the base with opposite-decussate
broad serrate leaves, most canes ending in a globose mophead of sterile four-sepal florets."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.plants import flowers, leaves
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.phyllotaxis import decussate_azimuths, golden_azimuths
from sempnbv_cli.plants.stems import bezier, point_along, taper, tube

#: Blade templates (differing droop, fold, twist) shared by all leaves of a plant.
_N_TEMPLATES = 4
#: One-sided area of a `flowers.floret` per squared diameter (m² / m²), to size the heads.
_FLORET_AREA_PER_D2 = 0.598
#: Fraction of the mophead's sphere cap that its florets would cover if laid flat (> 1: overlap).
_FLORET_COVER = 1.5
#: Smallest bounding-box width (m) of a bush (species range 0.40–0.60).
_MIN_WIDTH_M = 0.405
#: The mophead's florets cover the unit-sphere cap z ≥ this.
_HEAD_MIN_Z = -0.5


def _ovate_acuminate(u: np.ndarray) -> np.ndarray:
    """Broad ovate blade, widest at ~38 % of its length, narrowing into a drawn-out (acuminate)
    tip: a cos^1.8 shoulder is convex at the widest part and concave near the tip."""
    u = np.clip(u, 0, 1)
    peak = 0.38
    base = np.sin(0.5 * np.pi * np.clip(u / peak, 0, 1)) ** 0.6
    tip = np.cos(0.5 * np.pi * np.clip((u - peak) / (1 - peak), 0, 1)) ** 1.8
    return np.where(u < peak, base, tip)


def _head_size(rng: np.random.Generator, diameter_m: float) -> tuple[int, float]:
    """Floret count (100–250) and floret diameter (1.5–3 cm) that cover a mophead of
    `diameter_m` densely: bigger heads get bigger florets as well as more of them."""
    floret_d = np.clip(0.021 + 0.15 * (diameter_m - 0.12) + rng.normal(0, 0.0015), 0.015, 0.03)
    radius = 0.5 * diameter_m
    cap_m2 = 2 * np.pi * radius**2 * (1 - _HEAD_MIN_Z)
    n = int(np.clip(round(_FLORET_COVER * cap_m2 / (_FLORET_AREA_PER_D2 * floret_d**2)), 100, 250))
    return n, float(floret_d)


def _blade_transforms(az: np.ndarray, pitch: np.ndarray, roll: np.ndarray, size: np.ndarray,
                      attach: np.ndarray) -> np.ndarray:
    """(N,4,4) transforms of unit blades: yaw `az`, pitch (+ raises the tip), roll about the
    midrib, anisotropic size (length, width, length) and the attachment point."""
    n = len(az)
    cz, sz = np.cos(az), np.sin(az)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    Rz = np.zeros((n, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cz, -sz, sz, cz, 1.0
    Ry = np.zeros((n, 3, 3))
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 2, 0], Ry[:, 2, 2], Ry[:, 1, 1] = cp, -sp, sp, cp, 1.0
    Rx = np.zeros((n, 3, 3))
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2], Rx[:, 0, 0] = cr, -sr, sr, cr, 1.0
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = (Rz @ Ry @ Rx) * size[:, None, :]
    T[:, :3, 3] = attach
    T[:, 3, 3] = 1.0
    return T


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Hydrangea macrophylla: 3–8 leafy canes with decussate serrate leaves and 3–8 mopheads."""
    if test_model:
        n_canes, n_heads, pairs = 4, 3, [4, 4, 4, 4]
        leaf_len_m, leaf_w_m, head_d_m = 0.123, 0.0787, 0.135
        height_m, half_width_m = 0.50, 0.25
    else:
        n_canes = int(rng.integers(3, 9))
        n_heads = int(rng.integers(3, n_canes + 1))
        # 4–8 pairs per cane, 30–70 leaves in all
        n_leaves = rng.integers(30, 61)
        pairs = list(np.clip(np.round(n_leaves / (2 * n_canes) * rng.uniform(0.8, 1.2, n_canes)), 4, 8))
        leaf_len_m = rng.uniform(0.10, 0.165)
        leaf_w_m = leaf_len_m * rng.uniform(0.55, 0.7)
        head_d_m = rng.uniform(0.12, 0.19)
        height_m = rng.uniform(0.43, 0.57)
        half_width_m = rng.uniform(0.21, 0.285)
    b = MeshBuilder()

    # --- canes: leaning outward from a tight crown; the flowering ones are the tallest ---------
    cane_az = golden_azimuths(n_canes, rng.uniform(0, 2 * np.pi), jitter_rad=0.3, rng=rng)
    flowering = np.zeros(n_canes, dtype=bool)
    flowering[rng.choice(n_canes, n_heads, replace=False)] = True
    # many heads on one small bush stay smaller, so they do not all pile into each other
    head_jitter = 0.0 if test_model else 0.09
    head_d = (np.minimum(head_d_m, 2 * half_width_m * np.sqrt(0.6 / n_heads))
              * rng.uniform(1 - head_jitter, 1 + head_jitter, n_canes))
    heads = [None] * n_canes
    paths = []
    for j in range(n_canes):
        out = np.array([np.cos(cane_az[j]), np.sin(cane_az[j]), 0.0])
        lean = rng.uniform(0.25, 0.5)
        if flowering[j]:
            n_fl, fl_d = _head_size(rng, head_d[j])
            heads[j] = flowers.mophead(rng, head_d[j], n_fl, fl_d, min_z=_HEAD_MIN_Z)
            head_h = float(heads[j][0][:, 2].max())
            top_z = (height_m - head_h) * (1.0 if j == np.argmax(flowering) else rng.uniform(0.82, 1.0))
            # the head must stay within the width: lean less if its cane would carry it too far
            r_max = half_width_m - 0.5 * head_d[j]
            lean = min(lean, np.arctan2(max(r_max - 0.03, 0.0), top_z))
        else:
            top_z = (height_m - head_d_m) * rng.uniform(0.55, 0.85)
        # the foot sits a hair above the soil so the first tube ring stays out of the pot
        foot = out * rng.uniform(0.005, 0.03) + [0.0, 0.0, 0.003]
        top = foot + out * np.tan(lean) * top_z + [0.0, 0.0, top_z]
        mid = foot + 0.5 * (top - foot) + out * 0.05 * top_z
        path = bezier(np.array([foot, foot + [0.0, 0.0, 0.3 * top_z], mid, top]), 30)
        paths.append(path)
        r0 = rng.uniform(0.0053, 0.0057) if test_model else rng.uniform(0.0045, 0.0065)
        b.add(*tube(path, taper(30, r0, 0.6 * r0), sides=10, cap_end=not flowering[j]), STEM)

    # --- heads on the flowering canes, nodding a little outward --------------------------------
    for j in np.nonzero(flowering)[0]:
        _, tangent = point_along(paths[j], 1.0)
        out = np.array([np.cos(cane_az[j]), np.sin(cane_az[j]), 0.0])
        axis = tangent + out * rng.uniform(0.0, 0.25)
        R = flowers.axis_frame(axis, rng.normal(size=3))
        v, f = heads[j]
        b.add(v @ R.T + paths[j][-1], f, FLOWER)

    # --- leaves: decussate pairs on each cane, petiole then a spreading, drooping blade --------
    outline = leaves.serrate(_ovate_acuminate, n_teeth=int(rng.integers(12, 18)), depth=0.07)
    templates = [leaves.blade(1.0, 1.0, outline, nu=46, nv=4, droop=rng.uniform(0.05, 0.2),
                              fold=rng.uniform(0.05, 0.2), twist_rad=rng.uniform(-0.2, 0.2),
                              curl=rng.uniform(-0.4, 0.1)) for _ in range(_N_TEMPLATES)]
    node_pos, node_az, node_scale = [], [], []
    for j in range(n_canes):
        n_pairs = int(pairs[j])
        s = np.linspace(0.3, 0.93 if not flowering[j] else 0.88, n_pairs)
        az = decussate_azimuths(n_pairs, rng.uniform(0, np.pi)) + rng.uniform(-0.2, 0.2, 2 * n_pairs)
        for k in range(2 * n_pairs):
            p, _ = point_along(paths[j], s[k // 2])
            node_pos.append(p)
            node_az.append(az[k])
            # mid-cane leaves are the largest
            node_scale.append(0.85 + 0.2 * np.sin(np.pi * s[k // 2]))
    node_pos = np.array(node_pos)
    node_az = np.array(node_az)
    n_leaves = len(node_pos)
    scale = np.array(node_scale) * rng.uniform(0.9, 1.1, n_leaves)
    horiz = np.stack([np.cos(node_az), np.sin(node_az), np.zeros(n_leaves)], axis=1)

    # petioles: one straight unit tube template stretched along each petiole direction
    pet_len = rng.uniform(0.01, 0.03, n_leaves)
    pet_elev = rng.uniform(0.3, 0.7, n_leaves)
    pet_dir = horiz * np.cos(pet_elev)[:, None] + np.array([0.0, 0.0, 1.0]) * np.sin(pet_elev)[:, None]
    pet_v, pet_f = tube(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), 0.0018, sides=6, cap_end=False)
    Rp = flowers.axis_frames(pet_dir)[:, :, [2, 0, 1]]  # local x along the petiole
    Tp = np.zeros((n_leaves, 4, 4))
    Tp[:, :3, :3] = Rp
    Tp[:, :3, 0] *= pet_len[:, None]
    Tp[:, :3, 3] = node_pos
    Tp[:, 3, 3] = 1.0
    b.add_instances(pet_v, pet_f, Tp, STEM)
    attach = node_pos + pet_dir * pet_len[:, None]

    # blades: midrib along the horizontal direction, pitched −25…+20°, rolled a little
    pitch = rng.uniform(-0.45, 0.35, n_leaves)
    roll = rng.uniform(-0.25, 0.25, n_leaves)
    which = rng.integers(0, _N_TEMPLATES, n_leaves)
    size = np.stack([leaf_len_m * scale, leaf_w_m * scale * rng.uniform(0.9, 1.1, n_leaves),
                     leaf_len_m * scale], axis=1)
    if test_model:
        # pin the test specimen's total blade area (Σ length·width) to its nominal value
        size[:, 1] *= n_leaves * leaf_len_m * leaf_w_m * 0.95**2 / np.sum(size[:, 0] * size[:, 1])
    tmpl_v = np.stack([t[0] for t in templates])
    Tb = _blade_transforms(node_az, pitch, roll, size, attach)
    # low leaves that would droop into the pot are raised; the plant's width bounds the rest:
    # blades whose far end would pass it shrink about their attachment
    for _ in range(3):
        verts = np.einsum("nij,nvj->nvi", Tb[:, :3, :3], tmpl_v[which]) + attach[:, None, :]
        z_low = verts[:, :, 2].min(axis=1)
        low = z_low < 0.015
        if not low.any():
            break
        pitch[low] += np.clip((0.015 - z_low[low]) / (0.6 * size[low, 0]), 0.05, 0.6)
        Tb = _blade_transforms(node_az, pitch, roll, size, attach)
    verts = np.einsum("nij,nvj->nvi", Tb[:, :3, :3], tmpl_v[which]) + attach[:, None, :]
    r_attach = np.hypot(attach[:, 0], attach[:, 1])
    r_far = np.hypot(verts[:, :, 0], verts[:, :, 1]).max(axis=1)
    limit = half_width_m - 0.005
    shrink = np.where(r_far > limit, np.clip((limit - r_attach) / np.maximum(r_far - r_attach, 1e-6),
                                             0.4, 1.0), 1.0)
    Tb[:, :3, :3] *= shrink[:, None, None]
    for t in range(_N_TEMPLATES):
        b.add_instances(*templates[t], Tb[which == t], LEAF)
    return _ensure_min_width(b, _MIN_WIDTH_M)


def _ensure_min_width(b: MeshBuilder, min_width_m: float) -> MeshBuilder:
    """The bush's bounding-box width depends on where its few canes happen to point; a bush
    that came out narrower than `min_width_m` is spread horizontally (by a few per cent)."""
    mesh = b.build()
    width = mesh.height_width_m()[1]
    if width >= min_width_m:
        return b
    out = MeshBuilder()
    out.add_mesh(mesh.transformed(np.diag([min_width_m / width, min_width_m / width, 1.0, 1.0])))
    return out
