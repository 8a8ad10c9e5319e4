"""The xArm6 of the NBV episodes: mounted upside down above the plant, camera on the flange (docs/robot.md).

The base sits `mount_height_m` above the plant centre, turned 180° about y (base +z = world −z), as in the
authors' `upside_down_xarm6.urdf.xacro`. The camera optical centre is the flange origin and its optical axis
(OpenCV +z) the flange +z; no tool offset is modelled (docs/robot.md). Camera poses are used as given, full 6-D:
the roll about the optical axis is set by J6 alone (the flange origin lies on the J6 axis, range ±2π), so roll
never changes reachability, only q6 and hence the motion time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sempnbv_cli.config.nbv import ArmConfig
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.robot.kinematics import (
    Q_LOWER_RAD,
    Q_UPPER_RAD,
    BatchIKResult,
    SeedLibrary,
    beyond_reach,
    fk_base,
    nearest_wrap,
    solve_ik_batch,
)
from sempnbv_cli.robot.motion import trapezoid_time_s
from sempnbv_cli.sensors.poses import invert_rigid, look_at
from sempnbv_cli.sensors.samplers import VIEW_RADIUS_M, spherical_to_cartesian, top_down_pose

#: The 180° turn about y of the upside-down mount (URDF attach_rpy = (0, π, 0)).
R_WORLD_BASE_FLIPPED = np.diag([-1.0, 1.0, -1.0])
#: The "home" configuration of the xArm MoveIt config (all joints 0).
Q_HOME_RAD = np.zeros(6)
#: Cap on the per-arm pose caches (the runner checks tens of poses per view; this only bounds memory).
_CACHE_MAX = 200_000
#: Iteration cap when collecting branches for the nearest policy: seeds still unconverged by then are far off.
_BRANCH_ITERS = 30


@dataclass
class IKSolution:
    """An IK answer: q (6,) float64 rad within the joint limits; ok when FK(q) is within 0.1 mm / 1 mrad of
    the goal (otherwise q is the closest iterate found)."""

    q_rad: np.ndarray
    ok: bool
    pos_err_m: float
    rot_err_rad: float


def mount_transform(plant_centre_world: np.ndarray, mount_height_m: float) -> np.ndarray:
    """T_world_base (4,4): the base `mount_height_m` above the plant centre (3,) m, flipped 180° about y."""
    T = np.eye(4)
    T[:3, :3] = R_WORLD_BASE_FLIPPED
    T[:3, 3] = np.asarray(plant_centre_world, dtype=np.float64) + [0.0, 0.0, mount_height_m]
    return T


class ArmModel:
    """Kinematics, IK, reachability and joint-move times of the mounted arm (one per plant/episode)."""

    def __init__(self, cfg: ArmConfig, plant_centre_world: np.ndarray):
        self.cfg = cfg
        self.plant_centre_world = np.asarray(plant_centre_world, dtype=np.float64).copy()
        self.T_world_base = mount_transform(self.plant_centre_world, cfg.mount_height_m)
        self.T_base_world = invert_rigid(self.T_world_base)
        self._seeds = SeedLibrary()
        #: pose bytes → one accepted configuration (6,) from the seed library, or None: unreachable
        self._reach: dict[bytes, np.ndarray | None] = {}
        #: pose bytes → all accepted configurations (k,6) from the seed library (the branches `ik` picks from)
        self._branches: dict[bytes, np.ndarray] = {}

    # --- kinematics ---------------------------------------------------------------------------------------
    def fk_world(self, q_rad: np.ndarray) -> np.ndarray:
        """T_world_cam of the flange/camera: (4,4) for q (6,), (N,4,4) for q (N,6)."""
        return self.T_world_base @ fk_base(q_rad)

    def to_base(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The camera/flange goal (4,4) expressed in the arm base frame."""
        return self.T_base_world @ np.asarray(T_world_cam, dtype=np.float64)

    # --- IK -----------------------------------------------------------------------------------------------
    def _first_solution(self, T_world_cam: np.ndarray) -> np.ndarray | None:
        """One accepted IK configuration (6,) of a pose from the library seeds, None if none converges; cached.
        The solver stops at the first accepted seed, so this is the cheap path of reachability checks."""
        T = np.ascontiguousarray(T_world_cam, dtype=np.float64)
        key = T.tobytes()
        if key in self._reach:
            return self._reach[key]
        T_base = self.to_base(T)
        q = None
        if not beyond_reach(T_base):
            res = solve_ik_batch(T_base, self._seeds.seeds(T_base, self.cfg.ik_seeds), stop_at_first=True)
            q = res.q_rad[int(np.flatnonzero(res.ok)[0])].copy() if res.ok.any() else None
        if len(self._reach) >= _CACHE_MAX:
            self._reach.clear()
        self._reach[key] = q
        return q

    def _all_solutions(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Every accepted configuration (k,6) from the library seeds run to convergence (k = 0: unreachable);
        cached. Includes `_first_solution`, so it is non-empty whenever `is_reachable` is True."""
        T = np.ascontiguousarray(T_world_cam, dtype=np.float64)
        key = T.tobytes()
        hit = self._branches.get(key)
        if hit is not None:
            return hit
        first = self._first_solution(T)
        if first is None:
            sols = np.zeros((0, 6))
        else:
            T_base = self.to_base(T)
            res = solve_ik_batch(T_base, self._seeds.seeds(T_base, self.cfg.ik_seeds), max_iter=_BRANCH_ITERS)
            sols = np.concatenate([first[None], res.q_rad[res.ok]])
        if len(self._branches) >= _CACHE_MAX:
            self._branches.clear()
        self._branches[key] = sols
        return sols

    def is_reachable(self, T_world_cam: np.ndarray) -> bool:
        """Can the camera reach this pose (4,4) exactly (0.1 mm / 1 mrad) within the joint limits?

        Only joint limits are checked, as in the authors' MoveIt scene (no collision objects); self-collision
        is not modelled. Deterministic (library seeds) and cached by the pose's bytes.
        """
        return self._first_solution(T_world_cam) is not None

    def reachable_mask(self, T_world_cam: np.ndarray) -> np.ndarray:
        """`is_reachable` of each pose (N,4,4) → (N,) bool."""
        return np.array([self.is_reachable(T) for T in np.asarray(T_world_cam, dtype=np.float64)], dtype=bool)

    def ik(self, T_world_cam: np.ndarray, q_start: np.ndarray | None = None,
           rng: np.random.Generator | None = None) -> IKSolution:
        """Joint configuration placing the camera at T_world_cam (4,4), by the configured branch policy.

        "nearest": of the solutions from q_start and the library seeds (J1/J4/J6 shifted by 2π where that is
        closer), the one with the smallest max |q − q_start| (the move-time metric; q_start defaults to home).
        "random": MoveIt-like, the first solution from random seeds uniform in the joint limits (from `rng`),
        falling back to the library solution, so `ok` agrees with `is_reachable` whenever that is True.
        Without `rng` the "random" policy behaves as "nearest".
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        T_base = self.to_base(T)
        if self.cfg.ik_branch == "random" and rng is not None:
            res = solve_ik_batch(T_base, rng.uniform(Q_LOWER_RAD, Q_UPPER_RAD, (self.cfg.ik_seeds, 6)),
                                 stop_at_first=True)
            if res.ok.any():
                i = int(np.flatnonzero(res.ok)[0])
                return IKSolution(res.q_rad[i].copy(), True, float(res.pos_err_m[i]), float(res.rot_err_rad[i]))
            first = self._first_solution(T)
            if first is not None:
                return self._solution(T_base, first)
            return self._best_effort(T_base, res)
        q_ref = Q_HOME_RAD if q_start is None else np.asarray(q_start, dtype=np.float64)
        sols = self._all_solutions(T)
        res = solve_ik_batch(T_base, q_ref[None], max_iter=_BRANCH_ITERS)
        cands = [nearest_wrap(q, q_ref) for q in np.concatenate([sols, res.q_rad[res.ok]])]
        if not cands:
            return self._best_effort(T_base, res)
        d = np.array([np.abs(q - q_ref).max() + 1e-3 * np.linalg.norm(q - q_ref) for q in cands])
        return self._solution(T_base, cands[int(np.argmin(d))])

    def _solution(self, T_base: np.ndarray, q: np.ndarray) -> IKSolution:
        """IKSolution of an accepted configuration, with its errors measured by FK."""
        T = fk_base(q)
        pos_err = float(np.linalg.norm(T[:3, 3] - T_base[:3, 3]))
        rot_err = float(np.arccos(np.clip((np.trace(T[:3, :3].T @ T_base[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
        return IKSolution(np.array(q, dtype=np.float64), True, pos_err, rot_err)

    def _best_effort(self, T_base: np.ndarray, res: BatchIKResult) -> IKSolution:
        """A failed IKSolution: the lowest-error iterate among `res` and the library seeds."""
        lib = solve_ik_batch(T_base, self._seeds.seeds(T_base, self.cfg.ik_seeds))
        q = np.concatenate([res.q_rad, lib.q_rad])
        pe = np.concatenate([res.pos_err_m, lib.pos_err_m])
        re = np.concatenate([res.rot_err_rad, lib.rot_err_rad])
        i = int(np.argmin(pe + 0.1 * re))
        return IKSolution(q[i].copy(), False, float(pe[i]), float(re[i]))

    def q_top_down(self, radius_m: float = VIEW_RADIUS_M) -> np.ndarray:
        """Joints (6,) of the top-down view `radius_m` above the plant centre (view 1 of every episode),
        the solution nearest home. Raises ConfigError if the mount height makes it unreachable."""
        sol = self.ik(top_down_pose(self.plant_centre_world, radius_m), q_start=Q_HOME_RAD)
        if not sol.ok:
            raise ConfigError(f"the arm cannot reach the top-down view {radius_m} m above the plant with "
                              f"mount_height_m = {self.cfg.mount_height_m}")
        return sol.q_rad

    # --- motion -------------------------------------------------------------------------------------------
    def move_time_s(self, q_from: np.ndarray, q_to: np.ndarray) -> float:
        """Time (s) of a straight joint-space move: trapezoidal profile of the joint with the largest |Δq|."""
        d = float(np.max(np.abs(np.asarray(q_to, dtype=np.float64) - np.asarray(q_from, dtype=np.float64))))
        return trapezoid_time_s(d, self.cfg.joint_speed_rad_s, self.cfg.joint_accel_rad_s2)


def lift_on_meridian(is_reachable: Callable[[np.ndarray], bool], centre_world: np.ndarray, radius_m: float,
                     phi_rad: float, theta_rad: float, target_world: np.ndarray | None = None,
                     step_rad: float = math.radians(1.0)) -> tuple[np.ndarray | None, float]:
    """The grid pose (φ, θ) on the sphere about `centre_world`, moved up its meridian (smaller polar angle φ)
    in `step_rad` steps until reachable (docs/planners.md, even-space).

    The camera looks at `target_world` (default the centre). Returns (T_world_cam (4,4) or None if no polar
    angle down to 0 is reachable, how far it moved in rad).
    """
    centre = np.asarray(centre_world, dtype=np.float64)
    target = centre if target_world is None else np.asarray(target_world, dtype=np.float64)
    n_steps = int(math.floor(phi_rad / step_rad + 1e-9))
    for i in range(n_steps + 1):
        phi = phi_rad - i * step_rad
        eye = centre + spherical_to_cartesian(radius_m, np.array([phi]), np.array([theta_rad]))[0]
        T = look_at(eye, target)
        if is_reachable(T):
            return T, i * step_rad
    return None, phi_rad
