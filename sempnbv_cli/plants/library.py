"""The plant library: 12 procedural species × variants with the paper's fixed split, plus plants
imported from user meshes. A plant is identified by a `PlantRef`."""

from __future__ import annotations

import functools
import hashlib
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.io.atomic import atomic_path
from sempnbv_cli.plants.builder import MeshBuilder
from sempnbv_cli.plants.imports import load_imported
from sempnbv_cli.plants.species import (
    amaryllis,
    bigleaf_hydrangea,
    bog_marshcress,
    boston_fern,
    boxwood,
    coltsfoot,
    common_fern,
    funnel_weed,
    gazania,
    indian_cress,
    paddle_plant,
    taro,
)

#: Variant 0 of every species is its held-out test model (one per species, as in the paper).
TEST_VARIANT = 0


@dataclass(frozen=True)
class SpeciesInfo:
    """One species of the library. Sizes are (min, max) in metres for every variant."""

    id: str
    abbr: str
    name: str
    latin: str
    flowering: bool
    n_train: int
    height_m: tuple[float, float]
    width_m: tuple[float, float]
    build: Callable[[np.random.Generator, bool], MeshBuilder]


#: Ordered as the paper's Fig. 2 / Table III size ranking (largest first). 76 train + 12 test.
SPECIES: dict[str, SpeciesInfo] = {s.id: s for s in [
    SpeciesInfo("boxwood", "B", "Boxwood", "Buxus sempervirens", False, 7,
                (0.30, 0.50), (0.30, 0.50), boxwood.build),
    SpeciesInfo("bigleaf-hydrangea", "BH", "Bigleaf Hydrangea", "Hydrangea macrophylla", True, 7,
                (0.40, 0.60), (0.40, 0.60), bigleaf_hydrangea.build),
    SpeciesInfo("indian-cress", "IC", "Indian Cress", "Tropaeolum majus", True, 7,
                (0.18, 0.30), (0.30, 0.50), indian_cress.build),
    SpeciesInfo("amaryllis", "A", "Amaryllis", "Hippeastrum sp.", True, 7,
                (0.50, 0.70), (0.30, 0.50), amaryllis.build),
    SpeciesInfo("common-fern", "CF", "Common Fern", "Dryopteris / Athyrium type", False, 6,
                (0.40, 0.60), (0.50, 0.80), common_fern.build),
    SpeciesInfo("coltsfoot", "C", "Coltsfoot", "Tussilago farfara", False, 6,
                (0.15, 0.30), (0.25, 0.40), coltsfoot.build),
    SpeciesInfo("funnel-weed", "FW", "Funnel Weed", "funnel-rosette herb (identity unknown)", False, 6,
                (0.25, 0.40), (0.20, 0.35), funnel_weed.build),
    SpeciesInfo("boston-fern", "BF", "Boston Fern", "Nephrolepis exaltata", False, 6,
                (0.30, 0.50), (0.60, 0.90), boston_fern.build),
    SpeciesInfo("paddle-plant", "PP", "Paddle Plant", "Kalanchoe luciae", False, 6,
                (0.15, 0.30), (0.20, 0.40), paddle_plant.build),
    SpeciesInfo("bog-marshcress", "BM", "Bog Marshcress", "Rorippa palustris", False, 6,
                (0.20, 0.60), (0.20, 0.35), bog_marshcress.build),
    SpeciesInfo("gazania", "G", "Gazania", "Gazania rigens", True, 6,
                (0.15, 0.25), (0.20, 0.30), gazania.build),
    SpeciesInfo("taro", "T", "Taro", "Colocasia esculenta", False, 6,
                (0.35, 0.90), (0.30, 0.70), taro.build),
]}

SPECIES_BY_ABBR = {s.abbr: s for s in SPECIES.values()}


def get_species(species_id: str) -> SpeciesInfo:
    """Look up a species by id (kebab-case) or paper abbreviation."""
    if species_id in SPECIES:
        return SPECIES[species_id]
    if species_id in SPECIES_BY_ABBR:
        return SPECIES_BY_ABBR[species_id]
    raise InputError(f"unknown species {species_id!r}; expected one of: {', '.join(SPECIES)}")


def split_of(species_id: str, variant: int) -> str:
    """'test' for variant 0, 'train' for 1..n_train, 'extra' beyond (never used for datasets)."""
    info = get_species(species_id)
    if variant < 0:
        raise InputError(f"variant must be ≥ 0, got {variant}")
    if variant == TEST_VARIANT:
        return "test"
    return "train" if variant <= info.n_train else "extra"


@dataclass(frozen=True)
class PlantRef:
    """A plant: a generated (species, variant) or an imported mesh file (species 'user:<name>')."""

    species: str
    variant: int = 0
    mesh_path: str | None = None
    mesh_sha256: str | None = None

    @property
    def imported(self) -> bool:
        return self.mesh_path is not None

    @property
    def label(self) -> str:
        return self.species if self.imported else f"{self.species}#{self.variant}"

    def to_json(self) -> dict:
        d: dict = {"species": self.species, "variant": self.variant}
        if self.imported:
            d.update(mesh_path=self.mesh_path, mesh_sha256=self.mesh_sha256)
        return d

    @staticmethod
    def from_json(d: dict) -> PlantRef:
        return PlantRef(str(d["species"]), int(d.get("variant", 0)), d.get("mesh_path"),
                        d.get("mesh_sha256"))


def plant_rng(species_id: str, variant: int, library_seed: int = 0) -> np.random.Generator:
    """The generator's RNG: a stable function of (library seed, species, variant)."""
    return np.random.default_rng([library_seed, zlib.crc32(species_id.encode()), variant])


def generate_plant(species_id: str, variant: int, library_seed: int = 0) -> LabeledMesh:
    """Build one procedural plant in its plant frame (origin at the soil-surface centre, z up)."""
    info = get_species(species_id)
    split = split_of(info.id, variant)
    builder = info.build(plant_rng(info.id, variant, library_seed), variant == TEST_VARIANT)
    mesh = builder.build(species=info.id, variant=variant, split=split)
    mesh.meta["generator"] = generator_fingerprint()
    return mesh


@functools.cache
def generator_fingerprint() -> str:
    """Short hash of the plant-generator source code: cached meshes are keyed by it, so editing any
    generator invalidates them without a manual version bump."""
    h = hashlib.sha256()
    root = Path(__file__).parent
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def library_models(split: str = "all") -> list[PlantRef]:
    """The paper-sized library: 12 test models (variant 0) and 76 train models, species order."""
    refs = []
    for info in SPECIES.values():
        if split in ("test", "all"):
            refs.append(PlantRef(info.id, TEST_VARIANT))
        if split in ("train", "all"):
            refs += [PlantRef(info.id, v) for v in range(1, info.n_train + 1)]
    if split not in ("train", "test", "all"):
        raise InputError(f"unknown split {split!r}; expected train, test or all")
    return refs


class PlantCache:
    """Caches built plant meshes as .npz files keyed by generator source hash, seed, species, variant.

    `cache_dir=None` disables caching (every load regenerates)."""

    def __init__(self, cache_dir: str | Path | None):
        self.dir = Path(cache_dir) if cache_dir is not None else None

    def load(self, ref: PlantRef, library_seed: int = 0) -> LabeledMesh:
        if ref.imported:
            return load_imported(ref.mesh_path, ref.mesh_sha256, ref.species)
        if self.dir is None:
            return generate_plant(ref.species, ref.variant, library_seed)
        path = self.dir / f"{generator_fingerprint()}-s{library_seed}-{ref.species}-{ref.variant}.npz"
        if path.is_file():
            try:
                z = np.load(path)
                return LabeledMesh(z["vertices"], z["faces"], z["face_labels"], z["face_organ"],
                                   ref.species, ref.variant, split_of(ref.species, ref.variant))
            except (OSError, KeyError, ValueError):
                path.unlink(missing_ok=True)  # a corrupt cache entry is rebuilt
        mesh = generate_plant(ref.species, ref.variant, library_seed)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, vertices=mesh.vertices, faces=mesh.faces, face_labels=mesh.face_labels,
                         face_organ=mesh.face_organ)
        return mesh


def describe(mesh: LabeledMesh) -> dict:
    """Summary row of one plant model for tables: triangles, organ face counts, size, area."""
    h, w = mesh.height_width_m()
    counts = mesh.label_face_counts()
    return {
        "species": mesh.species, "variant": mesh.variant, "split": mesh.split,
        "triangles": mesh.n_faces, "stem_faces": counts["stem"], "leaf_faces": counts["leaf"],
        "flower_faces": counts["flower"], "height_m": round(h, 4), "width_m": round(w, 4),
        "area_m2": round(mesh.surface_area(), 5),
    }
