"""The default sensor renderer: Open3D `t.geometry.RaycastingScene` (Embree, CPU).

The scene is built once from labelled mesh parts, each with an instance id (0 = background: ground, pots),
then any number of views are rendered from it. One cast per camera gives planar depth (the rays have
camera-frame z = 1), the hit part (→ instance) and triangle (→ semantic label, through one fancy index into
a concatenated per-face label table with per-part offsets). RGB adds Lambert shading, shadow rays
(`test_occlusions`) and a world-space value-noise texture per material, for the left and the right camera.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.render.frame import RenderedFrame
from sempnbv_cli.render.materials import build_materials, part_override
from sempnbv_cli.render.rays import pinhole_rays
from sempnbv_cli.render.shading import ShadingParams, add_sensor_noise, shade
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics
from sempnbv_cli.sensors.stereo import DEPTH_TRUNCATION_M, STEREO_BASELINE_M, right_camera_pose


@dataclass
class RayHits:
    """Raw first hits of one ray bundle (H,W): t_m float32 (inf on a miss, = planar depth), geometry
    uint32 (part index, INVALID on a miss), primitive uint32 (triangle within the part), normals (H,W,3)
    float32 unit face normals as wound (not flipped), rays (H,W,6) float32 — the renderer's reusable
    buffer, valid until the next cast in the same slot (copy it to keep it)."""

    t_m: np.ndarray
    geometry: np.ndarray
    primitive: np.ndarray
    normals: np.ndarray
    rays: np.ndarray


class RaycastRenderer:
    """Render depth, labels, normals and shaded stereo RGB of a fixed set of labelled mesh parts.

    meshes: the parts (LabeledMesh); instance_ids: one per part (uint16; 0 = background). A part whose
    meta has "albedo_rgb" (and optionally "texture_contrast") is shaded with that colour instead of its
    label colour. nthreads: 0 = all cores. Not thread-safe (ray buffers are reused between calls)."""

    name = "raycast"

    def __init__(self, meshes: Sequence[LabeledMesh], instance_ids: Sequence[int], *, nthreads: int = 0,
                 shading: ShadingParams | None = None, max_depth_m: float = DEPTH_TRUNCATION_M) -> None:
        import open3d as o3d

        if len(meshes) != len(instance_ids):
            raise ValueError(f"{len(meshes)} meshes but {len(instance_ids)} instance ids")
        self._o3c = o3d.core
        self.nthreads = int(nthreads)
        self.shading = shading or ShadingParams()
        self.max_depth_m = float(max_depth_m)
        parts = [(m, int(i)) for m, i in zip(meshes, instance_ids, strict=True) if m.n_faces > 0]
        self.n_parts = len(parts)
        self.n_faces = sum(m.n_faces for m, _ in parts)
        t0 = time.perf_counter()
        self.scene = o3d.t.geometry.RaycastingScene(nthreads=self.nthreads)
        for m, _ in parts:
            self.scene.add_triangles(o3d.core.Tensor(m.vertices), o3d.core.Tensor(m.faces))
        # Lookup tables with one sentinel entry at the end (index n_parts / n_faces → background 0).
        counts = np.array([m.n_faces for m, _ in parts], dtype=np.int64)
        self._offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)     # (G+1,)
        self._labels = np.concatenate([m.face_labels for m, _ in parts] + [np.zeros(1, np.uint8)])
        self._instance = np.array([i for _, i in parts] + [0], dtype=np.uint16)
        self.materials, part_mat = build_materials([part_override(m.meta) for m, _ in parts])
        # appearance follows the organ even where the ground-truth labels do not ("whole" scenes keep the
        # organ labels in meta["material_labels"])
        mats = [np.full(m.n_faces, pm, np.uint16) if pm >= 0
                else np.asarray(m.meta.get("material_labels", m.face_labels)).astype(np.uint16)
                for (m, _), pm in zip(parts, part_mat, strict=True)]
        self._face_material = np.concatenate(mats + [np.zeros(1, np.uint16)])
        self._ray_buffers: dict[tuple, np.ndarray] = {}
        if self.n_parts:      # force the lazy BVH build now, so that render timings exclude it
            self.scene.cast_rays(o3d.core.Tensor(np.array([[0, 0, 0, 0, 0, 1]], dtype=np.float32)))
        self.build_s = time.perf_counter() - t0

    # --- low level -----------------------------------------------------------------------------------
    def _buffer(self, intrinsics: CameraIntrinsics, slot: int) -> np.ndarray:
        key = (intrinsics.height_px, intrinsics.width_px, slot)
        buf = self._ray_buffers.get(key)
        if buf is None:
            buf = self._ray_buffers[key] = np.empty((intrinsics.height_px, intrinsics.width_px, 6), np.float32)
        return buf

    def cast(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, slot: int = 0) -> RayHits:
        """First hits of the pinhole rays of a camera at T_world_cam (4,4) (no truncation applied)."""
        rays = pinhole_rays(intrinsics, T_world_cam, out=self._buffer(intrinsics, slot))
        res = self.scene.cast_rays(self._o3c.Tensor.from_numpy(rays), nthreads=self.nthreads)
        return RayHits(res["t_hit"].numpy(), res["geometry_ids"].numpy(), res["primitive_ids"].numpy(),
                       res["primitive_normals"].numpy(), rays)

    def _labels_and_depth(self, hits: RayHits) -> tuple[np.ndarray, ...]:
        valid = hits.t_m <= self.max_depth_m                 # inf (miss) and > truncation → False
        g = np.where(valid, hits.geometry, np.uint32(self.n_parts))
        g = g.astype(np.intp)
        face = np.take(self._offsets, g)
        face += np.where(valid, hits.primitive, np.uint32(0))
        semantic = np.take(self._labels, face)                # one fancy index over all parts' faces
        instance = np.take(self._instance, g)
        depth = np.where(valid, hits.t_m, np.float32(0.0))
        return depth, semantic, instance, valid

    def _face_normals(self, hits: RayHits) -> np.ndarray:
        """Unit face normals (H·W,3) float32, flipped to face the camera (garbage where nothing was hit)."""
        n = hits.normals.reshape(-1, 3)
        d = hits.rays.reshape(-1, 6)[:, 3:]
        flip = np.where(np.einsum("ij,ij->i", n, d) > 0, np.float32(-1.0), np.float32(1.0))
        return n * flip[:, None]

    def _rgb(self, hits: RayHits, T_world_cam: np.ndarray, rng: np.random.Generator | None,
             normals: np.ndarray | None = None) -> np.ndarray:
        """Shaded image (H,W,3) uint8 of one ray bundle from a camera at T_world_cam (no truncation)."""
        H, W = hits.t_m.shape
        p = self.shading
        t = hits.t_m.reshape(-1)
        hit = np.isfinite(t)
        d = hits.rays.reshape(-1, 6)[:, 3:]
        xyz = d * np.where(hit, t, np.float32(0.0))[:, None]
        xyz += T_world_cam[:3, 3].astype(np.float32)
        n = self._face_normals(hits) if normals is None else normals
        g = np.where(hit, hits.geometry.reshape(-1), np.uint32(self.n_parts))
        face = np.take(self._offsets, g.astype(np.intp))
        face += np.where(hit, hits.primitive.reshape(-1), np.uint32(0))
        mat = np.take(self._face_material, face)
        light = np.asarray(p.light_dir, dtype=np.float32)
        if p.shadows:
            # one shadow ray per pixel (cheaper than compacting to the lit-facing ones); the result only
            # matters where the surface faces the light, as shading zeroes the diffuse term elsewhere
            shadow_rays = np.empty((len(t), 6), dtype=np.float32)
            np.multiply(n, np.float32(p.shadow_offset_m), out=shadow_rays[:, :3])
            shadow_rays[:, :3] += xyz
            shadow_rays[:, 3:] = light
            lit = ~self.scene.test_occlusions(self._o3c.Tensor.from_numpy(shadow_rays),
                                              nthreads=self.nthreads).numpy()
        else:
            lit = np.ones(len(t), dtype=bool)
        img = shade(xyz, n, mat, lit, self.materials, p)
        img[~hit] = np.asarray(p.background_rgb, dtype=np.float32)
        return add_sensor_noise(img.reshape(H, W, 3), rng, p.noise_sigma)

    # --- public --------------------------------------------------------------------------------------
    def render(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, *, rgb: bool = True,
               normals: bool = False, rng: np.random.Generator | None = None,
               baseline_m: float = STEREO_BASELINE_M) -> RenderedFrame:
        """Render the view of the left camera at T_world_cam (4,4) float64.

        rgb=False: depth + semantic + instance only (one cast; fast). rgb=True: also the shaded left and
        right images (right camera = left + baseline_m·x_cam; Gaussian sensor noise drawn from `rng` if
        given, none otherwise). normals=True: world-frame camera-facing face normals of the valid pixels."""
        T = np.array(T_world_cam, dtype=np.float64)
        hits = self.cast(T, intrinsics, slot=0)
        depth, semantic, instance, valid = self._labels_and_depth(hits)
        frame = RenderedFrame(depth, semantic, instance, intrinsics.K, T, float(baseline_m))
        n_left = self._face_normals(hits) if (rgb or normals) else None
        if rgb:
            frame.rgb_left = self._rgb(hits, T, rng, n_left)
            T_right = right_camera_pose(T, baseline_m)
            frame.rgb_right = self._rgb(self.cast(T_right, intrinsics, slot=1), T_right, rng)
        if normals:
            n_left[~valid.reshape(-1)] = 0.0
            frame.normals = n_left.reshape(*depth.shape, 3)
        return frame

    def render_depth(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
        """Planar depth (H,W) float32 m only (0 = nothing within the truncation distance)."""
        return self._labels_and_depth(self.cast(T_world_cam, intrinsics))[0]
