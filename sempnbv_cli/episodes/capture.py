"""The episode's sensor: render a view of the scene and keep the target plant's points.

Depth source `gt` is the raycast renderer's planar depth (truncated at `depth_trunc_m`), i.e. the simulator's
ground-truth depth the authors used. `sgbm` and `net` render the stereo RGB pair (with sensor noise drawn
from a generator seeded by the pose) and take depth = fx·B/d from the disparity that OpenCV SGBM or the
learned stereo network estimates, after the per-pixel filters of `nbv.stereo_filters` (left-right
consistency, the network's confidence, flying pixels; sensors.depth_filters). In every case the target is
segmented by the renderer's instance ids, as the paper takes its 2-D segmentation from a separate model (their
per-colour masks). The ground-truth capture (`capture_gt`) stays available for what measures rather than
senses: the visibility pass behind `coverage_visible_*` and the oracle's probe. Captures are memoised by pose.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sempnbv_cli.config.nbv import NBVConfig, StereoFilters
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.geometry.backproject import backproject_depth
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.models.stereo.predict_io import DEFAULT_STEREO_CKPT
from sempnbv_cli.render.backends import make_renderer
from sempnbv_cli.sensors.depth_filters import trusted_disparity
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics, intrinsics_preset
from sempnbv_cli.sensors.stereo import depth_from_disparity

#: A stereo matcher: (left (H,W,3) uint8, right (H,W,3) uint8) → left-view disparity (H,W) float px, NaN or
#: ≤ 0 where it has none.
DisparityFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def check_depth_source(cfg: NBVConfig) -> None:
    """Fail early, before any episode runs, when the stereo model of `depth_source: net` cannot be loaded."""
    if cfg.depth_source == "net":
        make_disparity_fn(cfg)


def make_disparity_fn(cfg: NBVConfig) -> DisparityFn | None:
    """The stereo matcher of `cfg.depth_source` (None for `gt`): SGBM with the camera's fx and the rig's
    baseline, or the learned network from `cfg.stereo_ckpt` (default: the shipped model), followed by the
    per-pixel filters of `cfg.stereo_filters` (sensors.depth_filters) when they are enabled."""
    if cfg.depth_source == "gt":
        return None
    from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M

    ckpt = stereo_checkpoint(cfg.stereo_ckpt, "nbv.stereo_ckpt") if cfg.depth_source == "net" else None
    return make_matcher(cfg.depth_source, episode_intrinsics(cfg).fx, STEREO_BASELINE_M, ckpt, cfg.device,
                        cfg.stereo_filters)


def make_matcher(kind: str, fx_px: float, baseline_m: float, stereo_ckpt: str | None, device: str,
                 filters: StereoFilters | None = None) -> DisparityFn:
    """The stereo matcher `sgbm` (OpenCV SGBM for this fx and baseline) or `net` (the network of stereo_ckpt),
    followed by the per-pixel `filters` (sensors.depth_filters) when given and enabled."""
    enabled = filters is not None and filters.enabled
    matcher = _raw_matcher(kind, fx_px, baseline_m, stereo_ckpt, device,
                           filters.net_max_spread_px if enabled else 0.0)
    if not enabled:
        return matcher

    def filtered(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return trusted_disparity(matcher, left, right, filters.lr_max_diff_px, filters.flying_max_rel_step,
                                 filters.flying_radius_px)
    return filtered


def _raw_matcher(kind: str, fx_px: float, baseline_m: float, stereo_ckpt: str | None, device: str,
                 net_max_spread_px: float) -> DisparityFn:
    """The matcher alone; the network drops its ambiguous pixels itself when `net_max_spread_px` > 0."""
    if kind == "sgbm":
        from sempnbv_cli.models.stereo.sgbm import SGBMConfig, sgbm_disparity

        sgbm_cfg = SGBMConfig()

        def sgbm(left: np.ndarray, right: np.ndarray) -> np.ndarray:
            return sgbm_disparity(left, right, sgbm_cfg, fx_px=fx_px, baseline_m=baseline_m)
        return sgbm
    from sempnbv_cli.models.stereo.inference import load_stereo_predictor

    predictor = load_stereo_predictor(stereo_ckpt, device)
    if net_max_spread_px <= 0:
        return predictor.predict

    def confident(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        disparity, spread = predictor.predict_with_spread(left, right)
        return np.where(spread <= net_max_spread_px, disparity, np.nan).astype(np.float32)
    return confident


def stereo_checkpoint(stereo_ckpt: str | None, field: str) -> str:
    """The stereo checkpoint of config field `field` (its value `stereo_ckpt`), or the shipped
    `data/models/stereo_tiny.pt`; a ConfigError naming the field and the file if absent."""
    path = Path(stereo_ckpt) if stereo_ckpt else DEFAULT_STEREO_CKPT
    if not path.is_file():
        raise ConfigError(f"{field}: no stereo checkpoint at {path}; train one with "
                          "`make train-default-stereo` or pass --stereo-ckpt")
    return str(path)


def _pose_seed(seed: int, T_world_cam: np.ndarray) -> int:
    """A seed from (episode seed, pose bytes): the same view always gets the same sensor noise."""
    digest = hashlib.sha256(np.ascontiguousarray(T_world_cam, dtype=np.float64).tobytes()).digest()
    return int.from_bytes(digest[:8], "little") ^ int(seed)


def episode_intrinsics(cfg: NBVConfig) -> CameraIntrinsics:
    """The episode camera (preset at the configured resolution); a bad preset name is a ConfigError."""
    try:
        return intrinsics_preset(cfg.camera, cfg.width_px, cfg.height_px)
    except ValueError as e:
        raise ConfigError(f"nbv.camera = {cfg.camera!r}: {e}") from None


class TargetCamera:
    """Renders views of fixed scene parts and returns the target instance's world-frame points.

    parts: objects with `.mesh` and `.instance` (scenes.build.ScenePart); threads: Embree threads;
    disparity_fn: the stereo matcher that senses depth (None: ground-truth depth); noise_seed: seeds the
    stereo images' sensor noise together with the pose."""

    def __init__(self, parts, target_instance: int, intrinsics: CameraIntrinsics, depth_trunc_m: float,
                 threads: int = 1, disparity_fn: DisparityFn | None = None, noise_seed: int = 0) -> None:
        self.renderer = make_renderer([p.mesh for p in parts], [p.instance for p in parts], "raycast",
                                      nthreads=int(threads), max_depth_m=float(depth_trunc_m))
        self.instance = int(target_instance)
        self._plant_meshes = [p.mesh for p in parts if p.instance > 0]
        self.intrinsics = intrinsics
        self.depth_trunc_m = float(depth_trunc_m)
        self.disparity_fn = disparity_fn
        self.noise_seed = int(noise_seed)
        self._memo: dict[bytes, LabeledPoints] = {}
        self._memo_gt: dict[bytes, LabeledPoints] = {}
        #: per pose: the other plants' points of the sensed view (the planners' obstacles)
        self._memo_others: dict[bytes, np.ndarray] = {}
        self._clearance_scene = None

    @staticmethod
    def _key(T_world_cam: np.ndarray) -> bytes:
        return np.ascontiguousarray(T_world_cam, dtype=np.float64).tobytes()

    def capture_gt(self, T_world_cam: np.ndarray) -> LabeledPoints:
        """Target points (N,) world frame of the view at T_world_cam (4,4) with ground-truth depth: semantic
        labels, the instance id. Rendered once per distinct pose; the returned cloud must not be modified."""
        key = self._key(T_world_cam)
        pts = self._memo_gt.get(key)
        if pts is None:
            frame = self.renderer.render(np.asarray(T_world_cam, np.float64), self.intrinsics, rgb=False)
            pts = target_points(frame.depth, frame.K, frame.T_world_cam, frame.instance == self.instance,
                                frame.semantic, frame.instance)
            self._memo_gt[key] = pts
            if self.disparity_fn is None:
                self._memo_others[key] = _other_plants(frame, self.instance)
        return pts

    def capture(self, T_world_cam: np.ndarray) -> LabeledPoints:
        """What the sensor measures of the target at T_world_cam (4,4): `capture_gt` for ground-truth depth,
        else the points of the stereo depth on the target's pixels (labels from the renderer). Memoised."""
        if self.disparity_fn is None:
            return self.capture_gt(T_world_cam)
        key = self._key(T_world_cam)
        pts = self._memo.get(key)
        if pts is None:
            frame = self.stereo_frame(T_world_cam)
            disparity = self.disparity_fn(frame.rgb_left, frame.rgb_right)
            depth = sensed_depth(disparity, float(frame.K[0, 0]), frame.baseline_m, self.depth_trunc_m)
            sensed = dataclasses.replace(frame, depth=depth)
            pts = target_points(depth, frame.K, frame.T_world_cam, frame.instance == self.instance,
                                frame.semantic, frame.instance)
            self._memo[key] = pts
            self._memo_others[key] = _other_plants(sensed, self.instance)
        return pts

    def stereo_frame(self, T_world_cam: np.ndarray):
        """The rendered stereo pair (RenderedFrame with rgb_left / rgb_right) of the view at T_world_cam (4,4), with
        the pose-seeded sensor noise: the images that `capture` matches."""
        T = np.asarray(T_world_cam, np.float64)
        return self.renderer.render(T, self.intrinsics, rgb=True,
                                    rng=np.random.default_rng(_pose_seed(self.noise_seed, T)))

    def other_plants(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The neighbouring plants' points (N,3) float64 world, 5 mm voxels, that the sensor measured in the view
        at T_world_cam (captured first): what a planner knows of the obstacles around the target."""
        key = self._key(T_world_cam)
        if key not in self._memo_others:
            self.capture(T_world_cam)
        return self._memo_others[key]

    def mesh_clearance_m(self, eyes_xyz: np.ndarray) -> np.ndarray:
        """Exact distance (K,) float64 m from each point (K,3) to the nearest plant surface of the scene (the
        target and its neighbours, not the ground or pots): the true-geometry clearance of the oracle."""
        import open3d as o3d

        if self._clearance_scene is None:
            scene = o3d.t.geometry.RaycastingScene()
            for mesh in self._plant_meshes:
                plant = mesh.faces[mesh.face_labels > 0]
                if len(plant):
                    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                        o3d.core.Tensor(plant.astype(np.uint32)))
            self._clearance_scene = scene
        q = o3d.core.Tensor(np.asarray(eyes_xyz, np.float32).reshape(-1, 3))
        return self._clearance_scene.compute_distance(q).numpy().astype(np.float64)

    def simulate_capture(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The oracle's probe: target points (N,3) float64 world that this pose would capture (ground truth:
        the oracle is an upper reference, so it knows the geometry whatever the sensor)."""
        return self.capture_gt(T_world_cam).xyz.astype(np.float64)

    def forget(self, keep: list[np.ndarray] | None = None) -> None:
        """Drop memoised captures (all, or all but the poses in `keep`) to bound memory."""
        kept = {self._key(T) for T in keep or []}
        self._memo = {k: v for k, v in self._memo.items() if k in kept}
        self._memo_gt = {k: v for k, v in self._memo_gt.items() if k in kept}
        self._memo_others = {k: v for k, v in self._memo_others.items() if k in kept}


#: Voxel of the neighbours' obstacle points (clearance needs no finer grid).
OBSTACLE_VOXEL_M = 0.005


def _other_plants(frame, target_instance: int) -> np.ndarray:
    """World points (N,3) float64 of the frame's pixels on plants other than the target, one per 5 mm voxel."""
    mask = (frame.instance > 0) & (frame.instance != target_instance)
    return obstacle_points(frame.depth, frame.K, frame.T_world_cam, mask)


# --- the sensed-depth → labelled world points step, shared by the episodes and `sempnbv fuse` (sessions/session.py)

def sensed_depth(disparity_px: np.ndarray, fx_px: float, baseline_m: float, depth_trunc_m: float) -> np.ndarray:
    """Planar depth (H,W) float32 m of a matcher's disparity (H,W) px, fx·B/d; 0 where the disparity is NaN or
    ≤ 0 and beyond `depth_trunc_m`."""
    disparity = np.asarray(disparity_px, dtype=np.float32)
    disparity = np.where(np.isfinite(disparity) & (disparity > 0), disparity, 0.0).astype(np.float32)
    depth = depth_from_disparity(disparity, float(fx_px), float(baseline_m))
    depth[depth > depth_trunc_m] = 0.0
    return depth


def target_points(depth_m: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, target_mask: np.ndarray,
                  semantic: np.ndarray | None = None, instance: np.ndarray | None = None) -> LabeledPoints:
    """The target's world-frame labelled points of one view: the pixels with depth (H,W) m > 0 inside
    target_mask (H,W) bool, back-projected with K (3,3) and T_world_cam (4,4); labels from semantic (H,W)
    uint8 and instance (H,W) uint16 (0 where absent). What FusedCloud.add takes."""
    return backproject_depth(depth_m, K, T_world_cam, semantic, instance, mask=target_mask)


def obstacle_points(depth_m: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, obstacle_mask: np.ndarray
                    ) -> np.ndarray:
    """World points (N,3) float64 of the pixels with depth inside obstacle_mask (H,W) bool (the neighbouring
    plants), one per 5 mm voxel (OBSTACLE_VOXEL_M): a planner's obstacles."""
    from sempnbv_cli.geometry.voxels import voxel_keys

    mask = np.asarray(obstacle_mask, bool) & (np.asarray(depth_m) > 0)
    if not mask.any():
        return np.zeros((0, 3))
    xyz = backproject_depth(depth_m, K, T_world_cam, mask=mask).xyz.astype(np.float64)
    _, first = np.unique(voxel_keys(xyz, OBSTACLE_VOXEL_M), return_index=True)
    return xyz[first]
