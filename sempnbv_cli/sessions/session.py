"""A robot session: real captures fused into one labelled cloud, and the next view planned for it.

Frames and units (docs/architecture.md): world z up, metres; `T_world_cam` (4,4) float64 maps OpenCV camera
points (x right, y down, z forward) to the world; `K` (3,3) px with pixel centres at (u + 0.5, v + 0.5); depth
(H,W) planar z in metres, 0 = no measurement; disparity (H,W) px = fx·B/z; joints in radians. The robot loop:

    from sempnbv_cli.config.robot import PlanViewConfig
    from sempnbv_cli.sessions.session import Session

    session = Session.open("runs/session")                 # created on first use
    cfg = PlanViewConfig(planner="semp", centre_m=[0.0, 0.0, 0.15])
    for step in range(cfg.views):
        view = session.plan(cfg)                           # step 0: the top-down view above the plant point
        robot.move_joints(view.q_rad)                      # xArm6 IK (None with use_arm off: move to T_world_cam)
        depth_m, labels, mask = robot.capture()            # (H,W) m, (H,W) uint8 organ ids, (H,W) bool target
        session.fuse(view.T_world_cam, K, depth_m=depth_m, semantic=labels, target_mask=mask)
    cloud = session.cloud().points()                       # LabeledPoints, world frame

When no candidate is reachable, `plan` returns the last captured pose with `moved = False` and the loop simply
re-captures there (what `run-nbv` does); with `on_unreachable: raise` it raises NoReachableView instead.

The folder keeps everything needed to rebuild the cloud from scratch:

    session.json      the fusion settings, fixed when the session is created
    manifest.json     the captures and plans, in order; entries are only appended; rewritten atomically
    captures/NNNN/    depth.npy (sensed depth, m), semantic / target_mask / obstacle_mask .npy, the input files
                      copied, capture.json (pose, K, size, baseline, stamp, joints, id): renamed into place whole
    fused.npz         the fusion accumulators over the first `n_captures` captures (a cache of captures/)
    fused.ply         the fused labelled cloud

A kill at any point loses no committed capture and fuses none twice: opening a session adopts a capture
folder that the manifest missed and fuses only the captures the accumulators lack.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sempnbv_cli.config.robot import FuseConfig, PlanViewConfig
from sempnbv_cli.episodes.episode import (
    ReachabilityMemo,
    call_planner,
    episode_rng,
    episode_views,
    plain_info,
    plan_context,
)
from sempnbv_cli.errors import InputError
from sempnbv_cli.fusion.cloud import FusedCloud
from sempnbv_cli.fusion.matchers import stereo_checkpoint, stereo_matcher
from sempnbv_cli.fusion.points import obstacle_points, sensed_depth, target_points
from sempnbv_cli.io.atomic import atomic_path, remove_stale_temps, write_json
from sempnbv_cli.io.manifest import lock_folder
from sempnbv_cli.io.ply import write_points_ply
from sempnbv_cli.planners import make_planner
from sempnbv_cli.planners.base import TIMING_KEYS
from sempnbv_cli.robot.arm import ArmModel
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics
from sempnbv_cli.sensors.samplers import top_down_pose

SCHEMA = "sempnbv.session"
SCHEMA_VERSION = 1
#: The fusion settings a session keeps from its creation (a cloud on one grid).
FIXED_FIELDS = ("fuse_voxel_m", "depth_trunc_m", "instance")
#: The multi-view settings of the fusion (`stereo_filters`), fixed with the grid: the accumulators' view counts
#: depend on them. A session.json without them is a session fused with every voxel kept.
FIXED_FILTER_FIELDS = {"min_views": 1, "consistency_voxel_m": 0.004}
#: Rigid-transform tolerance: |RᵀR − I| and |det R − 1|.
RIGID_TOL = 1e-6


class NoReachableView(InputError):
    """The planner found no reachable camera pose (raised with plan_view.on_unreachable: raise)."""


def check_rigid(T: Any, name: str) -> np.ndarray:
    """T (4,4) float64 if it is a rigid transform (finite, rotation block orthonormal with det +1, last row
    0 0 0 1), else an InputError naming `name`."""
    try:
        T = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a 4 × 4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"{name}: expected a finite 4 × 4 pose T_world_cam, got shape {T.shape}")
    R = T[:3, :3]
    if (np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL or abs(np.linalg.det(R) - 1.0) > RIGID_TOL
            or np.abs(T[3] - [0, 0, 0, 1]).max() > RIGID_TOL):
        raise InputError(f"{name}: not a rigid transform (the rotation must be orthonormal with det +1 and the "
                         "last row 0 0 0 1)")
    return T


@dataclass
class FuseResult:
    """What `fuse` did: the capture's index, whether it was already the session's last capture (a retried call:
    nothing written), the voxels it added and the cloud's size."""

    index: int
    duplicate: bool
    new_voxels: int
    n_points: int
    fused_points: int


@dataclass
class PlanView:
    """The next view. T_world_cam (4,4) is where to capture next (the last pose when `moved` is False);
    camera_xyz_m the camera centre, look_at_m the point on the optical axis nearest the plant point; q_rad (6,)
    the xArm6 joints (None without the arm), ik_ok, move_time_s (modelled) from the last capture's joints."""

    step: int
    planner: str
    T_world_cam: np.ndarray
    centre_m: np.ndarray
    planned: bool
    reachable: bool
    moved: bool
    q_rad: np.ndarray | None
    ik_ok: bool | None
    move_time_s: float
    plan_s: float
    timings_s: dict[str, float]
    info: dict[str, Any]
    predicted_xyz: np.ndarray | None = None

    @property
    def camera_xyz_m(self) -> np.ndarray:
        return self.T_world_cam[:3, 3].copy()

    @property
    def look_at_m(self) -> np.ndarray:
        eye, axis = self.T_world_cam[:3, 3], self.T_world_cam[:3, 2]
        return eye + axis * max(0.0, float(np.dot(self.centre_m - eye, axis)))

    def to_json(self) -> dict[str, Any]:
        return {"step": self.step, "planner": self.planner, "T_world_cam": self.T_world_cam.tolist(),
                "camera_xyz_m": self.camera_xyz_m.tolist(), "look_at_m": self.look_at_m.tolist(),
                "centre_m": self.centre_m.tolist(), "planned": self.planned, "reachable": self.reachable,
                "moved": self.moved, "q_rad": None if self.q_rad is None else self.q_rad.tolist(),
                "ik_ok": self.ik_ok, "move_time_s": self.move_time_s, "move_time": "modelled",
                "plan_s": self.plan_s, "timings_s": self.timings_s, "info": self.info,
                "predicted_points": 0 if self.predicted_xyz is None else len(self.predicted_xyz)}

    def write(self, out_json: str | Path) -> list[Path]:
        """next_view.json at `out_json` and, when the planner predicts, the predicted cloud beside it
        (`<stem>_predicted.ply`). Returns the files written."""
        out = Path(out_json)
        written = [write_json(out, self.to_json())]
        if self.predicted_xyz is not None:
            from sempnbv_cli.geometry.types import LabeledPoints

            xyz = np.asarray(self.predicted_xyz, np.float32).reshape(-1, 3)
            pts = LabeledPoints(xyz, np.zeros(len(xyz), np.uint8), np.zeros(len(xyz), np.uint16))
            written.append(write_points_ply(out.with_name(f"{out.stem}_predicted.ply"), pts,
                                            {"planner": self.planner, "step": str(self.step)}))
        return written


@dataclass
class _State:
    """The fused cloud over the first n captures and their obstacle points (one (N,3) array per capture)."""

    cloud: FusedCloud
    obstacles: list[np.ndarray] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.obstacles)


class Session:
    """A session folder (see the module docstring). Use `Session.open`."""

    def __init__(self, root: Path, cfg: FuseConfig) -> None:
        self.root, self.cfg = root, cfg
        self.manifest: dict[str, Any] = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "captures": [],
                                         "plans": []}
        self._state: _State | None = None
        self._matchers: dict[tuple, Any] = {}

    # --- opening and recovery ------------------------------------------------------------------------------
    @classmethod
    def open(cls, root: str | Path, cfg: FuseConfig | None = None) -> Session:
        """Open (or create) the session at `root`, finishing what a killed command left: temporaries removed,
        a committed capture that the manifest missed adopted, the captures the cloud lacks fused (once).
        `cfg` gives the camera and matcher; its fusion grid must be the session's (InputError otherwise)."""
        root = Path(root)
        meta_path = root / "session.json"
        meta = _read_json(meta_path) if meta_path.is_file() else None
        # what the session was created with; a session.json from before multi-view fusion kept every voxel
        recorded = {**FIXED_FILTER_FIELDS, **meta} if meta is not None else None
        if cfg is None:
            cfg = FuseConfig()
            if recorded is not None:
                filters = cfg.stereo_filters.model_copy(update={k: recorded[k] for k in FIXED_FILTER_FIELDS})
                cfg = FuseConfig(**{k: recorded[k] for k in FIXED_FIELDS}, stereo_filters=filters)
        if recorded is not None:
            fixed = fusion_settings(cfg)
            for k, value in fixed.items():
                if k == "consistency_voxel_m" and fixed["min_views"] == 1:
                    continue            # no cell is counted while every voxel is kept (min_views agreed above)
                if recorded.get(k) != value:
                    raise InputError(f"{meta_path}: the session was created with {k} = {recorded.get(k)}, "
                                     f"not {value}; use another session folder")
        session = cls(root, cfg)
        if meta is None:
            return session       # nothing on disk yet: the first fuse creates the folder
        with session._locked():
            session._recover()
        return session

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        fd = lock_folder(self.root)
        try:
            yield
        finally:
            os.close(fd)

    def _recover(self) -> None:
        captures = self.root / "captures"
        if captures.is_dir():
            for tmp in captures.glob(".*.tmp"):
                shutil.rmtree(tmp, ignore_errors=True)
        remove_stale_temps(self.root)
        path = self.root / "manifest.json"
        if path.is_file():
            self.manifest = _read_json(path)
            if self.manifest.get("schema") != SCHEMA:
                raise InputError(f"{path}: not a sempnbv session manifest")
        adopted = False
        while (captures / f"{len(self.manifest['captures']):04d}" / "capture.json").is_file():
            rec = _read_json(captures / f"{len(self.manifest['captures']):04d}" / "capture.json")
            self.manifest["captures"].append(_manifest_entry(rec))
            adopted = True
        if adopted:
            write_json(path, self.manifest)
        state = self._load_state()
        if state.n < len(self.manifest["captures"]):
            self._catch_up(state)

    def _new_cloud(self, state: dict[str, np.ndarray] | None = None) -> FusedCloud:
        """An empty fused cloud on the session's grid and multi-view settings, or the one `state` saved."""
        fixed = fusion_settings(self.cfg)
        args = (fixed["fuse_voxel_m"], fixed["instance"])
        kwargs = {"min_views": fixed["min_views"], "consistency_voxel_m": fixed["consistency_voxel_m"]}
        return FusedCloud(*args, **kwargs) if state is None else FusedCloud.from_state(*args, state, **kwargs)

    def _load_state(self) -> _State:
        state = _State(self._new_cloud())
        path = self.root / "fused.npz"
        if path.is_file():
            with np.load(path) as z:
                state.cloud = self._new_cloud(z)
                counts = z["obstacle_counts"]
                state.obstacles = np.split(z["obstacles"], np.cumsum(counts)[:-1]) if len(counts) else []
        self._state = state
        return state

    def _catch_up(self, state: _State) -> None:
        """Fuse the stored captures the accumulators lack, in order, and save the cloud."""
        for entry in self.manifest["captures"][state.n:]:
            pts, obstacles = self._stored_points(entry["dir"])
            state.cloud.add(pts)
            state.obstacles.append(obstacles)
        self._save_state(state)

    def rebuild(self) -> FusedCloud:
        """The fused cloud rebuilt from scratch from captures/ (and saved): the same bits as the incremental one."""
        with self._locked():
            state = _State(self._new_cloud())
            self._catch_up(state)
            self._state = state
        return state.cloud

    # --- fusing -------------------------------------------------------------------------------------------
    @property
    def n_captures(self) -> int:
        return len(self.manifest["captures"])

    def poses(self) -> list[np.ndarray]:
        """The captured T_world_cam (4,4), in order."""
        return [np.asarray(e["T_world_cam"], np.float64) for e in self.manifest["captures"]]

    def cloud(self) -> FusedCloud:
        """The fused cloud (do not modify it)."""
        return (self._state or self._load_state()).cloud

    def fuse(self, T_world_cam: Any, K: Any, *, depth_m: Any = None, disparity_px: Any = None, left: Any = None,
             right: Any = None, semantic: Any = None, target_mask: Any = None, obstacle_mask: Any = None,
             stamp_s: float | None = None, q_rad: Any = None, names: dict[str, str] | None = None,
             files: dict[str, str | Path] | None = None) -> FuseResult:
        """Fuse one capture: depth (H,W) m, or disparity (H,W) px, or a rectified pair left/right (H,W,3)
        uint8 (matched with cfg.stereo); semantic (H,W) organ ids (default 0); target_mask (H,W) bool (default:
        every pixel); obstacle_mask (H,W) bool, the neighbouring plants (planners' obstacles); q_rad (6,) the
        arm's joints (default: those `plan` gave for this pose). `names` maps an argument to the file it came
        from (for errors); `files` are input files copied into the capture folder. Everything is checked before
        anything is written; a call repeating the last capture is a no-op (a retried command)."""
        names = names or {}
        cap = check_capture(T_world_cam, K, dict(depth_m=depth_m, disparity_px=disparity_px, left=left,
                                                   right=right, semantic=semantic, target_mask=target_mask,
                                                   obstacle_mask=obstacle_mask), names)
        depth = self._depth(cap)
        arrays = {"depth": depth, "semantic": cap["semantic"], "target_mask": cap["target_mask"],
                  "obstacle_mask": cap["obstacle_mask"]}
        arrays = {k: v for k, v in arrays.items() if v is not None}
        capture_id = _capture_id(cap["T"], cap["K"], arrays)
        self.root.mkdir(parents=True, exist_ok=True)
        with self._locked(), self._reload_on_error():
            self._recover_if_new()
            state = self._state or self._load_state()
            if self._is_retry(capture_id):
                return FuseResult(self.n_captures - 1, True, 0, 0, len(state.cloud))
            pts, obstacles = _points(arrays, cap["T"], cap["K"])
            index = self.n_captures
            q = self._joints_for(cap["T"], q_rad)
            record = {"index": index, "id": capture_id, "dir": f"captures/{index:04d}",
                      "T_world_cam": cap["T"].tolist(), "K": cap["K"].tolist(), "width_px": depth.shape[1],
                      "height_px": depth.shape[0], "baseline_m": self.cfg.baseline_m, "stamp_s": stamp_s,
                      "q_rad": q, "inputs": {k: str(v) for k, v in (files or {}).items()},
                      "source": cap["source"]}
            self._write_capture(index, arrays, files or {}, record)
            self.manifest["captures"].append(_manifest_entry(record))
            write_json(self.root / "manifest.json", self.manifest)
            new = state.cloud.add(pts)
            state.obstacles.append(obstacles)
            self._save_state(state)
        return FuseResult(index, False, new, len(pts), len(state.cloud))

    @contextlib.contextmanager
    def _reload_on_error(self) -> Iterator[None]:
        """After an error half-way through a write, reload the folder as a fresh open would (a kill skips this;
        the next open does it)."""
        try:
            yield
        except Exception:
            self.manifest = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "captures": [], "plans": []}
            self._state = None
            with contextlib.suppress(Exception):
                self._recover()
            raise

    def _recover_if_new(self) -> None:
        """First write into a folder: record the fusion settings (a later open checks them)."""
        meta = self.root / "session.json"
        if not meta.is_file():
            write_json(meta, {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, **fusion_settings(self.cfg)})

    def _is_retry(self, capture_id: str) -> bool:
        """Is this the last capture again, with no plan since that asked to stay and re-capture?"""
        caps = self.manifest["captures"]
        if not caps or caps[-1]["id"] != capture_id:
            return False
        stay = [p for p in self.manifest["plans"] if p["step"] == len(caps) and not p["moved"]]
        return not stay

    def _joints_for(self, T: np.ndarray, q_rad: Any) -> list[float] | None:
        if q_rad is not None:
            q = np.asarray(q_rad, np.float64).reshape(-1)
            if q.shape != (6,) or not np.isfinite(q).all():
                raise InputError("q_rad: expected 6 finite joint angles (rad)")
            return q.tolist()
        for p in reversed(self.manifest["plans"]):
            if p["step"] == self.n_captures and p.get("q_rad") is not None and np.array_equal(
                    np.asarray(p["T_world_cam"]), T):
                return p["q_rad"]
        return None

    def _depth(self, cap: dict[str, Any]) -> np.ndarray:
        """The sensed depth (H,W) float32 m of a checked capture: as given (no measurement where not finite or
        ≤ 0), from the disparity, or from the stereo matcher; 0 beyond depth_trunc_m."""
        fx, trunc = float(cap["K"][0, 0]), self.cfg.depth_trunc_m
        if cap["depth_m"] is not None:
            depth = np.asarray(cap["depth_m"], np.float32).copy()
            depth[~np.isfinite(depth) | (depth < 0)] = 0.0
            depth[depth > trunc] = 0.0
            return depth
        if cap["disparity_px"] is not None:
            return sensed_depth(cap["disparity_px"], fx, self.cfg.baseline_m, trunc)
        key = (self.cfg.stereo, fx, self.cfg.baseline_m)
        if key not in self._matchers:
            ckpt = stereo_checkpoint(self.cfg.stereo_ckpt, "fuse.stereo_ckpt") if self.cfg.stereo == "net" else None
            self._matchers[key] = stereo_matcher(self.cfg.stereo, fx, self.cfg.baseline_m, ckpt, self.cfg.device,
                                                 self.cfg.stereo_filters, self.cfg.sgbm)
        return sensed_depth(self._matchers[key](cap["left"], cap["right"]), fx, self.cfg.baseline_m, trunc)


    def _write_capture(self, index: int, arrays: dict[str, np.ndarray], files: dict[str, str | Path],
                       record: dict[str, Any]) -> None:
        """captures/NNNN/ written in a temporary folder, then renamed into place whole."""
        captures = self.root / "captures"
        captures.mkdir(parents=True, exist_ok=True)
        final = captures / f"{index:04d}"
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=captures))
        try:
            for name, a in arrays.items():
                np.save(tmp / f"{name}.npy", a)
            for name, src in files.items():
                shutil.copyfile(src, tmp / f"input_{name}{Path(src).suffix}")
            (tmp / "capture.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
            os.rename(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def _stored_points(self, rel_dir: str) -> tuple[Any, np.ndarray]:
        folder = self.root / rel_dir
        rec = _read_json(folder / "capture.json")
        arrays = {p.stem: np.load(p) for p in folder.glob("*.npy")}
        if "depth" not in arrays:
            raise InputError(f"{folder}: the capture has no depth.npy")
        return _points(arrays, np.asarray(rec["T_world_cam"], np.float64), np.asarray(rec["K"], np.float64))

    def _save_state(self, state: _State) -> None:
        """fused.ply, then fused.npz (whose n_captures is what a later open trusts), both atomically."""
        write_points_ply(self.root / "fused.ply", state.cloud.points(), {"captures": str(state.n)})
        obstacles = np.vstack(state.obstacles) if state.obstacles else np.zeros((0, 3))
        with atomic_path(self.root / "fused.npz") as tmp, open(tmp, "wb") as f:
            np.savez(f, **state.cloud.state(), obstacles=obstacles,
                     obstacle_counts=np.array([len(o) for o in state.obstacles], np.int64))
        self._state = state

    # --- planning -----------------------------------------------------------------------------------------
    def plan(self, cfg: PlanViewConfig, completer: Any | None = None) -> PlanView:
        """The next view after the captures so far, by the same planner objects and PlanContext as `run-nbv`
        (step 0: the top-down view `radius_m` above the plant point). The plan is recorded in the manifest:
        the planner's random stream continues from the previous step's plan, so replaying a simulated episode
        gives its poses. `completer`: a loaded Completer (default: from cfg.ckpt, loaded per call)."""
        planner = make_planner(cfg.planner, cfg.options)
        if getattr(planner, "needs_ground_truth", False):
            raise InputError(f"plan_view.planner {cfg.planner!r}: needs the plant's ground truth (simulation "
                             "only)")
        with self._locked() if self.root.is_dir() else contextlib.nullcontext():
            step, poses = self.n_captures, self.poses()
            centre = self._centre(cfg)
            arm = ArmModel(cfg.arm, centre) if cfg.use_arm else None
            reach = ReachabilityMemo(arm, cfg.arm.check_reachability) if arm is not None else (lambda _T: True)
            n_views = episode_views(planner, cfg.views)
            rng_state = None
            if step == 0:
                T, plan_s, timings, info, predicted = (top_down_pose(centre, cfg.radius_m), 0.0,
                                                       dict.fromkeys(TIMING_KEYS, 0.0), {"view": "top-down"}, None)
            else:
                if step >= n_views:
                    raise InputError(f"{self.root}: {step} captures; the acquisition of {n_views} views "
                                     f"(plan_view.views, or {planner.name}'s own count) is complete")
                rng = self._planner_rng(cfg, planner.name, step)
                ctx = plan_context(planner, step, n_views, centre, cfg.radius_m, self.cloud().observed(), poses,
                                   reach, rng, cfg.options, completer or plan_completer(planner, cfg),
                                   self._intrinsics(), (self._state or self._load_state()).obstacles,
                                   threads=cfg.threads)
                T, plan_s, timings, info, predicted = call_planner(planner, ctx)
                rng_state = rng.bit_generator.state
            view = self._view(cfg, planner.name, step, centre, T, arm, reach, poses, plan_s, timings, info,
                              predicted)
            self._record_plan(cfg, view, rng_state)
        if not view.moved and cfg.on_unreachable == "raise":
            raise NoReachableView(f"{self.root}: step {step}: {planner.name} found no reachable camera pose")
        return view

    def _view(self, cfg: PlanViewConfig, name: str, step: int, centre: np.ndarray, T: np.ndarray | None,
              arm: ArmModel | None, reach: Any, poses: list[np.ndarray], plan_s: float, timings: dict,
              info: dict, predicted: Any) -> PlanView:
        """The PlanView of a planner's answer, with run-nbv's rule: no pose, or an unreachable one, stays put."""
        planned = T is not None
        T = T if planned else poses[-1]
        reachable = bool(reach.truth(T)) if arm is not None else True
        moved = step == 0 or (planned and (reachable or not cfg.arm.check_reachability))
        T = T if moved else poses[-1]
        q, ik_ok, move_s = None, None, 0.0
        if arm is not None:
            q_start = self._last_joints(arm)
            if moved:
                sol = arm.ik(T, q_start=q_start, rng=episode_rng(cfg.plant_id, name, cfg.seed, "arm"))
                q, ik_ok = np.asarray(sol.q_rad, np.float64), bool(sol.ok)
                move_s = float(arm.move_time_s(q_start, q)) if q_start is not None else 0.0
            else:
                q, ik_ok = q_start, True
        pred = None if predicted is None else np.asarray(predicted, np.float64).reshape(-1, 3)
        return PlanView(step, name, np.asarray(T, np.float64), centre, planned, reachable, moved, q, ik_ok,
                        move_s, plan_s, {k: float(v) for k, v in timings.items()}, plain_info(info), pred)

    def _last_joints(self, arm: ArmModel) -> np.ndarray | None:
        """The joints of the last capture: recorded, else IK of its pose from home (None before any capture)."""
        if not self.manifest["captures"]:
            return None
        entry = self.manifest["captures"][-1]
        if entry.get("q_rad") is not None:
            return np.asarray(entry["q_rad"], np.float64)
        return np.asarray(arm.ik(np.asarray(entry["T_world_cam"], np.float64)).q_rad, np.float64)

    def _centre(self, cfg: PlanViewConfig) -> np.ndarray:
        if cfg.centre_m is not None:
            return np.asarray(cfg.centre_m, np.float64)
        pts = self.cloud().observed()
        if len(pts) == 0:
            raise InputError("plan_view.centre_m: the plant point is needed while the session's cloud is empty")
        return 0.5 * (pts.xyz.min(axis=0) + pts.xyz.max(axis=0)).astype(np.float64)

    def _intrinsics(self) -> CameraIntrinsics:
        rec = _read_json(self.root / self.manifest["captures"][-1]["dir"] / "capture.json")
        return CameraIntrinsics.from_K(np.asarray(rec["K"]), rec["width_px"], rec["height_px"])

    def _planner_rng(self, cfg: PlanViewConfig, name: str, step: int) -> np.random.Generator:
        """The planner's stream of run-nbv's episode (plant_id, planner, seed), continued from the latest plan
        of the previous step (fresh when there is none)."""
        rng = episode_rng(cfg.plant_id, name, cfg.seed, "planner")
        for p in reversed(self.manifest["plans"]):
            if (p["step"] == step - 1 and p.get("rng_state") and p["planner"] == name
                    and p["plant_id"] == cfg.plant_id and p["seed"] == cfg.seed):
                rng.bit_generator.state = p["rng_state"]
                break
        return rng

    def _record_plan(self, cfg: PlanViewConfig, view: PlanView, rng_state: dict | None) -> None:
        if not self.root.is_dir():
            return           # a plan before the first capture of a new folder: nothing to continue from
        self.manifest["plans"].append({
            "step": view.step, "planner": view.planner, "plant_id": cfg.plant_id, "seed": cfg.seed,
            "T_world_cam": view.T_world_cam.tolist(), "planned": view.planned, "moved": view.moved,
            "q_rad": None if view.q_rad is None else view.q_rad.tolist(), "rng_state": rng_state})
        write_json(self.root / "manifest.json", self.manifest)


# --- helpers ----------------------------------------------------------------------------------------------

def fusion_settings(cfg: FuseConfig) -> dict[str, Any]:
    """What a session fixes when it is created: the grid (`FIXED_FIELDS`) and the multi-view agreement that
    applies to every capture (`stereo_filters.min_views`, 1 when the filters are off; a robot's depth is always
    sensed, so, unlike in `run-nbv`, no capture is exempt)."""
    f = cfg.stereo_filters
    return {**{k: getattr(cfg, k) for k in FIXED_FIELDS}, "min_views": f.min_views if f.enabled else 1,
            "consistency_voxel_m": f.consistency_voxel_m}


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: unreadable session file ({e})") from None


def _manifest_entry(rec: dict[str, Any]) -> dict[str, Any]:
    return {k: rec[k] for k in ("index", "id", "dir", "T_world_cam", "stamp_s", "q_rad")}


def _capture_id(T: np.ndarray, K: np.ndarray, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(np.ascontiguousarray(T).tobytes() + np.ascontiguousarray(K).tobytes())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def _points(arrays: dict[str, np.ndarray], T: np.ndarray, K: np.ndarray) -> tuple[Any, np.ndarray]:
    """The capture's target points (LabeledPoints) and obstacle points (N,3), by the episodes' functions."""
    depth = arrays["depth"]
    mask = arrays.get("target_mask")
    mask = np.ones(depth.shape, bool) if mask is None else mask
    pts = target_points(depth, K, T, mask, arrays.get("semantic"))
    obstacle = arrays.get("obstacle_mask")
    return pts, (np.zeros((0, 3)) if obstacle is None else obstacle_points(depth, K, T, obstacle))


def check_capture(T: Any, K: Any, images: dict[str, Any], names: dict[str, str]) -> dict[str, Any]:
    """Validate one capture's inputs (nothing written yet): a rigid pose, K, one depth source, one image size,
    a non-empty target mask. Returns T, K, the images as arrays and `source`."""
    label = {k: names.get(k, k) for k in (*images, "T_world_cam", "K")}
    T = check_rigid(T, label["T_world_cam"])
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{label['K']}: expected a 3 × 3 camera matrix with fx, fy > 0")
    arr = {k: None if v is None else np.asarray(v) for k, v in images.items()}
    sources = [s for s in ("depth_m", "disparity_px", "left") if arr[s] is not None]
    if arr["left"] is not None and arr["right"] is None or arr["right"] is not None and arr["left"] is None:
        raise InputError(f"{label['right' if arr['left'] is not None else 'left']}: a stereo pair needs both "
                         "the left and the right image")
    if len(sources) != 1:
        raise InputError("a capture needs exactly one of a depth image, a disparity image or a left/right pair "
                         f"(got {', '.join(label[s] for s in sources) or 'none'})")
    ref = sources[0]
    shape = arr[ref].shape[:2]
    for k, a in arr.items():
        if a is None:
            continue
        want = 3 if k in ("left", "right") else 2
        if a.ndim != want or a.shape[:2] != shape:
            raise InputError(f"{label[k]}: image of shape {a.shape}, expected {shape} like {label[ref]}"
                             + (" × 3 (RGB)" if want == 3 else ""))
    for k in ("target_mask", "obstacle_mask"):
        if arr[k] is not None:
            arr[k] = arr[k].astype(bool)
    if arr["target_mask"] is not None and not arr["target_mask"].any():
        raise InputError(f"{label['target_mask']}: the target mask is empty (no pixel of the plant)")
    if arr["semantic"] is not None:
        arr["semantic"] = arr["semantic"].astype(np.uint8)
    return {"T": T, "K": K, **arr, "source": ref}


def plan_completer(planner: Any, cfg: PlanViewConfig) -> Any | None:
    """The completion a planner needs (model: cfg.ckpt or the shipped checkpoint; none: the observed cloud)."""
    if not getattr(planner, "needs_completer", False):
        return None
    mode = planner.completer_mode
    if mode == "truth":
        raise InputError(f"plan_view.options.completer: {planner.name} asks for the true surface, which only "
                         "the simulation has; use model or none")
    from sempnbv_cli.episodes.runner import DEFAULT_CKPT
    from sempnbv_cli.planners.completers import make_completer

    path = Path(cfg.ckpt) if cfg.ckpt else DEFAULT_CKPT
    if mode == "model" and not path.is_file():
        raise InputError(f"plan_view.ckpt: completion checkpoint {path} not found (needed by {planner.name})")
    return make_completer(mode, path, cfg.device, cfg.threads, None)


def read_pose_file(path: str | Path) -> np.ndarray:
    """T_world_cam (4,4) from a `.npy`, a text file of 16 numbers, or a JSON list or object with `T_world_cam`
    (a `next_view.json` or an exported `pose.json`); checked to be rigid, errors name the file."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: pose file not found")
    try:
        if p.suffix.lower() == ".npy":
            T = np.load(p, allow_pickle=False)
        elif p.suffix.lower() == ".json":
            d = json.loads(p.read_text(encoding="utf-8"))
            T = d.get("T_world_cam") if isinstance(d, dict) else d
            if T is None:
                raise InputError(f"{p}: no T_world_cam in this JSON object")
        else:
            T = np.loadtxt(p, dtype=np.float64).reshape(4, 4)
    except (ValueError, OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{p}: not a readable 4 × 4 pose ({e})") from None
    return check_rigid(T, str(p))


def fuse_intrinsics(cfg: FuseConfig, width_px: int, height_px: int) -> CameraIntrinsics:
    """The camera of a capture of (height_px, width_px): fx, fy, cx, cy when the config gives them (all four),
    else its preset at that size."""
    given = [cfg.fx, cfg.fy, cfg.cx, cfg.cy]
    if any(v is not None for v in given):
        if any(v is None for v in given):
            raise InputError("fuse.fx, fy, cx, cy: give all four or none (then the camera preset is used)")
        return CameraIntrinsics(int(width_px), int(height_px), *(float(v) for v in given))
    from sempnbv_cli.sensors.intrinsics import intrinsics_preset

    try:
        return intrinsics_preset(cfg.camera, width_px, height_px)
    except ValueError as e:
        raise InputError(f"fuse.camera = {cfg.camera!r}: {e}") from None
