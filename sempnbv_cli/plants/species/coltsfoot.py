"""Coltsfoot (Tussilago farfara): a basal rosette of long-stalked, hoof-shaped cordate leaves."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sempnbv_cli.geometry.types import LEAF, STEM
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import polar_blade
from sempnbv_cli.plants.phyllotaxis import golden_azimuths
from sempnbv_cli.plants.stems import bezier, taper, tube
from sempnbv_cli.plants.transforms import apply, make_T, rot_x, rot_y, rot_z

#: Margin samples per blade; the denticulate margin needs several per tooth.
_N_THETA = 170
#: Blade area (one side, m²) of the test specimen: with its petioles the plant totals ≈ 0.090 m².
_TEST_BLADE_AREA_M2 = 0.078


def _area_m2(v: np.ndarray, f: np.ndarray) -> float:
    """One-sided area of a triangle mesh (m²)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def _hoof_radius(radius_m: float, offset: float, n_lobes: int, lobe_amp: float, teeth: int,
                 tooth_amp: float, phase: float, sinus_half_rad: float
                 ) -> Callable[[np.ndarray], np.ndarray]:
    """Margin distance r(θ) from the petiole attachment of a suborbicular blade: a circle of
    radius `radius_m` whose centre lies `offset`·radius ahead (+x) of the attachment, with
    shallow angular lobes (triangle wave), small saw teeth on each lobe, and rounded basal lobes
    curving in to a narrow sinus that reaches the attachment at θ = ±(π − sinus_half_rad)."""
    c = offset * radius_m

    def r(th: np.ndarray) -> np.ndarray:
        circle = c * np.cos(th) + np.sqrt(radius_m**2 - (c * np.sin(th)) ** 2)
        tri = np.abs((n_lobes * th / (2 * np.pi) + phase) % 1.0 - 0.5) * 2.0
        lobes = 1.0 + lobe_amp * (1.0 - 2.0 * tri)
        tooth = 1.0 - tooth_amp * ((n_lobes * teeth * th / (2 * np.pi) + phase * teeth) % 1.0)
        # basal lobes swell a little and curve in towards the narrow sinus
        to_sinus = np.clip(np.pi - sinus_half_rad - np.abs(th), 0.0, None)
        basal = 1.0 - 0.92 * np.exp(-((to_sinus / 0.22) ** 2))
        return circle * lobes * tooth * basal
    return r


def _blade(rng: np.random.Generator, width_m: float, n_r: int) -> tuple[np.ndarray, np.ndarray]:
    """One cordate blade (attachment at the origin, tip towards +x, upper side +z), width_m across,
    with a deep narrow basal sinus, palmate vein furrows and a slightly cupped, wavy lamina."""
    radius_m = 0.5 * width_m
    sinus_half_rad = np.radians(rng.uniform(3.0, 7.0))
    r_fn = _hoof_radius(radius_m, rng.uniform(0.4, 0.5), int(rng.integers(9, 14)),
                        rng.uniform(0.03, 0.06), int(rng.integers(3, 6)), rng.uniform(0.015, 0.03),
                        rng.uniform(0, 1), sinus_half_rad)
    v, f = polar_blade(r_fn, n_theta=_N_THETA, n_r=n_r, cup_m=rng.uniform(-0.004, 0.012) * width_m / 0.14,
                       droop=rng.uniform(-0.05, 0.1), wave_amp_m=rng.uniform(0.001, 0.004),
                       wave_k=int(rng.integers(4, 8)),
                       theta_range=(-np.pi + sinus_half_rad, np.pi - sinus_half_rad))
    # shallow furrows along the 7–9 palmate main veins
    th = np.arctan2(v[:, 1], v[:, 0])
    rad = np.hypot(v[:, 0], v[:, 1])
    n_veins = int(rng.integers(7, 10))
    v[:, 2] -= 0.006 * rad * np.cos(0.5 * n_veins * th) ** 8
    # hoof-shaped: a little broader than long
    v[:, 1] *= rng.uniform(1.02, 1.12)
    return v, f


def build(rng: np.random.Generator, test_model: bool) -> MeshBuilder:
    """Coltsfoot rosette: 5–12 hoof-shaped, denticulate leaves 8–20 cm wide on 5–20 cm petioles,
    golden-angle arrangement, blades held near horizontal; no flowers."""
    if test_model:
        n_leaves, width_max_m, petiole_max_m = 7, 0.145, 0.19
    else:
        n_leaves = int(rng.integers(5, 13))
        width_max_m = rng.uniform(0.11, 0.175)
        petiole_max_m = rng.uniform(0.16, 0.21)
    n_r = int(np.clip(np.ceil(26000 / (n_leaves * 2 * _N_THETA)), 8, 16))
    b = MeshBuilder()
    blades = []
    az = golden_azimuths(n_leaves, rng.uniform(0, 2 * np.pi), np.radians(10.0), rng)
    # first leaves are the oldest: largest, on the longest and most spreading petioles
    age = np.linspace(1.0, 0.0, n_leaves) if n_leaves > 1 else np.ones(1)
    for k in range(n_leaves):
        width_m = width_max_m * (0.6 + 0.4 * age[k]) * rng.uniform(0.93, 1.05)
        pet_m = petiole_max_m * (0.55 + 0.45 * age[k]) * rng.uniform(0.92, 1.05)
        lean = np.radians(6 + 18 * age[k] + rng.uniform(-4, 4))
        out = np.array([np.cos(az[k]), np.sin(az[k]), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        base = 0.008 * out + [0.0, 0.0, 0.004]
        tip = base + pet_m * (np.sin(lean) * out + np.cos(lean) * up)
        # petiole rises steeply, then bows out so the blade sits on top of it
        ctrl = np.array([base, base + 0.45 * pet_m * up + 0.05 * pet_m * out,
                         tip - 0.25 * pet_m * out - 0.1 * pet_m * up, tip])
        path = bezier(ctrl, 18)
        pv, pf = tube(path, taper(18, rng.uniform(0.0018, 0.0026), 0.0013), sides=7)
        b.add(pv, pf, STEM)

        bv, bf = _blade(rng, width_m, n_r)
        # blade faces up, pitched a little (outer edge up or down) and rolled, tip pointing outwards
        pitch = np.radians(rng.uniform(-14, 12) - 6 * age[k])
        roll = np.radians(rng.uniform(-8, 8))
        R = rot_z(az[k] + rng.uniform(-0.15, 0.15)) @ rot_y(pitch) @ rot_x(roll)
        blades.append((bv, bf, make_T(R, tip)))
    # the test specimen's blades are rescaled together so its area does not drift with the
    # random shape details (lobing, sinus, offset) that change each blade's area by a few %
    scale = 1.0
    if test_model:
        scale = np.sqrt(_TEST_BLADE_AREA_M2 / sum(_area_m2(v, f) for v, f, _ in blades))
    for bv, bf, T in blades:
        b.add(apply(T, scale * bv), bf, LEAF)
    return b
