"""Parametric leaf blades (label 2) in a local frame.

Local frame of every blade: the petiole attaches at the origin, the midrib runs along +x, the
blade's width along ±y, and its upper side faces +z. Place blades with a 4×4 transform
(see `MeshBuilder.add_instances`). Blades are single-sided: the ray caster hits both sides.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

WidthFn = Callable[[np.ndarray], np.ndarray]


# --- outline half-width functions w(u), u ∈ [0,1] base→tip, max ≈ 1 ---------------------------

def elliptic(a: float = 1.0) -> WidthFn:
    return lambda u: np.sin(np.pi * np.clip(u, 0, 1)) ** a


def lanceolate(peak: float = 0.3, tip_power: float = 1.3) -> WidthFn:
    """Widest at `peak` (fraction of length) and tapering to an acute tip."""
    def w(u):
        u = np.clip(u, 0, 1)
        base = np.sin(0.5 * np.pi * np.clip(u / peak, 0, 1)) ** 0.8
        tip = np.clip((1 - u) / (1 - peak), 0, 1) ** tip_power
        return np.where(u < peak, base, tip)
    return w


def obovate(peak: float = 0.7) -> WidthFn:
    """Widest towards the tip (spatulate / paddle outline), rounded apex."""
    def w(u):
        u = np.clip(u, 0, 1)
        lo = np.sin(0.5 * np.pi * np.clip(u / peak, 0, 1)) ** 1.2
        hi = np.sqrt(np.clip(1 - ((u - peak) / (1 - peak)) ** 2, 0, 1))
        return np.where(u < peak, lo, hi)
    return w


def strap(tip_frac: float = 0.12) -> WidthFn:
    """Nearly constant width with a rounded tip (amaryllis, funnel-weed leaves)."""
    def w(u):
        u = np.clip(u, 0, 1)
        base = 0.75 + 0.25 * np.clip(u / 0.15, 0, 1)
        tip = np.sqrt(np.clip((1 - u) / tip_frac, 0, 1))
        return base * np.minimum(1.0, tip)
    return w


def lobed(base: WidthFn, n_lobes: int, depth: float) -> WidthFn:
    """Multiply an outline by a lobing term (pinnatifid / lyrate margins): depth ∈ [0,1)."""
    def w(u):
        lobe = 1 - depth * (0.5 - 0.5 * np.cos(2 * np.pi * n_lobes * np.clip(u, 0, 1)))
        return base(u) * lobe
    return w


def serrate(base: WidthFn, n_teeth: int, depth: float) -> WidthFn:
    """Saw-tooth margin on an outline: `n_teeth` per side, tooth depth as a fraction of width."""
    def w(u):
        frac = (np.clip(u, 0, 1) * n_teeth) % 1.0
        return base(u) * (1 - depth * frac)
    return w


# --- blades -------------------------------------------------------------------------------------

def blade(length_m: float, width_m: float, outline: WidthFn, nu: int = 12, nv: int = 5,
          droop: float = 0.0, fold: float = 0.0, wave_amp_m: float = 0.0, wave_k: float = 6.0,
          twist_rad: float = 0.0, curl: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A grid blade: `nu` stations along the midrib, `2·nv+1` across. Returns (V,3), (F,3).

    droop: tip drop as a fraction of length (quadratic along the midrib; negative lifts);
    fold: V-fold / cup height at the margin as a fraction of width (positive folds up);
    wave_amp_m, wave_k: margin undulation; twist_rad: twist about the midrib at the tip;
    curl: extra arching of the midrib (radians of turn over the whole length).
    """
    u = np.linspace(0.0, 1.0, nu)
    v = np.linspace(-1.0, 1.0, 2 * nv + 1)
    U, V = np.meshgrid(u, v, indexing="ij")
    half = 0.5 * width_m * outline(U)
    # a blade never closes to a point before the tip vertex row, so keep a tiny minimum width
    half = np.maximum(half, 1e-4 * width_m)
    half[-1, :] = np.maximum(half[-1, :], 1e-4)
    x = U * length_m
    y = V * half
    z = fold * width_m * 0.5 * V**2 * outline(U) + wave_amp_m * np.sin(wave_k * np.pi * U) * np.abs(V) ** 2
    z = z - droop * length_m * U**2
    if curl:
        # arch the midrib along a circle of total turn `curl` about the local y axis
        theta = U * curl
        radius = length_m / curl
        x, z = radius * np.sin(theta) - z * np.sin(theta), z * np.cos(theta) + radius * (1 - np.cos(theta))
    if twist_rad:
        ang = twist_rad * U
        y, z = y * np.cos(ang) - z * np.sin(ang), y * np.sin(ang) + z * np.cos(ang)
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    faces = grid_faces(nu, 2 * nv + 1)
    return verts, faces


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Two triangles per quad of a (nu × nv) vertex grid in row-major order."""
    i = np.arange(nu - 1)[:, None]
    j = np.arange(nv - 1)[None, :]
    a = i * nv + j
    b = a + 1
    c = a + nv
    d = c + 1
    return np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                           np.stack([a, d, c], -1).reshape(-1, 3)])


def polar_blade(radius_fn: Callable[[np.ndarray], np.ndarray], n_theta: int = 36, n_r: int = 6,
                centre_offset: tuple[float, float] = (0.0, 0.0), cup_m: float = 0.0,
                droop: float = 0.0, wave_amp_m: float = 0.0, wave_k: int = 7,
                theta_range: tuple[float, float] = (0.0, 2 * np.pi)) -> tuple[np.ndarray, np.ndarray]:
    """A blade in polar form around its attachment point: r(θ) gives the margin distance (m) at
    angle θ (θ = 0 along +x). For peltate (nasturtium, taro) and cordate (coltsfoot) leaves.

    The attachment (petiole) is at the origin; `centre_offset` shifts the ring centre in the
    blade plane. cup_m raises the rim (cupping), droop lowers the +x side (m per m of x),
    wave_amp_m/wave_k undulate the margin. For an open outline (cordate sinus) pass a
    `theta_range` narrower than 2π.
    """
    closed = np.isclose(theta_range[1] - theta_range[0], 2 * np.pi)
    th = np.linspace(theta_range[0], theta_range[1], n_theta, endpoint=not closed)
    R = np.asarray(radius_fn(th), dtype=np.float64)
    s = np.linspace(0.0, 1.0, n_r + 1)[1:]
    cx, cy = centre_offset
    x = cx * (1 - s[:, None]) + s[:, None] * R[None, :] * np.cos(th)[None, :]
    y = cy * (1 - s[:, None]) + s[:, None] * R[None, :] * np.sin(th)[None, :]
    z = cup_m * s[:, None] ** 2 + wave_amp_m * s[:, None] ** 3 * np.sin(wave_k * th)[None, :]
    z = z - droop * np.maximum(x, 0.0)
    ring = np.stack([x, y, z], -1).reshape(-1, 3)
    verts = np.concatenate([[[cx, cy, 0.0]], ring])
    m = n_theta
    jn = (np.arange(m) + 1) % m if closed else np.arange(1, m)
    j0 = np.arange(m) if closed else np.arange(m - 1)
    fan = np.stack([np.zeros_like(j0), 1 + j0, 1 + jn], -1)
    faces = [fan]
    for k in range(n_r - 1):
        a = 1 + k * m + j0
        b = 1 + k * m + jn
        c = 1 + (k + 1) * m + j0
        d = 1 + (k + 1) * m + jn
        faces.append(np.stack([a, c, d], -1))
        faces.append(np.stack([a, d, b], -1))
    return verts, np.concatenate(faces)


def thick_paddle(length_m: float, width_m: float, thickness_m: float, outline: WidthFn,
                 nu: int = 12, nv: int = 6, cup: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed succulent leaf (lens cross-section) for the paddle plant: upper and lower surfaces
    meet at the margin. Returns (V,3), (F,3)."""
    u = np.linspace(0.0, 1.0, nu)
    v = np.linspace(-1.0, 1.0, 2 * nv + 1)
    U, V = np.meshgrid(u, v, indexing="ij")
    w = np.maximum(outline(U), 1e-3)
    x = U * length_m
    y = V * 0.5 * width_m * w
    lens = 0.5 * thickness_m * np.sqrt(np.clip(1 - V**2, 0, 1)) * np.sqrt(w)
    bend = cup * width_m * 0.5 * V**2 * w
    top = np.stack([x, y, bend + lens], -1).reshape(-1, 3)
    bot = np.stack([x, y, bend - lens], -1).reshape(-1, 3)
    nvv = 2 * nv + 1
    f = grid_faces(nu, nvv)
    # share margin vertices (|v| = 1) and midrib ends implicitly by welding top/bottom copies
    verts = np.concatenate([top, bot])
    faces = np.concatenate([f, f[:, ::-1] + len(top)])
    return verts, faces
