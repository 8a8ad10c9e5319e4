"""Boxwood (Buxus sempervirens): a dense evergreen shrub clipped to a ball or dome.

A space-colonisation skeleton fills the crown (trunk and 3–5 woody branch orders, pipe-model
radii), and leafy shoots (the last one or two orders) grow outward from the crown's outer shell,
each carrying small elliptic leaves in opposite-decussate pairs.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM, LabeledMesh
from sempnbv_cli.plants import branching as br
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import blade, elliptic
from sempnbv_cli.plants.phyllotaxis import GOLDEN_ANGLE_RAD
from sempnbv_cli.plants.stems import tube

#: The held-out test specimen's total one-sided area (m²), ranking first of the 12 species.
TEST_AREA_M2 = 0.46
#: Twig radius of the leafy shoots (m): just over the 1 mm floor, so no instance falls below it.
SHOOT_RADIUS_M = 0.00105


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Boxwood: woody branched skeleton filling a ball/dome crown, leaves on decussate shoots."""
    if test_model:
        height_m, width_m, dome = 0.38, 0.38, 0.75
        leaf_len_m, shoot_len_m, n_att = 0.018, 0.03, 900
    else:
        height_m, width_m = rng.uniform(0.33, 0.48), rng.uniform(0.34, 0.49)
        dome = rng.uniform(0.55, 1.0)
        leaf_len_m, shoot_len_m = rng.uniform(0.014, 0.022), rng.uniform(0.022, 0.038)
        n_att = int(rng.integers(650, 1100))
    leaf_ratio = rng.uniform(0.45, 0.6)

    # crown envelope of the skeleton; shoots and leaves reach about `margin_m` beyond it. The
    # crown is an ellipsoid cut flat at −dome·c (a dome; a ball when dome → 1) just above the soil.
    margin_m = 0.9 * shoot_len_m
    a_m = 0.5 * width_m - margin_m
    top_m = height_m - margin_m
    bottom_m = rng.uniform(0.03, 0.07) + margin_m
    c_m = (top_m - bottom_m) / (1.0 + dome)
    centre = np.array([0.0, 0.0, top_m - c_m])
    axes = np.array([a_m, a_m, c_m])
    att = centre + _crown_points(rng, n_att, a_m, c_m, dome)
    # a few stems from the base, splayed a little, as in a potted multi-stemmed bush
    n_stems = 3 if test_model else int(rng.integers(1, 5))
    az = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(n_stems) / n_stems
    # roots a few mm above the soil so the leaning trunks' first rings stay above it
    roots = 0.012 * np.stack([np.cos(az), np.sin(az), np.zeros(n_stems)], 1) * (n_stems > 1)
    roots[:, 2] = 0.004
    lean = rng.uniform(0.15, 0.4, n_stems) * (n_stems > 1)
    dirs = np.stack([np.sin(lean) * np.cos(az), np.sin(lean) * np.sin(az), np.cos(lean)], 1)
    skel = br.space_colonization(rng, att, roots=roots, step_m=0.02, influence_m=0.075,
                                 kill_m=0.03, initial_dir=dirs, tropism=np.array([0.0, 0.0, 0.15]),
                                 jitter=0.15)
    radii = br.pipe_radii(skel, tip_radius_m=0.0011, exponent=3.0, max_radius_m=0.008)
    woody = br.sweep_chains(*br.chain_geometry(skel, radii), sides=6)
    b = MeshBuilder()
    b.add_mesh(woody)

    def outward(p: np.ndarray) -> np.ndarray:
        """Unit normals of the crown ellipsoid's level surfaces at points (N,3)."""
        g = (p - centre) / axes**2
        return g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)

    rho = np.linalg.norm((skel.positions - centre) / axes, axis=1)
    leaf_v, leaf_f = blade(1.0, leaf_ratio, elliptic(0.6), nu=5, nv=2,
                           droop=0.08, fold=-0.12)
    leaf_unit_m2 = _area(leaf_v, leaf_f)

    # foliage 1: decussate leaf pairs straight on the thin skeleton twigs of the outer shell
    has = skel.parents >= 0
    child = np.flatnonzero(has & (rho > 0.7) & (radii < 0.0019))
    seg_a, seg_b = skel.positions[skel.parents[child]], skel.positions[child]
    seg_len = np.linalg.norm(seg_b - seg_a, axis=1)
    n_pairs = np.floor(seg_len / 0.005).astype(int)
    seg = np.repeat(np.arange(len(child)), n_pairs)
    k = np.concatenate([np.arange(m) for m in n_pairs]) if len(seg) else np.zeros(0, int)
    t = (k + 0.5) / n_pairs[seg]
    pos = seg_a[seg] + t[:, None] * (seg_b - seg_a)[seg]
    tang = (seg_b - seg_a)[seg] / seg_len[seg, None]
    frames = br.frames_from_dirs(tang, outward(pos))
    T_twig, s_twig = _pair_leaves(rng, pos, frames, k + child[seg], np.full(len(pos), leaf_len_m),
                                  np.full(len(pos), 0.35), outward(pos), radii[child][seg])

    # foliage 2: short leafy side shoots aimed at evenly spread points of the crown surface (in
    # a low-discrepancy order, so however many are kept they cover the crown evenly); each grows
    # from the nearest shell node towards its point, filling the gaps between branches
    cand = np.flatnonzero((rho > 0.6) & (skel.positions[:, 2] > 0.04))
    n_max = 900
    targets = centre + axes * _spread_directions(rng, n_max, dome)
    d2 = np.sum((targets[:, None, :] - skel.positions[None, cand, :]) ** 2, axis=2)
    base_idx = cand[np.argmin(d2, axis=1)]
    bases = skel.positions[base_idx]
    nrm = outward(bases)
    gap = targets - bases
    gap_m = np.linalg.norm(gap, axis=1)
    lengths = np.clip(gap_m + 0.3 * shoot_len_m, 0.7 * shoot_len_m, 1.5 * shoot_len_m
                      ) * rng.uniform(0.85, 1.15, n_max)
    fwd = gap / np.maximum(gap_m, 1e-9)[:, None] + 0.6 * nrm + 0.35 * rng.normal(size=(n_max, 3))
    fwd[:, 2] = np.maximum(fwd[:, 2], -0.3 * np.linalg.norm(fwd[:, :2], axis=1))  # none dives down
    R = br.frames_from_dirs(fwd, nrm)
    pairs = np.maximum(3, np.round(lengths / 0.0042)).astype(int)
    owner = np.repeat(np.arange(n_max), pairs)
    kk = np.concatenate([np.arange(m) for m in pairs])
    frac = (kk + 0.6) / pairs[owner]
    pos2 = bases[owner] + (frac * lengths[owner])[:, None] * R[owner, :, 0]
    size2 = leaf_len_m * rng.uniform(0.85, 1.15, n_max)[owner] * (1.0 - 0.45 * frac**2)
    T_shoot, s_shoot = _pair_leaves(rng, pos2, R[owner], kk + 7 * owner, size2,
                                    np.full(len(pos2), 0.0), nrm[owner],
                                    np.full(len(pos2), SHOOT_RADIUS_M))
    owner2 = np.repeat(owner, 2)

    twig_v, twig_f = tube(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), SHOOT_RADIUS_M, sides=5,
                          cap_end=False, min_radius_m=SHOOT_RADIUS_M)
    shoot_m2 = (np.bincount(owner2, s_shoot**2, n_max) * leaf_unit_m2
                + lengths * _area(twig_v, twig_f))
    n_twig_leaves = len(s_twig)
    if test_model:
        need_m2 = TEST_AREA_M2 - woody.surface_area() - leaf_unit_m2 * float(np.sum(s_twig**2))
        n_keep = int(np.searchsorted(np.cumsum(shoot_m2), need_m2)) + 1
    else:
        crown_m2 = 4 * np.pi * (a_m + margin_m) ** 2 * 0.8
        target = np.clip(crown_m2 * rng.uniform(9000, 14000), 1500, 5000) - n_twig_leaves
        n_keep = int(np.searchsorted(np.cumsum(np.bincount(owner2, minlength=n_max)), target)) + 1
    n_keep = int(np.clip(n_keep, 0, n_max))

    twig_T = np.zeros((n_keep, 4, 4))
    twig_T[:, :3, 0] = R[:n_keep, :, 0] * lengths[:n_keep, None]
    twig_T[:, :3, 1:3] = R[:n_keep, :, 1:3]
    twig_T[:, :3, 3], twig_T[:, 3, 3] = bases[:n_keep], 1.0
    b.add_instances(twig_v, twig_f, twig_T, STEM)
    leaves_T = np.concatenate([T_twig, T_shoot[owner2 < n_keep]])
    # the lowest leaves would reach into the soil over the pot: drop them
    tip_z = leaves_T[:, 2, 3] + leaves_T[:, 2, 0]
    leaves_T = leaves_T[np.minimum(leaves_T[:, 2, 3], tip_z) > 0.012]
    b.add_instances(leaf_v, leaf_f, leaves_T, LEAF)
    return b


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """One-sided area (m²) of a template part."""
    return LabeledMesh(vertices, faces, np.zeros(len(faces)), np.zeros(len(faces))).surface_area()


def _crown_points(rng: np.random.Generator, n: int, a_m: float, c_m: float, dome: float
                  ) -> np.ndarray:
    """Attraction points in an ellipsoid (semi-axes a, a, c) centred at the origin, denser in the
    outer shell where the foliage is, and cut flat below at z = −dome·c (a dome when dome < 1)."""
    pts = []
    while sum(len(p) for p in pts) < n:
        u = rng.normal(size=(2 * n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        r = rng.uniform(0, 1, 2 * n) ** (1 / 5)
        p = u * r[:, None]
        pts.append(p[p[:, 2] > -dome])
    p = np.concatenate(pts)[:n]
    return p * np.array([a_m, a_m, c_m])


def _spread_directions(rng: np.random.Generator, n: int, dome: float) -> np.ndarray:
    """n points (n,3) on the unit sphere above z = −dome, evenly spread (a Fibonacci lattice) and
    ordered by van der Corput bit reversal so that every prefix is spread evenly too."""
    m = int(np.ceil(n * 2.0 / (1.0 + dome)))  # lattice size on the full sphere
    lattice = np.arange(m)
    z = 1.0 - 2.0 * (lattice + 0.5) / m
    th = GOLDEN_ANGLE_RAD * lattice + rng.uniform(0, 2 * np.pi)
    r = np.sqrt(1.0 - z**2)
    pts = np.stack([r * np.cos(th), r * np.sin(th), z], 1)
    pts = pts[z > -dome]
    bits = int(np.ceil(np.log2(max(len(pts), 2))))
    idx = np.arange(2**bits)
    rev = np.zeros_like(idx)
    for k in range(bits):
        rev |= ((idx >> k) & 1) << (bits - 1 - k)
    order = rev[rev < len(pts)]
    pts = pts[order][:n]
    return pts + rng.normal(0.0, 0.03, pts.shape)


def _pair_leaves(rng: np.random.Generator, nodes: np.ndarray, frames: np.ndarray, pair_index: np.ndarray,
                 leaf_len_m: np.ndarray, lean: np.ndarray, out: np.ndarray, stem_radius_m: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Transforms (2N,4,4) and scales (2N,) of opposite leaf pairs at N nodes on twigs.

    frames (N,3,3): x along the twig; successive `pair_index` values turn the pair by 90°
    (decussate). Each leaf leaves the twig at 50–75° forward, leans by `lean` (N,) towards the
    crown's outward normal `out` (N,3), and turns its upper face outwards, as boxwood leaves
    twist towards the light.
    """
    n = len(nodes)
    L = 2 * n
    node = np.repeat(np.arange(n), 2)
    side = np.tile([0.0, np.pi], n)
    phi = 0.5 * np.pi * pair_index[node] + side + rng.uniform(-0.25, 0.25, L)
    alpha = rng.uniform(0.9, 1.3, L)
    x_s, y_s, z_s = frames[node, :, 0], frames[node, :, 1], frames[node, :, 2]
    radial = np.cos(phi)[:, None] * y_s + np.sin(phi)[:, None] * z_s
    d = np.cos(alpha)[:, None] * x_s + np.sin(alpha)[:, None] * radial + lean[node, None] * out[node]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    up = x_s - np.sum(x_s * d, axis=1, keepdims=True) * d + 1.5 * out[node]
    F = br.frames_from_dirs(d, up)
    scale = leaf_len_m[node] * rng.uniform(0.88, 1.12, L)
    T = np.zeros((L, 4, 4))
    T[:, :3, :3] = F * scale[:, None, None]
    T[:, :3, 3] = nodes[node] + stem_radius_m[node, None] * radial
    T[:, 3, 3] = 1.0
    return T, scale
