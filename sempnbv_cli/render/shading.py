"""Lambert shading with shadow rays and world-space texture (view-independent, so stereo-consistent)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sempnbv_cli.render.materials import MaterialTable
from sempnbv_cli.render.texture import DEFAULT_OCTAVES, fractal_noise


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class ShadingParams:
    """light_dir: unit vector towards a directional light (world); ambient + diffuse·max(0, n·l)·lit;
    background_rgb for rays that hit nothing; noise_sigma: Gaussian sensor noise (0–255 units), applied
    only when an rng is passed; shadow_offset_m: shadow-ray origin offset along the normal."""

    light_dir: tuple[float, float, float] = tuple(_unit([0.35, -0.45, 0.82]))
    ambient: float = 0.38
    diffuse: float = 0.72
    background_rgb: tuple[int, int, int] = (185, 195, 205)
    noise_sigma: float = 2.0
    shadow_offset_m: float = 1e-4
    octaves: tuple[tuple[float, float], ...] = field(default=DEFAULT_OCTAVES)
    shadows: bool = True


def shade(points_world: np.ndarray, normals_world: np.ndarray, material: np.ndarray, lit: np.ndarray,
          materials: MaterialTable, params: ShadingParams) -> np.ndarray:
    """Linear RGB (M,3) float32 in 0–255 for hit points (M,3) with camera-facing unit normals (M,3),
    material ids (M,) and lit (M,) bool (not in shadow)."""
    mat = material.astype(np.intp)
    tex = fractal_noise(points_world, params.octaves, np.take(materials.salt, mat))
    tex -= np.float32(0.5)
    tex *= np.take(2.0 * materials.contrast, mat)
    tex += np.float32(1.0)                                  # albedo × (1 ± contrast)
    ndotl = normals_world @ np.asarray(params.light_dir, dtype=np.float32)
    np.maximum(ndotl, 0.0, out=ndotl)
    ndotl *= lit
    ndotl *= np.float32(params.diffuse)
    ndotl += np.float32(params.ambient)
    tex *= ndotl
    out = np.take(materials.albedo, mat, axis=0)
    out *= tex[:, None]
    return out


def add_sensor_noise(rgb: np.ndarray, rng: np.random.Generator | None, sigma: float) -> np.ndarray:
    """Quantise float RGB (H,W,3) 0–255 to uint8, after adding N(0, sigma²) noise if an rng is given."""
    if rng is not None and sigma > 0:
        rgb = rgb + rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(sigma)
    return np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
