"""The plain data types shared by every stage: labelled triangle meshes and labelled point clouds."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Semantic ids (docs/architecture.md, frames and units).
BACKGROUND, STEM, LEAF, FLOWER = 0, 1, 2, 3
LABEL_NAMES = {BACKGROUND: "background", STEM: "stem", LEAF: "leaf", FLOWER: "flower"}
#: RGB colours (0-255) used for organ-coloured figures and PLY vertex colours.
LABEL_COLORS = np.array(
    [[60, 60, 60], [150, 90, 40], [40, 160, 60], [230, 60, 160]], dtype=np.uint8
)


@dataclass
class LabeledMesh:
    """A triangle mesh with one semantic label and one organ index per face.

    vertices (V,3) float32 metres; faces (F,3) uint32; face_labels (F,) uint8 in {0,1,2,3};
    face_organ (F,) uint32 (which stem/leaf/flower element a face belongs to).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_labels: np.ndarray
    face_organ: np.ndarray
    species: str = ""
    variant: int = -1
    split: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.uint32).reshape(-1, 3)
        self.face_labels = np.ascontiguousarray(self.face_labels, dtype=np.uint8).reshape(-1)
        self.face_organ = np.ascontiguousarray(self.face_organ, dtype=np.uint32).reshape(-1)
        n = len(self.faces)
        if len(self.face_labels) != n or len(self.face_organ) != n:
            raise ValueError(
                f"LabeledMesh: {n} faces but {len(self.face_labels)} labels and "
                f"{len(self.face_organ)} organ ids"
            )

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def face_areas(self) -> np.ndarray:
        """Area of every face in m², (F,) float64."""
        v = self.vertices.astype(np.float64)
        a, b, c = v[self.faces[:, 0]], v[self.faces[:, 1]], v[self.faces[:, 2]]
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)

    def surface_area(self, labels: tuple[int, ...] | None = None) -> float:
        """Total (one-sided) area in m² of the faces whose label is in `labels` (all if None)."""
        areas = self.face_areas()
        if labels is not None:
            areas = areas[np.isin(self.face_labels, labels)]
        return float(areas.sum())

    def bounds(self) -> np.ndarray:
        """Axis-aligned bounds (2,3) float64: [min_xyz, max_xyz]."""
        if len(self.vertices) == 0:
            return np.zeros((2, 3))
        v = self.vertices.astype(np.float64)
        return np.stack([v.min(axis=0), v.max(axis=0)])

    def bbox_centre(self) -> np.ndarray:
        """Centre (3,) float64 of the axis-aligned bounds: the plant point that dataset views aim at and NBV
        episodes orbit."""
        lo, hi = self.bounds()
        return 0.5 * (lo + hi)

    def height_width_m(self) -> tuple[float, float]:
        """Height above the origin (max z) and the larger horizontal extent, in metres."""
        lo, hi = self.bounds()
        return float(hi[2]), float(max(hi[0] - lo[0], hi[1] - lo[1]))

    def label_face_counts(self) -> dict[str, int]:
        counts = np.bincount(self.face_labels, minlength=4)
        return {LABEL_NAMES[i]: int(counts[i]) for i in range(4)}

    def transformed(self, T: np.ndarray) -> LabeledMesh:
        """A copy with vertices mapped by the 4×4 rigid/similarity transform T."""
        v = self.vertices.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
        return LabeledMesh(
            v, self.faces.copy(), self.face_labels.copy(), self.face_organ.copy(),
            self.species, self.variant, self.split, dict(self.meta),
        )

    @staticmethod
    def concatenate(meshes: list[LabeledMesh], species: str = "", variant: int = -1,
                    split: str = "") -> LabeledMesh:
        """Merge meshes into one; organ ids are offset so they stay distinct."""
        verts, faces, labels, organs = [], [], [], []
        v_off = 0
        o_off = 0
        for m in meshes:
            verts.append(m.vertices)
            faces.append(m.faces.astype(np.int64) + v_off)
            labels.append(m.face_labels)
            organs.append(m.face_organ.astype(np.int64) + o_off)
            v_off += len(m.vertices)
            o_off += int(m.face_organ.max()) + 1 if m.n_faces else 0
        if not meshes:
            return LabeledMesh(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        return LabeledMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(labels),
                           np.concatenate(organs), species, variant, split)


@dataclass
class LabeledPoints:
    """A labelled point cloud: xyz (N,3) float32 m, semantic (N,) uint8, instance (N,) uint16,
    optional rgb (N,3) uint8."""

    xyz: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    rgb: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xyz = np.ascontiguousarray(self.xyz, dtype=np.float32).reshape(-1, 3)
        self.semantic = np.ascontiguousarray(self.semantic, dtype=np.uint8).reshape(-1)
        self.instance = np.ascontiguousarray(self.instance, dtype=np.uint16).reshape(-1)
        if self.rgb is not None:
            self.rgb = np.ascontiguousarray(self.rgb, dtype=np.uint8).reshape(-1, 3)
        if not (len(self.semantic) == len(self.instance) == len(self.xyz)):
            raise ValueError("LabeledPoints: xyz, semantic and instance lengths differ")

    def __len__(self) -> int:
        return len(self.xyz)
