"""The episode's sensor: render a view of the scene and keep the target plant's points.

Depth source `gt` is the raycast renderer's planar depth (truncated at `depth_trunc_m`), i.e. the simulator's
ground-truth depth the authors used. `sgbm` and `net` render the stereo RGB pair (with sensor noise drawn
from a generator seeded by the pose) and take depth = fx·B/d from the disparity that OpenCV SGBM or the
learned stereo network estimates, after the per-pixel filters of `nbv.stereo_filters` (left-right
consistency, the network's confidence, flying pixels; fusion.depth_filters). In every case the target is
segmented by the renderer's instance ids, as the paper takes its 2-D segmentation from a separate model (their
per-colour masks). The ground-truth capture (`capture_gt`) stays available for what measures rather than
senses: the visibility pass behind `coverage_visible_*` and the oracle's probe. Captures are memoised by pose.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.fusion.matchers import DisparityFn, stereo_checkpoint, stereo_matcher
from sempnbv_cli.fusion.points import obstacle_points, sensed_depth, target_points
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.render.backends import make_renderer
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics, intrinsics_preset


def check_depth_source(cfg: NBVConfig) -> None:
    """Fail early, before any episode runs, when the stereo model of `depth_source: net` cannot be loaded."""
    if cfg.depth_source == "net":
        make_disparity_fn(cfg)


def make_disparity_fn(cfg: NBVConfig) -> DisparityFn | None:
    """The stereo matcher of `cfg.depth_source` (None for `gt`): SGBM with the camera's fx and the rig's
    baseline, or the learned network from `cfg.stereo_ckpt` (default: the shipped model), followed by the
    per-pixel filters of `cfg.stereo_filters` (fusion.depth_filters) when they are enabled."""
    if cfg.depth_source == "gt":
        return None
    from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M

    ckpt = stereo_checkpoint(cfg.stereo_ckpt, "nbv.stereo_ckpt") if cfg.depth_source == "net" else None
    return stereo_matcher(cfg.depth_source, episode_intrinsics(cfg).fx, STEREO_BASELINE_M, ckpt, cfg.device,
                          cfg.stereo_filters, cfg.sgbm)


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

    def simulate_capture(self, T_world_cam: np.ndarray) -> LabeledPoints:
        """The oracle's probe: the labelled target points (world frame) that this pose would capture (ground
        truth: the oracle is an upper reference, so it knows the geometry and the organs whatever the sensor).
        The returned cloud must not be modified."""
        return self.capture_gt(T_world_cam)

    def forget(self, keep: list[np.ndarray] | None = None) -> None:
        """Drop memoised captures (all, or all but the poses in `keep`) to bound memory."""
        kept = {self._key(T) for T in keep or []}
        self._memo = {k: v for k, v in self._memo.items() if k in kept}
        self._memo_gt = {k: v for k, v in self._memo_gt.items() if k in kept}
        self._memo_others = {k: v for k, v in self._memo_others.items() if k in kept}


def _other_plants(frame, target_instance: int) -> np.ndarray:
    """World points (N,3) float64 of the frame's pixels on plants other than the target, one per 5 mm voxel."""
    mask = (frame.instance > 0) & (frame.instance != target_instance)
    return obstacle_points(frame.depth, frame.K, frame.T_world_cam, mask)
