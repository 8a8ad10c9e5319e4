"""MeshBuilder: accumulates labelled organ meshes (and batched instances of templates) into one
LabeledMesh, dropping degenerate faces and refusing NaNs."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LabeledMesh

#: Faces with area below this (m²) are dropped: they add nothing and break normals.
MIN_FACE_AREA_M2 = 1e-10


class MeshBuilder:
    """Collects parts; each part is one organ (or a batch of organs) with one semantic label."""

    def __init__(self) -> None:
        self._verts: list[np.ndarray] = []
        self._faces: list[np.ndarray] = []
        self._labels: list[np.ndarray] = []
        self._organs: list[np.ndarray] = []
        self._n_verts = 0
        self._next_organ = 0

    def new_organ(self) -> int:
        """Reserve a fresh organ index (to put several parts in one organ)."""
        o = self._next_organ
        self._next_organ += 1
        return o

    def add(self, vertices: np.ndarray, faces: np.ndarray, label: int,
            organ: int | None = None) -> int:
        """Add one part: vertices (V,3) m, faces (F,3) indices into them. Returns its organ index."""
        if organ is None:
            organ = self.new_organ()
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if len(f) == 0:
            return organ
        self._verts.append(v)
        self._faces.append(f + self._n_verts)
        self._labels.append(np.full(len(f), label, dtype=np.uint8))
        self._organs.append(np.full(len(f), organ, dtype=np.int64))
        self._n_verts += len(v)
        return organ

    def add_instances(self, vertices: np.ndarray, faces: np.ndarray, transforms: np.ndarray,
                      label: int, organs: np.ndarray | None = None) -> np.ndarray:
        """Add N copies of a template part, copy i mapped by transforms[i] (N,4,4).

        Vectorised so that thousands of leaves cost one einsum. Returns the (N,) organ indices.
        """
        T = np.asarray(transforms, dtype=np.float64).reshape(-1, 4, 4)
        n = len(T)
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if organs is None:
            organs = np.arange(self._next_organ, self._next_organ + n)
            self._next_organ += n
        organs = np.asarray(organs, dtype=np.int64)
        vv = np.einsum("nij,vj->nvi", T[:, :3, :3], v) + T[:, None, :3, 3]
        ff = f[None, :, :] + (np.arange(n) * len(v))[:, None, None]
        self._verts.append(vv.reshape(-1, 3))
        self._faces.append(ff.reshape(-1, 3) + self._n_verts)
        self._labels.append(np.full(n * len(f), label, dtype=np.uint8))
        self._organs.append(np.repeat(organs, len(f)))
        self._n_verts += n * len(v)
        return organs

    def add_mesh(self, mesh: LabeledMesh, organ_offset: bool = True) -> None:
        """Append an existing LabeledMesh, keeping its labels (organ ids shifted to stay unique)."""
        off = self._next_organ if organ_offset else 0
        self._verts.append(mesh.vertices.astype(np.float64))
        self._faces.append(mesh.faces.astype(np.int64) + self._n_verts)
        self._labels.append(mesh.face_labels.copy())
        self._organs.append(mesh.face_organ.astype(np.int64) + off)
        self._n_verts += len(mesh.vertices)
        if mesh.n_faces:
            self._next_organ = max(self._next_organ, off + int(mesh.face_organ.max()) + 1)

    def build(self, species: str = "", variant: int = -1, split: str = "") -> LabeledMesh:
        """Concatenate all parts; drop zero-area faces and unreferenced vertices."""
        if not self._faces:
            return LabeledMesh(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0),
                               species, variant, split)
        v = np.concatenate(self._verts)
        f = np.concatenate(self._faces)
        lab = np.concatenate(self._labels)
        org = np.concatenate(self._organs)
        if not np.isfinite(v).all():
            raise ValueError(f"{species or 'mesh'} variant {variant}: non-finite vertex coordinates")
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        keep = area > MIN_FACE_AREA_M2
        f, lab, org = f[keep], lab[keep], org[keep]
        used = np.zeros(len(v), dtype=bool)
        used[f.ravel()] = True
        remap = np.cumsum(used) - 1
        return LabeledMesh(v[used], remap[f], lab, org, species, variant, split)
