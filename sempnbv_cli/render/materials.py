"""Surface materials for shaded rendering: albedo colour and texture contrast per material.

Materials 0–3 are the semantic labels (background, stem, leaf, flower); a mesh part whose
`meta["albedo_rgb"]` is set (e.g. the ground tarp, a terracotta pot) gets a material of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Albedo (RGB 0–255) per semantic label: background (soil / pot grey-brown), stem, leaf, flower.
LABEL_ALBEDO_RGB = np.array([[120, 105, 90], [125, 100, 55], [62, 128, 48], [215, 95, 165]], dtype=np.float32)
#: Relative texture amplitude per semantic label (albedo × (1 ± contrast)).
LABEL_TEXTURE_CONTRAST = np.array([0.45, 0.35, 0.30, 0.25], dtype=np.float32)
DEFAULT_PART_CONTRAST = 0.45


@dataclass
class MaterialTable:
    """albedo (M,3) float32 0–255, contrast (M,) float32, salt (M,) uint32 texture-pattern selectors."""

    albedo: np.ndarray
    contrast: np.ndarray
    salt: np.ndarray


def build_materials(part_overrides: list[tuple[tuple[int, int, int], float] | None]) -> tuple[MaterialTable,
                                                                                             np.ndarray]:
    """The material table plus, per part, its material id (−1: use the face's label)."""
    albedo = [*LABEL_ALBEDO_RGB]
    contrast = [*LABEL_TEXTURE_CONTRAST]
    part_material = np.full(len(part_overrides), -1, dtype=np.int64)
    for i, ov in enumerate(part_overrides):
        if ov is not None:
            part_material[i] = len(albedo)
            albedo.append(np.asarray(ov[0], dtype=np.float32))
            contrast.append(np.float32(ov[1]))
    m = len(albedo)
    salt = (np.arange(m, dtype=np.uint32) * np.uint32(0x9E3779B1)) << np.uint32(8)
    return MaterialTable(np.array(albedo, np.float32), np.array(contrast, np.float32), salt), part_material


def part_override(meta: dict) -> tuple[tuple[int, int, int], float] | None:
    """(albedo_rgb, texture_contrast) of a part from its meta, or None to colour by label."""
    if "albedo_rgb" not in meta:
        return None
    rgb = tuple(int(c) for c in meta["albedo_rgb"])
    return rgb, float(meta.get("texture_contrast", DEFAULT_PART_CONTRAST))
