"""Scene spec → world-frame geometry: plant meshes (instance k+1), pots and ground (instance 0)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from sempnbv_cli.geometry.ground import ground_plane_mesh
from sempnbv_cli.geometry.types import BACKGROUND, LEAF, LabeledMesh
from sempnbv_cli.plants.library import PlantCache
from sempnbv_cli.plants.pot import pot_mesh, soil_mesh
from sempnbv_cli.plants.transforms import make_T, rot_z
from sempnbv_cli.scenes.spec import SceneSpec


@dataclass
class ScenePart:
    """One renderable geometry with its instance id (0 = background)."""

    mesh: LabeledMesh
    instance: int
    name: str


@dataclass
class SceneGeometry:
    spec: SceneSpec
    parts: list[ScenePart]
    #: T_world_plant (4,4) per pot: where each plant frame (soil-surface centre) sits in the world
    plant_poses: list[np.ndarray]

    def plant(self, instance: int) -> LabeledMesh:
        """The world-frame mesh of plant `instance` (1-based)."""
        for p in self.parts:
            if p.instance == instance:
                return p.mesh
        raise KeyError(f"scene {self.spec.id} has no plant instance {instance}")

    def sha256(self) -> str:
        """Hash of every array of every part, in order: equal iff the geometry is identical."""
        h = hashlib.sha256()
        for p in self.parts:
            h.update(f"{p.name}:{p.instance}".encode())
            for a in (p.mesh.vertices, p.mesh.faces, p.mesh.face_labels, p.mesh.face_organ):
                h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()


def ground_mesh(spec: SceneSpec) -> LabeledMesh:
    """The black tarp at z = 0, covering the grid plus a margin."""
    margin = float(spec.ground.get("margin_m", 1.0))
    half = max(spec.cols - 1, spec.rows - 1) / 2 * spec.spacing_m + margin
    return ground_plane_mesh(half_size_m=half)


def build_scene(spec: SceneSpec, cache: PlantCache | None = None) -> SceneGeometry:
    """Deterministically rebuild every plant, pot and the ground in world coordinates."""
    cache = cache or PlantCache(None)
    parts: list[ScenePart] = [ScenePart(ground_mesh(spec), 0, "ground")]
    poses = []
    for k, p in enumerate(spec.pots):
        soil_z = p.pot.height_m - p.pot.soil_drop_m
        T = make_T(rot_z(p.yaw_rad), np.array([p.x_m, p.y_m, soil_z]))
        poses.append(T)
        plant = cache.load(p.plant, spec.library_seed).transformed(T)
        if spec.labelling == "whole":
            plant.meta["material_labels"] = plant.face_labels.copy()
            plant.face_labels[plant.face_labels != BACKGROUND] = LEAF
        parts.append(ScenePart(plant, k + 1, p.plant.label))
        parts.append(ScenePart(pot_mesh(p.pot).transformed(T), 0, f"pot{k + 1}"))
        parts.append(ScenePart(soil_mesh(p.pot).transformed(T), 0, f"soil{k + 1}"))
    return SceneGeometry(spec, parts, poses)
