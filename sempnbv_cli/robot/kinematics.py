"""xArm6 kinematics in its own base frame: the UFACTORY DH table, batched FK, Jacobian and a bounded IK solver.

Frames follow standard DH (docs/robot.md, kinematics): A_i = Rz(q_i + θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i); the flange
(`link_eef`, no tool offset) is frame 6. Everything here is in the arm base frame, metres and radians; the
mounting (upside down above the plant) lives in `robot.arm`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: Upper arm: the URDF's joint-3 origin (0.0535, −0.2845) folded into one DH link and a joint offset.
_A2_M = math.hypot(0.2845, 0.0535)
_J2_OFFSET_RAD = -math.atan2(0.2845, 0.0535)

#: Standard DH of the xArm6 (UFACTORY "kinematic and dynamic parameters"), one entry per joint.
DH_THETA_OFFSET_RAD = np.array([0.0, _J2_OFFSET_RAD, -_J2_OFFSET_RAD, 0.0, 0.0, 0.0])
DH_D_M = np.array([0.267, 0.0, 0.0, 0.3425, 0.0, 0.097])
DH_ALPHA_RAD = np.array([-math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0])
DH_A_M = np.array([0.0, _A2_M, 0.0775, 0.0, 0.076, 0.0])

#: Joint limits (rad) from `xarm6.urdf.xacro` (humble).
Q_LOWER_RAD = np.array([-2 * math.pi, -2.059, -3.927, -2 * math.pi, -1.69297, -2 * math.pi])
Q_UPPER_RAD = np.array([2 * math.pi, 2.0944, 0.19198, 2 * math.pi, math.pi, 2 * math.pi])
#: Joints whose range spans 4π, so q ± 2π is the same pose (J1, J4, J6).
WRAP_JOINTS = np.array([0, 3, 5])

#: Acceptance tolerance of an IK solution (docs/robot.md, IK: 0.1 mm and 1 mrad).
POS_TOL_M = 1e-4
ROT_TOL_RAD = 1e-3
#: The solver keeps iterating a seed until it is this tight (quadratic convergence makes it nearly free).
_POS_TIGHT_M = 1e-7
_ROT_TIGHT_RAD = 1e-6
#: A seed is dropped after this many accepted steps that each cut its cost by less than this fraction.
_STALL_ITERS = 3
_STALL_REL_DECREASE = 1e-3
#: Rotation residual weight (m per unit of chordal rotation error), as in "position + 0.1·rotation".
_ROT_WEIGHT_M = 0.1

_CA, _SA = np.cos(DH_ALPHA_RAD), np.sin(DH_ALPHA_RAD)
#: Largest distance from the J2 axis point (0, 0, d1) to o5: upper arm + forearm + wrist offset (+ 1 µm slack).
_MAX_REACH_O5_M = _A2_M + math.hypot(DH_A_M[2], DH_D_M[3]) + DH_A_M[4] + 1e-6
_ROW_C = np.stack([np.ones(6), np.zeros(6), np.zeros(6), DH_A_M], axis=1)          # (6,4)
_ROW_S = np.stack([np.zeros(6), -_CA, _SA, np.zeros(6)], axis=1)
_ROWS_23 = np.stack([np.stack([np.zeros(6), _SA, _CA, DH_D_M], axis=1),
                     np.tile([0.0, 0.0, 0.0, 1.0], (6, 1))], axis=1)                   # (6,2,4)


def fk_frames(q_rad: np.ndarray) -> np.ndarray:
    """Frames 0…6 of configurations q (N,6) rad in the base frame: (N,7,4,4) float64 (frame 0 = identity,
    frame 6 = flange)."""
    q = np.atleast_2d(np.asarray(q_rad, dtype=np.float64))
    n = len(q)
    th = q + DH_THETA_OFFSET_RAD
    ct, st = np.cos(th)[..., None], np.sin(th)[..., None]
    A = np.empty((n, 6, 4, 4))
    # rows 0 and 1 of Rz(θ)·Tz(d)·Tx(a)·Rx(α) are cθ·C ± sθ·S; rows 2 and 3 do not depend on θ.
    A[:, :, 0] = ct * _ROW_C + st * _ROW_S
    A[:, :, 1] = st * _ROW_C - ct * _ROW_S
    A[:, :, 2:] = _ROWS_23
    frames = np.empty((n, 7, 4, 4))
    frames[:, 0] = np.eye(4)
    for i in range(6):
        frames[:, i + 1] = frames[:, i] @ A[:, i]
    return frames


def fk_base(q_rad: np.ndarray) -> np.ndarray:
    """Flange pose(s) T_base_flange: (4,4) for q (6,), (N,4,4) for q (N,6)."""
    q = np.asarray(q_rad, dtype=np.float64)
    T = fk_frames(q)[:, 6]
    return T[0] if q.ndim == 1 else T


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u × v over the last axis (broadcast); hand-written because np.cross has a large fixed cost."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _residual_and_jacobian(q: np.ndarray, R_goal: np.ndarray, p_goal: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Weighted residual e (N,12) = [p_goal − p, w·(R_goal − R) columns], its Jacobian J (N,12,6) = ∂(p, w·R)/∂q,
    the position error (N,) m and the rotation angle error (N,) rad.

    The rotation residual is chordal (matrix columns), which is smooth everywhere, unlike a log map near π.
    """
    F = fk_frames(q)
    z = F[:, :6, :3, 2]                           # joint axes (N,6,3)
    o = F[:, :6, :3, 3]                           # points on the axes (N,6,3)
    p = F[:, 6, :3, 3]
    R = F[:, 6, :3, :3]
    n = len(q)
    # columns: ∂p/∂q_i = z_i × (p − o_i); ∂(R e_k)/∂q_i = z_i × (R e_k), k = 0…2
    v = np.empty((n, 4, 6, 3))
    v[:, 0] = p[:, None, :] - o
    v[:, 1:] = _ROT_WEIGHT_M * R.transpose(0, 2, 1)[:, :, None, :]
    J = _cross(z[:, None], v).transpose(0, 1, 3, 2).reshape(n, 12, 6)
    dR = R_goal - R
    e = np.concatenate([p_goal - p, _ROT_WEIGHT_M * dR.transpose(0, 2, 1).reshape(n, 9)], axis=1)
    pos_err = np.linalg.norm(p_goal - p, axis=1)
    cos_ang = (np.einsum("ij,nij->n", R_goal, R) - 1.0) / 2.0
    rot_err = np.arccos(np.clip(cos_ang, -1.0, 1.0))
    return e, J, pos_err, rot_err


@dataclass
class BatchIKResult:
    """Final iterate of every seed: q (N,6) rad within limits, errors (N,) and which seeds were accepted."""

    q_rad: np.ndarray
    pos_err_m: np.ndarray
    rot_err_rad: np.ndarray
    ok: np.ndarray
    iterations: int


def solve_ik_batch(T_base_flange: np.ndarray, seeds_rad: np.ndarray, max_iter: int = 60,
                   stop_at_first: bool = False) -> BatchIKResult:
    """Bounded Levenberg–Marquardt IK of one flange pose (4,4) from all seeds (N,6) at once.

    Each seed is an independent damped Gauss–Newton run on the 12-residual (position + 0.1 m · rotation
    columns) with its own damping, projected onto the joint limits after every step (so every iterate is a
    valid configuration). Seeds stop when tight or stalled; with `stop_at_first` the batch stops as soon as
    one seed is accepted (enough for a reachability test). A seed is accepted at 0.1 mm / 1 mrad.
    Why not scipy.optimize.least_squares: its per-call overhead (≈ 1–3 ms) times several seeds breaks the
    ≈ 5 ms budget per reachability check, whereas this batch costs one vectorised FK per iteration.
    """
    T = np.asarray(T_base_flange, dtype=np.float64)
    R_goal, p_goal = T[:3, :3], T[:3, 3]
    q = np.clip(np.atleast_2d(np.asarray(seeds_rad, dtype=np.float64)), Q_LOWER_RAD, Q_UPPER_RAD).copy()
    n = len(q)
    e, J, pos_err, rot_err = _residual_and_jacobian(q, R_goal, p_goal)
    cost = np.einsum("ni,ni->n", e, e)
    lam = np.full(n, 1e-3)
    active = np.ones(n, dtype=bool)
    stalls = np.zeros(n, dtype=np.int64)
    eye = np.eye(6)
    iterations = 0
    while iterations < max_iter:
        tight = (pos_err < _POS_TIGHT_M) & (rot_err < _ROT_TIGHT_RAD)
        active &= ~tight & (lam < 1e8) & (stalls < _STALL_ITERS)
        if not active.any() or (stop_at_first and tight.any()):
            break
        iterations += 1
        idx = np.flatnonzero(active)
        Ja, ea = J[idx], e[idx]
        JtJ = Ja.transpose(0, 2, 1) @ Ja
        g = np.einsum("nij,ni->nj", Ja, ea)
        # Marquardt scaling (damp by diag(JᵀJ)) plus a small floor so near-singular wrists still move.
        H = JtJ + lam[idx, None, None] * (eye * (np.einsum("nii->ni", JtJ)[:, :, None] + 1e-6))
        step = np.linalg.solve(H, g[..., None])[..., 0]
        q_try = np.clip(q[idx] + step, Q_LOWER_RAD, Q_UPPER_RAD)
        e_t, J_t, pe_t, re_t = _residual_and_jacobian(q_try, R_goal, p_goal)
        cost_t = np.einsum("ni,ni->n", e_t, e_t)
        better = cost_t < cost[idx]
        # a seed whose cost stops falling has found a local minimum that is not a solution: drop it
        slow = better & (cost_t > cost[idx] * (1.0 - _STALL_REL_DECREASE))
        stalls[idx] = np.where(slow, stalls[idx] + 1, np.where(better, 0, stalls[idx]))
        acc = idx[better]
        q[acc], e[acc], J[acc], cost[acc] = q_try[better], e_t[better], J_t[better], cost_t[better]
        pos_err[acc], rot_err[acc] = pe_t[better], re_t[better]
        lam[acc] = np.maximum(lam[acc] * 0.3, 1e-9)
        lam[idx[~better]] *= 5.0
    ok = (pos_err < POS_TOL_M) & (rot_err < ROT_TOL_RAD)
    return BatchIKResult(q, pos_err, rot_err, ok, iterations)


def beyond_reach(T_base_flange: np.ndarray) -> bool:
    """A cheap exact rejection: True when the flange pose (4,4) cannot be reached by any configuration.

    The J5/J6 point o5 = p − d6·z (z the tool axis) is at most a2 + forearm + a5 from the J2 axis point
    (0, 0, d1): the arm is planar up to the wrist centre, and o5 lies a5 from it.
    """
    T = np.asarray(T_base_flange, dtype=np.float64)
    o5 = T[:3, 3] - DH_D_M[5] * T[:3, 2]
    return bool(np.linalg.norm(o5 - [0.0, 0.0, DH_D_M[0]]) > _MAX_REACH_O5_M)


def within_limits(q_rad: np.ndarray) -> np.ndarray:
    """Whether configuration(s) (…,6) are inside the joint limits."""
    q = np.asarray(q_rad, dtype=np.float64)
    return np.all((q >= Q_LOWER_RAD - 1e-12) & (q <= Q_UPPER_RAD + 1e-12), axis=-1)


def nearest_wrap(q_rad: np.ndarray, q_ref_rad: np.ndarray) -> np.ndarray:
    """q (6,) with J1/J4/J6 shifted by multiples of 2π (staying within limits) to be nearest q_ref (6,):
    the same flange pose, a shorter move."""
    q = np.array(q_rad, dtype=np.float64)
    for j in WRAP_JOINTS:
        cands = q[j] + 2 * math.pi * np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
        cands = cands[(cands >= Q_LOWER_RAD[j]) & (cands <= Q_UPPER_RAD[j])]
        q[j] = cands[np.argmin(np.abs(cands - q_ref_rad[j]))]
    return q


class SeedLibrary:
    """IK seeds by nearest neighbour in a sampled table of configurations (q1 = q6 = 0, q2…q5 random).

    The flange position and tool axis are invariant (up to a rotation about base z) to q1 and the roll about the
    tool axis is set by q6 alone, so a table over q2…q5 covers every pose: a query is rotated to the table
    sample's azimuth, which gives q1, and q6 is solved from the goal's roll. This makes the seeds generic (any
    camera pose) while usually landing within a few LM iterations of a solution on each nearby branch.
    """

    def __init__(self, n_samples: int = 20000, seed: int = 0):
        rng = np.random.default_rng(seed)
        q = np.zeros((n_samples, 6))
        q[:, 1:5] = rng.uniform(Q_LOWER_RAD[1:5], Q_UPPER_RAD[1:5], (n_samples, 4))
        T = fk_base(q)
        self._q = q
        self._psi = np.arctan2(T[:, 1, 3], T[:, 0, 3])
        self._tree = cKDTree(self._features(T[:, :3, 3], T[:, :3, 2], self._psi))

    @staticmethod
    def _features(p: np.ndarray, z_axis: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """(N,5) features of flange positions p (N,3) and tool axes (N,3), rotated by −ψ about base z."""
        c, s = np.cos(psi), np.sin(psi)
        zx = c * z_axis[:, 0] + s * z_axis[:, 1]
        zy = -s * z_axis[:, 0] + c * z_axis[:, 1]
        return np.stack([np.hypot(p[:, 0], p[:, 1]), p[:, 2], _ROT_WEIGHT_M * zx, _ROT_WEIGHT_M * zy,
                         _ROT_WEIGHT_M * z_axis[:, 2]], axis=1)

    def seeds(self, T_base_flange: np.ndarray, k: int) -> np.ndarray:
        """k seeds (k,6) rad for a flange pose (4,4), nearest table samples first."""
        T = np.asarray(T_base_flange, dtype=np.float64)
        p, z_axis = T[:3, 3], T[:3, 2]
        psi = math.atan2(p[1], p[0])
        feat = self._features(p[None], z_axis[None], np.array([psi]))[0]
        _, idx = self._tree.query(feat, k=k)
        q = self._q[np.atleast_1d(idx)].copy()
        q[:, 0] = np.angle(np.exp(1j * (psi - self._psi[np.atleast_1d(idx)])))
        # q6: the roll that takes the flange x axis (at q6 = 0) onto the goal's x axis.
        R = fk_base(q)[:, :3, :3]
        x_local = np.einsum("nji,j->ni", R, T[:3, 0])
        q[:, 5] = np.arctan2(x_local[:, 1], x_local[:, 0])
        return q
