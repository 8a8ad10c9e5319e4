"""Pots with soil (label 0): a truncated-cone wall with a rim and a soil disc."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sempnbv_cli.geometry.types import BACKGROUND, LabeledMesh
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.leaves import grid_faces


@dataclass(frozen=True)
class PotGeometry:
    """Pot dimensions in metres. The soil surface sits `soil_drop_m` below the rim."""

    top_radius_m: float = 0.10
    bottom_radius_m: float = 0.075
    height_m: float = 0.16
    soil_drop_m: float = 0.015

    def validate(self) -> None:
        if not (0.03 <= self.top_radius_m <= 0.25):
            raise ValueError(f"pot top_radius_m={self.top_radius_m}: expected 0.03–0.25 m")
        if not (0 < self.bottom_radius_m <= self.top_radius_m):
            raise ValueError("pot bottom_radius_m must be in (0, top_radius_m]")
        if not (0.05 <= self.height_m <= 0.5):
            raise ValueError(f"pot height_m={self.height_m}: expected 0.05–0.5 m")
        if not (0 <= self.soil_drop_m < self.height_m):
            raise ValueError("pot soil_drop_m must be in [0, height_m)")


#: Renderer albedos (RGB 0–255) read from mesh.meta: a dark plastic pot and moist potting soil.
POT_ALBEDO_RGB = (52, 52, 56)
SOIL_ALBEDO_RGB = (88, 64, 44)


def pot_mesh(pot: PotGeometry, sides: int = 32) -> LabeledMesh:
    """Pot wall, rim and bottom in the plant frame: origin at the soil-surface centre, pot bottom at
    z = −(height − soil_drop). All faces label 0; see `soil_mesh` for the soil disc."""
    z_top = pot.soil_drop_m
    z_bot = pot.soil_drop_m - pot.height_m
    th = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    rim_w = 0.008
    rings = [  # (radius, z) from the outer bottom up and over the rim to the inner wall at the soil
        (pot.bottom_radius_m, z_bot),
        (pot.top_radius_m, z_top),
        (pot.top_radius_m - rim_w, z_top),
        (_soil_radius(pot), 0.0),
    ]
    b = MeshBuilder()
    wall = np.array([[[r * ci, r * si, z] for ci, si in zip(c, s)] for r, z in rings])
    wall = np.concatenate([wall, wall[:, :1]], axis=1)  # close the seam
    b.add(wall.reshape(-1, 3), grid_faces(len(rings), sides + 1), BACKGROUND)
    j = np.arange(sides)
    bottom = np.concatenate([[[0.0, 0.0, z_bot]],
                             np.stack([pot.bottom_radius_m * c, pot.bottom_radius_m * s,
                                       np.full(sides, z_bot)], 1)])
    b.add(bottom, np.stack([np.zeros(sides, int), 1 + (j + 1) % sides, 1 + j], 1), BACKGROUND)
    mesh = b.build(species="pot")
    mesh.meta.update(albedo_rgb=POT_ALBEDO_RGB, material="pot")
    return mesh


def soil_mesh(pot: PotGeometry, sides: int = 32) -> LabeledMesh:
    """The soil disc at z = 0 (label 0) filling the pot's inner rim."""
    th = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    r = _soil_radius(pot)
    v = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([r * np.cos(th), r * np.sin(th), np.zeros(sides)], 1)])
    j = np.arange(sides)
    mesh = LabeledMesh(v, np.stack([np.zeros(sides, int), 1 + j, 1 + (j + 1) % sides], 1),
                       np.full(sides, BACKGROUND), np.zeros(sides), species="soil")
    mesh.meta.update(albedo_rgb=SOIL_ALBEDO_RGB, material="soil")
    return mesh


def _soil_radius(pot: PotGeometry) -> float:
    return pot.top_radius_m - 0.010
