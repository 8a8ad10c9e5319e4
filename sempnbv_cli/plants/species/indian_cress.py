"""Indian cress / nasturtium (Tropaeolum majus): succulent stems mounding out of the pot and
trailing over its rim, round peltate leaves held flat on long petioles, spurred flowers."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.plants import flowers, leaves
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.phyllotaxis import golden_azimuths
from sempnbv_cli.plants.stems import bezier, point_along, taper, tube
from sempnbv_cli.plants.transforms import axis_angle, make_T, rot_z

#: Blades are drawn from this many template shapes (different margin waves), then instanced.
_N_TEMPLATES = 4


def _peltate_blade(rng: np.random.Generator, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """A unit-radius near-orbicular peltate blade: the petiole attaches at the origin, `offset`
    (fraction of the radius) from the blade centre, which lies along +x; wavy margin."""
    phase = rng.uniform(0, 2 * np.pi)
    lobing = rng.uniform(0.01, 0.035)

    def margin(th):
        # distance from the attachment to a circle centred at (offset, 0), slightly 7-angled
        # where the radiating veins end
        circle = offset * np.cos(th) + np.sqrt(1.0 - (offset * np.sin(th)) ** 2)
        return circle * (1.0 + lobing * np.cos(7 * th + phase))
    return leaves.polar_blade(margin, n_theta=48, n_r=8, cup_m=rng.uniform(0.03, 0.1),
                              wave_amp_m=rng.uniform(0.02, 0.05), wave_k=int(rng.integers(6, 10)))


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Tropaeolum majus: mounding stems, 30–80 peltate leaves on long petioles, spurred flowers."""
    if test_model:
        n_stems, n_leaves, leaf_d_m = 6, 52, 0.0647
        height_m, half_width_m, n_flowers, flower_d_m = 0.24, 0.21, 10, 0.048
    else:
        n_stems = int(rng.integers(4, 9))
        n_leaves = int(rng.integers(30, 81))
        leaf_d_m = rng.uniform(0.05, 0.085)
        height_m = rng.uniform(0.2, 0.28)
        half_width_m = rng.uniform(0.17, 0.235)
        n_flowers = int(rng.integers(5, 16))
        flower_d_m = rng.uniform(0.04, 0.058)
    b = MeshBuilder()

    # stems: rise from the crown, arch outward and (when long enough) trail over the pot rim
    stem_az = golden_azimuths(n_stems, rng.uniform(0, 2 * np.pi), jitter_rad=0.3, rng=rng)
    paths = []
    for az in stem_az:
        out = np.array([np.cos(az), np.sin(az), 0.0])
        side = np.array([-out[1], out[0], 0.0]) * rng.uniform(-0.04, 0.04)
        tip_r = (half_width_m - 0.4 * leaf_d_m) * rng.uniform(0.6, 1.0)
        peak_z = height_m * rng.uniform(0.25, 0.45)
        tip_z = rng.uniform(-0.04, 0.0) if tip_r > 0.15 else rng.uniform(0.02, 0.05)
        ctrl = np.array([out * 0.005,
                         out * 0.2 * tip_r + [0.0, 0.0, peak_z * 1.1],
                         out * 0.65 * tip_r + side + [0.0, 0.0, peak_z * 1.1],
                         out * tip_r + 2 * side + [0.0, 0.0, tip_z]])
        path = bezier(ctrl, 40)
        # keep the stem out of the pot: below the soil level only beyond 0.13 m
        inside = np.hypot(path[:, 0], path[:, 1]) < 0.135
        path[inside, 2] = np.maximum(path[inside, 2], 0.005)
        paths.append(path)
        b.add(*tube(path, taper(40, rng.uniform(0.003, 0.004), 0.0015), sides=8, cap_end=True), STEM)

    # nodes: leaves shared among the stems, alternate along each, from near the base to the tip
    node_stem = np.sort(rng.integers(0, n_stems, n_leaves))
    node_s = np.concatenate([np.sort(rng.uniform(0.12, 0.97, np.sum(node_stem == j)))
                             for j in range(n_stems)])
    templates = [_peltate_blade(rng, rng.uniform(0.1, 0.2)) for _ in range(_N_TEMPLATES)]
    which = rng.integers(0, _N_TEMPLATES, n_leaves)
    # younger leaves towards the stem tips are smaller
    leaf_d = np.clip(leaf_d_m * (1.15 - 0.45 * node_s) * rng.uniform(0.8, 1.2, n_leaves), 0.04, 0.10)
    if test_model:
        # pin the test specimen's total blade area (Σ d²) to its nominal value
        leaf_d *= 0.9 * leaf_d_m / np.sqrt(np.mean(leaf_d**2))
    leaf_T = np.zeros((n_leaves, 4, 4))
    anchors = []
    for k in range(n_leaves):
        node, tangent = point_along(paths[node_stem[k]], node_s[k])
        r_node = np.hypot(node[0], node[1])
        out = node[:2] / max(r_node, 1e-6)
        out = np.array([out[0], out[1], 0.0])
        lateral = np.cross([0.0, 0.0, 1.0], tangent)
        lateral = lateral / max(np.linalg.norm(lateral), 1e-9) * (1 if k % 2 else -1)
        d = leaf_d[k]
        # mound: blades fill a dome, highest in the middle, in layers below its surface; the
        # petiole rises as far as that needs
        r_goal = r_node + 0.02
        z_goal = (height_m - 0.015 - 0.55 * height_m * (r_goal / half_width_m) ** 2
                  - rng.uniform(0.0, 0.35) ** 1.5 * height_m)
        pet_len = np.clip((z_goal - node[2]) / rng.uniform(0.55, 0.9), 0.05, 0.15)
        rise = np.clip((z_goal - node[2]) / pet_len, 0.25, 0.95)
        horiz = np.sqrt(1 - rise**2)
        spread = 0.6 * lateral + 0.4 * out
        spread /= np.linalg.norm(spread)
        tip = node + pet_len * (rise * np.array([0.0, 0.0, 1.0]) + horiz * spread)
        # keep the blade's far margin inside the plant's width
        r_tip = np.hypot(tip[0], tip[1])
        r_room = half_width_m - 0.5 * d * 1.2
        if r_tip > r_room:
            tip[:2] *= r_room / r_tip
        mid = node + 0.5 * pet_len * np.array([0.0, 0.0, 1.0]) + 0.25 * pet_len * horiz * spread
        ppath = bezier(np.array([node, mid, tip]), 10)
        b.add(*tube(ppath, 0.0015, sides=6, cap_end=False), STEM)
        # blade about horizontal, its centre offset away from the plant axis, tilted a little
        # towards the outside (towards the light)
        blade_az = np.arctan2(out[1], out[0]) + rng.uniform(-0.8, 0.8)
        tilt_axis = np.array([-np.sin(blade_az), np.cos(blade_az), 0.0])
        R = axis_angle(tilt_axis, rng.uniform(0.0, 0.3)) @ rot_z(blade_az)
        leaf_T[k] = make_T(R, tip, scale=0.5 * d)
        anchors.append(node)
    for t in range(_N_TEMPLATES):
        b.add_instances(*templates[t], leaf_T[which == t], LEAF)

    # flowers in leaf axils, on pedicels a little longer than the petioles, facing out and up
    fl_nodes = rng.choice(n_leaves, size=min(n_flowers, n_leaves), replace=False)
    fl_v, fl_f = flowers.nasturtium(flower_d_m, rng.uniform(0.02, 0.03))
    fl_T = np.zeros((len(fl_nodes), 4, 4))
    for i, k in enumerate(fl_nodes):
        node = anchors[k]
        ln = rng.uniform(0.05, 0.10)
        r_node = np.hypot(node[0], node[1])
        z_goal = height_m + 0.01 - 0.55 * height_m * (r_node / half_width_m) ** 2
        rise = np.clip((z_goal - node[2]) / ln, 0.35, 0.98)
        # flowers face outward, off the side and top of the mound
        away = np.array([node[0], node[1], 0.0]) / max(r_node, 1e-6) + rng.normal(0, 0.35, 3) * [1, 1, 0]
        away /= np.linalg.norm(away)
        tip = node + ln * (rise * np.array([0.0, 0.0, 1.0]) + np.sqrt(1 - rise**2) * away)
        r_tip = np.hypot(tip[0], tip[1])
        if r_tip > half_width_m - 0.03:
            tip[:2] *= (half_width_m - 0.03) / r_tip
        mid = node + 0.55 * ln * np.array([0.0, 0.0, 1.0])
        ppath = bezier(np.array([node, mid, tip]), 10)
        b.add(*tube(ppath, 0.0012, sides=6, cap_end=False), STEM)
        elev = rng.uniform(0.3, 0.9)
        axis = np.cos(elev) * away + np.array([0.0, 0.0, np.sin(elev)])
        fl_T[i] = make_T(flowers.axis_frame(axis), tip, scale=rng.uniform(0.85, 1.15))
    b.add_instances(fl_v, fl_f, fl_T, FLOWER)
    return b
