"""SimNBV: the predictive, organ-aware planner that chooses distance and aim by simulating each capture.

Per call (docs/planners.md, "SimNBV"):
1. What is missing. An occupancy map of the observed cloud on `sim_voxel_m` voxels (the volumetric planner's
   map, `planners.volumetric.OccupancyMap`) gives the unknown frontier: voxels next to the observed surface
   that no captured image saw past (inside the image, the ray reaching them). Completion (model, truth or
   none) adds the predicted-new points P_n whose voxels are neither observed nor seen free. Together they are
   the targets, each labelled with the organ of its nearest observed point.
2. Candidates. Every direction of the 5 × 16 grid and the top-down view, at every radius of
   `candidate_radii_m`, looking at the plant point (`planners.candidates.rich_candidates`), and at every radius
   of `aim_radii_m` around the extra aims: `sim_missing_aims` centroids of the targets, `sim_stem_aims` of the
   stem-labelled ones. A pose is admissible when
   the camera is above the pot and keeps `clearance_m` from every observed and predicted point and from the
   neighbours' observed points, and (checked in rank order) the arm reaches it.
3. Simulated capture. Each target is projected into each candidate's image at the camera's resolution
   (`geometry.backproject.pixel_indices_batch`): it counts when it falls inside the image and the depth range
   and the ray from the camera reaches it before any observed map voxel, any predicted blocker (by default, the
   points of the whole prediction P_p outside the observed map voxels as small squares in their tangent planes,
   `sim_predicted_blockers: surfels`, so that a ray grazing the predicted surface is not stopped by it; or the
   targets' map voxels, or the 2 mm voxels of P_p) or any measured voxel of the neighbours (exact ray casting;
   the observed voxels as cubes, the volumetric planner's map, so that scoring and carving agree; a target's own
   cube or square does not hide it). Its gain is
   weighted by the pixel density it would get, (2 mm · f / z)² · |cos incidence| capped at 1, by its organ's weight
   (rarer organs weigh more, `sim_organ_weight`; `sim:whole` weighs every organ alike) and predicted targets
   by `sim_predicted_weight`.
4. The best admissible candidate wins. Stopping rule: when the best predicted gain is below `sim_stop_gain` of
   the observed voxels, the result says `stop` (the episode ends there with `stop_early`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.backproject import pixel_indices_batch
from sempnbv_cli.geometry.occluders import RayOccluders, SurfelMap
from sempnbv_cli.geometry.pointsets import even_indices
from sempnbv_cli.geometry.types import STEM
from sempnbv_cli.geometry.voxels import (
    OBSTACLE_VOXEL_M,
    majority_per_group,
    pack_voxel_indices,
    unique_voxel_keys,
    voxel_centres,
    voxel_keys,
)
from sempnbv_cli.planners.base import PlanContext, PlanResult
from sempnbv_cli.planners.candidates import RichCandidates, admissible_rich, obstacle_distance, weighted_centroids
from sempnbv_cli.planners.prediction import completion_input, predict_complete, predicted_new_points
from sempnbv_cli.planners.volumetric import HIT_TOLERANCE_VOXELS, OccupancyMap
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics

#: The metric's voxel (2 mm): the pixel-density weight asks whether such a voxel would get a pixel.
DENSITY_VOXEL_M = 0.002
#: Neighbours for the surface normals of the occupied voxels.
NORMAL_NEIGHBOURS = 10
#: Depth range of the simulated capture (m), as the sensor's truncation.
NEAR_M, FAR_M = 0.05, 1.5
#: Two-stage scoring: every candidate on this many targets, then the best SIM_REFINED on `sim_max_targets`.
SIM_COARSE_TARGETS = 800
SIM_REFINED = 24
#: A surfel's half side, as a share of the mean distance from its P_p point to the 4 nearest others, clipped to
#: SURFEL_HALF_M (m): large enough that neighbouring squares overlap into a closed sheet (tuned on `tune`).
SURFEL_SPACING_SHARE = 0.75
SURFEL_HALF_M = (0.001, 0.004)


@dataclass
class Targets:
    """What a view may still add: voxel centres xyz (T,3) m (the frontier, then the predicted-missing ones),
    weight (T,), unit normals (T,3) and organ ids (T,); the occupancy map; the predicted-missing voxel centres
    (P,3) m; counts for the diagnostics."""

    xyz: np.ndarray
    weight: np.ndarray
    normal: np.ndarray
    #: (T,) m: a ray reaches its target when nothing is hit until this far short of it
    tolerance_m: np.ndarray
    omap: OccupancyMap
    #: what hides a target, ray-castable, one occluder each: the observed voxels as cubes (the carving map), the
    #: prediction (`sim_predicted_blockers`: squares or cubes) and the neighbours' measured voxels as cubes
    blockers: tuple[RayOccluders, ...]
    predicted_xyz: np.ndarray
    n_frontier: int
    n_predicted: int
    #: (T,) int: each target's organ id, that of its nearest occupied map voxel (0 when nothing is occupied)
    organ: np.ndarray

    def subset(self, keep: np.ndarray) -> Targets:
        """The targets where `keep` (T,) bool holds (frontier ones first, as here), with the same map and
        blockers: to score what a view would add of one organ."""
        keep = np.asarray(keep, bool)
        return Targets(self.xyz[keep], self.weight[keep], self.normal[keep], self.tolerance_m[keep], self.omap,
                       self.blockers, self.predicted_xyz, int(keep[:self.n_frontier].sum()),
                       int(keep[self.n_frontier:].sum()), self.organ[keep])


def organ_weights(semantic: np.ndarray, exponent: float, max_weight: float = 4.0) -> dict[int, float]:
    """Weight per organ id of the observed voxels' labels (N,): (1 / (n_organs · share)) ** exponent, clipped to
    1/max_weight … max_weight."""
    labels, counts = np.unique(np.asarray(semantic), return_counts=True)
    if len(labels) == 0 or exponent == 0:
        return {int(lab): 1.0 for lab in labels}
    share = counts / counts.sum()
    w = np.clip((1.0 / (len(labels) * share)) ** exponent, 1.0 / max_weight, max_weight)
    return {int(lab): float(x) for lab, x in zip(labels, w)}


def voxel_normals(centres_xyz: np.ndarray, at: np.ndarray | None = None, tree: cKDTree | None = None
                  ) -> np.ndarray:
    """Unit normals (M,3) of the voxel centres (N,3) m indexed by `at` (M,) (default: all): the least-variance
    axis of each one's neighbourhood among all centres (`tree`: their k-d tree, if already built)."""
    n = len(centres_xyz)
    at = np.arange(n) if at is None else np.asarray(at)
    if n < 3:
        return np.tile([0.0, 0.0, 1.0], (len(at), 1))
    k = min(NORMAL_NEIGHBOURS, n)
    idx = (tree or cKDTree(centres_xyz)).query(centres_xyz[at], k=k)[1]
    nb = centres_xyz[idx] - centres_xyz[idx].mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.matmul(nb.transpose(0, 2, 1), nb))
    return vecs[:, :, 0]


def image_visibility(T_world_cams: np.ndarray, intr: CameraIntrinsics, xyz: np.ndarray,
                     blockers: tuple[RayOccluders, ...], tolerance_m: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Which points xyz (N,3) m each camera (C,4,4) sees, (C,N) bool: inside its image and the depth range, and
    nothing of any of the `blockers` on the ray up to `tolerance_m` (N,) m short of the point (None: each one's
    default); and their depths (C,N) float32 m. Each casts only the rays the ones before it let through.
    The carving (`seen_free`) and the simulated capture (`simulated_visibility`) share it."""
    T = np.asarray(T_world_cams, np.float64).reshape(-1, 4, 4)
    pix, depth = pixel_indices_batch(xyz, intr.K, T, intr.width_px, intr.height_px, NEAR_M, FAR_M)
    seen = pix >= 0
    c, n = np.nonzero(seen)
    for blocker in blockers:
        reached = blocker.reaches_pairs(T[c, :3, 3], xyz[n], None if tolerance_m is None else tolerance_m[n])
        seen[c[~reached], n[~reached]] = False
        c, n = c[reached], n[reached]
    return seen, depth


def seen_free(omap: OccupancyMap, T_world_cams: np.ndarray, intr: CameraIntrinsics, xyz: np.ndarray) -> np.ndarray:
    """(N,) bool: did a captured camera (C,4,4) measure past point xyz (N,3) m, i.e. see it inside its image and
    depth range with a ray that reaches it before any occupied voxel of `omap`? A point outside every image was
    never looked at, whatever lies on the line to the camera."""
    T = np.asarray(T_world_cams, np.float64).reshape(-1, 4, 4)
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if len(T) == 0 or len(xyz) == 0:
        return np.zeros(len(xyz), bool)
    return image_visibility(T, intr, xyz, (omap,))[0].any(axis=0)


class FreeSpace:
    """The shell voxels that a captured camera has seen free (`seen_free`), kept over an episode's calls so that
    each call tests only new shell voxels and new cameras. Free space is taken as monotone: a voxel once seen
    free stays free (a later observation behind it does not undo the ray)."""

    def __init__(self) -> None:
        self.free_keys = np.zeros(0, np.int64)
        self.tested_keys = np.zeros(0, np.int64)
        self.n_cameras = 0

    def frontier(self, omap: OccupancyMap, T_world_cams: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
        """Unknown shell voxels (R,3) int64 of `omap` given every captured camera (C,4,4) (cameras only grow)."""
        T = np.asarray(T_world_cams, np.float64).reshape(-1, 4, 4)
        shell = omap.shell_ijk()
        keys = pack_voxel_indices(shell)
        open_ = ~np.isin(keys, self.free_keys, assume_unique=True)
        old = open_ & np.isin(keys, self.tested_keys, assume_unique=True)
        new = open_ & ~old
        free = np.zeros(len(keys), bool)
        if len(T) > self.n_cameras and old.any():
            free[old] = seen_free(omap, T[self.n_cameras:], intr, omap.centres_m(shell[old]))
        if new.any():
            free[new] = seen_free(omap, T, intr, omap.centres_m(shell[new]))
        self.free_keys = np.union1d(self.free_keys, keys[free])
        self.tested_keys, self.n_cameras = keys, len(T)
        return shell[open_ & ~free]


def voxel_labels(keys: np.ndarray, semantic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique voxel keys (K,) of points' keys (N,) and each voxel's majority label (K,) (ties → smaller id)."""
    occupied, inv = np.unique(keys, return_inverse=True)
    return occupied, majority_per_group(inv, np.asarray(semantic, np.int64).reshape(-1), len(occupied))


def predicted_missing(pn_xyz: np.ndarray, observed_xyz: np.ndarray, omap: OccupancyMap, T_world_cams: np.ndarray,
                      intr: CameraIntrinsics, voxel_m: float) -> np.ndarray:
    """Centres (P,3) m of the `voxel_m` voxels of P_n (N,3) m that hold no observed point and that no captured
    camera (C,4,4) has seen free (`seen_free`: predicted surface that the captures contradict is dropped)."""
    if len(pn_xyz) == 0:
        return np.zeros((0, 3))
    keys = unique_voxel_keys(pn_xyz, voxel_m)
    keys = keys[~np.isin(keys, unique_voxel_keys(observed_xyz, voxel_m), assume_unique=True)]
    xyz = voxel_centres(keys, voxel_m)
    return xyz[~seen_free(omap, T_world_cams, intr, xyz)]


@dataclass
class Prediction:
    """What completion says of the plant: P_p (K,3) m, the completer's whole output, which hides what lies behind
    it, and P_n (M,3) m, its predicted-new points, the candidates for missing surface."""

    complete_xyz: np.ndarray
    new_xyz: np.ndarray

    @classmethod
    def empty(cls) -> Prediction:
        """No prediction (no completer, or nothing observed yet)."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3)))


def predicted_surfels(complete_xyz: np.ndarray, occupied_keys: np.ndarray, map_voxel_m: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points (S,3) m of P_p (K,3) m whose map voxel (`map_voxel_m`) holds no observed point (sorted
    `occupied_keys`), their unit normals (S,3) (local PCA over P_p) and their squares' half sides (S,) m."""
    pp = np.asarray(complete_xyz, np.float64).reshape(-1, 3)
    at = np.flatnonzero(~np.isin(voxel_keys(pp, map_voxel_m), occupied_keys))
    if len(pp) < 5 or len(at) == 0:
        return pp[at], np.tile([0.0, 0.0, 1.0], (len(at), 1)), np.full(len(at), SURFEL_HALF_M[0])
    tree = cKDTree(pp)
    spacing = tree.query(pp[at], k=5)[0][:, 1:].mean(axis=1)
    return pp[at], voxel_normals(pp, at, tree), np.clip(SURFEL_SPACING_SHARE * spacing, *SURFEL_HALF_M)


def predicted_blocker_keys(complete_xyz: np.ndarray, occupied_keys: np.ndarray, voxel_m: float,
                           map_voxel_m: float) -> np.ndarray:
    """Sorted keys (B,) of the `voxel_m` voxels of P_p (K,3) m whose map voxel (`map_voxel_m`) holds no observed
    point (sorted `occupied_keys`; those are blockers already)."""
    keys = unique_voxel_keys(np.asarray(complete_xyz, np.float64).reshape(-1, 3), voxel_m)
    return keys[~np.isin(voxel_keys(voxel_centres(keys, voxel_m), map_voxel_m), occupied_keys)]


@dataclass
class PredictedBlockers:
    """What of the prediction hides what lies behind it (`sim_predicted_blockers`), and where its P
    predicted-missing targets stand to it: the occluder (None: nothing), the map-voxel keys that hold part of it,
    the targets (P,3) m (moved onto the prediction's points with `surfels`), their ray tolerances (P,) m, and
    which of them sit on the prediction (P,) bool, with its unit normals there (P,3) (rows of the others unused)."""

    occluder: RayOccluders | None
    map_keys: np.ndarray
    target_xyz: np.ndarray
    tolerance_m: np.ndarray
    on_surface: np.ndarray
    surface_normal: np.ndarray


def predicted_blockers(prediction: Prediction, pred_xyz: np.ndarray, occupied_keys: np.ndarray,
                       options: PlannerOptions, threads: int) -> PredictedBlockers:
    """The blockers of `sim_predicted_blockers` for the predicted-missing targets pred_xyz (P,3) m, given the
    observed map voxels (sorted `occupied_keys`):
    - `surfels`: P_p outside the observed map voxels as squares in their tangent planes; each target outside
      the observed map voxels moves onto the nearest of those points, so that its rays end on its own square (up
      to its half side short of it) and a ray that grazes the surface passes the squares beside it;
    - `prediction`: the same points as cubes of the predicted voxel (P_p, not only P_n, so that no seam opens
      where P_n leaves out the prediction next to the observed cloud);
    - `targets`: the targets' own map voxels.
    A target in a cube (the observed map voxel that holds it, or its predicted blocker) may end its rays up to
    that cube's diagonal short of it."""
    v, fv = options.sim_voxel_m, options.sim_predicted_voxel_m
    n = len(pred_xyz)
    inside = np.isin(voxel_keys(pred_xyz, v), occupied_keys)     # (P,) inside an observed map voxel
    tolerance = np.full(n, np.sqrt(3.0) * v)
    on_surface, surface_normal, target_xyz = np.zeros(n, bool), np.zeros((n, 3)), pred_xyz
    if options.sim_predicted_blockers == "surfels":
        s_xyz, s_normal, s_half = predicted_surfels(prediction.complete_xyz, occupied_keys, v)
        bv, keys = fv, unique_voxel_keys(s_xyz, fv)
        occluder: RayOccluders | None = SurfelMap(s_xyz, s_normal, s_half, threads) if len(s_xyz) else None
        tolerance[~inside] = np.sqrt(3.0) * fv
        if len(s_xyz):
            on_surface = ~inside
            nearest = cKDTree(s_xyz).query(pred_xyz[on_surface])[1]
            target_xyz = pred_xyz.copy()
            target_xyz[on_surface] = s_xyz[nearest]
            tolerance[on_surface] = s_half[nearest]
            surface_normal[on_surface] = s_normal[nearest]
    else:
        if options.sim_predicted_blockers == "prediction":
            bv, keys = fv, predicted_blocker_keys(prediction.complete_xyz, occupied_keys, fv, v)
        else:
            bv, keys = v, np.unique(voxel_keys(pred_xyz, v)[~inside])
        tolerance[~inside] = np.sqrt(3.0) * bv
        occluder = OccupancyMap(None, bv, occupied_keys=keys, threads=threads) if len(keys) else None
    return PredictedBlockers(occluder, voxel_keys(voxel_centres(keys, bv), v), target_xyz, tolerance, on_surface,
                             surface_normal)


def find_targets(ctx: PlanContext, prediction: Prediction, options: PlannerOptions, organ_exponent: float,
                 free_space: FreeSpace | None = None) -> Targets:
    """The unknown frontier (map voxels) and the predicted-missing voxels (`sim_predicted_voxel_m`) of
    `ctx.observed`, weighted, with normals and ray tolerances, and what hides them (`sim_predicted_blockers`:
    the predicted-missing targets' map voxels, the voxels of the whole prediction, or its points as surfels)."""
    v, fv = options.sim_voxel_m, options.sim_predicted_voxel_m
    obs = np.asarray(ctx.observed.xyz, np.float64).reshape(-1, 3)
    occ_keys, occ_sem = voxel_labels(voxel_keys(obs, v), ctx.observed.semantic)
    omap = OccupancyMap(obs, v, occupied_keys=occ_keys, threads=ctx.threads)
    cams = np.asarray(ctx.captured_T_world_cam, np.float64).reshape(-1, 4, 4)
    frontier = omap.centres_m((free_space or FreeSpace()).frontier(omap, cams, ctx.intrinsics))
    pred = predicted_missing(prediction.new_xyz, obs, omap, cams, ctx.intrinsics, fv)
    hiding = predicted_blockers(prediction, pred, occ_keys, options, ctx.threads)
    pred = hiding.target_xyz
    # A frontier voxel that holds predicted blockers may be hidden by one that reaches its centre: its rays may end
    # up to half the map voxel's diagonal short of it.
    frontier_blocked = np.isin(voxel_keys(frontier, v), hiding.map_keys)
    tolerance = np.concatenate([np.where(frontier_blocked, 0.5 * np.sqrt(3.0) * v, HIT_TOLERANCE_VOXELS * v),
                                hiding.tolerance_m])
    xyz = np.vstack([frontier, pred])
    weight = np.concatenate([np.ones(len(frontier)), np.full(len(pred), options.sim_predicted_weight)])
    occ_xyz = omap.centres_m(omap.occupied_ijk)
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    organ = np.zeros(len(xyz), np.int64)
    if len(xyz) and len(occ_xyz):
        occ_tree = cKDTree(occ_xyz)
        nearest = occ_tree.query(xyz)[1]
        organ = occ_sem[nearest].astype(np.int64)
        organs_of = getattr(ctx.completer, "organs", None)
        if options.sim_organ_source == "completer" and organs_of is not None and len(pred):
            organ[len(frontier):] = organs_of(pred)
        # an organ that the completer names but nothing observed yet is the rarest: it gets the largest weight
        lookup = np.full(int(max(occ_sem.max(), organ.max())) + 1,
                         options.sim_organ_weight_max if organ_exponent > 0 else 1.0)
        for label, w in organ_weights(occ_sem, organ_exponent, options.sim_organ_weight_max).items():
            lookup[label] = w
        weight = weight * lookup[organ]
        # normals only of the occupied voxels that some target is nearest to
        used, back = np.unique(nearest, return_inverse=True)
        normals = voxel_normals(occ_xyz, used, occ_tree)[back]
    normals[len(frontier):][hiding.on_surface] = hiding.surface_normal[hiding.on_surface]
    blockers: tuple[RayOccluders, ...] = (omap,) if hiding.occluder is None else (omap, hiding.occluder)
    if ctx.obstacles_xyz is not None and len(ctx.obstacles_xyz):
        # the neighbours' leaves hide the target as they will in the image (their points come one per voxel)
        blockers += (OccupancyMap(np.asarray(ctx.obstacles_xyz, np.float64).reshape(-1, 3), OBSTACLE_VOXEL_M,
                                  threads=ctx.threads),)
    return Targets(xyz, weight, normals, tolerance, omap, blockers, pred, len(frontier), len(pred), organ)


def ranked_gains(cands: RichCandidates, targets: Targets, intr: CameraIntrinsics, options: PlannerOptions
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Candidates best first (K,) int and their gains (K,): every candidate scored on `SIM_COARSE_TARGETS`
    targets, then the best `SIM_REFINED` again on up to `sim_max_targets` (their order comes first; no second
    pass when the first scored every target)."""
    n_coarse = min(SIM_COARSE_TARGETS, options.sim_max_targets)
    coarse = simulated_gain(cands, targets, intr, n_coarse)
    order = np.argsort(-coarse, kind="stable")
    if len(targets.xyz) <= n_coarse:             # the coarse pass scored every target: nothing to refine
        return order, coarse
    top = order[:SIM_REFINED]
    fine = simulated_gain(cands.subset(np.isin(np.arange(len(cands)), top)), targets, intr, options.sim_max_targets)
    gain = coarse.copy()
    gain[np.sort(top)] = fine
    return np.concatenate([np.sort(top)[np.argsort(-fine, kind="stable")], order[SIM_REFINED:]]), gain


def simulated_visibility(cands: RichCandidates, targets: Targets, intr: CameraIntrinsics, pick: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Which of the targets `pick` (P,) int each candidate's simulated capture sees, (K,P) bool (`image_visibility`
    through `targets.blockers`, up to each target's tolerance), and their depths (K,P) float32 m."""
    return image_visibility(cands.T_world_cam, intr, targets.xyz[pick], targets.blockers, targets.tolerance_m[pick])


def simulated_gain(cands: RichCandidates, targets: Targets, intr: CameraIntrinsics, max_targets: int
                   ) -> np.ndarray:
    """Predicted gain (K,) of each candidate: the weighted targets its simulated capture sees
    (`simulated_visibility`), at the pixel density it would give them; scored on an even subsample of at most
    `max_targets` targets, scaled back to all of them."""
    if len(cands) == 0 or len(targets.xyz) == 0:
        return np.zeros(len(cands))
    pick = even_indices(len(targets.xyz), max_targets)
    t_xyz, t_w, t_n = targets.xyz[pick], targets.weight[pick], targets.normal[pick]
    seen, depth = simulated_visibility(cands, targets, intr, pick)
    # |(t − e) · n| / |t − e| for every candidate e and target t, from inner products (no (C,T,3) array)
    eyes = cands.eyes_xyz
    dot = np.einsum("tj,tj->t", t_xyz, t_n)[None] - eyes @ t_n.T
    dist2 = (np.einsum("tj,tj->t", t_xyz, t_xyz)[None] - 2.0 * (eyes @ t_xyz.T)
             + np.einsum("cj,cj->c", eyes, eyes)[:, None])
    cos = np.abs(dot) / np.sqrt(np.maximum(dist2, 1e-18))
    density = np.minimum(1.0, (DENSITY_VOXEL_M * intr.fx / np.maximum(depth, 1e-3)) ** 2 * cos)
    return (seen * density) @ t_w * (len(targets.xyz) / len(pick))


class SimNBVPlanner:
    """SimNBV (spec `sim`, organ-aware; `sim:whole`, every organ alike): simulated-capture gain over the rich
    candidates of distance and direction, with clearance and a stopping rule."""

    needs_completer = True
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None) -> None:
        if arg not in (None, "", "whole"):
            raise ValueError(f"sim planner takes no argument or 'whole', got {arg!r}")
        self.options = options or PlannerOptions()
        self.whole = arg == "whole"
        self.name = "sim:whole" if self.whole else "sim"
        self.free_space = FreeSpace()

    @property
    def organ_exponent(self) -> float:
        return 0.0 if self.whole else self.options.sim_organ_weight

    def predict(self, observed_xyz: np.ndarray, completer) -> Prediction:
        """P_p and P_n of the observed cloud (N,3) m through `completer` (none: both empty), the predictive
        pipeline's."""
        obs = np.asarray(observed_xyz, np.float64).reshape(-1, 3)
        if completer is None or len(obs) == 0:
            return Prediction.empty()
        inp = completion_input(obs)
        if len(inp) == 0:
            return Prediction.empty()
        pred = predict_complete(completer, inp)
        return Prediction(pred, predicted_new_points(pred, inp, self.options.pn_margin_m, self.options.pn_voxel_m))

    def candidates(self, ctx: PlanContext, targets: Targets) -> tuple[RichCandidates, dict]:
        """The admissible rich candidates (above the pot, clear of the plant and the neighbours) around the plant
        point, the `sim_missing_aims` centroids of the targets and the `sim_stem_aims` centroids of the
        stem-labelled targets (those two at `aim_radii_m`)."""
        obstacles = [targets.omap.centres_m(targets.omap.occupied_ijk), targets.predicted_xyz]
        if ctx.obstacles_xyz is not None:
            obstacles.append(np.asarray(ctx.obstacles_xyz, np.float64).reshape(-1, 3))
        stem = targets.organ == STEM
        aims = np.vstack([np.asarray(ctx.centre_world, np.float64).reshape(1, 3),
                          weighted_centroids(targets.xyz, targets.weight, self.options.sim_missing_aims),
                          weighted_centroids(targets.xyz[stem], targets.weight[stem], self.options.sim_stem_aims)])
        cands, high, clear = admissible_rich(aims, self.options.candidate_radii_m, ctx.observed.xyz,
                                             obstacle_distance(np.vstack(obstacles), self.options.clearance_m),
                                             self.options.clearance_m, self.options.aim_radii_m)
        return cands.subset(high & clear), {"n_candidates": len(cands), "n_low": int((~high).sum()),
                                            "n_blocked": int((high & ~clear).sum())}

    def plan(self, ctx: PlanContext) -> PlanResult:
        if ctx.intrinsics is None:
            raise ValueError(f"{self.name}: PlanContext.intrinsics (the episode camera) is required")
        t0 = time.perf_counter()
        prediction = self.predict(ctx.observed.xyz, ctx.completer)
        pn = prediction.new_xyz
        t1 = time.perf_counter()
        targets = find_targets(ctx, prediction, self.options, self.organ_exponent, self.free_space)
        cands, info = self.candidates(ctx, targets)
        t2 = time.perf_counter()
        order, gain = ranked_gains(cands, targets, ctx.intrinsics, self.options)
        t3 = time.perf_counter()
        chosen, n_tried = None, 0
        for i in order:
            n_tried += 1
            if ctx.is_reachable(cands.T_world_cam[i]):
                chosen = int(i)
                break
        t4 = time.perf_counter()
        n_occ = max(1, len(targets.omap.occupied_ijk))
        best = float(gain[chosen]) if chosen is not None else 0.0
        info |= {"n_admissible": len(cands), "n_tried": n_tried, "n_frontier": targets.n_frontier,
                 "n_predicted": targets.n_predicted, "n_pn": len(pn), "predicted_gain": best,
                 "predicted_gain_share": best / n_occ, "stop": best / n_occ < self.options.sim_stop_gain}
        if chosen is not None:
            info |= {"radius_m": float(cands.radius_m[chosen]), "candidate": cands.label(chosen)}
        T = None if chosen is None else cands.T_world_cam[chosen].copy()
        return PlanResult(T, timings_s={"completion": t1 - t0, "candidates": (t2 - t1) + (t4 - t3),
                                        "other": t3 - t2}, info=info,
                          predicted_xyz=pn if len(pn) else None)
