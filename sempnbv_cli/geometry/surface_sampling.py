"""Area-weighted random sampling of labelled mesh surfaces (dense ground truth for coverage metrics)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sempnbv_cli.geometry.types import LabeledMesh, LabeledPoints


def sample_surface(mesh: LabeledMesh, n_points: int, rng: np.random.Generator, instance_id: int = 0,
                   labels: Sequence[int] | None = None, return_faces: bool = False
                   ) -> LabeledPoints | tuple[LabeledPoints, np.ndarray]:
    """`n_points` points uniform by area on the faces of `mesh` (only faces whose label is in `labels`,
    if given). Each point carries its face's semantic label and `instance_id`.

    Returns LabeledPoints (xyz float32 m), and with return_faces also the face index (n_points,) int64."""
    areas = mesh.face_areas()
    face_ids = np.arange(mesh.n_faces)
    if labels is not None:
        keep = np.isin(mesh.face_labels, np.asarray(labels))
        areas, face_ids = areas[keep], face_ids[keep]
    total = float(areas.sum())
    if n_points <= 0 or total <= 0:
        empty = LabeledPoints(np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        return (empty, np.zeros(0, np.int64)) if return_faces else empty
    cdf = np.cumsum(areas)
    f = face_ids[np.minimum(np.searchsorted(cdf, rng.random(n_points) * cdf[-1], side="right"),
                            len(cdf) - 1)]
    r1 = np.sqrt(rng.random(n_points))
    r2 = rng.random(n_points)
    v = mesh.vertices.astype(np.float64)
    tri = mesh.faces[f]
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    xyz = (1.0 - r1)[:, None] * a + (r1 * (1.0 - r2))[:, None] * b + (r1 * r2)[:, None] * c
    pts = LabeledPoints(xyz, mesh.face_labels[f], np.full(n_points, instance_id))
    return (pts, f.astype(np.int64)) if return_faces else pts


def sample_surface_density(mesh: LabeledMesh, points_per_m2: float, rng: np.random.Generator,
                           instance_id: int = 0, labels: Sequence[int] | None = None) -> LabeledPoints:
    """Sample ceil(area · points_per_m2) points (area of the selected faces), e.g. 1e7/m² ≈ 10 per mm²
    for 2 mm GT voxels."""
    area = mesh.surface_area(tuple(labels) if labels is not None else None)
    return sample_surface(mesh, int(np.ceil(area * points_per_m2)), rng, instance_id, labels)
