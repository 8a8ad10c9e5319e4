"""The planner protocol: what a next-best-view planner sees (PlanContext) and returns (PlanResult).

A planner never moves the arm or renders; the episode runner (`sempnbv_cli.episodes`) does, and asks the
planner for view `ctx.step` after fusing the views before it. All poses are `T_world_cam` (4,4) float64,
OpenCV camera convention, world frame z up, metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LabeledPoints

#: Keys of `PlanResult.timings_s`; the episode reports planning time split this way.
TIMING_KEYS = ("completion", "candidates", "hpr", "other")


@dataclass
class PlanContext:
    """Everything a planner may use to choose view `step` (0-based; view 0, the top-down view, is already
    captured when the first planner call happens with step = 1)."""

    step: int
    n_views: int
    #: (3,) float64 m — the plant point: hemisphere centre and default look-at target (target bbox centre).
    centre_world: np.ndarray
    radius_m: float
    #: fused target-plant cloud so far, world frame, 1 mm voxels; semantic 1/2/3 (organs) or 2 (whole scenes).
    observed: LabeledPoints
    #: poses already captured, view 0 first, (step,4,4) float64.
    captured_T_world_cam: np.ndarray
    #: can the arm reach this camera pose? (the arm model; always True when reachability is off)
    is_reachable: Callable[[np.ndarray], bool]
    rng: np.random.Generator
    options: PlannerOptions = field(default_factory=PlannerOptions)
    #: completion model (`Completer`) for pred/whole/semp; None for planners that do not predict.
    completer: Any | None = None
    #: ground-truth probe for the oracle only: pose → the labelled target-plant points (world frame) that this
    #: pose would capture. Other planners must not use it.
    simulate_capture: Callable[[np.ndarray], LabeledPoints] | None = None
    #: the episode camera (`sensors.intrinsics.CameraIntrinsics`), for planners that simulate a capture.
    intrinsics: Any | None = None
    #: the neighbouring plants' points measured so far (N,3) float64 world, 5 mm voxels: obstacles.
    obstacles_xyz: np.ndarray | None = None
    #: ground truth for the oracle only: camera centres (K,3) → distance (K,) m to the nearest true plant surface.
    true_clearance_m: Callable[[np.ndarray], np.ndarray] | None = None
    #: CPU threads the planner's ray casting may use (the stage's `threads`: one per worker when episodes run
    #: side by side, all cores for one robot).
    threads: int = 1


@dataclass
class PlanResult:
    """A planner's answer. `T_world_cam` None means no candidate was reachable: the camera stays put and
    re-captures (the authors' behaviour)."""

    T_world_cam: np.ndarray | None
    #: seconds per TIMING_KEYS entry (missing keys count as 0).
    timings_s: dict[str, float] = field(default_factory=dict)
    #: free-form diagnostics written to the episode results (organ, radius_m, n_tried, moved_deg, scores …).
    info: dict[str, Any] = field(default_factory=dict)
    #: the predicted complete cloud P_p (K,3) float64 world, for figures; None if the planner does not predict.
    predicted_xyz: np.ndarray | None = None


class Planner(Protocol):
    """One NBV strategy. Instances are built per episode, so they may keep per-episode state."""

    name: str
    #: does this planner need `ctx.completer` / `ctx.simulate_capture`?
    needs_completer: bool
    needs_ground_truth: bool

    def plan(self, ctx: PlanContext) -> PlanResult:
        """Choose the pose of view `ctx.step`."""
        ...


def first_reachable(poses: np.ndarray, ctx: PlanContext) -> tuple[int | None, int]:
    """Index of the first pose (in the given order) the arm can reach, and how many were tried."""
    for i, T in enumerate(poses):
        if ctx.is_reachable(T):
            return i, i + 1
    return None, len(poses)
