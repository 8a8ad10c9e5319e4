"""Swept stems: tubes along 3-D curves with rotation-minimising frames and taper.

Used for every label-1 organ: stems, petioles, scapes, rachises, pedicels, twigs.
"""

from __future__ import annotations

import numpy as np

#: The paper stresses thin stems and petioles; below this radius they alias away at 640 px.
MIN_STEM_RADIUS_M = 0.001


def bezier(ctrl: np.ndarray, n: int) -> np.ndarray:
    """Points (n,3) on the Bézier curve with control points ctrl (k,3), k ≥ 2."""
    ctrl = np.asarray(ctrl, dtype=np.float64)
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = ctrl.copy()
    # de Casteljau, vectorised over t
    pts = np.broadcast_to(pts, (n, *pts.shape)).copy()
    for k in range(len(ctrl) - 1, 0, -1):
        pts = (1 - t[:, :, None]) * pts[:, :k] + t[:, :, None] * pts[:, 1 : k + 1]
    return pts[:, 0]


def rotation_minimizing_frames(path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangents, normals and binormals (P,3) each along a polyline (P,3) by the double-reflection
    method (Wang et al. 2008), so the swept tube does not twist."""
    p = np.asarray(path, dtype=np.float64)
    d = np.diff(p, axis=0)
    seg = np.linalg.norm(d, axis=1, keepdims=True)
    d = d / np.maximum(seg, 1e-12)
    tan = np.empty_like(p)
    tan[0], tan[-1] = d[0], d[-1]
    if len(p) > 2:
        mid = d[:-1] + d[1:]
        n_mid = np.linalg.norm(mid, axis=1, keepdims=True)
        tan[1:-1] = np.where(n_mid > 1e-9, mid / np.maximum(n_mid, 1e-12), d[:-1])
    t0 = tan[0]
    ref = np.array([0.0, 0.0, 1.0]) if abs(t0[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    r = np.cross(t0, ref)
    r /= np.linalg.norm(r)
    normals = np.empty_like(p)
    normals[0] = r
    for i in range(len(p) - 1):
        v1 = p[i + 1] - p[i]
        c1 = v1 @ v1
        if c1 < 1e-20:
            normals[i + 1] = normals[i]
            continue
        rl = normals[i] - (2.0 / c1) * (v1 @ normals[i]) * v1
        tl = tan[i] - (2.0 / c1) * (v1 @ tan[i]) * v1
        v2 = tan[i + 1] - tl
        c2 = v2 @ v2
        normals[i + 1] = rl - (2.0 / c2) * (v2 @ rl) * v2 if c2 > 1e-20 else rl
        normals[i + 1] /= np.linalg.norm(normals[i + 1])
    binormals = np.cross(tan, normals)
    return tan, normals, binormals


def tube(path: np.ndarray, radius_m: np.ndarray | float, sides: int = 8,
         cap_start: bool = False, cap_end: bool = True,
         min_radius_m: float = MIN_STEM_RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
    """Sweep a circle of `sides` vertices along `path` (P,3), radius per path point (P,) or scalar.

    Radii are clamped to `min_radius_m`. Returns vertices (P·sides [+caps], 3) and faces (F,3).
    """
    p = np.asarray(path, dtype=np.float64)
    P = len(p)
    r = np.broadcast_to(np.asarray(radius_m, dtype=np.float64), (P,))
    r = np.maximum(r, min_radius_m)
    _, nrm, bin_ = rotation_minimizing_frames(p)
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.cos(ang)[None, :, None] * nrm[:, None, :] + np.sin(ang)[None, :, None] * bin_[:, None, :]
    verts = (p[:, None, :] + r[:, None, None] * ring).reshape(-1, 3)
    i = np.arange(P - 1)[:, None]
    j = np.arange(sides)[None, :]
    a = i * sides + j
    b = i * sides + (j + 1) % sides
    c = (i + 1) * sides + j
    d = (i + 1) * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)])
    extra_v, extra_f = [verts], [faces]
    n = len(verts)
    for cap, row, flip in ((cap_start, 0, True), (cap_end, P - 1, False)):
        if not cap:
            continue
        extra_v.append(p[row][None])
        ring_idx = row * sides + np.arange(sides)
        nxt = row * sides + (np.arange(sides) + 1) % sides
        centre = np.full(sides, n)
        tri = np.stack([centre, nxt, ring_idx] if flip else [centre, ring_idx, nxt], -1)
        extra_f.append(tri)
        n += 1
    return np.concatenate(extra_v), np.concatenate(extra_f)


def taper(n: int, r_base_m: float, r_tip_m: float, power: float = 1.0) -> np.ndarray:
    """Radii (n,) from base to tip: r_tip + (r_base − r_tip)·(1 − s)^power, s ∈ [0,1]."""
    s = np.linspace(0.0, 1.0, n)
    return r_tip_m + (r_base_m - r_tip_m) * (1.0 - s) ** power


def arc_path(start: np.ndarray, direction: np.ndarray, length_m: float, bend_rad: float,
             n: int = 12, bend_towards: np.ndarray | None = None) -> np.ndarray:
    """A circular-arc polyline (n,3) of arc length `length_m` leaving `start` along `direction`,
    turning by `bend_rad` in total towards `bend_towards` (default: world −z, i.e. drooping)."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    tgt = np.array([0.0, 0.0, -1.0]) if bend_towards is None else np.asarray(bend_towards, float)
    side = tgt - np.dot(tgt, d) * d
    if np.linalg.norm(side) < 1e-9:
        side = np.array([1.0, 0.0, 0.0]) - d[0] * d
    side /= np.linalg.norm(side)
    s = np.linspace(0.0, 1.0, n)[:, None]
    if abs(bend_rad) < 1e-6:
        return np.asarray(start, float) + s * length_m * d
    R = length_m / bend_rad
    th = s * bend_rad
    return np.asarray(start, float) + R * np.sin(th) * d + R * (1 - np.cos(th)) * side


def polyline_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def point_along(path: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit tangent at fraction s ∈ [0,1] of the arc length of a polyline (P,3)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.clip(s, 0.0, 1.0) * cum[-1]
    i = int(np.clip(np.searchsorted(cum, target) - 1, 0, len(seg) - 1))
    w = (target - cum[i]) / max(seg[i], 1e-12)
    tangent = (path[i + 1] - path[i]) / max(seg[i], 1e-12)
    return path[i] + w * (path[i + 1] - path[i]), tangent
