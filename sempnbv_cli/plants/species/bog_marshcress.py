"""Bog marshcress (Rorippa palustris): an erect, branched annual herb. A basal rosette of petiolate,
lyrate-pinnatifid toothed leaves with a large terminal lobe; thin branched stems carrying smaller,
sessile, auriculate stem leaves, leafless towards the (flowerless here) raceme tips."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM, LabeledMesh
from sempnbv_cli.plants import branching as br
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import blade
from sempnbv_cli.plants.phyllotaxis import GOLDEN_ANGLE_RAD
from sempnbv_cli.plants.stems import arc_path, taper, tube

#: The held-out test specimen's total one-sided area (m²).
TEST_AREA_M2 = 0.050


def lyrate_outline(n_lobes: int, terminal_frac: float, depth: float, n_teeth: int,
                   auricle: float = 0.0):
    """Lyrate-pinnatifid half-width w(u): `n_lobes` lateral lobes per side growing towards the tip,
    cut to within (1 − depth) of the midrib, a round terminal lobe over the last `terminal_frac`
    of the length, a toothed margin, and optional clasping auricles at the base (stem leaves)."""
    split = 1.0 - terminal_frac

    def w(u):
        u = np.clip(u, 0.0, 1.0)
        term = np.sqrt(np.clip(1.0 - ((u - (split + 0.5 * terminal_frac)) / (0.55 * terminal_frac)) ** 2,
                               0.0, 1.0))
        s = np.clip(u / split, 0.0, 1.0)
        env = 0.2 + 0.5 * s**1.3  # lateral lobes grow towards the terminal lobe
        lobe = np.abs(np.sin(np.pi * n_lobes * s)) ** 0.7
        lateral = env * (1.0 - depth * (1.0 - lobe))
        out = np.where(u < split, lateral, np.maximum(term, lateral * (u < split + 0.1)))
        teeth = 1.0 - 0.12 * ((u * n_teeth) % 1.0)
        base = auricle * np.exp(-((u / 0.06) ** 2))
        return np.maximum(out * teeth, base)
    return w


def _leaf_template(rng: np.random.Generator, length: float, width: float, auricle: float, nu: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """A unit-length lyrate blade with lobes swept forward (towards the tip), slight droop."""
    outline = lyrate_outline(int(rng.integers(3, 6)), rng.uniform(0.3, 0.4), rng.uniform(0.6, 0.85),
                             int(rng.integers(14, 22)), auricle)
    v, f = blade(length, width, outline, nu=nu, nv=4, droop=rng.uniform(0.05, 0.15),
                 fold=rng.uniform(0.05, 0.15), wave_amp_m=0.01 * width, wave_k=9.0)
    lateral = v[:, 0] < 0.65 * length
    v[lateral, 0] += 0.35 * np.abs(v[lateral, 1]) * (v[lateral, 0] / (0.65 * length))
    return v, f


#: Accepted plant sizes (m): the species range, a little inside it.
HEIGHT_M, WIDTH_M = (0.205, 0.59), (0.205, 0.345)
#: The library's triangle budget is 20k–250k per plant; a sparse draw can fall below it.
MIN_FACES = 21000
#: Rorippa palustris carries 10–30 leaves.
MAX_LEAVES = 30


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Bog marshcress: rosette of lyrate leaves, erect branched thin stems with small leaves."""
    # branching and the golden-angle rosette make the axis-aligned width vary a lot, so draw
    # again (from the same rng, hence deterministic) until the plant fits the species range
    for _ in range(30):
        b = _attempt(rng, test_model)
        mesh = b.build()
        h, w = mesh.height_width_m()
        if (HEIGHT_M[0] <= h <= HEIGHT_M[1] and WIDTH_M[0] <= w <= WIDTH_M[1]
                and mesh.n_faces >= MIN_FACES):
            break
    return b


def _attempt(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """One draw of the plant."""
    if test_model:
        height_m, n_rosette, n_stems, rosette_len_m = 0.38, 7, 2, 0.125
    else:
        height_m = rng.uniform(0.22, 0.56)
        n_rosette = int(rng.integers(5, 11))
        n_stems = int(rng.integers(1, 4))
        rosette_len_m = rng.uniform(0.09, 0.125)
    b = MeshBuilder()

    # --- stems: 1–3 erect axes with laterals and a few secondary branches -----------------------
    lean = rng.uniform(0.02, 0.2, n_stems) * np.where(np.arange(n_stems) == 0, 0.5, 1.5)
    az0 = rng.uniform(0, 2 * np.pi) + GOLDEN_ANGLE_RAD * np.arange(n_stems)
    dirs = np.stack([np.sin(lean) * np.cos(az0), np.sin(lean) * np.sin(az0), np.cos(lean)], 1)
    lengths = height_m * np.where(np.arange(n_stems) == 0, 0.93, rng.uniform(0.6, 0.85, n_stems))
    bases = np.column_stack([0.004 * np.cos(az0), 0.004 * np.sin(az0), np.full(n_stems, 0.003)])
    trunk = br.BranchLevel(curve_rad=0.25, tropism_rad=0.1, segments=18)
    levels = [
        br.BranchLevel(n_children=(3, 6), length_frac=(0.35, 0.55), length_decay=0.6,
                       down_angle_rad=(0.45, 0.8), start_frac=(0.3, 0.85), curve_rad=0.3,
                       tropism_rad=0.45, segments=9),
        br.BranchLevel(n_children=(0, 2), length_frac=(0.35, 0.6), length_decay=0.5,
                       down_angle_rad=(0.4, 0.7), start_frac=(0.3, 0.8), curve_rad=0.3,
                       tropism_rad=0.3, segments=6),
    ]
    skel, orders = br.recursive_branching(rng, bases, dirs, lengths, trunk, levels)
    radii = br.pipe_radii(skel, tip_radius_m=0.001, exponent=3.0, max_radius_m=0.0017)
    chains = skel.chains()
    stems = br.sweep_chains(*br.chain_geometry(skel, radii, chains), sides=8)
    b.add_mesh(stems)

    # --- stem leaves: alternate, on the lower 75 % of order-0/1 chains, smaller upwards ---------
    nodes, tangents = [], []
    for ch in chains:
        if ch.order > 1:
            continue
        idx = ch.nodes[1:-1]
        frac = np.arange(1, len(ch.nodes) - 1) / (len(ch.nodes) - 1)
        keep = (frac > (0.12 if ch.order == 0 else 0.2)) & (frac < 0.75)
        every = 1 if ch.order == 0 else 2
        sel = idx[keep][::every]
        nodes.append(sel)
        nxt = ch.nodes[2:][keep][::every]
        tangents.append(skel.positions[nxt] - skel.positions[sel])
    nodes_a = np.concatenate(nodes)
    tang = np.concatenate(tangents)
    if len(nodes_a) > MAX_LEAVES - n_rosette:
        keep_idx = np.sort(rng.choice(len(nodes_a), MAX_LEAVES - n_rosette, replace=False))
        nodes_a, tang = nodes_a[keep_idx], tang[keep_idx]
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    n_leaf = len(nodes_a)
    rel_h = np.clip(skel.positions[nodes_a, 2] / height_m, 0, 1)
    stem_size = rng.uniform(0.065, 0.085) * (1.0 - 0.5 * rel_h) * rng.uniform(0.85, 1.15, n_leaf)
    az = GOLDEN_ANGLE_RAD * np.arange(n_leaf) + rng.uniform(-0.3, 0.3, n_leaf)
    ref = br.frames_from_dirs(tang, np.array([1.0, 0.0, 0.0]))
    radial = np.cos(az)[:, None] * ref[:, :, 1] + np.sin(az)[:, None] * ref[:, :, 2]
    ang = rng.uniform(0.7, 1.1, n_leaf)  # leaf angle from the stem
    d = np.cos(ang)[:, None] * tang + np.sin(ang)[:, None] * radial
    F = br.frames_from_dirs(d, tang + np.array([0.0, 0.0, 0.5]))
    stem_T = np.zeros((n_leaf, 4, 4))
    stem_T[:, :3, :3] = F
    stem_T[:, :3, 3] = skel.positions[nodes_a] + 0.001 * radial
    stem_T[:, 3, 3] = 1.0

    # --- basal rosette: petiolate lyrate leaves, golden angle, spreading and drooping -----------
    raz = rng.uniform(0, 2 * np.pi) + GOLDEN_ANGLE_RAD * np.arange(n_rosette)
    rsize = rosette_len_m * rng.uniform(0.75, 1.15, n_rosette) * np.linspace(1.0, 0.75, n_rosette)
    elev = rng.uniform(0.3, 0.8, n_rosette)
    pet_len = rsize * rng.uniform(0.25, 0.4, n_rosette)
    ros_T = np.zeros((n_rosette, 4, 4))
    petioles = []
    for i in range(n_rosette):
        d0 = np.array([np.cos(raz[i]) * np.cos(elev[i] + 0.35), np.sin(raz[i]) * np.cos(elev[i] + 0.35),
                       np.sin(elev[i] + 0.35)])
        path = arc_path(np.array([0.0, 0.0, 0.004]), d0, pet_len[i], 0.35, n=6)
        petioles.append(path)
        tip_dir = path[-1] - path[-2]
        F1 = br.frames_from_dirs(tip_dir, np.array([0.0, 0.0, 1.0]))[0]
        ros_T[i, :3, :3] = F1
        ros_T[i, :3, 3] = path[-1]
        ros_T[i, 3, 3] = 1.0
    pet_v, pet_f, pet_m2 = [], [], 0.0
    for path in petioles:
        v, f = tube(path, taper(len(path), 0.0013, 0.001), sides=5, cap_end=False)
        pet_v.append(v)
        pet_f.append(f)
        pet_m2 += _area(v, f)

    # --- templates (two of each kind so neighbours differ) and area calibration -----------------
    ros_tpl = [_leaf_template(rng, 1.0, rng.uniform(0.3, 0.4), 0.0, 72) for _ in range(2)]
    stem_tpl = [_leaf_template(rng, 1.0, rng.uniform(0.28, 0.38), 0.35, 56) for _ in range(2)]
    ros_pick = np.arange(n_rosette) % 2
    stem_pick = np.arange(n_leaf) % 2
    leaf_m2 = (sum(_area(*ros_tpl[k]) * np.sum(rsize[ros_pick == k] ** 2) for k in range(2))
               + sum(_area(*stem_tpl[k]) * np.sum(stem_size[stem_pick == k] ** 2) for k in range(2)))
    scale = 1.0
    if test_model:
        scale = float(np.sqrt(max(TEST_AREA_M2 - stems.surface_area() - pet_m2, 0.3 * leaf_m2) / leaf_m2))
    for v, f in zip(pet_v, pet_f):
        b.add(v, f, STEM)
    for k in range(2):
        sel = ros_pick == k
        T = ros_T[sel].copy()
        T[:, :3, :3] *= (scale * rsize[sel])[:, None, None]
        b.add_instances(*ros_tpl[k], T, LEAF)
        sel = stem_pick == k
        T = stem_T[sel].copy()
        T[:, :3, :3] *= (scale * stem_size[sel])[:, None, None]
        b.add_instances(*stem_tpl[k], T, LEAF)
    return b


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """One-sided area (m²) of a part."""
    return LabeledMesh(vertices, faces, np.zeros(len(faces)), np.zeros(len(faces))).surface_area()
