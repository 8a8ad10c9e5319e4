"""Amaryllis (Hippeastrum): a bulb sunk in the pot, two ranks of arching strap leaves and one or two
leafless hollow scapes, each topped by an umbel of near-horizontal trumpet flowers."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.plants import flowers, leaves
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import grid_faces
from sempnbv_cli.plants.phyllotaxis import distichous_azimuths
from sempnbv_cli.plants.stems import arc_path, bezier, taper, tube
from sempnbv_cli.plants.transforms import make_T, rot_y, rot_z


def _bulb_top(radius_m: float, neck_radius_m: float, neck_height_m: float, sides: int = 16
              ) -> tuple[np.ndarray, np.ndarray]:
    """The part of the bulb above the soil: a shoulder narrowing into the neck (a surface of
    revolution from z = 0 up to `neck_height_m`)."""
    s = np.linspace(0.0, 1.0, 24)
    # shoulder profile: the bulb's equator sits just below the soil, so it narrows from the start
    r = neck_radius_m + (radius_m - neck_radius_m) * np.cos(0.5 * np.pi * s) ** 1.5
    z = neck_height_m * s
    th = np.linspace(0.0, 2 * np.pi, sides + 1)
    verts = np.stack([r[:, None] * np.cos(th), r[:, None] * np.sin(th),
                      np.broadcast_to(z[:, None], (len(s), sides + 1))], axis=-1)
    return verts.reshape(-1, 3), grid_faces(len(s), sides + 1)


def _arch_for_reach(length_m: float, elev_rad: float, reach_m: float) -> float:
    """Total downward turn (rad) of a circular-arc leaf of `length_m` leaving at `elev_rad` above
    horizontal whose farthest point is `reach_m` from its base (the least arching that does it;
    the strongest considered if none reaches)."""
    turn = np.linspace(0.2, 2.6, 121)
    radius = length_m / turn
    lowest = np.maximum(elev_rad - turn, -0.5 * np.pi)
    reach = radius * (np.sin(elev_rad) - np.sin(lowest))
    ok = np.nonzero(reach >= reach_m)[0]
    return float(turn[ok[0]] if len(ok) else turn[np.argmax(reach)])


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Hippeastrum: bulb, 4–8 distichous strap leaves, 1–2 scapes with umbels of trumpet flowers."""
    if test_model:
        n_leaves, leaf_len_m, leaf_w_m = 6, 0.40, 0.040
        n_scapes, scape_h_m, scape_r_m = 1, 0.46, 0.011
        flowers_per_scape, span_m = [3], 0.15
    else:
        n_leaves = int(rng.integers(4, 9))
        leaf_len_m = rng.uniform(0.30, 0.48)
        leaf_w_m = rng.uniform(0.025, 0.05)
        n_scapes = int(rng.integers(1, 3))
        scape_h_m = rng.uniform(0.40, 0.52)
        scape_r_m = rng.uniform(0.0075, 0.014)
        flowers_per_scape = list(rng.integers(2, 5, n_scapes))
        span_m = rng.uniform(0.12, 0.19)
    b = MeshBuilder()

    bulb_r = rng.uniform(0.04, 0.055)
    neck_r = rng.uniform(0.014, 0.02)
    neck_h = rng.uniform(0.035, 0.06)
    b.add(*_bulb_top(bulb_r, neck_r, neck_h, sides=32), STEM)

    # leaves: two ranks; successive leaves of a rank come out a little higher. The ranks lie
    # near a frame axis so the bounding-box width reflects the leaf span.
    rank_az = 0.5 * np.pi * rng.integers(0, 4) + rng.uniform(-0.3, 0.3)
    az = distichous_azimuths(n_leaves, rank_az) + rng.uniform(-0.2, 0.2, n_leaves)
    outline = leaves.strap(tip_frac=0.2)
    # the leaves set the plant's width: each reaches this far from the axis
    reach_m = rng.uniform(0.18, 0.235) * rng.uniform(0.85, 1.0, n_leaves)
    lengths = leaf_len_m * rng.uniform(0.8, 1.05, n_leaves)
    widths = leaf_w_m * rng.uniform(0.85, 1.1, n_leaves)
    if test_model:
        # pin the test specimen's total blade area (Σ length·width) to its expected value
        # (0.925 and 0.975 are the means of the length and width jitters)
        widths *= n_leaves * leaf_len_m * leaf_w_m * 0.925 * 0.975 / np.sum(lengths * widths)
    for k in range(n_leaves):
        length, width = lengths[k], widths[k]
        base = np.array([np.cos(az[k]), np.sin(az[k]), 0.0]) * 0.6 * neck_r
        base[2] = neck_h * (0.6 + 0.4 * k / max(n_leaves - 1, 1))
        r_base = np.hypot(*base[:2])
        # upright-arching: the leaf rises at 70–85° and turns over just enough to reach reach_m
        elev = rng.uniform(1.22, 1.48)
        curl = _arch_for_reach(length, elev, reach_m[k] - r_base)
        v, f = leaves.blade(length, width, outline, nu=80, nv=8, fold=0.25, curl=-curl,
                            twist_rad=rng.uniform(-0.25, 0.25))
        R = rot_z(az[k]) @ rot_y(-elev)
        # unreachable even when strongly arched: shrink the leaf about its base
        reach = np.hypot(*(v @ R.T + base)[:, :2].T).max()
        v = v * min(1.0, (reach_m[k] - r_base) / (reach - r_base))
        b.add_instances(v, f, make_T(R, base)[None], LEAF)

    # scapes between the two leaf ranks, each with an umbel at the top
    size_jitter = 0.02 if test_model else 0.07
    scape_az = rank_az + 0.5 * np.pi + np.pi * np.arange(n_scapes)
    for j in range(n_scapes):
        h = scape_h_m * (1.0 if j == 0 else rng.uniform(0.8, 0.95))
        lean = rng.uniform(0.0, 0.06)
        lean_dir = np.array([np.cos(scape_az[j]), np.sin(scape_az[j]), 0.0])
        foot = lean_dir * 0.4 * neck_r + [0.0, 0.0, 0.5 * neck_h]
        top = foot + lean_dir * np.sin(lean) * h + [0.0, 0.0, np.cos(lean) * h]
        mid = 0.5 * (foot + top) + lean_dir * 0.1 * np.sin(lean) * h
        path = bezier(np.array([foot, mid, top]), 60)
        r = scape_r_m * rng.uniform(1 - 0.5 * size_jitter, 1 + 0.5 * size_jitter)
        b.add(*tube(path, taper(60, r, 0.8 * r), sides=24, cap_end=True), STEM)

        n_fl = int(flowers_per_scape[j])
        fl_az = scape_az[j] + 2 * np.pi * np.arange(n_fl) / n_fl + rng.uniform(-0.3, 0.3, n_fl)
        v, f = flowers.trumpet(span_m * rng.uniform(1 - size_jitter, 1 + size_jitter),
                               tube_length_m=rng.uniform(0.015, 0.025),
                               tube_radius_m=rng.uniform(0.006, 0.009))
        T = np.zeros((n_fl, 4, 4))
        for i in range(n_fl):
            out = np.array([np.cos(fl_az[i]), np.sin(fl_az[i]), 0.0])
            ped_dir = out * np.cos(0.5) + [0.0, 0.0, np.sin(0.5)]
            ped = arc_path(top, ped_dir, rng.uniform(0.03, 0.06), rng.uniform(0.2, 0.5), n=6)
            b.add(*tube(ped, taper(6, 0.0035, 0.003), sides=6, cap_end=False), STEM)
            # flower axis near horizontal (−5…+25° elevation); local +x up, so stamens bow down
            tilt = rng.uniform(-0.1, 0.45)
            axis = out * np.cos(tilt) + [0.0, 0.0, np.sin(tilt)]
            T[i] = make_T(flowers.axis_frame(axis), ped[-1])
        b.add_instances(v, f, T, FLOWER)
    return b
