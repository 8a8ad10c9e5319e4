"""Pred-NBV planners (docs/planners.md, Pred-NBV).

`PredNBVPlanner` ('pred:r100', 'pred:r1000', 'pred:r10000'): the SemP-NBV paper's Pred-NBV-rR baselines, i.e.
WholeNBV's PCA candidates and scoring with one constant, absolute HPR radius R (m) instead of the search.

`PredRingsPlanner` ('pred-rings'): the original Pred-NBV (Dhami et al. 2023). 36 candidates on three
horizontal rings around the centroid of P_p (12 azimuths each; middle ring radius 1.5·r_max at the centroid's
height, top and bottom rings 1.2·r_max at ± max height / 2, r_max = largest centroid distance of P_p, heights
relative to the centroid), all looking horizontally at the vertical axis through the centroid. A predicted
point is new if no observed point lies within 1 cm. Only P_p occludes, HPR radius = 100 × the diagonal of
P_p's bounding box in the camera frame. Score = distinct pixels hit by the visible new points in a 480 × 480,
f = 240 px pinhole (90° FOV). Choice: among the admissible (above the pot, reachable) candidates, scores
normalised by (max + 1), the nearest to the current camera (farther than 1 mm) with normalised score > 0.9;
if none, the farthest. Deviations from the original: cameras sit at centroid + ring offset (the original's
translation quirk put them at cloud centre + pose), and no FPFH/RANSAC alignment (our completion is already
in the world frame).
"""

from __future__ import annotations

import math
import re
import time
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.backproject import project_points
from sempnbv_cli.geometry.hpr import hidden_point_removal
from sempnbv_cli.planners.base import PlanContext, PlanResult
from sempnbv_cli.planners.candidates import min_camera_z
from sempnbv_cli.planners.prediction import completion_input, predict_complete
from sempnbv_cli.planners.whole import (
    no_prediction_result,
    plan_segment,
    result_from_segment,
)
from sempnbv_cli.sensors.poses import camera_centre, look_at_batch

RING_AZIMUTHS = 12
#: (radius factor × r_max, height as a fraction of the maximum height above the centroid) per ring.
RINGS = ((1.5, 0.0), (1.2, 0.5), (1.2, -0.5))
NEW_POINT_DISTANCE_M = 0.01
HPR_DIAMETER_FACTOR = 100.0
IMAGE_SIZE_PX = 480
FOCAL_PX = 240.0
GAIN_FRACTION = 0.90
MIN_MOVE_M = 1e-3


def parse_radius_arg(arg: str | None) -> float:
    """'r100' → 100.0 (m); None → 100.0 (the radius the paper attributes to Pred-NBV)."""
    if arg is None:
        return 100.0
    m = re.fullmatch(r"r(\d+(?:\.\d*)?(?:e\d+)?)", arg.strip().lower())
    if not m or float(m.group(1)) <= 0:
        raise ValueError(f"pred: argument must look like r100 / r1000 / r10000, got {arg!r}")
    return float(m.group(1))


class PredNBVPlanner:
    """Pred-NBV-rR: WholeNBV candidates and scoring at the constant HPR radius R (arg 'r<R>', metres)."""

    needs_completer = True
    needs_ground_truth = False

    def __init__(self, arg: str | None = "r100", options: PlannerOptions | None = None) -> None:
        self.options = options or PlannerOptions()
        self.radius_m = parse_radius_arg(arg)
        self.name = f"pred:r{self.radius_m:g}"

    def plan(self, ctx: PlanContext) -> PlanResult:
        t_start = time.perf_counter()
        if ctx.completer is None:
            raise ValueError(f"{self.name}: PlanContext.completer is required")
        seg = plan_segment("whole", ctx.observed.xyz, ctx.completer, self.options, ctx.radius_m, "const",
                           const_radius_m=self.radius_m)
        if seg is None:
            return no_prediction_result(ctx, t_start, "empty completion input")
        return result_from_segment(seg, ctx, seg.timings_s, t_start, {"search": "const"})


def ring_candidates(pred_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 36 ring views of P_p (K,3): eyes (36,3) m and T_world_cam (36,4,4), ring by ring (middle, top,
    bottom), azimuths 0°, 30°, … 330° from world +x; each camera looks horizontally at the centroid's axis."""
    pred = np.asarray(pred_xyz, dtype=np.float64).reshape(-1, 3)
    c = pred.mean(axis=0)
    r_max = float(np.linalg.norm(pred - c, axis=1).max())
    h_max = float((pred[:, 2] - c[2]).max())
    az = np.arange(RING_AZIMUTHS) * (2.0 * math.pi / RING_AZIMUTHS)
    eyes = []
    for factor, height in RINGS:
        rad = factor * r_max
        eyes.append(np.stack([c[0] + rad * np.cos(az), c[1] + rad * np.sin(az),
                              np.full(RING_AZIMUTHS, c[2] + height * h_max)], axis=1))
    eyes_xyz = np.vstack(eyes)
    targets = np.column_stack([np.full(len(eyes_xyz), c[0]), np.full(len(eyes_xyz), c[1]), eyes_xyz[:, 2]])
    return eyes_xyz, look_at_batch(eyes_xyz, targets)


def pixel_gain(pred_xyz: np.ndarray, new_mask: np.ndarray, T_world_cam: np.ndarray) -> tuple[int, float]:
    """Pred-NBV's information gain of one view and its HPR radius (m): HPR of P_p (K,3) alone with radius
    100 × the camera-frame AABB diagonal, the visible points with new_mask (K,) bool projected into the
    480 × 480, f = 240 camera; gain = number of distinct in-image pixels."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    cam_frame = (pred_xyz - T[:3, 3]) @ T[:3, :3]
    radius = HPR_DIAMETER_FACTOR * max(float(np.linalg.norm(cam_frame.max(axis=0) - cam_frame.min(axis=0))), 1e-9)
    vis = hidden_point_removal(pred_xyz, T[:3, 3], radius)
    vis = vis[new_mask[vis]]
    if len(vis) == 0:
        return 0, radius
    K = np.array([[FOCAL_PX, 0.0, IMAGE_SIZE_PX / 2], [0.0, FOCAL_PX, IMAGE_SIZE_PX / 2], [0.0, 0.0, 1.0]])
    uv, _ = project_points(pred_xyz[vis], K, T)
    px = np.floor(uv[np.isfinite(uv).all(axis=1)]).astype(np.int64)
    inside = (px >= 0).all(axis=1) & (px < IMAGE_SIZE_PX).all(axis=1)
    return len(np.unique(px[inside, 1] * IMAGE_SIZE_PX + px[inside, 0])), radius


def nearest_good_candidate(scores: np.ndarray, eyes_xyz: np.ndarray, current_xyz: np.ndarray) -> int:
    """Index of the nearest candidate (by distance to current_xyz, farther than 1 mm) whose score / (max + 1)
    exceeds 0.9; if none qualifies, the farthest candidate. scores (M,), eyes (M,3), M ≥ 1."""
    norm = np.asarray(scores, dtype=np.float64) / (float(np.max(scores)) + 1.0)
    dist = np.linalg.norm(np.asarray(eyes_xyz) - np.asarray(current_xyz), axis=1)
    order = np.argsort(dist, kind="stable")
    for i in order:
        if dist[i] > MIN_MOVE_M and norm[i] > GAIN_FRACTION:
            return int(i)
    return int(order[-1])


class PredRingsPlanner:
    """The original Pred-NBV ring planner (no argument)."""

    needs_completer = True
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None) -> None:
        if arg is not None:
            raise ValueError(f"pred-rings takes no argument, got {arg!r}")
        self.options = options or PlannerOptions()
        self.name = "pred-rings"

    def plan(self, ctx: PlanContext) -> PlanResult:
        t_start = time.perf_counter()
        if ctx.completer is None:
            raise ValueError(f"{self.name}: PlanContext.completer is required")
        observed = ctx.observed.xyz.astype(np.float64)
        inp = completion_input(observed)
        if len(inp) == 0:
            return no_prediction_result(ctx, t_start, "empty completion input")
        pred = predict_complete(ctx.completer, inp)
        t1 = time.perf_counter()
        new_mask = cKDTree(observed).query(pred, k=1)[0] > NEW_POINT_DISTANCE_M
        eyes, poses = ring_candidates(pred)
        t2 = time.perf_counter()
        z_min = min_camera_z(observed)
        admissible = [i for i in range(len(poses)) if eyes[i, 2] > z_min and ctx.is_reachable(poses[i])]
        t3 = time.perf_counter()
        timings = {"completion": t1 - t_start, "candidates": t2 - t1}
        info: dict[str, Any] = {"n_tried": int((eyes[:, 2] > z_min).sum()), "n_admissible": len(admissible),
                                "n_new": int(new_mask.sum()), "n_input": len(inp)}
        if not admissible:
            timings["hpr"] = 0.0
            timings["other"] = time.perf_counter() - t_start - sum(timings.values())
            return PlanResult(None, timings, {**info, "candidate": None}, pred)
        gains = [pixel_gain(pred, new_mask, poses[i]) for i in admissible]
        scores = np.array([g for g, _ in gains])
        t4 = time.perf_counter()
        current = camera_centre(ctx.captured_T_world_cam[-1])
        j = nearest_good_candidate(scores, eyes[admissible], current)
        pick = admissible[j]
        timings["hpr"] = t4 - t3
        timings["other"] = max(0.0, time.perf_counter() - t_start - sum(timings.values()))
        info.update({"organ": "whole", "candidate": int(pick), "radius_m": float(gains[j][1]),
                     "score": int(scores[j]), "scores": dict(zip(map(int, admissible), scores.tolist()))})
        return PlanResult(poses[pick].copy(), timings, info, pred)
