"""Foreign plants: four procedural plants of kinds the library does not contain (a sunflower, a sedge
tuft, an echeveria rosette, a twining vine), built from the library's building blocks. They are never
library species, train or test plants: they exist to report the planner ranking on plants whose kind
the planners and the completion network never saw (see docs/plants.md)."""

from __future__ import annotations

import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM, LabeledMesh
from sempnbv_cli.io.ply import write_labeled_ply
from sempnbv_cli.plants import flowers, leaves
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.phyllotaxis import golden_azimuths
from sempnbv_cli.plants.stems import arc_path, bezier, point_along, taper, tube
from sempnbv_cli.plants.transforms import make_T, rot_x, rot_y, rot_z

#: Split name written into the meshes (and the PLY comments) of foreign plants.
FOREIGN_SPLIT = "foreign"


def _out(az: float) -> np.ndarray:
    """Horizontal unit vector (3,) at azimuth `az` (rad)."""
    return np.array([np.cos(az), np.sin(az), 0.0])


def _stem_path(height_m: float, nod_rad: float, nod_az: float, n: int = 48) -> np.ndarray:
    """A vertical stem (n,3) whose top fifth arches over by `nod_rad` towards azimuth `nod_az`."""
    straight = np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 0.8 * height_m], n - n // 4)
    top = arc_path(straight[-1], [0.0, 0.0, 1.0], 0.2 * height_m, nod_rad, n=n // 4 + 1,
                   bend_towards=_out(nod_az))
    return np.concatenate([straight, top[1:]])


def sunflower(rng: np.random.Generator) -> MeshBuilder:
    """Dwarf sunflower (Helianthus annuus): one tall unbranched stem, 8–12 alternate ovate serrate leaves
    on petioles, smaller upwards, and one large nodding capitulum at the top."""
    b = MeshBuilder()
    height_m = rng.uniform(0.34, 0.46)
    nod_az = rng.uniform(0, 2 * np.pi)
    stem = _stem_path(height_m, rng.uniform(0.5, 0.8), nod_az)
    r_base = rng.uniform(0.0055, 0.007)
    b.add(*tube(stem, taper(len(stem), r_base, 0.6 * r_base), sides=12, cap_end=False), STEM)

    n_leaves = int(rng.integers(8, 13))
    az = golden_azimuths(n_leaves, rng.uniform(0, 2 * np.pi), jitter_rad=0.2, rng=rng)
    outline = leaves.serrate(leaves.lanceolate(peak=0.35, tip_power=1.1), 9, 0.06)
    for k in range(n_leaves):
        s = 0.12 + 0.68 * k / max(n_leaves - 1, 1)
        foot, _ = point_along(stem, s)
        length = rng.uniform(0.085, 0.11) * (1.0 - 0.45 * s)
        elev = rng.uniform(0.5, 0.9)
        pet = arc_path(foot, _out(az[k]) * np.cos(elev) + [0.0, 0.0, np.sin(elev)],
                       length * rng.uniform(0.45, 0.7), rng.uniform(0.3, 0.6), n=8)
        b.add(*tube(pet, taper(8, 0.0022, 0.0014), sides=6), STEM)
        v, f = leaves.blade(length, 0.8 * length, outline, nu=20, nv=6, droop=rng.uniform(0.1, 0.25),
                            fold=0.1, twist_rad=rng.uniform(-0.2, 0.2))
        R = rot_z(az[k]) @ rot_y(-rng.uniform(-0.1, 0.3)) @ rot_x(rng.uniform(-0.2, 0.2))
        b.add(v @ R.T + pet[-1], f, LEAF)

    head_d = rng.uniform(0.12, 0.16)
    hv, hf = flowers.capitulum(head_d, head_d * rng.uniform(0.42, 0.5), int(rng.integers(21, 30)),
                               ray_angle_rad=rng.uniform(1.4, 1.6), involucre_height_m=0.012, rng=rng)
    axis = stem[-1] - stem[-2]
    b.add_instances(hv, hf, make_T(flowers.axis_frame(axis / np.linalg.norm(axis)), stem[-1])[None], FLOWER)
    return b


def sedge_tuft(rng: np.random.Generator) -> MeshBuilder:
    """Sedge tuft (Carex type): 40–70 long, thin, keeled blades arching out of one crown, and 3–6 thin
    flowering culms standing above them, each ending in a slender spike (label flower)."""
    b = MeshBuilder()
    crown_r = rng.uniform(0.012, 0.018)
    b.add(*tube(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.012]]), crown_r, sides=16), STEM)
    n_blades = int(rng.integers(40, 71))
    az = golden_azimuths(n_blades, rng.uniform(0, 2 * np.pi), jitter_rad=0.3, rng=rng)
    outline = leaves.lanceolate(peak=0.08, tip_power=1.0)
    age = rng.uniform(0.0, 1.0, n_blades)
    for k in range(n_blades):
        length = rng.uniform(0.2, 0.32) * (0.7 + 0.3 * age[k])
        elev = 1.45 - 0.45 * age[k] + rng.uniform(-0.08, 0.08)
        v, f = leaves.blade(length, rng.uniform(0.004, 0.007), outline, nu=28, nv=1, fold=0.4,
                            curl=-rng.uniform(0.5, 1.0) * (0.6 + 1.4 * age[k]),
                            twist_rad=rng.uniform(-0.6, 0.6))
        R = rot_z(az[k]) @ rot_y(-elev)
        v = v @ R.T + _out(az[k]) * 0.7 * crown_r + [0.0, 0.0, 0.008]
        v[:, 2] = np.maximum(v[:, 2], 0.0015)    # blades arching to the ground lie on the soil
        b.add(v, f, LEAF)

    n_culms = int(rng.integers(3, 7))
    spike = tube(np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 6), taper(6, 1.0, 0.5), sides=8,
                 cap_start=True, min_radius_m=0.0)
    for az_c in golden_azimuths(n_culms, rng.uniform(0, 2 * np.pi), jitter_rad=0.5, rng=rng):
        lean = rng.uniform(0.05, 0.3)
        ln = rng.uniform(0.28, 0.4)
        foot = _out(az_c) * 0.4 * crown_r + [0.0, 0.0, 0.01]
        top = foot + ln * (np.sin(lean) * _out(az_c) + [0.0, 0.0, np.cos(lean)])
        path = bezier(np.array([foot, foot + [0.0, 0.0, 0.5 * ln], top]), 30)
        b.add(*tube(path, taper(30, 0.0013, 0.001), sides=6, cap_end=False), STEM)
        d = path[-1] - path[-2]
        d /= np.linalg.norm(d)
        sv, sf = spike
        # the unit spike scaled to a 2–3.5 cm long, 2.5–3.5 mm thick spike along the culm's end
        sv = sv * [rng.uniform(0.0025, 0.0035), rng.uniform(0.0025, 0.0035), rng.uniform(0.02, 0.035)]
        b.add(sv @ flowers.axis_frame(d).T + path[-1], sf, FLOWER)
    return b


def _bell(length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A small five-petalled bell flower `length_m` long, base at the origin, opening along +z."""
    v, f = flowers.petal(length_m, 0.45 * length_m, leaves.elliptic(0.6), 0.25, 0.7, cup=0.3,
                         base_radius_m=0.0015, nu=6, nv=2)
    return flowers.around_axis(v, f, 5)


def echeveria(rng: np.random.Generator) -> MeshBuilder:
    """Echeveria rosette: 30–50 thick spoon-shaped leaves in a tight golden-angle spiral on a short stem,
    young inner leaves upright, old outer ones spreading, and 1–2 arching stalks of small bells."""
    b = MeshBuilder()
    stem_h = rng.uniform(0.012, 0.025)
    b.add(*tube(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, stem_h]]), rng.uniform(0.008, 0.011), sides=16),
          STEM)
    n_leaves = int(rng.integers(30, 51))
    az = golden_azimuths(n_leaves, rng.uniform(0, 2 * np.pi), jitter_rad=0.04, rng=rng)
    outline = leaves.obovate(peak=rng.uniform(0.65, 0.75))
    leaf_len = rng.uniform(0.05, 0.07)
    age = np.linspace(1.0, 0.0, n_leaves)      # the first leaves are the outer, oldest ones
    for k in range(n_leaves):
        length = leaf_len * (0.45 + 0.55 * age[k] ** 0.7)
        v, f = leaves.thick_paddle(length, 0.55 * length, rng.uniform(0.005, 0.008), outline,
                                   nu=12, nv=5, cup=0.25)
        R = rot_z(az[k]) @ rot_y(-(1.35 - 1.1 * age[k] ** 0.6))
        foot = _out(az[k]) * 0.006 * (0.3 + age[k]) + [0.0, 0.0, stem_h + 0.012 * (1.0 - age[k])]
        b.add(v @ R.T + foot, f, LEAF)

    bell_v, bell_f = _bell(rng.uniform(0.01, 0.014))
    for _ in range(int(rng.integers(1, 3))):
        out = _out(rng.uniform(0, 2 * np.pi))
        foot = out * 0.012 + [0.0, 0.0, stem_h]
        ln = rng.uniform(0.2, 0.28)
        path = arc_path(foot, 0.45 * out + [0.0, 0.0, 1.0], ln, rng.uniform(0.6, 1.0), n=36,
                        bend_towards=out)
        b.add(*tube(path, taper(36, 0.0022, 0.0012), sides=8), STEM)
        n_fl = int(rng.integers(6, 11))
        T = np.zeros((n_fl, 4, 4))
        for i in range(n_fl):
            p, d = point_along(path, 0.55 + 0.45 * i / max(n_fl - 1, 1))
            ped = arc_path(p, -0.6 * d + out * 0.2 + [0.0, 0.0, -0.5], 0.012, 0.3, n=4)
            b.add(*tube(ped, 0.001, sides=5, cap_end=False), STEM)
            T[i] = make_T(flowers.axis_frame((ped[-1] - ped[-2]) / np.linalg.norm(ped[-1] - ped[-2])), ped[-1])
        b.add_instances(bell_v, bell_f, T, FLOWER)
    return b


def _heart_blade(width_m: float, wave_k: int) -> tuple[np.ndarray, np.ndarray]:
    """A cordate blade `width_m` across (attachment at the origin, acuminate tip towards +x, upper side +z):
    a circle ahead of the attachment, a short drip tip and a narrow basal sinus."""
    radius, sinus = 0.5 * width_m, 0.12

    def r(th: np.ndarray) -> np.ndarray:
        c = 0.45 * radius
        circle = c * np.cos(th) + np.sqrt(radius**2 - (c * np.sin(th)) ** 2)
        tip = 1.0 + 0.35 * np.exp(-((th / 0.3) ** 2))
        basal = 1.0 - 0.9 * np.exp(-(((np.pi - sinus - np.abs(th)) / 0.25) ** 2))
        return circle * tip * basal
    return leaves.polar_blade(r, n_theta=48, n_r=6, cup_m=0.08 * width_m, droop=0.15,
                              wave_amp_m=0.02 * width_m, wave_k=wave_k,
                              theta_range=(-np.pi + sinus, np.pi - sinus))


def twining_vine(rng: np.random.Generator) -> MeshBuilder:
    """Twining vine (Ipomoea / bindweed habit): two or three stems wound round each other into a helical
    rope that climbs 30–45 cm and leans over at the top, with small heart-shaped leaves on petioles."""
    b = MeshBuilder()
    height_m = rng.uniform(0.3, 0.45)
    n_stems = int(rng.integers(2, 4))
    turns = rng.uniform(4.0, 6.0)
    helix_r = rng.uniform(0.006, 0.01)
    lean_az = rng.uniform(0, 2 * np.pi)
    t = np.linspace(0.0, 1.0, 160)
    # the rope's axis: vertical, the top quarter leaning over towards lean_az
    over = (np.clip(t - 0.75, 0, None)[:, None] / 0.25) ** 2
    axis = [0.0, 0.0, 0.003] + t[:, None] * [0.0, 0.0, height_m] + 0.08 * over * _out(lean_az)
    width_m = rng.uniform(0.035, 0.05)
    for s in range(n_stems):
        phase = 2 * np.pi * s / n_stems
        ang = 2 * np.pi * turns * t + phase
        path = axis + helix_r * (1.0 - 0.5 * t)[:, None] * np.stack([np.cos(ang), np.sin(ang), 0 * t], 1)
        b.add(*tube(path, taper(len(t), 0.0022, 0.0012), sides=8), STEM)
        n_leaves = int(rng.integers(6, 10))
        for i in range(n_leaves):
            j = int((0.12 + 0.85 * (i + rng.uniform(0.0, 0.5)) / n_leaves) * (len(t) - 1))
            az = ang[j] + rng.uniform(-0.3, 0.3)
            pet = arc_path(path[j], _out(az) * 0.8 + [0.0, 0.0, 0.6], rng.uniform(0.025, 0.04),
                           rng.uniform(0.4, 0.8), n=8)
            b.add(*tube(pet, 0.0011, sides=6), STEM)
            v, f = _heart_blade(width_m * rng.uniform(0.7, 1.1) * (1.0 - 0.3 * t[j]), int(rng.integers(4, 7)))
            R = rot_z(az) @ rot_y(rng.uniform(-0.2, 0.25)) @ rot_x(rng.uniform(-0.2, 0.2))
            b.add(v @ R.T + pet[-1], f, LEAF)
    return b


#: name → builder(rng) -> MeshBuilder; the names become the plant ids (`user:<name>`) in NBV runs.
FOREIGN_PLANTS: dict[str, Callable[[np.random.Generator], MeshBuilder]] = {
    "sunflower": sunflower,
    "sedge-tuft": sedge_tuft,
    "echeveria": echeveria,
    "twining-vine": twining_vine,
}


def foreign_plant(name: str, seed: int = 0) -> LabeledMesh:
    """Build one foreign plant in its plant frame (origin at the soil-surface centre, z up, metres); the
    same (name, seed) gives the same mesh on every machine."""
    if name not in FOREIGN_PLANTS:
        raise InputError(f"unknown foreign plant {name!r}; expected one of: {', '.join(FOREIGN_PLANTS)}")
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    return FOREIGN_PLANTS[name](rng).build(species=f"foreign:{name}", variant=seed, split=FOREIGN_SPLIT)


def export_foreign(out_dir: str | Path, seed: int = 0) -> list[Path]:
    """Write every foreign plant as `<out_dir>/<name>.ply` (labelled binary PLY, atomically), ready for
    `sempnbv run-nbv --plants <out_dir>/*.ply`. Returns the paths in FOREIGN_PLANTS order."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [write_labeled_ply(out / f"{name}.ply", foreign_plant(name, seed)) for name in FOREIGN_PLANTS]
