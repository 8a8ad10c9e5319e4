"""The test plants of an NBV run and the scene each episode sees.

A target is one plant instance of a scene: the built-in test scene (12 test plants on a 2 × 6 grid), any scene
JSON, or imported plants (`--plants`), each alone on a pot or on bare ground. Seed 0 keeps the scene as it is;
any other seed re-rolls the target's yaw and its neighbours (which plant stands in every other pot and its yaw),
deterministically from (seed, plant id), so that seeds vary occlusions without moving the target's pot.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import STEM, LabeledMesh
from sempnbv_cli.io.manifest import sha256_file
from sempnbv_cli.plants.imports import load_imported
from sempnbv_cli.plants.library import PlantCache, PlantRef, get_species
from sempnbv_cli.plants.transforms import make_T, rot_z
from sempnbv_cli.scenes.build import ScenePart, build_scene, ground_mesh
from sempnbv_cli.scenes.generate import load_scene
from sempnbv_cli.scenes.spec import PotSpec, SceneSpec


@dataclass(frozen=True)
class TargetPlant:
    """One test plant: the base scene it stands in and its 1-based instance id there.

    plant_id is unique within a run (the model label, e.g. `boxwood#0`, suffixed `@k` when a scene holds the
    same model twice); potless: the scene is this plant alone on the ground (no pot, no soil)."""

    plant_id: str
    species: str
    scene: SceneSpec
    instance: int
    potless: bool = False

    @property
    def ref(self) -> PlantRef:
        return self.scene.pots[self.instance - 1].plant


@dataclass
class TargetGeometry:
    """What one episode renders: the scene parts (culled to the target's surroundings), the target mesh and
    the plant point (target bounding-box centre, (3,) float64 world m)."""

    parts: list[ScenePart]
    target: LabeledMesh
    instance: int
    centre_world: np.ndarray


def scene_targets(spec: SceneSpec) -> list[TargetPlant]:
    """Every plant of a scene as a target, in pot order."""
    labels = [p.plant.label for p in spec.pots]
    out = []
    for k, p in enumerate(spec.pots):
        pid = p.plant.label if labels.count(p.plant.label) == 1 else f"{p.plant.label}@{k + 1}"
        out.append(TargetPlant(pid, p.plant.species, spec, k + 1))
    return out


def imported_targets(paths: Sequence[str | Path], on_pot: bool = True) -> list[TargetPlant]:
    """Imported plant PLYs (from `sempnbv plants import`), each alone in a 1 × 1 scene, on a pot or not."""
    out = []
    for path in paths:
        p = Path(path)
        load_imported(p)   # a missing or malformed mesh fails now, with the file named
        ref = PlantRef(f"user:{p.stem}", 0, str(p.resolve()), sha256_file(p))
        spec = SceneSpec(f"plant-{p.stem}", 0, "test", "organs", 1, 1, 0.60,
                         (PotSpec(0, 0, 0.0, 0.0, 0.0, ref),))
        out.append(TargetPlant(ref.species, ref.species, spec, 1, potless=not on_pot))
    ids = [t.plant_id for t in out]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise InputError(f"--plants: two plant files share the name {dup[0]!r}; rename one")
    return out


def _species_key(name: str) -> str:
    """A species filter entry → the species id it means (id, paper abbreviation, or `user:<name>`)."""
    if name.startswith("user:"):
        return name
    try:
        return get_species(name).id
    except InputError:
        return f"user:{name}"


def select_species(targets: list[TargetPlant], species: Sequence[str]) -> list[TargetPlant]:
    """Keep the targets of these species (ids or paper abbreviations); an unmatched name is an error."""
    if not species:
        return targets
    wanted = [_species_key(s) for s in species]
    have = {t.species for t in targets}
    missing = [s for s, w in zip(species, wanted) if w not in have]
    if missing:
        raise InputError(f"--species {missing[0]!r}: no such plant in this run "
                         f"(plants: {', '.join(sorted(have))})")
    return [t for t in targets if t.species in wanted]


def resolve_targets(scene: str, plants: Sequence[str], species: Sequence[str], on_pot: bool = True
                    ) -> list[TargetPlant]:
    """The run's targets: imported `plants` if any, else every plant of `scene` ('test' or a JSON path),
    filtered by `species`."""
    targets = imported_targets(plants, on_pot) if plants else scene_targets(load_scene(scene))
    if not targets:
        raise InputError(f"scene {scene!r} has no plants")
    return select_species(targets, species)


def seeded_scene(target: TargetPlant, seed: int) -> SceneSpec:
    """The target's scene for `seed`: unchanged for seed 0; otherwise the target gets a new yaw and every other
    pot a plant drawn by permuting the neighbours' plants, each with a new yaw."""
    spec = target.scene
    if seed == 0:
        return spec
    rng = np.random.default_rng([seed, zlib.crc32(target.plant_id.encode())])
    k = target.instance - 1
    others = [i for i in range(len(spec.pots)) if i != k]
    perm = rng.permutation(len(others))
    yaws = rng.uniform(0.0, 2.0 * np.pi, len(spec.pots))
    pots = list(spec.pots)
    pots[k] = dataclasses.replace(spec.pots[k], yaw_rad=float(yaws[k]))
    for dst, src in zip(others, perm):
        pots[dst] = dataclasses.replace(spec.pots[dst], plant=spec.pots[others[src]].plant,
                                        yaw_rad=float(yaws[dst]))
    return dataclasses.replace(spec, pots=tuple(pots))


def _bbox_distance(mesh: LabeledMesh, point: np.ndarray) -> float:
    """Distance (m) from a point to a mesh's axis-aligned bounding box (0 inside)."""
    lo, hi = mesh.bounds()
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - point, point - hi))))


#: Slack (m) added to the occlusion ball of `build_target_geometry`.
CULL_MARGIN_M = 0.05


def build_target_geometry(target: TargetPlant, seed: int, cache: PlantCache, radius_m: float) -> TargetGeometry:
    """Build the seeded scene, keeping the ground, the target and the parts that can occlude it.

    Cameras sit `radius_m` from a look-at point inside the target's bounding box, so every camera and every
    target point lies in the ball of radius radius_m + half the box diagonal around the plant point, and so does
    every segment between them (a ball is convex): a part whose bounding box misses that ball (+ CULL_MARGIN_M)
    can neither occlude the target nor be segmented as it, and is dropped to keep the renderer small."""
    spec = seeded_scene(target, seed)
    if target.potless:
        pot = spec.pots[0]
        mesh = cache.load(pot.plant, spec.library_seed).transformed(make_T(rot_z(pot.yaw_rad),
                                                                           np.array([pot.x_m, pot.y_m, 0.0])))
        parts = [ScenePart(ground_mesh(spec), 0, "ground"), ScenePart(mesh, 1, pot.plant.label)]
    else:
        parts = build_scene(spec, cache).parts
    mesh = next(p.mesh for p in parts if p.instance == target.instance)
    if mesh.n_faces == 0 or not np.any(mesh.face_labels >= STEM):
        raise InputError(f"plant {target.plant_id}: its mesh has no plant faces")
    lo, hi = mesh.bounds()
    centre = mesh.bbox_centre()
    cull_m = radius_m + 0.5 * float(np.linalg.norm(hi - lo)) + CULL_MARGIN_M
    keep = [p for p in parts if p.name == "ground" or p.instance == target.instance
            or _bbox_distance(p.mesh, centre) <= cull_m]
    return TargetGeometry(keep, mesh, target.instance, centre)
