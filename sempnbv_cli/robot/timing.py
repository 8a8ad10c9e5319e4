"""Calibrated system-time model of an episode, always labelled "modelled" (docs/robot.md, system time).

Joint motion alone explains only ≈ 1 s of the paper's ≈ 12 s per view, so the model adds a per-plant and a
per-view overhead (gantry, settle/capture waits, rendering, cloud fusion, logging) fitted so that the
even-space runs reproduce the paper's figures exactly: 100.2 s at 8 views and 234.2 s at 20 views.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sempnbv_cli.config.nbv import ArmConfig
from sempnbv_cli.paper_values import PAPER_EVEN_SPACE_S
from sempnbv_cli.robot.arm import Q_HOME_RAD, ArmModel, lift_on_meridian
from sempnbv_cli.robot.motion import trapezoid_time_s
from sempnbv_cli.sensors.samplers import VIEW_RADIUS_M, hemisphere_grid, top_down_pose

__all__ = ["PAPER_EVEN_SPACE_S", "SystemTimeModel", "even_space_sequence", "sequence_move_times_s",
           "trapezoid_time_s"]

_PAPER_STEPS = {8: 11, 20: 4}
#: Random-branch move totals are averaged over this many draws (fixed generator, so the fit is reproducible).
_RANDOM_DRAWS = 16


def even_space_sequence(arm: ArmModel, step: int, radius_m: float = VIEW_RADIUS_M) -> list[np.ndarray]:
    """Camera poses of an even-space run on the paper's grid (5 × 16, π/20 … 9π/20, look-at the centre, no
    jitter): the top-down view, then grid indices step, 2·step, … < 80, each unreachable one moved up its
    meridian in 1° steps. Returns a list of T_world_cam (4,4)."""
    centre = arm.plant_centre_world
    _, phi, theta = hemisphere_grid(centre, radius_m)
    poses = [top_down_pose(centre, radius_m)]
    for k in range(step, len(phi), step):
        T, _ = lift_on_meridian(arm.is_reachable, centre, radius_m, float(phi[k]), float(theta[k]))
        if T is None:
            raise ValueError(f"even-space grid index {k} is unreachable at every polar angle")
        poses.append(T)
    return poses


def sequence_move_times_s(arm: ArmModel, poses: Sequence[np.ndarray],
                          rng: np.random.Generator | None = None) -> np.ndarray:
    """Modelled move times (len(poses) − 1,) s between consecutive views, each goal solved by the arm's IK
    branch policy from the previous configuration (the first from home; that move is per-plant overhead)."""
    q_prev = Q_HOME_RAD
    qs = []
    for T in poses:
        sol = arm.ik(T, q_start=q_prev, rng=rng)
        if not sol.ok:
            raise ValueError("sequence_move_times_s: a pose of the sequence is unreachable")
        qs.append(sol.q_rad)
        q_prev = sol.q_rad
    return np.array([arm.move_time_s(a, b) for a, b in zip(qs[:-1], qs[1:])])


@dataclass
class SystemTimeModel:
    """t_plant = per_plant_s + n_views · per_view_s + Σ planning + Σ joint moves (all modelled, in s)."""

    per_plant_s: float
    per_view_s: float
    label: str = "modelled"
    #: how the overheads were obtained (move totals M_8 / M_20, IK branch, paper figures).
    calibration: dict = field(default_factory=dict)

    @classmethod
    def fit_to_paper(cls, cfg: ArmConfig) -> SystemTimeModel:
        """Overheads that make the modelled even-space runs (8 and 20 views, paper grid, 0.40 m, our IK and
        motion model with `cfg`'s limits and branch policy) take exactly 100.2 s and 234.2 s.

        With M_n the modelled move total of the n-view run: per_view = (234.2 − 100.2 − (M_20 − M_8)) / 12 and
        per_plant = 100.2 − 8 · per_view − M_8 (even-space planning time is taken as 0).
        """
        arm = ArmModel(cfg, np.zeros(3))
        draws = _RANDOM_DRAWS if cfg.ik_branch == "random" else 1
        rng = np.random.default_rng(0)
        moves = {}
        for n_views, step in _PAPER_STEPS.items():
            poses = even_space_sequence(arm, step)
            if len(poses) != n_views:
                raise AssertionError(f"grid step {step} gave {len(poses)} views, expected {n_views}")
            moves[n_views] = float(np.mean([sequence_move_times_s(arm, poses, rng).sum() for _ in range(draws)]))
        (n_a, t_a), (n_b, t_b) = sorted(PAPER_EVEN_SPACE_S.items())
        per_view = (t_b - t_a - (moves[n_b] - moves[n_a])) / (n_b - n_a)
        per_plant = t_a - n_a * per_view - moves[n_a]
        calib = {"source": "paper even-space 100.2 s @ 8 views, 234.2 s @ 20 views",
                 "ik_branch": cfg.ik_branch, "move_total_8_s": moves[n_a], "move_total_20_s": moves[n_b],
                 "draws": draws, "joint_speed_rad_s": cfg.joint_speed_rad_s,
                 "joint_accel_rad_s2": cfg.joint_accel_rad_s2}
        return cls(per_plant_s=per_plant, per_view_s=per_view, calibration=calib)

    def episode_s(self, plan_s: Sequence[float], motion_s: Sequence[float]) -> float:
        """Modelled system time (s) of one plant's episode.

        `plan_s` and `motion_s` hold one entry per view after the first (planner call and joint move that
        lead to view 2 … N; a failed plan that leaves the arm in place contributes its planning time and a
        0 s move), so the episode has len(plan_s) + 1 views. View 1 (top-down) is reached within per_plant_s.
        """
        if len(plan_s) != len(motion_s):
            raise ValueError("episode_s: plan_s and motion_s need one entry per view after the first")
        n_views = len(plan_s) + 1
        return float(self.per_plant_s + n_views * self.per_view_s + np.sum(plan_s) + np.sum(motion_s))
