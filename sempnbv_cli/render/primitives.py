"""The analytic ray caster: exact first hits of rays with planes, rectangles, ellipses, boxes and spheres.

The companion of the mesh backend (`raycast`, Embree) for scenes made of a few closed-form surfaces, where a
triangle mesh would only approximate a sphere or an ellipse: the generic stereo set
(`datasets.stereo_generic`) renders through it, so its ground-truth depth is exact in float64. Rays come from
`rays.camera_directions` like the mesh backend's; with directions of camera-frame z = 1 from an origin at
z = 0 the ray parameter of a hit is its planar depth, as in Open3D's casts.

A primitive is any object with `kind` (one of PRIMITIVE_KINDS), `centre_m` (3,), `axes` (3,3) whose columns
are its orthonormal x, y, z axes, and `half_m` (3,): rect/ellipse (a, b, 0) in the x-y plane (normal z), box
half-sides, sphere (r, r, r); unused for the infinite "plane" through `centre_m` with normal z.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

#: Primitive kinds the caster intersects.
PRIMITIVE_KINDS = ("plane", "rect", "ellipse", "box", "sphere")


class Primitive(Protocol):
    """What the caster reads of a primitive (see the module docstring)."""

    kind: str
    centre_m: np.ndarray
    axes: np.ndarray
    half_m: np.ndarray


def bounding_radius_m(prim: Primitive) -> float:
    """Radius of a ball around `centre_m` that holds the (finite) primitive, m."""
    return float(prim.half_m[0]) if prim.kind == "sphere" else float(np.linalg.norm(prim.half_m))


def _ray_bounds(prim: Primitive, origin: np.ndarray) -> tuple[float, float, float, float] | None:
    """Conservative (x/z, y/z) box of the directions from `origin` that can hit `prim` (None: any ray may):
    the extremes of x/z and y/z over the primitive's bounding cube lie at its corners."""
    if prim.kind == "plane":
        return None
    r = bounding_radius_m(prim)
    rel = prim.centre_m - origin
    if rel[2] - r <= 0:
        return None
    corners = rel + r * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    x, y = corners[:, 0] / corners[:, 2], corners[:, 1] / corners[:, 2]
    return x.min(), x.max(), y.min(), y.max()


def intersect(prim: Primitive, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First hit of rays origin + t·dirs (dirs (M,3) with z = 1, so t is depth for a z = 0 origin) with `prim`.
    Returns t (M,) float64 (inf: no hit) and the unit normal (M,3) float64 at the hit (outward, or the plane's z)."""
    rel = origin - prim.centre_m
    t = np.full(len(dirs), np.inf)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if prim.kind in ("plane", "rect", "ellipse"):
            n = prim.axes[:, 2]
            tp = -(rel @ n) / (dirs @ n)
            hit = np.isfinite(tp) & (tp > 0)
            if prim.kind != "plane":
                local = (rel + tp[:, None] * dirs) @ prim.axes[:, :2]
                a, b = prim.half_m[0], prim.half_m[1]
                inside = ((np.abs(local[:, 0]) <= a) & (np.abs(local[:, 1]) <= b) if prim.kind == "rect"
                          else (local[:, 0] / a) ** 2 + (local[:, 1] / b) ** 2 <= 1.0)
                hit &= inside
            t[hit] = tp[hit]
            return t, np.broadcast_to(n, dirs.shape)
        if prim.kind == "sphere":
            r = prim.half_m[0]
            a = np.einsum("ij,ij->i", dirs, dirs)
            b = dirs @ rel
            disc = b * b - a * (rel @ rel - r * r)
            ts = (-b - np.sqrt(disc)) / a
            hit = (disc >= 0) & (ts > 0)
            t[hit] = ts[hit]
            normal = (rel + np.where(hit, ts, 0.0)[:, None] * dirs) / r
            return t, normal
        # box: slab test in the box frame
        o_l, d_l = rel @ prim.axes, dirs @ prim.axes
        t1, t2 = (-prim.half_m - o_l) / d_l, (prim.half_m - o_l) / d_l
        lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
        near, far = lo.max(axis=1), hi.min(axis=1)
        hit = (near <= far) & (near > 0)
        t[hit] = near[hit]
        face = lo.argmax(axis=1)
        n_local = np.zeros_like(d_l)
        n_local[np.arange(len(d_l)), face] = -np.sign(d_l[np.arange(len(d_l)), face])
        return t, n_local @ prim.axes.T


def cast_primitives(prims: Sequence[Primitive], origin: np.ndarray, dirs: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of each ray origin (3,) + t·dirs (M,3) over `prims`: t (M,) float64 (inf: none), primitive
    index (M,) int16 (−1: none), unit normal (M,3) float64 at the hit (zero where none)."""
    m = len(dirs)
    t_best = np.full(m, np.inf)
    index = np.full(m, -1, dtype=np.int16)
    normal = np.zeros((m, 3))
    dx, dy = np.ascontiguousarray(dirs[:, 0]), np.ascontiguousarray(dirs[:, 1])
    for k, prim in enumerate(prims):
        bounds = _ray_bounds(prim, origin)
        if bounds is None:
            sel = np.arange(m)
        else:
            x0, x1, y0, y1 = bounds
            sel = np.flatnonzero((dx >= x0) & (dx <= x1) & (dy >= y0) & (dy <= y1))
            if len(sel) == 0:
                continue
        t, n = intersect(prim, origin, dirs[sel])
        closer = t < t_best[sel]
        idx = sel[closer]
        t_best[idx], index[idx], normal[idx] = t[closer], k, n[closer]
    return t_best, index, normal
