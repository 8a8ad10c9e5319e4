"""Quick organ-coloured previews of labelled meshes (orthographic or pinhole) by Open3D ray casting.

Used for contact sheets and scene overviews; the sensor renderer for datasets lives beside it.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LABEL_COLORS, LabeledMesh

#: Light direction (towards the light) for preview shading, world frame.
_LIGHT_DIR = np.array([0.35, -0.45, 0.82]) / np.linalg.norm([0.35, -0.45, 0.82])


def _scene(meshes: list[LabeledMesh]):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(m.vertices.astype(np.float32)),
                            o3d.core.Tensor(m.faces.astype(np.uint32)))
    return scene


def shade_hits(meshes: list[LabeledMesh], rays: np.ndarray, colors: np.ndarray | None = None,
               background: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """Cast rays (H,W,6) [origin, direction] against the meshes and return an (H,W,3) uint8
    image coloured by semantic label (or per-mesh `colors` (len(meshes),3)), Lambert-shaded."""
    import open3d as o3d

    scene = _scene(meshes)
    res = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    gid = res["geometry_ids"].numpy().astype(np.int64)
    pid = res["primitive_ids"].numpy().astype(np.int64)
    nrm = res["primitive_normals"].numpy()
    hit = res["t_hit"].numpy() < np.inf
    H, W = gid.shape
    img = np.empty((H, W, 3), dtype=np.float32)
    img[:] = background
    if not hit.any():
        return img.astype(np.uint8)
    label_tables = [m.face_labels for m in meshes]
    offsets = np.concatenate([[0], np.cumsum([len(t) for t in label_tables])])
    all_labels = np.concatenate(label_tables)
    g, p = gid[hit], pid[hit]
    if colors is None:
        base = LABEL_COLORS[all_labels[offsets[g] + p]].astype(np.float32)
    else:
        base = np.asarray(colors, dtype=np.float32)[g]
    d = rays[..., 3:][hit]
    n = nrm[hit]
    n = n * -np.sign(np.sum(n * d, axis=1, keepdims=True) + 1e-12)
    lam = np.clip(n @ _LIGHT_DIR, 0, 1)
    img[hit] = base * (0.45 + 0.55 * lam[:, None])
    return np.clip(img, 0, 255).astype(np.uint8)


def ortho_rays(centre: np.ndarray, view_dir: np.ndarray, up: np.ndarray, extent_m: float,
               size_px: tuple[int, int]) -> np.ndarray:
    """Parallel rays (H,W,6) looking along `view_dir`, covering a square of side `extent_m`
    (the longer image side) centred on `centre`."""
    W, H = size_px
    d = np.asarray(view_dir, float) / np.linalg.norm(view_dir)
    right = np.cross(d, up)
    right /= np.linalg.norm(right)
    down = np.cross(d, right)
    px = extent_m / max(W, H)
    u = (np.arange(W) + 0.5 - W / 2) * px
    v = (np.arange(H) + 0.5 - H / 2) * px
    origins = (np.asarray(centre, float) - 10.0 * d
               + u[None, :, None] * right + v[:, None, None] * down)
    dirs = np.broadcast_to(d, origins.shape)
    return np.concatenate([origins, dirs], axis=-1)


def plant_views(mesh: LabeledMesh, size_px: int = 256, extra: list[LabeledMesh] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Top-down and side (looking along +y) orthographic previews (size,size,3) uint8 each."""
    lo, hi = mesh.bounds()
    meshes = [mesh] + list(extra or [])
    centre = 0.5 * (lo + hi)
    extent = float(max(hi - lo)) * 1.08 + 1e-3
    top = shade_hits(meshes, ortho_rays(centre, [0, 0, -1], [0, 1, 0], extent, (size_px, size_px)))
    side = shade_hits(meshes, ortho_rays(centre, [0, 1, 0], [0, 0, 1], extent, (size_px, size_px)))
    return top, side


def look_at_rays(eye: np.ndarray, target: np.ndarray, fx_px: float, size_px: tuple[int, int]
                 ) -> np.ndarray:
    """Pinhole rays (H,W,6) from `eye` towards `target` (world z up), focal length fx_px."""
    W, H = size_px
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    right = np.cross(f, up)
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    u = (np.arange(W) + 0.5 - W / 2) / fx_px
    v = (np.arange(H) + 0.5 - H / 2) / fx_px
    dirs = f + u[None, :, None] * right + v[:, None, None] * down
    origins = np.broadcast_to(np.asarray(eye, float), dirs.shape)
    return np.concatenate([origins, dirs], axis=-1)
