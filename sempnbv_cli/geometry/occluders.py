"""Ray-castable occluders for simulated captures: triangles in an Embree scene (Open3D `RaycastingScene`) and the
one test every occluder answers, whether a ray from an eye reaches its target before any triangle. Voxel maps
(cubes) and sampled surfaces (`SurfelMap`, squares in their tangent planes) are both built on it.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d


class RayOccluders:
    """Triangles (float32, relative to an anchor) in an Embree scene, and the one test that every ray-castable
    occluder answers: does a ray from an eye reach its target before any triangle."""

    def __init__(self, verts_m: np.ndarray, faces: np.ndarray, anchor_m: np.ndarray, threads: int,
                 default_tolerance_m: float) -> None:
        """`verts_m` (V,3) float64 m relative to `anchor_m` (3,) m (float32 keeps them exact to ~1e-7 m near the
        anchor), `faces` (F,3) uint32; queries use `threads` Embree threads."""
        self.threads = int(threads)
        self.n_faces = len(faces)
        self._anchor_m = np.asarray(anchor_m, np.float64)
        self._default_tolerance_m = float(default_tolerance_m)
        self._scene = o3d.t.geometry.RaycastingScene()
        if self.n_faces:
            self._scene.add_triangles(o3d.core.Tensor(np.asarray(verts_m).reshape(-1, 3).astype(np.float32)),
                                      o3d.core.Tensor(np.asarray(faces, np.uint32).reshape(-1, 3)))

    def reaches_pairs(self, eyes_m: np.ndarray, targets_m: np.ndarray,
                      tolerance_m: float | np.ndarray | None = None) -> np.ndarray:
        """(P,) bool: does the ray from eyes_m[p] (P,3) m reach targets_m[p] (P,3) m before any triangle, up to
        `tolerance_m` (scalar or (P,)) short of it (default: the occluder's own)."""
        eyes, targets = np.asarray(eyes_m, float).reshape(-1, 3), np.asarray(targets_m, float).reshape(-1, 3)
        if self.n_faces == 0 or len(targets) == 0:
            return np.ones(len(targets), dtype=bool)
        tol = self._default_tolerance_m if tolerance_m is None else np.asarray(tolerance_m, float)
        d = targets - eyes
        dist = np.linalg.norm(d, axis=1)
        # each ray ends at t = 1, the tolerance short of its target: an occlusion query (any hit, early exit) is
        # cheaper than the closest hit
        short = np.maximum(dist - tol, 0.0) / np.maximum(dist, 1e-12)
        rays = np.concatenate([eyes - self._anchor_m, d * short[:, None]], axis=1).astype(np.float32)
        hit = self._scene.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=1.0, nthreads=self.threads)
        return ~hit.numpy().astype(bool)


class SurfelMap(RayOccluders):
    """Points as small squares in their tangent planes (two triangles each), ray-castable: a sampled surface that
    hides what lies behind it, while a ray that grazes it, ending on one of its points, passes its neighbours
    (voxel cubes of the same surface would stand in that ray's way)."""

    def __init__(self, xyz: np.ndarray, normals: np.ndarray, half_m: np.ndarray, threads: int = 1) -> None:
        """Squares centred on xyz (N,3) m, across unit normals (N,3), of half side half_m (N,) m; rays end at
        their targets by default (the target's own square lies in its plane)."""
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        n = np.asarray(normals, np.float64).reshape(-1, 3)
        # any unit vector across the normal, then the third axis
        helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        u = np.cross(n, helper)
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
        w = np.cross(n, u)
        h = np.asarray(half_m, np.float64).reshape(-1, 1)
        anchor = xyz[0] if len(xyz) else np.zeros(3)
        corners = np.stack([xyz + h * (u + w), xyz + h * (u - w), xyz - h * (u + w), xyz - h * (u - w)], axis=1)
        faces = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)[None] + (4 * np.arange(len(xyz), dtype=np.uint32))[
            :, None, None]
        super().__init__(corners - anchor, faces, anchor, threads, 0.0)
