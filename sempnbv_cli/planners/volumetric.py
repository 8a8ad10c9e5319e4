"""Volumetric information-gain baseline (classic, no learning; docs/planners.md, Isler et al. 2016).

Occupancy map on the world-anchored grid (`options.volumetric_voxel_m`): voxels holding observed points are
occupied; a voxel is free when a ray from some captured camera reaches its centre before any occupied
voxel (the per-voxel form of carving every depth ray up to its first hit); every other voxel is unknown.
The gain of a candidate camera is the number of "rear-side" voxels — unknown voxels 6-adjacent to an
occupied one, i.e. the frontier of the observed surface — that a ray from the candidate reaches before any
occupied voxel. Candidates are the 80 poses of the paper's even-space grid; the reachable one with the
highest gain wins (ties → lower grid index).

Only the one-voxel shell around the occupied voxels needs a state for this gain, so the map is kept sparse:
occupied keys plus the shell, instead of a dense box. Rays are cast exactly against the occupied voxels as
axis-aligned cubes with Open3D's `RaycastingScene` (Embree), so no step size or leaking through diagonal gaps.
The camera's field of view and depth truncation are not modelled (a plant 0.4 m away fits the wide camera),
nor are neighbouring plants.
"""

from __future__ import annotations

import time

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.occluders import RayOccluders
from sempnbv_cli.geometry.pointsets import even_indices
from sempnbv_cli.geometry.voxels import pack_voxel_indices, unpack_voxel_keys, voxel_indices
from sempnbv_cli.planners.base import PlanContext, PlanResult, first_reachable
from sempnbv_cli.planners.even import paper_grid_poses

#: Rear-side voxels probed per candidate (evenly subsampled above; the ranking uses the same probes for all).
MAX_IG_PROBES = 8000
#: A hit closer than (distance to the voxel centre − this × voxel) means the voxel is hidden.
HIT_TOLERANCE_VOXELS = 0.05
#: Embree threads per query by default: one, as an episode gets one core (the runner's workers run episodes side
#: by side); planners pass `PlanContext.threads`.
RAY_THREADS = 1

_NEIGHBOURS_6 = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], dtype=np.int64)
_CUBE_CORNERS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
#: 12 triangles of the unit cube over _CUBE_CORNERS (index = 4x + 2y + z).
_CUBE_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.uint32)
#: Outward normal of each face (triangle pair) of _CUBE_FACES: −x, +x, −y, +y, −z, +z.
_FACE_NORMALS = np.array([(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1)], dtype=np.int64)


class OccupancyMap(RayOccluders):
    """Occupied voxels (world-anchored indices) as a ray-castable cube mesh, and free/unknown queries."""

    def __init__(self, observed_xyz: np.ndarray, voxel_m: float, occupied_keys: np.ndarray | None = None,
                 threads: int = RAY_THREADS) -> None:
        """The map of the voxels holding observed points (N,3) m, or of `occupied_keys` (K,) sorted unique packed
        keys when given (then `observed_xyz` is ignored); its ray queries use `threads` Embree threads and end
        HIT_TOLERANCE_VOXELS voxels short of their targets by default."""
        self.voxel_m = float(voxel_m)
        if occupied_keys is None:
            occupied_keys = np.unique(pack_voxel_indices(voxel_indices(observed_xyz, voxel_m)))
        #: occupied voxel keys (K,) int64 sorted unique, and their indices (K,3) int64
        self.occupied_keys = np.asarray(occupied_keys, np.int64)
        self.occupied_ijk = unpack_voxel_keys(self.occupied_keys)
        verts, faces, anchor_m = np.zeros((0, 3)), np.zeros((0, 3), np.uint32), np.zeros(3)
        if len(self.occupied_ijk):
            # cubes relative to the first voxel
            anchor_m = self.occupied_ijk[0] * self.voxel_m
            verts = ((self.occupied_ijk - self.occupied_ijk[0])[:, None, :] + _CUBE_CORNERS[None]) * self.voxel_m
            faces = _CUBE_FACES[None] + (8 * np.arange(len(self.occupied_ijk), dtype=np.uint32))[:, None, None]
            # a face shared by two occupied voxels lies inside their union, so a ray from outside meets another
            # face first: only the boundary faces go into the scene (about a third of them for a surface)
            neighbour = (self.occupied_ijk[:, None, :] + _FACE_NORMALS[None]).reshape(-1, 3)
            exposed = ~np.isin(pack_voxel_indices(neighbour), self.occupied_keys).reshape(-1, 6)
            faces = faces[np.repeat(exposed, 2, axis=1)]
        super().__init__(verts, faces, anchor_m, threads, HIT_TOLERANCE_VOXELS * self.voxel_m)

    def shell_ijk(self) -> np.ndarray:
        """Voxels (S,3) int64 6-adjacent to an occupied voxel and not occupied themselves (sorted by key)."""
        if len(self.occupied_ijk) == 0:
            return np.zeros((0, 3), dtype=np.int64)
        keys = np.unique(pack_voxel_indices((self.occupied_ijk[:, None, :] + _NEIGHBOURS_6[None]).reshape(-1, 3)))
        keys = keys[~np.isin(keys, self.occupied_keys, assume_unique=True)]
        return unpack_voxel_keys(keys)

    def centres_m(self, ijk: np.ndarray) -> np.ndarray:
        """Voxel centres (N,3) float64 m."""
        return (np.asarray(ijk, float) + 0.5) * self.voxel_m

    def reaches(self, eyes_m: np.ndarray, targets_m: np.ndarray) -> np.ndarray:
        """(C,N) bool: does the ray from eye c (C,3) m reach target n (N,3) m before any occupied voxel."""
        eyes, targets = np.atleast_2d(eyes_m), np.atleast_2d(targets_m)
        C, N = len(eyes), len(targets)
        return self.reaches_pairs(np.repeat(eyes, N, axis=0), np.tile(targets, (C, 1))).reshape(C, N)


def rear_side_voxels(omap: OccupancyMap, camera_xyz: np.ndarray, shell: np.ndarray | None = None) -> np.ndarray:
    """Unknown shell voxels (R,3) int64: adjacent to an occupied voxel and reached by no captured camera (C,3) m.
    `shell` (S,3): `omap.shell_ijk()` if already computed."""
    shell = omap.shell_ijk() if shell is None else shell
    cams = np.asarray(camera_xyz, float).reshape(-1, 3)
    if len(cams) == 0 or len(shell) == 0:
        return shell
    free = omap.reaches(cams, omap.centres_m(shell)).any(axis=0)
    return shell[~free]


def information_gain(observed_xyz: np.ndarray, camera_xyz: np.ndarray, candidate_xyz: np.ndarray, voxel_m: float,
                     max_probes: int = MAX_IG_PROBES, threads: int = RAY_THREADS) -> tuple[np.ndarray, dict]:
    """Rear-side-voxel gain (K,) int64 of candidate cameras (K,3) m, given the observed cloud (N,3) m captured
    from cameras (C,3) m; plus map statistics. With more than `max_probes` rear-side voxels, an even subsample
    is probed and the counts are scaled back to the full set. `threads`: Embree threads."""
    omap = OccupancyMap(np.asarray(observed_xyz, float).reshape(-1, 3), voxel_m, threads=threads)
    shell = omap.shell_ijk()
    rear = rear_side_voxels(omap, camera_xyz, shell)
    probe = rear[even_indices(len(rear), max_probes)]
    seen = omap.reaches(np.asarray(candidate_xyz, float).reshape(-1, 3), omap.centres_m(probe)).sum(axis=1)
    scale = len(rear) / len(probe) if len(probe) else 0.0
    stats = {"n_occupied": int(len(omap.occupied_ijk)), "n_shell": int(len(shell)),
             "n_rear_side": int(len(rear)), "n_probed": int(len(probe))}
    return np.rint(seen * scale).astype(np.int64), stats


class VolumetricPlanner:
    """Rear-side-voxel information gain on an occupancy map (spec `volumetric`)."""

    needs_completer = False
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None,
                 max_probes: int = MAX_IG_PROBES) -> None:
        if arg not in (None, ""):
            raise ValueError(f"volumetric planner takes no argument, got {arg!r}")
        self.options = options or PlannerOptions()
        self.max_probes = int(max_probes)
        self.name = "volumetric"

    def plan(self, ctx: PlanContext) -> PlanResult:
        t0 = time.perf_counter()
        poses = paper_grid_poses(ctx.centre_world, ctx.radius_m)
        t1 = time.perf_counter()
        xyz = np.asarray(ctx.observed.xyz, float).reshape(-1, 3)
        info: dict = {"voxel_m": self.options.volumetric_voxel_m}
        cams = np.asarray(ctx.captured_T_world_cam, float).reshape(-1, 4, 4)[:, :3, 3]
        ig, stats = information_gain(xyz, cams, poses[:, :3, 3], self.options.volumetric_voxel_m, self.max_probes,
                                     ctx.threads)
        info |= stats
        t2 = time.perf_counter()
        order = np.argsort(-ig, kind="stable")              # ties → lower grid index
        pick, n_tried = first_reachable(poses[order], ctx)
        chosen = None if pick is None else int(order[pick])
        t3 = time.perf_counter()
        info |= {"ig": ig.tolist(), "n_tried": n_tried, "grid_index": chosen,
                 "best_ig": None if chosen is None else int(ig[chosen])}
        T = None if chosen is None else poses[chosen]
        return PlanResult(T, timings_s={"candidates": (t1 - t0) + (t3 - t2), "other": t2 - t1}, info=info)
