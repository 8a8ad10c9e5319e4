"""Common fern: a "shuttlecock" Dryopteris / Athyrium crown of bipinnate lanceolate fronds."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.fronds import FrondSpec, add_frond, arching_rachis
from sempnbv_cli.plants.leaves import blade, elliptic
from sempnbv_cli.plants.phyllotaxis import golden_azimuths

#: Cap on pinnules per plant (12 triangles each) to stay inside the triangle and time budget.
_MAX_PINNULES = 14000
#: Rachis curvature: angle from vertical grows by bend·s^power along the frond.
_BEND_POWER = 2.2
#: Longest pinna / blade length of the test specimen, calibrated to its 0.175 m² target area.
_TEST_WIDTH_FRAC = 0.122


def _tilt_for_reach(length_m: float, bend_rad: float, reach_m: float) -> float:
    """Base tilt from vertical (rad) at which a frond's rachis reaches `reach_m` horizontally."""
    tilts = np.radians(np.linspace(5.0, 70.0, 40))
    reach = [np.hypot(*arching_rachis(length_m, 0.0, t, bend_rad, n=16, bend_power=_BEND_POWER)[0][-1, :2])
             for t in tilts]
    return float(np.interp(reach_m, reach, tilts))


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Shuttlecock fern: 8–18 bipinnate fronds (stipe ≈ ¼–⅓) in a golden-angle crown, arching
    20–60° from vertical."""
    if test_model:
        n_fronds, frond_len_m, n_pairs, pinnules = 8, 0.52, 18, 9
        inner_tilt_deg, half_width_m, stipe_frac, width_frac = 8.0, 0.37, 0.28, _TEST_WIDTH_FRAC
    else:
        n_fronds = int(rng.integers(8, 19))
        frond_len_m = rng.uniform(0.5, 0.64)
        n_pairs = int(rng.integers(15, 31))
        pinnules = int(rng.integers(6, 12))
        inner_tilt_deg = rng.uniform(4.0, 14.0)
        half_width_m = rng.uniform(0.33, 0.42)
        stipe_frac = rng.uniform(0.24, 0.33)
        area_factor = rng.uniform(0.45, 1.7)
    # keep the leaflet count in budget for the big train variants
    est = n_fronds * 2 * n_pairs * (2 * pinnules + 1) * 0.6
    pinnules = max(4, int(pinnules * min(1.0, _MAX_PINNULES / est)))
    if not test_model:
        # blade width from the sampled area relative to the test specimen (area ∝ fronds · pairs ·
        # pinna² · (2p+1)/(p+½)² for p pinnules a side), so crowded crowns get narrower fronds
        def leaflet_fill(p: int) -> float:
            return (2 * p + 1) / (p + 0.5) ** 2

        crowd = ((n_fronds / 8) * (n_pairs / 18) * (frond_len_m / 0.52) ** 2
                 * leaflet_fill(pinnules) / leaflet_fill(9))
        width_frac = float(np.clip(_TEST_WIDTH_FRAC * np.sqrt(area_factor / crowd), 0.07, 0.16))
    pinna_max_m = width_frac * frond_len_m * (1 - stipe_frac)
    # outer (older) fronds arch more than the young upright ones in the middle; the outermost
    # frond's tilt is chosen so that the crown (rachis + half a pinna) spans the sampled width
    bend_inner, bend_outer = np.radians(rng.uniform(15, 25)), np.radians(rng.uniform(40, 55))
    outer_tilt = _tilt_for_reach(frond_len_m, bend_outer, half_width_m - 0.4 * pinna_max_m)

    pinnule = blade(1.0, 0.55, elliptic(0.6), nu=4, nv=1, fold=0.25, droop=0.04)
    b = MeshBuilder()
    az = golden_azimuths(n_fronds, rng.uniform(0, 2 * np.pi), np.radians(12.0), rng)
    # oldest (first) fronds are the outermost and most inclined; young ones near upright
    age = np.linspace(1.0, 0.0, n_fronds)
    tilt = np.radians(inner_tilt_deg) + (outer_tilt - np.radians(inner_tilt_deg)) * age
    tilt = tilt + np.radians(rng.uniform(-3, 3, n_fronds))
    for k in range(n_fronds):
        length_m = frond_len_m * (0.9 + 0.1 * age[k]) * rng.uniform(0.95, 1.03)
        base = 0.012 * np.array([np.cos(az[k]), np.sin(az[k]), 0.0]) + [0.0, 0.0, 0.005]
        bend = bend_inner + (bend_outer - bend_inner) * age[k] + np.radians(rng.uniform(-5, 5))
        path, lateral = arching_rachis(length_m, az[k], tilt[k], bend,
                                       n=30, bend_power=_BEND_POWER, sway_rad=rng.uniform(-0.25, 0.25),
                                       base_xyz=base)
        spec = FrondSpec(
            stipe_frac=stipe_frac * rng.uniform(0.92, 1.08),
            n_pairs=n_pairs,
            pair_offset=rng.uniform(0.3, 0.5),
            pinna_length_m=pinna_max_m * length_m / frond_len_m,
            peak=rng.uniform(0.28, 0.4),
            base=rng.uniform(0.45, 0.65),
            tip=0.12,
            tip_power=0.85,
            spacing_power=0.88,
            pinna_angle_base=np.radians(rng.uniform(72, 84)),
            pinna_angle_tip=np.radians(rng.uniform(45, 58)),
            pinna_elevation=np.radians(rng.uniform(5, 18)),
            twist=rng.uniform(-0.35, 0.35),
            rachis_radius_base_m=rng.uniform(0.0026, 0.0034),
            rachis_radius_tip_m=0.00102,
            rachis_taper_power=1.5,
            pinnules_per_side=pinnules,
            pinnule_angle=np.radians(rng.uniform(55, 68)),
            pinnule_length_per_spacing=rng.uniform(2.2, 2.5),
        )
        add_frond(b, path, lateral, spec, pinnule, rng)
    return b
