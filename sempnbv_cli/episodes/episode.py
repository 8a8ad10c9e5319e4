"""One NBV episode: a plant, a planner and a seed (docs/evaluation.md; docs/robot.md, system time).

View 0 is the top-down view 0.40 m above the plant point (every planner). Then, per view: plan → reachability
(arm model) → move (joint-motion time through IK, nearest branch by default) → capture (ground-truth depth,
target instance) → fuse (world frame, 1 mm voxels, majority organ labels) → metrics (observed voxels and GT
coverage at 2 / 5 mm on the world-anchored grid). A plan with no reachable pose, or an unreachable one, leaves
the camera where it is and re-captures (the authors' behaviour). The same (plant, planner, seed) always gives
the same rows, except the wall-clock columns in TIMING_COLUMNS.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.episodes.capture import TargetCamera
from sempnbv_cli.episodes.targets import TargetGeometry, TargetPlant
from sempnbv_cli.episodes.visibility import Visibility, ground_truth_samples
from sempnbv_cli.errors import InputError
from sempnbv_cli.eval.coverage import CoverageTracker
from sempnbv_cli.fusion.cloud import FusedCloud
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners import PlannerSpec, make_planner
from sempnbv_cli.planners.base import TIMING_KEYS, PlanContext, Planner
from sempnbv_cli.robot.arm import ArmModel
from sempnbv_cli.robot.timing import SystemTimeModel
from sempnbv_cli.sensors.samplers import top_down_pose

#: Columns that hold wall-clock measurements (they differ between otherwise identical runs).
TIMING_COLUMNS = ("plan_s", "completion_s", "candidates_s", "hpr_s", "other_s", "system_s", "wall_s")
#: The label of every modelled (not measured) robot time.
SYSTEM_TIME_LABEL = "modelled"
#: Planner info entries copied into steps.csv (the rest goes to the episode's JSON file).
INFO_COLUMNS = ("organ", "radius_m", "n_tried", "stop")


@dataclass
class EpisodeResult:
    """Rows of one episode (one per view), its summary, per-view planner info and the fused cloud."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    info: list[dict[str, Any]]
    fused: LabeledPoints
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))


def episode_rng(plant_id: str, planner: str, seed: int, stream: str) -> np.random.Generator:
    """Independent, reproducible streams per (plant, planner, seed) and purpose (planner, arm)."""
    return np.random.default_rng([seed, zlib.crc32(plant_id.encode()), zlib.crc32(planner.encode()),
                                  zlib.crc32(stream.encode())])


def episode_views(planner: Planner, default_views: int) -> int:
    """Images of an episode: the planner's own count where it has one (even:n → ⌈80/n⌉), else the config's."""
    n = getattr(planner, "n_views", None)
    return int(n) if isinstance(n, int) and n >= 1 else int(default_views)


def plain_info(info: dict[str, Any]) -> dict[str, Any]:
    """JSON-safe planner diagnostics: scalars and short lists only (long per-candidate arrays are dropped)."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, np.ndarray) and v.size <= 16:
            v = v.tolist()
        if v is None or isinstance(v, (bool, int, float, str)):
            out[k] = v
        elif isinstance(v, (list, tuple)) and len(v) <= 16 and all(
                isinstance(x, (bool, int, float, str)) or x is None for x in v):
            out[k] = list(v)
    return out


def _info_value(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else ""
    return "" if v is None else v


class ReachabilityMemo:
    """The arm's reachability test, memoised by pose (planners and the runner ask about the same poses)."""

    def __init__(self, arm: Any, enforce: bool) -> None:
        self.arm, self.enforce = arm, enforce
        self._memo: dict[bytes, bool] = {}

    def truth(self, T_world_cam: np.ndarray) -> bool:
        """Can the arm reach the pose (whether or not reachability is enforced)?"""
        key = np.ascontiguousarray(T_world_cam, dtype=np.float64).tobytes()
        if key not in self._memo:
            self._memo[key] = bool(self.arm.is_reachable(np.asarray(T_world_cam, np.float64)))
        return self._memo[key]

    def __call__(self, T_world_cam: np.ndarray) -> bool:
        """What planners see: the truth, or always True with `check_reachability: false`."""
        return self.truth(T_world_cam) if self.enforce else True


def depth_label(planner_name: str, depth_source: str) -> str:
    """The episode label: the planner's name, suffixed by the depth source when it is not ground truth
    (``whole@sgbm``), so that GT- and stereo-depth episodes are separate rows of one comparison."""
    return planner_name if depth_source == "gt" else f"{planner_name}@{depth_source}"


@dataclass
class _Loop:
    """The state of one episode's view loop."""

    cfg: NBVConfig
    planner: Planner
    camera: TargetCamera
    centre: np.ndarray
    n_views: int
    reach: ReachabilityMemo
    rng_plan: np.random.Generator
    completer: Any | None
    fused: FusedCloud
    obstacles: list[np.ndarray] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)

    def plan(self, step: int) -> tuple[np.ndarray | None, float, dict[str, float], dict[str, Any], Any]:
        """Ask the planner for view `step`: (pose or None, plan_s, timings, info, predicted cloud)."""
        needs_gt = getattr(self.planner, "needs_ground_truth", False)
        ctx = plan_context(self.planner, step, self.n_views, self.centre, self.cfg.radius_m, self.fused.observed(),
                           self.poses, self.reach, self.rng_plan, self.cfg.options, self.completer,
                           self.camera.intrinsics, self.obstacles,
                           simulate_capture=self.camera.simulate_capture if needs_gt else None,
                           true_clearance_m=self.camera.mesh_clearance_m if needs_gt else None,
                           threads=self.cfg.threads)
        return call_planner(self.planner, ctx)


def plan_context(planner: Planner, step: int, n_views: int, centre_world: np.ndarray, radius_m: float,
                 observed: LabeledPoints, poses: list[np.ndarray], reach: Any, rng: np.random.Generator,
                 options: Any, completer: Any | None, intrinsics: Any, obstacles: list[np.ndarray],
                 simulate_capture: Any = None, true_clearance_m: Any = None, threads: int = 1) -> PlanContext:
    """The PlanContext of view `step`, shared by the episodes and `sempnbv plan-view` (sessions/session.py):
    observed the fused cloud, poses the captured T_world_cam (4,4) so far, obstacles the per-view obstacle
    points (N,3) m; the completer only for a planner that needs one, the ground-truth probes only given;
    threads those of the planner's ray casting."""
    return PlanContext(step=step, n_views=n_views, centre_world=np.array(centre_world, np.float64),
                       radius_m=radius_m, observed=observed, captured_T_world_cam=np.stack(poses),
                       is_reachable=reach, rng=rng, options=options,
                       completer=completer if getattr(planner, "needs_completer", False) else None,
                       simulate_capture=simulate_capture, intrinsics=intrinsics,
                       obstacles_xyz=np.vstack(obstacles) if obstacles else np.zeros((0, 3)),
                       true_clearance_m=true_clearance_m, threads=threads)


def call_planner(planner: Planner, ctx: PlanContext
                 ) -> tuple[np.ndarray | None, float, dict[str, float], dict[str, Any], Any]:
    """Run `planner.plan(ctx)`: (pose (4,4) float64 or None, plan_s, timings per TIMING_KEYS, info, predicted)."""
    timings = dict.fromkeys(TIMING_KEYS, 0.0)
    t0 = time.perf_counter()
    res = planner.plan(ctx)
    plan_s = time.perf_counter() - t0
    for k, v in (res.timings_s or {}).items():
        if k in timings:
            timings[k] = float(v)
    T = None if res.T_world_cam is None else np.asarray(res.T_world_cam, np.float64)
    return T, plan_s, timings, dict(res.info or {}), res.predicted_xyz


def episode_fusion(cfg: NBVConfig, instance: int) -> FusedCloud:
    """The episode's fused cloud: multi-view consistency (`stereo_filters.min_views`) for stereo depth with the
    filters enabled, every voxel for ground-truth depth."""
    f = cfg.stereo_filters
    min_views = f.min_views if cfg.depth_source != "gt" and f.enabled else 1
    return FusedCloud(cfg.fuse_voxel_m, instance, min_views, f.consistency_voxel_m)


def run_episode(cfg: NBVConfig, target: TargetPlant, geometry: TargetGeometry, spec: PlannerSpec, seed: int,
                visibility: Visibility | None, camera: TargetCamera, completer: Any | None = None,
                planner: Planner | None = None, gt: LabeledPoints | None = None, arm: ArmModel | None = None,
                timing: SystemTimeModel | None = None) -> EpisodeResult:
    """Run one episode on a built scene. `camera` renders `geometry`; `visibility` marks which of the plant's GT
    samples `gt` (default: ground_truth_samples of the target) the candidate views can see. `arm` (ArmModel at
    the plant point) and `timing` (SystemTimeModel) are built from cfg.arm when not given. With
    `cfg.stop_early`, the episode ends after the view at which the planner's stopping rule fired."""
    t_start = time.perf_counter()
    planner = planner if planner is not None else make_planner(spec, cfg.options)
    name = str(getattr(planner, "name", spec.text))
    label = depth_label(name, cfg.depth_source)
    centre = np.asarray(geometry.centre_world, np.float64)
    if gt is None:
        gt = ground_truth_samples(geometry.target, cfg, target.plant_id, seed)
    if visibility is not None and len(visibility.visible) != len(gt):
        raise ValueError(f"visibility mask of {len(visibility.visible)} samples for {len(gt)} GT samples")
    visible = None if visibility is None else gt.xyz[visibility.visible].astype(np.float64)
    tracker = CoverageTracker(gt.xyz.astype(np.float64), voxels_m=tuple(cfg.metric_voxels_m), visible_gt_xyz=visible,
                              gt_semantic=gt.semantic)
    arm = arm if arm is not None else ArmModel(cfg.arm, centre)
    # seeded by the planner's name, not the label: GT- and stereo-depth episodes take the same random draws
    loop = _Loop(cfg, planner, camera, centre, episode_views(planner, cfg.views),
                 ReachabilityMemo(arm, cfg.arm.check_reachability), episode_rng(target.plant_id, name, seed, "planner"),
                 completer, episode_fusion(cfg, geometry.instance))
    rng_arm = episode_rng(target.plant_id, name, seed, "arm")
    timing = timing if timing is not None else SystemTimeModel.fit_to_paper(cfg.arm)
    rows: list[dict[str, Any]] = []
    infos: list[dict[str, Any]] = []
    plan_hist: list[float] = []
    motion_hist: list[float] = []
    q = None
    for step in range(loop.n_views):
        t_view = time.perf_counter()
        timings, plan_s, info, predicted = dict.fromkeys(TIMING_KEYS, 0.0), 0.0, {}, None
        if step == 0:
            T, planned = top_down_pose(centre, cfg.radius_m), True
        else:
            T, plan_s, timings, info, predicted = loop.plan(step)
            planned = T is not None
            T = T if planned else loop.poses[-1]
        reachable = loop.reach.truth(T)
        moved = step == 0 or (planned and (reachable or not cfg.arm.check_reachability))
        if not moved:
            T = loop.poses[-1]
        motion_s, ik_ok = 0.0, True
        if moved:
            # view 0 starts the arm at the top-down pose: its move belongs to the per-plant overhead
            sol = arm.ik(T, q_start=q, rng=rng_arm)
            q_new = np.asarray(sol.q_rad, np.float64)
            motion_s = float(arm.move_time_s(q, q_new)) if q is not None else 0.0
            q, ik_ok = q_new, bool(sol.ok)
        pts = camera.capture(T)
        if step == 0 and len(pts) == 0:
            raise InputError(f"plant {target.plant_id}: the top-down view {cfg.radius_m:.2f} m above the plant "
                             "point sees no point of the plant (occluded or outside the image)")
        kept = loop.fused.add_view(pts)
        loop.obstacles.append(camera.other_plants(T))
        # multi-view consistency: the metrics count the voxels the views agree on, as they become kept
        measured = pts if loop.fused.min_views <= 1 else kept
        metrics = tracker.add_view(measured.xyz.astype(np.float64), n_pixels=len(pts))
        loop.poses.append(T)
        if step > 0:     # the time model takes the planning and move leading to views 2 … N
            plan_hist.append(plan_s)
            motion_hist.append(motion_s)
        row = _step_row(target, label, seed, step, T, pts, len(loop.fused), metrics, plan_s, timings, motion_s,
                        timing.episode_s(plan_hist, motion_hist), info)
        row.update({"reachable": bool(reachable), "moved": bool(moved), "ik_ok": ik_ok})
        row["wall_s"] = time.perf_counter() - t_view
        rows.append(row)
        entry = plain_info(info)
        if predicted is not None:
            entry["predicted_points"] = int(np.asarray(predicted).reshape(-1, 3).shape[0])
        infos.append(entry)
        if cfg.stop_early and info.get("stop"):
            break
    summary = summarise(rows, time.perf_counter() - t_start)
    return EpisodeResult(rows, summary, infos, loop.fused.points(), np.stack(loop.poses))


def _step_row(target: TargetPlant, label: str, seed: int, step: int, T: np.ndarray, pts: LabeledPoints,
              fused_points: int, metrics: dict[str, Any], plan_s: float, timings: dict[str, float],
              motion_s: float, system_s: float, info: dict[str, Any]) -> dict[str, Any]:
    """One steps.csv row (the reachability flags and wall time are added by the caller)."""
    split = {k: timings[k] for k in ("completion", "candidates", "hpr")}
    eye, axis = T[:3, 3], T[:3, 2]
    row: dict[str, Any] = {
        "plant": target.plant_id, "species": target.species, "planner": label, "seed": seed, "step": step,
        "cam_x": float(eye[0]), "cam_y": float(eye[1]), "cam_z": float(eye[2]),
        "dir_x": float(axis[0]), "dir_y": float(axis[1]), "dir_z": float(axis[2]),
        "reachable": True, "moved": True, "ik_ok": True, "n_points": len(pts), "fused_points": fused_points,
    }
    row.update({k: (v.item() if isinstance(v, np.generic) else v) for k, v in metrics.items()
                if k not in ("view", "n_pixels")})
    row.update({"plan_s": plan_s, "completion_s": split["completion"], "candidates_s": split["candidates"],
                "hpr_s": split["hpr"], "other_s": max(0.0, plan_s - sum(split.values())), "motion_s": motion_s,
                "system_s": float(system_s)})
    row.update({k: _info_value(info.get(k)) for k in INFO_COLUMNS})
    return row


def summarise(rows: list[dict[str, Any]], wall_s: float) -> dict[str, Any]:
    """One episodes.csv row: identity, final metrics, totals (modelled system time labelled as such)."""
    last = rows[-1]
    metric_keys = [k for k in last if k.startswith(("observed_", "coverage_", "precision_", "fscore_"))]
    eff_keys = [k for k in last if k.startswith("efficiency_")]
    out: dict[str, Any] = {k: last[k] for k in ("plant", "species", "planner", "seed")}
    out["views"] = len(rows)
    out.update({k: last[k] for k in metric_keys})
    for k in eff_keys:   # the paper's mean efficiency over iterations 2 … N (views 1 … N−1 here)
        out[f"{k}_mean"] = float(np.mean([r[k] for r in rows[1:]])) if len(rows) > 1 else ""
    out["unreachable_views"] = sum(1 for r in rows if not r["reachable"])
    out["stayed_views"] = sum(1 for r in rows[1:] if not r["moved"])
    plan = [r["plan_s"] for r in rows[1:]]
    out["plan_s"] = float(np.sum(plan)) if plan else 0.0
    out["plan_s_median"] = float(np.median(plan)) if plan else 0.0
    out["motion_s"] = float(np.sum([r["motion_s"] for r in rows]))
    out["system_s"] = last["system_s"]
    out["system_time"] = SYSTEM_TIME_LABEL
    out["fused_points"] = last["fused_points"]
    out["wall_s"] = float(wall_s)
    return out
