"""Scene specs: a versioned JSON description of a pot grid from which geometry is rebuilt
deterministically (species/variant or imported mesh, yaw, position and pot of every plant)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_json
from sempnbv_cli.plants.library import PlantRef
from sempnbv_cli.plants.pot import PotGeometry

SCHEMA = "sempnbv.scene"
SCHEMA_VERSION = 1
LABELLING_MODES = ("organs", "whole")


@dataclass(frozen=True)
class PotSpec:
    """One pot of the grid: world position of the soil-surface centre's xy (m), plant yaw (rad)."""

    row: int
    col: int
    x_m: float
    y_m: float
    yaw_rad: float
    plant: PlantRef
    pot: PotGeometry = PotGeometry()


@dataclass(frozen=True)
class SceneSpec:
    """A whole scene. Instance id of pots[k]'s plant is k + 1."""

    id: str
    seed: int
    split: str
    labelling: str
    rows: int
    cols: int
    spacing_m: float
    pots: tuple[PotSpec, ...]
    library_seed: int = 0
    ground: dict = field(default_factory=lambda: {"kind": "tarp", "color": "black", "margin_m": 1.0})

    def to_json(self) -> dict:
        return {
            "schema": SCHEMA, "schema_version": SCHEMA_VERSION,
            "id": self.id, "seed": self.seed, "split": self.split, "labelling": self.labelling,
            "library_seed": self.library_seed,
            "grid": {"rows": self.rows, "cols": self.cols, "spacing_m": self.spacing_m},
            "ground": dict(self.ground),
            "pots": [{
                "row": p.row, "col": p.col, "x_m": p.x_m, "y_m": p.y_m, "yaw_rad": p.yaw_rad,
                "plant": p.plant.to_json(),
                "pot": {"top_radius_m": p.pot.top_radius_m, "bottom_radius_m": p.pot.bottom_radius_m,
                        "height_m": p.pot.height_m, "soil_drop_m": p.pot.soil_drop_m},
            } for p in self.pots],
        }

    @staticmethod
    def from_json(d: dict, source: str = "scene") -> SceneSpec:
        """Parse and validate; errors name the source and the field."""
        found = d.get("schema") if isinstance(d, dict) else None
        if found != SCHEMA:
            raise InputError(f"{source}: not a sempnbv scene (schema {found!r}, expected {SCHEMA!r})")
        if d.get("schema_version") != SCHEMA_VERSION:
            raise InputError(f"{source}: scene schema_version {d.get('schema_version')!r} is not supported "
                             f"(expected {SCHEMA_VERSION})")
        try:
            grid = d["grid"]
            pots = []
            for i, p in enumerate(d["pots"]):
                pot = PotGeometry(**p.get("pot", {}))
                try:
                    pot.validate()
                except ValueError as e:
                    raise InputError(f"{source}: pots[{i}].pot: {e}") from None
                pots.append(PotSpec(int(p["row"]), int(p["col"]), float(p["x_m"]), float(p["y_m"]),
                                    float(p["yaw_rad"]), PlantRef.from_json(p["plant"]), pot))
            spec = SceneSpec(str(d["id"]), int(d["seed"]), str(d["split"]), str(d["labelling"]),
                             int(grid["rows"]), int(grid["cols"]), float(grid["spacing_m"]),
                             tuple(pots), int(d.get("library_seed", 0)),
                             dict(d.get("ground", {"kind": "tarp", "color": "black", "margin_m": 1.0})))
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{source}: malformed scene field: {e}") from None
        if spec.labelling not in LABELLING_MODES:
            raise InputError(f"{source}: labelling {spec.labelling!r}; expected one of {LABELLING_MODES}")
        return spec

    def save(self, path: str | Path) -> Path:
        return write_json(path, self.to_json())


def read_scene(path: str | Path) -> SceneSpec:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: scene file not found")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{p}: not valid JSON ({e})") from None
    return SceneSpec.from_json(data, str(p))
