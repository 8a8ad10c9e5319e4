"""Pinnate fern fronds: a rachis curve (label 1) with alternate pinnae (label 2, once-pinnate) or
costae (label 1) carrying pinnules (label 2, bipinnate). Pinna length follows a bell-shaped
envelope along the blade; every pinna / pinnule is an instance of one template so that a crown
of fronds with thousands of leaflets costs a handful of vectorised calls.

Template frame (as in `leaves`): attachment at the origin, midrib along +x with unit length,
width along ±y, upper side +z. Copies are mirrored where needed so that the template's +y half
always faces the apex of the axis it sits on (acroscopic side): an asymmetric or falcate
template curves the right way on both ranks. The frond's upper side is `tangent × lateral`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.stems import taper, tube

#: Sides of the instanced costa: a unit cylinder along +x scaled per pinna to (length, r, r).
_COSTA_SIDES = 6


def bell_envelope(u: np.ndarray, peak: float = 0.4, base: float = 0.5, tip: float = 0.05,
                  tip_power: float = 1.0) -> np.ndarray:
    """Relative pinna length (max 1) at blade fraction u ∈ [0,1] (base → apex).

    Rises smoothly from `base` at u = 0 to 1 at `peak`, then falls to `tip` at the apex;
    tip_power < 1 keeps the blade parallel-sided for longer (Nephrolepis), > 1 tapers early.
    """
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    rise = base + (1.0 - base) * np.sin(0.5 * np.pi * np.clip(u / peak, 0.0, 1.0))
    fall_arg = np.clip((u - peak) / (1.0 - peak), 0.0, 1.0)
    fall = tip + (1.0 - tip) * np.cos(0.5 * np.pi * fall_arg) ** tip_power
    return np.where(u < peak, rise, fall)


def arching_rachis(length_m: float, azimuth_rad: float, tilt_rad: float, bend_rad: float,
                   n: int = 28, bend_power: float = 1.5, sway_rad: float = 0.0,
                   base_xyz: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A frond axis (n,3) of arc length `length_m` leaving `base_xyz` at `tilt_rad` from vertical
    towards `azimuth_rad`, its angle from vertical growing by `bend_rad`·s^bend_power (s = arc
    fraction; bend_rad > π/2 − tilt makes it pendant) and its azimuth drifting by `sway_rad`.

    Returns the path and a lateral hint (n,3): the horizontal direction across the frond.
    """
    s = np.linspace(0.0, 1.0, n)
    theta = tilt_rad + bend_rad * s**bend_power
    phi = azimuth_rad + sway_rad * s
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    step = 0.5 * (d[1:] + d[:-1]) * (length_m / (n - 1))
    base = np.zeros(3) if base_xyz is None else np.asarray(base_xyz, dtype=np.float64)
    path = base + np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)])
    lateral = np.stack([-np.sin(phi), np.cos(phi), np.zeros(n)], axis=1)
    return path, lateral


@dataclass(frozen=True)
class FrondSpec:
    """Shape of one frond. Angles in radians, lengths in metres.

    stipe_frac: bare lower part of the rachis (no pinnae) as a fraction of its arc length.
    n_pairs: pinna pairs; pair_offset: 0 opposite, 0.5 fully alternate (fraction of a spacing).
    pinna_length_m: longest pinna; peak/base/tip/tip_power: `bell_envelope` parameters.
    spacing_power < 1 crowds pinnae towards the apex as they shrink.
    pinna_angle_base/tip: angle between pinna and rachis (towards the apex) at the blade base/tip.
    pinna_elevation: pinnae raised towards the upper side (V-shaped, keeled frond); twist: roll
    of the frond plane about the rachis at the apex. jitter_*: per-pinna random variation.
    rachis_taper_power > 1 thins the rachis quickly above a stout stipe base (tube area matters:
    a 1 mm tube has 2π mm² of surface per mm, more than a pinna of the same length).
    pinnules_per_side: 0 → once-pinnate (the template is the whole pinna); > 0 → bipinnate, the
    number of pinnules on each side of the longest pinna (shorter pinnae get proportionally fewer,
    so pinnules stay about one size). pinnule_* shape the pinnules on the costa.
    """

    stipe_frac: float = 0.3
    n_pairs: int = 20
    pair_offset: float = 0.5
    pinna_length_m: float = 0.08
    peak: float = 0.35
    base: float = 0.5
    tip: float = 0.05
    tip_power: float = 1.0
    spacing_power: float = 0.9
    pinna_angle_base: float = np.radians(75.0)
    pinna_angle_tip: float = np.radians(50.0)
    pinna_elevation: float = np.radians(10.0)
    twist: float = 0.0
    jitter_angle: float = np.radians(4.0)
    jitter_length: float = 0.08
    rachis_radius_base_m: float = 0.003
    rachis_radius_tip_m: float = 0.001
    rachis_taper_power: float = 1.0
    rachis_sides: int = 6
    pinnules_per_side: int = 0
    pinnule_angle: float = np.radians(60.0)
    pinnule_elevation: float = np.radians(8.0)
    pinnule_length_per_spacing: float = 2.0
    pinnule_offset: float = 0.3
    pinnule_taper_tip: float = 0.35
    costa_radius_m: float = 0.00102


@dataclass
class FrondInfo:
    """What `add_frond` placed: counts, and per pinna its blade fraction, length, base point and
    unit direction."""

    n_pinnae: int
    n_pinnules: int
    pinna_u: np.ndarray
    pinna_length_m: np.ndarray
    pinna_base_xyz: np.ndarray
    pinna_dir: np.ndarray


def _frames(x_dirs: np.ndarray, z_hints: np.ndarray) -> np.ndarray:
    """Rotations (N,3,3) with columns x = x_dirs (normalised), z = z_hints made ⟂ x, y = z × x."""
    x = x_dirs / np.linalg.norm(x_dirs, axis=1, keepdims=True)
    z = z_hints - np.sum(z_hints * x, axis=1, keepdims=True) * x
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=2)


def _transforms(R: np.ndarray, scale_xyz: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """4×4 transforms (N,4,4): x ↦ R·diag(scale)·x + pos; scale (N,) or (N,3)."""
    sc = np.broadcast_to(np.asarray(scale_xyz, dtype=np.float64).reshape(len(R), -1), (len(R), 3))
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R * sc[:, None, :]
    T[:, :3, 3] = pos
    T[:, 3, 3] = 1.0
    return T


def _sample_rachis(path: np.ndarray, lateral: np.ndarray, s: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, unit tangents and unit laterals (⟂ tangent) at arc fractions s (N,) of `path`."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    tan = np.gradient(path, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)

    def interp(a: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(s, cum, a[:, k]) for k in range(3)], axis=1)

    p, t, lat = interp(path), interp(tan), interp(lateral)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    lat = lat - np.sum(lat * t, axis=1, keepdims=True) * t
    lat /= np.linalg.norm(lat, axis=1, keepdims=True)
    return p, t, lat


def _costa_template() -> tuple[np.ndarray, np.ndarray]:
    ang = np.linspace(0.0, 2 * np.pi, _COSTA_SIDES, endpoint=False)
    ring = np.stack([np.zeros_like(ang), np.cos(ang), np.sin(ang)], axis=1)
    verts = np.concatenate([ring, ring + [1.0, 0.0, 0.0]])
    j = np.arange(_COSTA_SIDES)
    jn = (j + 1) % _COSTA_SIDES
    faces = np.concatenate([np.stack([j, jn, jn + _COSTA_SIDES], 1),
                            np.stack([j, jn + _COSTA_SIDES, j + _COSTA_SIDES], 1)])
    return verts, faces


def add_frond(builder: MeshBuilder, path: np.ndarray, lateral: np.ndarray, spec: FrondSpec,
              leaf_template: tuple[np.ndarray, np.ndarray], rng: np.random.Generator) -> FrondInfo:
    """Add one frond along `path` (P,3) with lateral hints (P,3) (see `arching_rachis`).

    The rachis + stipe is one tapered tube. Once-pinnate: `leaf_template` (unit length) is
    scaled uniformly to each pinna's length. Bipinnate: each pinna is a costa tube carrying
    alternate pinnules plus a terminal one, all instances of `leaf_template`.
    """
    path = np.asarray(path, dtype=np.float64)
    radii = taper(len(path), spec.rachis_radius_base_m, spec.rachis_radius_tip_m,
                   power=spec.rachis_taper_power)
    rv, rf = tube(path, radii, sides=spec.rachis_sides, cap_end=True)
    builder.add(rv, rf, STEM)

    # pinna positions: left rank at i/n, right rank shifted by pair_offset; crowded to the apex
    n = spec.n_pairs
    i = np.arange(n, dtype=np.float64)
    side = np.concatenate([np.ones(n), -np.ones(n)])
    q = np.concatenate([i + 0.15, i + 0.15 + spec.pair_offset]) / (n + 0.2)
    u = np.clip(q, 0.0, 0.995) ** spec.spacing_power
    s = spec.stipe_frac + (1.0 - spec.stipe_frac) * u
    p, t, lat = _sample_rachis(path, np.asarray(lateral, dtype=np.float64), s)
    roll = (spec.twist * u)[:, None]
    up = np.cross(t, lat)
    lat, up = lat * np.cos(roll) + up * np.sin(roll), up * np.cos(roll) - lat * np.sin(roll)

    m = len(u)
    length = spec.pinna_length_m * bell_envelope(u, spec.peak, spec.base, spec.tip, spec.tip_power)
    length *= 1.0 + rng.uniform(-spec.jitter_length, spec.jitter_length, m)
    ang = spec.pinna_angle_base + (spec.pinna_angle_tip - spec.pinna_angle_base) * u
    ang = ang + rng.uniform(-spec.jitter_angle, spec.jitter_angle, m)
    elev = spec.pinna_elevation + rng.uniform(-spec.jitter_angle, spec.jitter_angle, m)
    in_plane = np.cos(ang)[:, None] * t + (side * np.sin(ang))[:, None] * lat
    d = np.cos(elev)[:, None] * in_plane + np.sin(elev)[:, None] * up
    R = _frames(d, up)
    d = R[:, :, 0]
    # +y of a pinna frame points basiscopic on the `side = +1` rank: mirror those copies
    mirror = -side
    tv, tf = leaf_template

    if spec.pinnules_per_side <= 0:
        sc = np.stack([length, mirror * length, length], 1)
        builder.add_instances(tv, tf, _transforms(R, sc, p), LEAF)
        return FrondInfo(m, 0, u, length, p, d)

    # bipinnate: pinnule count ∝ pinna length, so the pinnule spacing stays about constant
    n_max = spec.pinnules_per_side
    n_k = np.clip(np.rint(n_max * length / length.max()), 1, n_max).astype(np.int64)
    spacing = length / (n_k + 0.5)
    s_end = n_k / (n_k + 0.5)
    cv, cf = _costa_template()
    r_c = np.full(m, spec.costa_radius_m)
    builder.add_instances(cv, cf, _transforms(R, np.stack([s_end * length, r_c, r_c], 1), p), STEM)

    k_idx, j_idx, sd_idx = np.meshgrid(np.arange(m), np.arange(n_max), [0, 1], indexing="ij")
    keep = j_idx < n_k[:, None, None]
    k, j, sd = k_idx[keep], j_idx[keep], sd_idx[keep]
    sv = (j + 0.5 + spec.pinnule_offset * sd) / (n_k[k] + 0.5)
    lsign = np.where(sd == 0, 1.0, -1.0)
    pl = spec.pinnule_length_per_spacing * spacing[k] * (1.0 - (1.0 - spec.pinnule_taper_tip) * sv)
    pl = np.minimum(pl, 0.45 * length[k]) * (1.0 + rng.uniform(-0.06, 0.06, len(k)))
    ga = spec.pinnule_angle + rng.uniform(-0.05, 0.05, len(k))
    ge = spec.pinnule_elevation
    loc = np.stack([np.cos(ga) * np.cos(ge), lsign * np.sin(ga) * np.cos(ge),
                    np.full(len(k), np.sin(ge))], axis=1)
    # terminal pinnule continuing the costa to the pinna tip
    loc = np.concatenate([loc, np.tile([1.0, 0.0, 0.0], (m, 1))])
    k_all = np.concatenate([k, np.arange(m)])
    s_all = np.concatenate([sv, s_end])
    l_term = np.maximum((1.0 - s_end) * length,
                        0.9 * spec.pinnule_length_per_spacing * spacing * spec.pinnule_taper_tip)
    l_all = np.concatenate([pl, np.minimum(l_term, 0.45 * length)])
    dirs = np.einsum("nij,nj->ni", R[k_all], loc)
    Rp = _frames(dirs, R[k_all][:, :, 2])
    pos = p[k_all] + (s_all * length[k_all])[:, None] * d[k_all]
    # pinnules on the pinna's +y side (lsign = +1) have +y pointing back to the costa base
    mirror_p = np.concatenate([-lsign, np.ones(m)])
    sc = np.stack([l_all, mirror_p * l_all, l_all], 1)
    builder.add_instances(tv, tf, _transforms(Rp, sc, pos), LEAF)
    return FrondInfo(m, len(k_all), u, length, p, d)
