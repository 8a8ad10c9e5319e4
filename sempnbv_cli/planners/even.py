"""Even-space baseline: every n-th pose of the 5×16 hemisphere grid (docs/planners.md, even-space).

View 0 is the top-down view (captured by the runner); views 1 … N−1 are the flat grid indices n, 2n, … < 80.
Two grids: `paper` (the paper's text: φ rows linspace(π/20, 9π/20, 5), k → row k mod 5, column k div 5,
θ_j = j·2π/16) and `authors-code` (φ = clamp(0.09π·(k mod 5), π/20, 9π/20), θ = (2π/16)·⌊k/16⌋ — only
azimuths 0 … 90°). A grid pose the arm cannot reach is moved up its meridian (smaller φ) in 1° steps.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.planners.base import PlanContext, PlanResult
from sempnbv_cli.robot.arm import lift_on_meridian
from sempnbv_cli.sensors.poses import look_at_batch
from sempnbv_cli.sensors.samplers import hemisphere_grid

#: The paper's grid: 5 polar rows × 16 azimuth columns, flat indices 0 … 79.
GRID_ROWS, GRID_COLS = 5, 16
GRID_SIZE = GRID_ROWS * GRID_COLS
DEFAULT_STEP = 11
PHI_MIN_RAD, PHI_MAX_RAD = math.pi / 20, 9 * math.pi / 20
#: Look-at jitter of the authors' loop: ±5 cm in x and y, 0 … 10 cm in z (m).
JITTER_XY_M, JITTER_Z_M = 0.05, 0.10
#: Meridian move increment for unreachable grid poses.
MERIDIAN_STEP_DEG = 1.0


#: The largest step that still visits a grid pose after the top-down view (79: 2 images).
MAX_STEP = GRID_SIZE - 1


def grid_indices(n: int) -> list[int]:
    """Flat grid indices n, 2n, … < 80 visited after the top-down view by even-space with step n (1 … 79; a
    larger step would visit no grid pose and give a top-down-only episode)."""
    if not 1 <= n <= MAX_STEP:
        raise ValueError(f"even-space step must be 1 … {MAX_STEP} (the {GRID_SIZE}-pose grid gives 80 … 2 images "
                         f"with the top-down view), not {n}")
    return list(range(n, GRID_SIZE, n))


def even_view_count(n: int) -> int:
    """Images per even-space run with step n, the top-down view included (n = 11 → 8, 4 → 20, 2 → 40)."""
    return 1 + len(grid_indices(n))


def grid_angles(k: np.ndarray | int, grid: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """Polar angle φ and azimuth θ (radians, arrays shaped like k) of flat grid index k (0 … 79)."""
    k = np.asarray(k, dtype=np.int64)
    if np.any((k < 0) | (k >= GRID_SIZE)):
        raise ValueError(f"grid index out of 0 … {GRID_SIZE - 1}")
    if grid == "paper":
        phis = np.linspace(PHI_MIN_RAD, PHI_MAX_RAD, GRID_ROWS)
        return phis[k % GRID_ROWS], (k // GRID_ROWS) * (2.0 * math.pi / GRID_COLS)
    if grid == "authors-code":
        # the authors' C++: polar from k mod 5, azimuth from integer k / 16 (so θ ∈ {0, 22.5, …, 90°})
        phi = np.clip(0.09 * math.pi * (k % GRID_ROWS), PHI_MIN_RAD, PHI_MAX_RAD)
        return phi, (k // GRID_COLS) * (2.0 * math.pi / GRID_COLS)
    raise ValueError(f"even-space grid must be 'paper' or 'authors-code', not {grid!r}")


def paper_grid_poses(centre_world: np.ndarray, radius_m: float) -> np.ndarray:
    """The 80 poses (80,4,4) of the paper's grid around `centre_world` (3,) m, looking at the centre, in flat
    index order. The candidate set of the volumetric planner and the oracle."""
    eyes, _, _ = hemisphere_grid(centre_world, radius_m, GRID_ROWS, GRID_COLS, PHI_MIN_RAD, PHI_MAX_RAD)
    return look_at_batch(eyes, np.asarray(centre_world, float))


def move_up_meridian(centre_world: np.ndarray, target_world: np.ndarray, radius_m: float, phi_rad: float,
                     theta_rad: float, is_reachable, step_deg: float = MERIDIAN_STEP_DEG
                     ) -> tuple[np.ndarray | None, float, int]:
    """The first reachable pose at polar angle φ, φ − 1°, φ − 2°, … ≥ 0 on azimuth θ, looking at `target_world`
    (the arm model's `lift_on_meridian`, which also builds the calibrated time model's sequences).

    Returns (T_world_cam (4,4) or None if none is reachable, degrees moved, poses tried)."""
    T, moved_rad = lift_on_meridian(is_reachable, centre_world, radius_m, phi_rad, theta_rad, target_world,
                                    math.radians(step_deg))
    n_steps = int(math.floor(math.degrees(phi_rad) / step_deg + 1e-9))
    if T is None:
        return None, n_steps * step_deg, n_steps + 1
    i = int(round(math.degrees(moved_rad) / step_deg))
    return T, i * step_deg, i + 1


class EvenSpacePlanner:
    """Even-space sampling with step n (spec `even:n`, default 11 → the paper's 8 images)."""

    needs_completer = False
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None) -> None:
        try:
            self.step_n = DEFAULT_STEP if arg in (None, "") else int(arg)
        except ValueError as err:
            raise ValueError(f"even-space planner: step must be an integer, not {arg!r}") from err
        self.indices = grid_indices(self.step_n)
        self.options = options or PlannerOptions()
        self.name = f"even:{self.step_n}"

    @property
    def n_views(self) -> int:
        """Images this planner provides, the top-down view included."""
        return len(self.indices) + 1

    def plan(self, ctx: PlanContext) -> PlanResult:
        t0 = time.perf_counter()
        if ctx.step < 1 or ctx.step > len(self.indices):
            raise ValueError(f"even-space step n={self.step_n} gives {self.n_views} views (top-down included); "
                             f"view {ctx.step + 1} (step {ctx.step}) does not exist")
        k = self.indices[ctx.step - 1]
        phi, theta = (float(a) for a in grid_angles(k, self.options.even_grid))
        centre = np.asarray(ctx.centre_world, float)
        target = centre.copy()
        if self.options.even_jitter:
            target += ctx.rng.uniform([-JITTER_XY_M, -JITTER_XY_M, 0.0], [JITTER_XY_M, JITTER_XY_M, JITTER_Z_M])
        T, moved_deg, n_tried = move_up_meridian(centre, target, ctx.radius_m, phi, theta, ctx.is_reachable)
        info = {"grid": self.options.even_grid, "grid_index": k, "phi_deg": math.degrees(phi),
                "theta_deg": math.degrees(theta), "moved_deg": moved_deg, "moved": moved_deg > 0,
                "n_tried": n_tried, "target_offset_m": (target - centre).tolist()}
        return PlanResult(T, timings_s={"candidates": time.perf_counter() - t0}, info=info)
