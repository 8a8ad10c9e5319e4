"""Scene background geometry: the ground plane (a large black tarp at z = 0)."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import BACKGROUND, LabeledMesh

#: Albedo of the black tarp the pots stand on (RGB 0–255); the raycast renderer reads meta["albedo_rgb"].
TARP_ALBEDO_RGB = (28, 28, 30)


def ground_plane_mesh(half_size_m: float = 5.0, z_m: float = 0.0, centre_xy_m: tuple[float, float] = (0.0, 0.0),
                      albedo_rgb: tuple[int, int, int] = TARP_ALBEDO_RGB) -> LabeledMesh:
    """A square quad (2 triangles, normal +z) of side 2·half_size_m at height z_m, label 0 (background).

    `meta["albedo_rgb"]` carries the tarp colour for renderers; `meta["material"] = "ground"`."""
    cx, cy = centre_xy_m
    h = float(half_size_m)
    v = np.array([[cx - h, cy - h, z_m], [cx + h, cy - h, z_m], [cx + h, cy + h, z_m], [cx - h, cy + h, z_m]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    mesh = LabeledMesh(v, faces, np.full(2, BACKGROUND), np.zeros(2), species="ground")
    mesh.meta.update(albedo_rgb=tuple(int(c) for c in albedo_rgb), material="ground")
    return mesh
