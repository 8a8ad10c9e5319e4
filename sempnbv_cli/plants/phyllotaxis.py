"""Phyllotaxis: azimuths and positions of leaves, florets and fronds."""

from __future__ import annotations

import numpy as np

GOLDEN_ANGLE_RAD = np.pi * (3.0 - np.sqrt(5.0))  # 137.508°


def golden_azimuths(n: int, start_rad: float = 0.0, jitter_rad: float = 0.0,
                    rng: np.random.Generator | None = None) -> np.ndarray:
    """Spiral phyllotaxis: azimuth (n,) of the k-th organ = start + k·137.5° (+ optional jitter)."""
    az = start_rad + GOLDEN_ANGLE_RAD * np.arange(n)
    if jitter_rad and rng is not None:
        az = az + rng.uniform(-jitter_rad, jitter_rad, n)
    return az


def distichous_azimuths(n: int, start_rad: float = 0.0) -> np.ndarray:
    """Two ranks, 180° apart (amaryllis)."""
    return start_rad + np.pi * (np.arange(n) % 2)


def decussate_azimuths(n_pairs: int, start_rad: float = 0.0) -> np.ndarray:
    """Opposite pairs, successive pairs rotated 90°: (2·n_pairs,) azimuths, pairs adjacent."""
    k = np.arange(n_pairs)
    base = start_rad + 0.5 * np.pi * (k % 2)
    return np.stack([base, base + np.pi], axis=1).reshape(-1)


def vogel_disc(n: int, radius_m: float) -> np.ndarray:
    """Vogel's sunflower model: (n,2) points filling a disc of `radius_m` (floret discs, rosettes)."""
    k = np.arange(n) + 0.5
    r = radius_m * np.sqrt(k / n)
    th = GOLDEN_ANGLE_RAD * np.arange(n)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def fibonacci_sphere(n: int, min_z: float = -1.0) -> np.ndarray:
    """(n,3) near-uniform unit vectors on the sphere cap z ≥ min_z (mophead florets)."""
    k = np.arange(n) + 0.5
    z = 1.0 - (1.0 - min_z) * k / n
    r = np.sqrt(np.clip(1 - z**2, 0, 1))
    th = GOLDEN_ANGLE_RAD * np.arange(n)
    return np.stack([r * np.cos(th), r * np.sin(th), z], axis=1)
