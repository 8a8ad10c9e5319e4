"""Bring your own plant: import PLY (face property `label`) or OBJ/GLB (organs named by group,
material or node) into a validated LabeledMesh in the plant frame, and store it in a library folder."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import BACKGROUND, FLOWER, LEAF, STEM, LabeledMesh
from sempnbv_cli.io.atomic import write_json
from sempnbv_cli.io.manifest import sha256_file
from sempnbv_cli.io.ply import read_labeled_ply, write_labeled_ply

#: Organ keywords in group/material/node names → semantic label. The rightmost match in a name wins,
#: because OBJ loaders join object and group names ("Leaf_1_petal_a" is a petal).
ORGAN_PATTERNS: list[tuple[re.Pattern, int]] = [
    (re.compile(r"stem|petiole|stalk|branch|twig|trunk|rachis|stipe|scape|pedicel|peduncle|cane|"
                r"internode|midrib|costa", re.I), STEM),
    (re.compile(r"leaf|leaves|frond|blade|pinna|pinnule|foliage|lamina|needle", re.I), LEAF),
    (re.compile(r"flower|petal|tepal|sepal|floret|bloom|blossom|stamen|pistil|anther|capitul|"
                r"corolla|inflorescence", re.I), FLOWER),
    (re.compile(r"pot|soil|ground|dirt|planter|base_?plate", re.I), BACKGROUND),
]

#: Plausible plant heights (m). Outside the hard bounds an import is refused.
HARD_HEIGHT_M = (0.02, 5.0)
SOFT_HEIGHT_M = (0.05, 2.0)


def label_from_name(name: str) -> int | None:
    """Semantic label for an organ name, or None if no keyword matches."""
    best: tuple[int, int] | None = None
    for pattern, label in ORGAN_PATTERNS:
        for m in pattern.finditer(name):
            if best is None or m.start() > best[0]:
                best = (m.start(), label)
    return None if best is None else best[1]


def _load_scene_mesh(path: Path, default_label: int | None) -> LabeledMesh:
    import trimesh

    try:
        scene = trimesh.load(path, force="scene", group_material=False, split_objects=True,
                             split_groups=True, process=False)
    except Exception as e:  # trimesh raises many types for broken files
        raise InputError(f"{path}: cannot read mesh: {e}") from None
    parts, unmatched = [], []
    for organ, node in enumerate(scene.graph.nodes_geometry):
        T, gname = scene.graph[node]
        geom = scene.geometry[gname]
        if not hasattr(geom, "faces") or len(geom.faces) == 0:
            continue
        names = [str(node), str(gname)]
        material = getattr(getattr(geom, "visual", None), "material", None)
        if material is not None and getattr(material, "name", None):
            names.append(str(material.name))
        label = next((lab for lab in map(label_from_name, names) if lab is not None), default_label)
        if label is None:
            unmatched.append(str(node))
            continue
        v = np.asarray(geom.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
        f = np.asarray(geom.faces, dtype=np.int64)
        parts.append(LabeledMesh(v, f, np.full(len(f), label), np.full(len(f), organ)))
    if unmatched:
        raise InputError(
            f"{path}: cannot tell the organ of part(s) {', '.join(unmatched[:6])}"
            f"{' …' if len(unmatched) > 6 else ''}: name groups/materials/nodes after stem, petiole, "
            "leaf, frond, flower, petal… or pass --default-label"
        )
    if not parts:
        raise InputError(f"{path}: mesh has no faces")
    return LabeledMesh.concatenate(parts)


def read_plant_mesh(path: str | Path, default_label: int | None = None) -> LabeledMesh:
    """Read a user mesh (PLY with face `label`, or OBJ/GLB/GLTF with organ-named parts)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: file is empty")
    suffix = path.suffix.lower()
    if suffix == ".ply":
        mesh = read_labeled_ply(path, require_labels=default_label is None)
        if default_label is not None and not mesh.face_labels.any():
            mesh.face_labels[:] = default_label
        return mesh
    if suffix in (".obj", ".glb", ".gltf"):
        return _load_scene_mesh(path, default_label)
    raise InputError(f"{path}: unsupported mesh format {suffix!r}; expected .ply, .obj, .glb or .gltf")


def check_structure(mesh: LabeledMesh, source: str) -> None:
    """Refuse meshes without faces, with NaN vertices, bad indices or labels outside 0–3."""
    if mesh.n_faces == 0:
        raise InputError(f"{source}: mesh has no faces")
    if not np.isfinite(mesh.vertices).all():
        bad = int((~np.isfinite(mesh.vertices)).any(axis=1).sum())
        raise InputError(f"{source}: {bad} vertices have NaN or infinite coordinates")
    if int(mesh.faces.max()) >= len(mesh.vertices):
        raise InputError(f"{source}: face indices out of range")
    bad_labels = sorted(set(np.unique(mesh.face_labels).tolist()) - {0, 1, 2, 3})
    if bad_labels:
        raise InputError(f"{source}: face labels {bad_labels} out of range; expected 0 background, "
                         "1 stem, 2 leaf, 3 flower")
    if not np.isin(mesh.face_labels, (STEM, LEAF, FLOWER)).any():
        raise InputError(f"{source}: no face is labelled stem (1), leaf (2) or flower (3)")


def validate_plant_mesh(mesh: LabeledMesh, source: str) -> list[str]:
    """Refuse broken or implausibly scaled plants with a clear message; return warnings for odd ones."""
    check_structure(mesh, source)
    out = []
    lo, hi = mesh.bounds()
    height = float(hi[2] - lo[2])
    if not HARD_HEIGHT_M[0] <= height <= HARD_HEIGHT_M[1]:
        hint = " (millimetres? try --scale 0.001)" if height > HARD_HEIGHT_M[1] else \
            " (wrong units? try --scale)"
        raise InputError(f"{source}: implausible plant height {height:.4g} m{hint}")
    if not SOFT_HEIGHT_M[0] <= height <= SOFT_HEIGHT_M[1]:
        out.append(f"{source}: unusual plant height {height:.3g} m; check --scale and --up")
    return out


def to_plant_frame(mesh: LabeledMesh, scale: float = 1.0, up: str = "z") -> LabeledMesh:
    """Scale, rotate y-up meshes to z-up, drop pot/soil faces and put the origin at the plant base:
    horizontally at the centre of the lowest 2 cm of plant faces, vertically at the lowest point."""
    if scale <= 0 or not np.isfinite(scale):
        raise InputError(f"--scale must be a positive number, got {scale}")
    if up not in ("z", "y"):
        raise InputError(f"--up must be 'z' or 'y', got {up!r}")
    v = mesh.vertices.astype(np.float64) * scale
    if up == "y":
        v = v @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]).T  # +90° about x: y → z
    keep = mesh.face_labels != BACKGROUND
    faces, labels, organs = mesh.faces[keep], mesh.face_labels[keep], mesh.face_organ[keep]
    areas = 0.5 * np.linalg.norm(np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]]),
                                 axis=1)
    nz = areas > 0
    faces, labels, organs = faces[nz], labels[nz], organs[nz]
    used = np.unique(faces)
    z0 = v[used, 2].min()
    base = used[v[used, 2] < z0 + 0.02]
    centre = v[base, :2].mean(axis=0)
    v = v - np.array([centre[0], centre[1], z0])
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return LabeledMesh(v[used], remap[faces], labels, organs, mesh.species, mesh.variant, "imported")


def import_plant(path: str | Path, name: str, library_dir: str | Path, scale: float = 1.0,
                 up: str = "z", default_label: int | None = None, force: bool = False) -> tuple[Path, list[str]]:
    """Validate, normalise and store a user plant as `<library>/<name>.ply` (+ `.json` provenance). A plant of
    that name already in the library is refused unless `force` (scenes record its hash, so replacing it
    silently would break them).

    Returns the stored path and the warnings raised on the way."""
    if not re.fullmatch(r"[a-z0-9][a-z0-9_-]{0,63}", name):
        raise InputError(f"--name {name!r}: use 1–64 lowercase letters, digits, '-' or '_'")
    out = Path(library_dir) / f"{name}.ply"
    if not force and (out.exists() or out.with_suffix(".json").exists()):
        raise InputError(f"{out}: a plant named {name!r} is already in the library; pass --force to replace it "
                         "or choose another --name")
    path = Path(path)
    raw = read_plant_mesh(path, default_label)
    check_structure(raw, str(path))
    mesh = to_plant_frame(raw, scale, up)
    mesh.species = f"user:{name}"
    warn = validate_plant_mesh(mesh, str(path))
    dropped = int((raw.face_labels == BACKGROUND).sum())
    if dropped:
        warn.append(f"{path}: {dropped} pot/soil/background faces were dropped (scenes add their own pot)")
    degenerate = raw.n_faces - dropped - mesh.n_faces
    if degenerate:
        warn.append(f"{path}: {degenerate} zero-area faces were dropped")
    write_labeled_ply(out, mesh)
    write_json(out.with_suffix(".json"), {
        "name": name, "source": str(path), "source_sha256": sha256_file(path),
        "scale": scale, "up": up, "faces": mesh.n_faces,
        "label_faces": mesh.label_face_counts(), "height_width_m": mesh.height_width_m(),
        "mesh_sha256": sha256_file(out),
    })
    return out, warn


def load_imported(mesh_path: str | Path, expected_sha256: str | None = None, name: str = "") -> LabeledMesh:
    """Load a stored imported plant; refuse it if it changed since a scene recorded its hash."""
    p = Path(mesh_path)
    if not p.is_file():
        raise InputError(f"{p}: imported plant mesh not found")
    if expected_sha256 and sha256_file(p) != expected_sha256:
        raise InputError(f"{p}: file changed since the scene was generated (sha256 mismatch)")
    mesh = read_labeled_ply(p)
    for w in validate_plant_mesh(mesh, str(p)):
        warnings.warn(w, stacklevel=2)
    mesh.species = name or mesh.species
    mesh.split = "imported"
    return mesh


def list_imported(library_dir: str | Path) -> list[dict]:
    """Provenance records of the plants stored in a library folder."""
    d = Path(library_dir)
    if not d.is_dir():
        return []
    return [json.loads(p.read_text()) for p in sorted(d.glob("*.json"))]
