"""Boston fern (Nephrolepis exaltata): a dense crown of arching, once-pinnate narrow fronds."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.fronds import FrondSpec, add_frond, arching_rachis
from sempnbv_cli.plants.leaves import blade, serrate
from sempnbv_cli.plants.phyllotaxis import golden_azimuths

_BEND_POWER = 1.3
#: Length of the youngest (innermost) frond relative to the oldest.
_YOUNG_LENGTH = 0.85


def _pinna_template(rng: np.random.Generator, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit-length oblong-lanceolate pinna with a crenulate margin, an acroscopic basal auricle
    (+y) and a slightly falcate tip curving towards the frond apex."""
    def oblong(u: np.ndarray) -> np.ndarray:
        u = np.clip(u, 0.0, 1.0)
        base = np.sin(0.5 * np.pi * np.clip(u / 0.12, 0.0, 1.0)) ** 0.6
        return base * np.sqrt(np.clip(1.0 - (np.maximum(u - 0.5, 0.0) / 0.5) ** 2, 0.0, 1.0))

    v, f = blade(1.0, width, serrate(oblong, n_teeth=8, depth=0.06), nu=9, nv=1, fold=0.2, droop=0.05)
    x = v[:, 0]
    v[:, 1] += np.where(v[:, 1] > 0, 0.35 * width * np.exp(-((x - 0.08) / 0.08) ** 2), 0.0)
    v[:, 1] += rng.uniform(0.05, 0.12) * x**2
    return v, f


def _unit_extent(tilt_rad: float, bends_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal reach and height (max z) of unit-length rachises with the given bends."""
    paths = [arching_rachis(1.0, 0.0, tilt_rad, bnd, n=24, bend_power=_BEND_POWER)[0] for bnd in bends_rad]
    reach = np.array([np.hypot(p[:, 0], p[:, 1]).max() for p in paths])
    return reach, np.array([p[:, 2].max() for p in paths])


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Boston fern: 20–50 (test: fewer) once-pinnate fronds with 40–60 alternate pinna pairs,
    golden-angle crown, fronds arching over into a pendant habit."""
    if test_model:
        n_fronds, n_pairs, pinna_m, half_width_m, height_m = 9, 40, 0.0205, 0.37, 0.38
        tilt_out, bend_out, tilt_in = np.radians(30.0), np.radians(158.0), np.radians(6.0)
    else:
        n_fronds = int(rng.integers(20, 51))
        n_pairs = int(rng.integers(40, 61))
        pinna_m = rng.uniform(0.022, 0.036)
        half_width_m = rng.uniform(0.33, 0.4)
        height_m = rng.uniform(0.33, 0.46)
        tilt_out, bend_out = np.radians(rng.uniform(24, 40)), np.radians(rng.uniform(145, 175))
        tilt_in = np.radians(rng.uniform(3, 10))
    # the oldest frond leans out and hangs: its reach sets the frond length (crown width) ...
    reach_out = _unit_extent(tilt_out, np.array([bend_out]))[0][0]
    frond_len_m = (half_width_m - 0.4 * pinna_m) / reach_out
    # ... and the youngest, near-upright frond is bent just enough to give the crown height
    bends = np.radians(np.linspace(20.0, 120.0, 21))
    height_unit = _unit_extent(tilt_in, bends)[1] * _YOUNG_LENGTH * frond_len_m
    bend_in = float(np.interp(-height_m, -height_unit, bends))

    # pinna width / length (pinned for the test specimen: it scales the leaf area)
    pinna_width = 0.245 if test_model else rng.uniform(0.2, 0.28)
    pinna = _pinna_template(rng, pinna_width)
    b = MeshBuilder()
    az = golden_azimuths(n_fronds, rng.uniform(0, 2 * np.pi), np.radians(10.0), rng)
    # young fronds (last) stand up in the middle, older ones lean out and hang over the rim
    age = np.linspace(1.0, 0.0, n_fronds) ** 0.8
    for k in range(n_fronds):
        jitter = 1.0 if k in (0, n_fronds - 1) else rng.uniform(0.88, 1.02)
        length_m = frond_len_m * (_YOUNG_LENGTH + (1 - _YOUNG_LENGTH) * age[k]) * jitter
        tilt = tilt_in + (tilt_out - tilt_in) * age[k] + np.radians(rng.uniform(-3, 3))
        bend = bend_in + (bend_out - bend_in) * age[k] + np.radians(rng.uniform(-8, 8))
        base = 0.01 * np.array([np.cos(az[k]), np.sin(az[k]), 0.0]) + [0.0, 0.0, 0.004]
        path, lateral = arching_rachis(length_m, az[k], tilt, bend, n=32, bend_power=_BEND_POWER,
                                       sway_rad=rng.uniform(-0.3, 0.3), base_xyz=base)
        spec = FrondSpec(
            stipe_frac=rng.uniform(0.08, 0.14),
            n_pairs=n_pairs,
            pair_offset=0.5,
            pinna_length_m=pinna_m * (0.85 + 0.15 * age[k]),
            peak=rng.uniform(0.3, 0.45),
            base=rng.uniform(0.3, 0.45),
            tip=0.18,
            tip_power=0.5,
            spacing_power=0.95,
            pinna_angle_base=np.radians(rng.uniform(80, 90)),
            pinna_angle_tip=np.radians(rng.uniform(55, 65)),
            pinna_elevation=np.radians(rng.uniform(-2, 8)),
            twist=rng.uniform(-0.5, 0.5),
            jitter_angle=np.radians(5.0),
            rachis_radius_base_m=rng.uniform(0.0016, 0.002),
            rachis_radius_tip_m=0.00102,
            rachis_taper_power=1.6,
            rachis_sides=5,
        )
        add_frond(b, path, lateral, spec, pinna, rng)
    return b
