"""The episode's sensor: render a view of the scene and keep the target plant's points.

Depth source `gt` is the raycast renderer's planar depth (truncated at `depth_trunc_m`), i.e. the simulator's
ground-truth depth the authors used; the target is segmented by its instance id, as their per-colour masks did.
Captures are memoised by pose, so the candidate renders of the visibility pass are reused by the oracle's
`simulate_capture` within the same process.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.render.backends import make_renderer
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics, intrinsics_preset


def check_depth_source(cfg: NBVConfig) -> None:
    """Only ground-truth depth is wired into episodes; say so clearly for `stereo`."""
    if cfg.depth_source != "gt":
        raise ConfigError(f"nbv.depth_source = {cfg.depth_source!r}: stereo depth is not available yet for NBV "
                          "episodes; use depth_source: gt")


def episode_intrinsics(cfg: NBVConfig) -> CameraIntrinsics:
    """The episode camera (preset at the configured resolution); a bad preset name is a ConfigError."""
    try:
        return intrinsics_preset(cfg.camera, cfg.width_px, cfg.height_px)
    except ValueError as e:
        raise ConfigError(f"nbv.camera = {cfg.camera!r}: {e}") from None


class TargetCamera:
    """Renders views of fixed scene parts and returns the target instance's world-frame points.

    parts: objects with `.mesh` and `.instance` (scenes.build.ScenePart); threads: Embree threads."""

    def __init__(self, parts, target_instance: int, intrinsics: CameraIntrinsics, depth_trunc_m: float,
                 threads: int = 1) -> None:
        self.renderer = make_renderer([p.mesh for p in parts], [p.instance for p in parts], "raycast",
                                      nthreads=int(threads), max_depth_m=float(depth_trunc_m))
        self.instance = int(target_instance)
        self.intrinsics = intrinsics
        self._memo: dict[bytes, LabeledPoints] = {}

    @staticmethod
    def _key(T_world_cam: np.ndarray) -> bytes:
        return np.ascontiguousarray(T_world_cam, dtype=np.float64).tobytes()

    def capture(self, T_world_cam: np.ndarray) -> LabeledPoints:
        """Target points (N,) world frame of the view at T_world_cam (4,4): semantic labels, the instance id.
        Rendered once per distinct pose; the returned cloud must not be modified."""
        key = self._key(T_world_cam)
        pts = self._memo.get(key)
        if pts is None:
            frame = self.renderer.render(np.asarray(T_world_cam, np.float64), self.intrinsics, rgb=False)
            pts = frame.to_points(mask=frame.instance == self.instance)
            self._memo[key] = pts
        return pts

    def simulate_capture(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The oracle's probe: target points (N,3) float64 world that this pose would capture."""
        return self.capture(T_world_cam).xyz.astype(np.float64)

    def forget(self, keep: list[np.ndarray] | None = None) -> None:
        """Drop memoised captures (all, or all but the poses in `keep`) to bound memory."""
        kept = {self._key(T) for T in keep or []}
        self._memo = {k: v for k, v in self._memo.items() if k in kept}
