"""Reusable flower builders (label 3): hydrangea floret and mophead cluster, amaryllis trumpet,
nasturtium flower with spur, composite capitulum (gazania).

Local frame of every builder: the flower's base (where the pedicel or peduncle joins) is at the
origin and the flower faces along +z. Each returns (vertices (V,3) m, faces (F,3)); place it with a
4×4 transform, e.g. `make_T(axis_frame(direction), tip_of_pedicel)`.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.plants import leaves
from sempnbv_cli.plants.leaves import WidthFn, grid_faces
from sempnbv_cli.plants.phyllotaxis import fibonacci_sphere
from sempnbv_cli.plants.stems import bezier, taper, tube
from sempnbv_cli.plants.transforms import rot_z

#: Hippeastrum stamens per flower (plus one style).
_N_STAMENS = 6


# --- frames and copies -----------------------------------------------------------------------

def axis_frames(axes: np.ndarray, ref: np.ndarray | None = None) -> np.ndarray:
    """Rotations (N,3,3) that map local +z onto each unit of `axes` (N,3) and local +x as close as
    possible to `ref` (3,) or (N,3) (default world +z; world +x where the axis is vertical)."""
    z = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    r = np.broadcast_to(np.array([0.0, 0.0, 1.0]) if ref is None else np.asarray(ref, float), z.shape)
    x = r - np.sum(r * z, axis=1, keepdims=True) * z
    # axes parallel to the reference: fall back to whichever world axis is least aligned
    bad = np.linalg.norm(x, axis=1) < 1e-6
    if bad.any():
        alt = np.where(np.abs(z[bad, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        x[bad] = alt - np.sum(alt * z[bad], axis=1, keepdims=True) * z[bad]
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)


def axis_frame(axis: np.ndarray, ref: np.ndarray | None = None) -> np.ndarray:
    """Rotation (3,3) mapping local +z onto `axis`, local +x as close as possible to `ref`."""
    return axis_frames(np.asarray(axis, float)[None], ref)[0]


def around_axis(vertices: np.ndarray, faces: np.ndarray, n: int, phase_rad: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """`n` copies of a part rotated about +z by phase + 2πk/n (petal whorls)."""
    ang = phase_rad + 2 * np.pi * np.arange(n) / n
    c, s = np.cos(ang), np.sin(ang)
    v = np.asarray(vertices, dtype=np.float64)
    x = c[:, None] * v[None, :, 0] - s[:, None] * v[None, :, 1]
    y = s[:, None] * v[None, :, 0] + c[:, None] * v[None, :, 1]
    z = np.broadcast_to(v[None, :, 2], x.shape)
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    ff = np.asarray(faces)[None] + (np.arange(n) * len(v))[:, None, None]
    return verts, ff.reshape(-1, 3)


def merge(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate (V,F) parts into one vertex/face pair."""
    verts, faces, off = [], [], 0
    for v, f in parts:
        verts.append(np.asarray(v, dtype=np.float64).reshape(-1, 3))
        faces.append(np.asarray(f, dtype=np.int64).reshape(-1, 3) + off)
        off += len(verts[-1])
    return np.concatenate(verts), np.concatenate(faces)


# --- petals ----------------------------------------------------------------------------------

def petal(length_m: float, width_m: float, outline: WidthFn, angle_start_rad: float,
          angle_end_rad: float, cup: float = 0.0, bend_power: float = 1.0,
          base_radius_m: float = 0.0, base_z_m: float = 0.0, nu: int = 8, nv: int = 2,
          wave_amp_m: float = 0.0, wave_k: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """A curved petal (tepal, sepal, ray) leaving the flower axis towards +x.

    Its midrib lies in the xz plane and starts at (base_radius, 0, base_z); its direction turns
    from `angle_start_rad` to `angle_end_rad` measured from the +z axis (0 = along the axis,
    π/2 = flat and radial, > π/2 = reflexed) as u**bend_power. cup > 0 raises the margins towards
    the flower's inside (fraction of the half-width); wave_amp_m undulates the margin. The grid
    has `nu` stations along the midrib and 2·nv + 1 (nv ≥ 1) across.
    """
    u = np.linspace(0.0, 1.0, nu)
    theta = angle_start_rad + (angle_end_rad - angle_start_rad) * u**bend_power
    tangent = np.stack([np.sin(theta), np.zeros(nu), np.cos(theta)], axis=1)
    inner = np.stack([-np.cos(theta), np.zeros(nu), np.sin(theta)], axis=1)
    step = 0.5 * (tangent[1:] + tangent[:-1]) * (length_m / (nu - 1))
    mid = np.concatenate([[[0.0, 0.0, 0.0]], np.cumsum(step, axis=0)]) + [base_radius_m, 0.0, base_z_m]
    v = np.linspace(-1.0, 1.0, 2 * nv + 1)
    # a small minimum width keeps the base and tip rows free of zero-area slivers
    half = 0.5 * width_m * np.maximum(outline(u), 0.03)
    V = v[None, :]
    lift = cup * half[:, None] * V**2 + wave_amp_m * np.sin(wave_k * np.pi * u)[:, None] * V**2
    verts = (mid[:, None, :] + np.array([0.0, 1.0, 0.0]) * (V * half[:, None])[..., None]
             + inner[:, None, :] * lift[..., None])
    return verts.reshape(-1, 3), grid_faces(nu, 2 * nv + 1)


def clawed(claw_frac: float = 0.3, claw_width: float = 0.2) -> WidthFn:
    """Clawed petal outline: a narrow stalk-like claw, then a rounded (orbicular) limb."""
    centre = 0.5 * (1.0 + claw_frac)
    radius = 0.5 * (1.0 - claw_frac)

    def w(u):
        u = np.clip(u, 0, 1)
        limb = np.sqrt(np.clip(1 - ((u - centre) / radius) ** 2, 0, 1))
        claw = claw_width * (0.6 + 0.4 * np.clip(u / claw_frac, 0, 1))
        return np.where(u < centre, np.maximum(limb, claw), limb)
    return w


def _cone(r0_m: float, r1_m: float, z0_m: float, z1_m: float, sides: int = 12, rows: int = 2
          ) -> tuple[np.ndarray, np.ndarray]:
    """An open truncated-cone surface about +z (floral tubes, involucres)."""
    s = np.linspace(0.0, 1.0, rows)
    r = r0_m + (r1_m - r0_m) * s
    z = z0_m + (z1_m - z0_m) * s
    th = np.linspace(0.0, 2 * np.pi, sides + 1)
    verts = np.stack([r[:, None] * np.cos(th), r[:, None] * np.sin(th),
                      np.broadcast_to(z[:, None], (rows, sides + 1))], axis=-1)
    return verts.reshape(-1, 3), grid_faces(rows, sides + 1)


# --- hydrangea -------------------------------------------------------------------------------

def floret(diameter_m: float, n_sepals: int = 4, cup_m: float | None = None, n_theta: int = 24
           ) -> tuple[np.ndarray, np.ndarray]:
    """A sterile hydrangea floret `diameter_m` across: `n_sepals` broad rounded sepals, as one
    lobed polar disc (notched between sepals) cupped slightly forward (+z). A fan of
    3·n_theta triangles keeps thousands of florets cheap; n_theta a multiple of 2·n_sepals puts
    a vertex on every sepal tip."""
    r_max = 0.5 * diameter_m
    phase = np.pi / n_sepals

    def outline(th):
        # |cos| lobes: full radius mid-sepal, a notch of 35 % radius between sepals
        return r_max * (0.35 + 0.65 * np.abs(np.cos(0.5 * n_sepals * (th - phase))) ** 0.5)
    cup = 0.18 * r_max if cup_m is None else cup_m
    return leaves.polar_blade(outline, n_theta=n_theta, n_r=2, cup_m=cup)


def mophead(rng: np.random.Generator, diameter_m: float, n_florets: int, floret_diameter_m: float,
            min_z: float = -0.5) -> tuple[np.ndarray, np.ndarray]:
    """A globose mophead: `n_florets` florets on a Fibonacci sphere cap (z ≥ min_z of the unit
    sphere), jittered in direction, depth, size and spin. The cap's lowest point is at the origin
    so the head sits on the end of its cane; the head is `diameter_m` across."""
    radius = 0.5 * diameter_m - 0.25 * floret_diameter_m
    dirs = fibonacci_sphere(n_florets, min_z)
    dirs = dirs + rng.normal(0.0, 0.08, dirs.shape)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # random spin about each floret's axis: rotate a random reference vector into its tangent plane
    R = axis_frames(dirs, rng.normal(size=dirs.shape))
    scale = rng.uniform(0.8, 1.15, n_florets)
    depth = radius * rng.uniform(0.9, 1.0, n_florets)
    centre = np.array([0.0, 0.0, -min_z * radius])
    T = np.zeros((n_florets, 4, 4))
    T[:, :3, :3] = R * scale[:, None, None]
    T[:, :3, 3] = centre + dirs * depth[:, None]
    T[:, 3, 3] = 1.0
    v, f = floret(floret_diameter_m)
    vv = np.einsum("nij,vj->nvi", T[:, :3, :3], v) + T[:, None, :3, 3]
    ff = f[None] + (np.arange(n_florets) * len(v))[:, None, None]
    return vv.reshape(-1, 3), ff.reshape(-1, 3)


# --- amaryllis -------------------------------------------------------------------------------

def _tepal_outline(u: np.ndarray) -> np.ndarray:
    """Broad ovate-lanceolate tepal: already half-wide where it leaves the tube (the tepals are
    fused there), widest at 45 %, then an acute tip."""
    u = np.clip(u, 0, 1)
    rise = 0.5 + 0.5 * np.sin(0.5 * np.pi * np.clip(u / 0.45, 0, 1))
    fall = np.clip((1 - u) / 0.55, 0, 1) ** 0.9
    return np.where(u < 0.45, rise, fall)


def trumpet(span_m: float, tube_length_m: float = 0.02, tube_radius_m: float = 0.008,
            n_tepals: int = 6, angle_start_rad: float = 0.35, angle_end_rad: float = 1.6,
            tepal_width_frac: float = 0.6, stamen_frac: float = 0.75, nu: int = 28, nv: int = 6
            ) -> tuple[np.ndarray, np.ndarray]:
    """A Hippeastrum trumpet `span_m` across: a short funnel tube, then `n_tepals` tepals
    (outer whorl at 0°, 120°, 240°, the slightly narrower inner whorl between) curving outward
    from the tube mouth, plus 6 declinate stamens and a style as thin cylinders bending
    towards local −x (the flower's lower side)."""
    mouth_r = 1.6 * tube_radius_m
    # tepal length that makes the whorl `span_m` across for this curvature
    unit, _ = petal(1.0, 0.01, leaves.elliptic(), angle_start_rad, angle_end_rad, bend_power=1.6,
                    nu=nu, nv=1)
    reach = float(np.max(unit[:, 0]))
    length = max(0.5 * span_m - mouth_r, 0.01) / reach
    parts = [_cone(tube_radius_m, mouth_r, 0.0, tube_length_m, sides=24, rows=4)]
    half = n_tepals // 2
    for whorl, (width, phase, z_off) in enumerate(((1.0, 0.0, 0.0), (0.85, np.pi / half, -0.002))):
        v, f = petal(length * (1.0 - 0.05 * whorl), tepal_width_frac * length * width, _tepal_outline,
                     angle_start_rad, angle_end_rad, cup=0.25, bend_power=1.6,
                     base_radius_m=mouth_r * 0.9, base_z_m=tube_length_m + z_off, nu=nu, nv=nv)
        parts.append(around_axis(v, f, half, phase))
    # stamens and style: from the tube floor along the axis, bowing to the lower side (−x)
    # and curving up at the tip
    for k in range(_N_STAMENS + 1):
        is_style = k == _N_STAMENS
        spread = (k - 2.5) * 0.0025 if not is_style else 0.0
        ln = length * (stamen_frac + (0.12 if is_style else 0.0) + 0.015 * (k % 3))
        ctrl = np.array([[0.0, spread * 0.3, 0.3 * tube_length_m],
                         [-0.35 * ln, spread, 0.45 * ln],
                         [-0.45 * ln, spread * 1.4, 0.95 * ln]])
        path = bezier(ctrl, 6)
        parts.append(tube(path, taper(6, 0.0012, 0.001), sides=6, cap_end=True))
        if not is_style:
            # anther: a short fat segment across the filament tip
            tip = path[-1]
            parts.append(tube(np.array([tip - [0.0, 0.0, 0.004], tip + [0.0, 0.0, 0.004]]), 0.0018,
                              sides=4, cap_start=True, cap_end=True))
    return merge(parts)


# --- nasturtium ------------------------------------------------------------------------------

def nasturtium(diameter_m: float, spur_length_m: float, angle_start_rad: float = 0.55,
               angle_end_rad: float = 1.35, nu: int = 8, nv: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A Tropaeolum flower `diameter_m` across: 5 clawed petals flaring into an open funnel
    (the two upper ones, towards local +x, a little larger) plus a backward conical nectar spur
    `spur_length_m` long leaving the back of the flower and curving towards +x."""
    unit, _ = petal(1.0, 0.01, clawed(), angle_start_rad, angle_end_rad, nu=nu, nv=1)
    reach = float(np.max(unit[:, 0]))
    base_r = 0.004
    length = max(0.5 * diameter_m - base_r, 0.008) / reach
    parts = []
    for k in range(5):
        upper = k in (0, 4)
        v, f = petal(length * (1.05 if upper else 0.95), length * (0.9 if upper else 0.8), clawed(),
                     angle_start_rad, angle_end_rad, cup=0.15, base_radius_m=base_r,
                     nu=nu, nv=nv, wave_amp_m=0.06 * length, wave_k=4.0)
        parts.append((v @ rot_z(2 * np.pi * (k + 0.5) / 5).T, f))
    # receptacle/calyx cup joining petals and spur
    parts.append(_cone(0.003, base_r * 1.3, -0.006, 0.002, sides=10, rows=2))
    ctrl = np.array([[0.002, 0.0, -0.004], [0.004, 0.0, -0.5 * spur_length_m],
                     [0.35 * spur_length_m, 0.0, -0.9 * spur_length_m]])
    path = bezier(ctrl, 7)
    parts.append(tube(path, taper(7, 0.0045, 0.001, power=1.2), sides=8, cap_end=True))
    return merge(parts)


# --- composite head --------------------------------------------------------------------------

def capitulum(diameter_m: float, disc_diameter_m: float, n_rays: int, ray_angle_rad: float = 1.45,
              involucre_height_m: float = 0.008, ray_width_frac: float = 0.85,
              rng: np.random.Generator | None = None, ray_nu: int = 10, ray_nv: int = 2,
              disc_n_theta: int = 36, disc_n_r: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A daisy-type head `diameter_m` across: a cup-shaped involucre, a slightly domed disc of
    `disc_diameter_m` on top and `n_rays` strap ray florets around it. ray_width_frac: total ray
    width as a fraction of the circumference at mid-ray (1 makes neighbouring rays touch)."""
    r_disc = 0.5 * disc_diameter_m
    zt = involucre_height_m
    parts = [_cone(0.004, r_disc, 0.0, zt, sides=disc_n_theta, rows=4)]
    disc, disc_f = leaves.polar_blade(lambda th: np.full_like(th, r_disc), n_theta=disc_n_theta,
                                      n_r=disc_n_r)
    rho = np.linalg.norm(disc[:, :2], axis=1) / r_disc
    disc[:, 2] = zt + 0.12 * r_disc * (1 - rho**2)
    parts.append((disc, disc_f))
    ray_len = max(0.5 * diameter_m - 0.9 * r_disc, 0.005) / np.sin(ray_angle_rad)
    ray_w = ray_width_frac * 2 * np.pi * (0.9 * r_disc + 0.5 * ray_len) / n_rays
    jitter = (rng.uniform(-0.08, 0.08, n_rays) if rng is not None else np.zeros(n_rays))
    v, f = petal(ray_len, ray_w, leaves.strap(tip_frac=0.25), ray_angle_rad - 0.15,
                 ray_angle_rad + 0.1, cup=0.15, base_radius_m=0.9 * r_disc, base_z_m=zt, nu=ray_nu,
                 nv=ray_nv)
    for k in range(n_rays):
        # alternate rays sit a hair higher so overlapping rays do not z-fight
        lift = np.array([0.0, 0.0, 0.0006 * (k % 2)])
        parts.append((v @ rot_z(2 * np.pi * k / n_rays + jitter[k]).T + lift, f))
    return merge(parts)
