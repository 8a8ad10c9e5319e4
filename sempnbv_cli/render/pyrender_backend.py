"""Optional renderer backend: pyrender (OpenGL rasterisation, headless on OSMesa or EGL) for PBR-lit RGB.

Same interface and conventions as `RaycastRenderer`: built once from labelled mesh parts with an instance id
each, then `render(T_world_cam, intrinsics, ...) -> RenderedFrame`. Per view it draws

- a SEG pass (flat colours, no multisampling): one mesh node per (part, semantic label) group (split further
  by appearance where meta["material_labels"] differs from the labels), whose colour is the 24-bit code
  group index + 1; decoding the colours gives the semantic (uint8) and instance (uint16)
  images, and the same pass's depth buffer gives planar depth in metres (0 = nothing hit or beyond the
  truncation distance);
- a lit colour pass (metallic-roughness PBR, one directional light plus ambient) for the left camera and one
  for the right camera (left + baseline along the camera's +x);
- only when normals are asked for: a FLAT pass of a second scene whose vertex colours encode the face normals.

pyrender's SEG and DEPTH_ONLY passes always cull back faces (`material.doubleSided` is ignored there), and
plant leaves are single sheets. Every group mesh therefore carries a reversed-winding copy of its faces with
negated normals, and all passes cull back faces: from either side exactly one copy is drawn, and its normal
faces the camera (as the raycast backend's normals, flipped towards the camera, do).

Cameras: OpenCV poses (x right, y down, z forward) are turned into pyrender's OpenGL camera pose (x right,
y up, looking along −z) by T_world_cam · diag(1, −1, −1, 1); an `IntrinsicsCamera(fx, fy, cx, cy)` with
explicit znear / zfar puts pixel (u, v) centres at (u + 0.5, v + 0.5), as `pinhole_rays` does.

GL platform: PYOPENGL_PLATFORM is chosen (osmesa if libOSMesa is found and PyOpenGL ≥ 3.1.5, else egl) and
set in os.environ before pyrender / OpenGL are first imported, which happens lazily in the constructor, so
`import sempnbv_cli` never touches OpenGL. Install: `pip install 'sempnbv-cli[pyrender]'` (the `pyrender2`
fork, imported as `pyrender`, with PyOpenGL 3.1.10) and `apt-get install -y libosmesa6`. Stock pyrender
0.1.45 also works (PyOpenGL ≥ 3.1.5 installed past its pin for OSMesa; a numpy-2 `np.infty` shim is set).
"""

from __future__ import annotations

import ctypes.util
import functools
import importlib
import importlib.metadata
import math
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

from sempnbv_cli.errors import SempnbvError
from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.render.frame import RenderedFrame
from sempnbv_cli.render.materials import build_materials, part_override
from sempnbv_cli.render.shading import ShadingParams, add_sensor_noise
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics
from sempnbv_cli.sensors.stereo import DEPTH_TRUNCATION_M, STEREO_BASELINE_M, right_camera_pose

#: What to install when the backend cannot start.
INSTALL_HINT = ("install the extra with `pip install 'sempnbv-cli[pyrender]'` (pyrender2 + PyOpenGL>=3.1.9) "
                "and the OSMesa library with `apt-get install -y libosmesa6` (or use EGL: "
                "libegl1 libegl-mesa0 libgl1-mesa-dri, PYOPENGL_PLATFORM=egl)")
#: Oldest PyOpenGL whose OSMesa bindings have OSMesaCreateContextAttribs (pyrender's OSMesa platform).
MIN_PYOPENGL_FOR_OSMESA = (3, 1, 5)
#: OpenCV camera frame → OpenGL camera frame (flip y and z), right-multiplied onto T_world_cam.
OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
#: pyrender's PBR diffuse term is (1 − F)·c_diff/π with c_diff = albedo·(1 − 0.04): light intensity scale.
_PBR_DIFFUSE_SCALE = math.pi / (1.0 - 0.04)
#: Display gamma of pyrender's colour shader (output = linear^(1/2.2)).
_GAMMA = 2.2


class PyrenderUnavailableError(SempnbvError, RuntimeError):
    """The pyrender backend cannot start: the package, an OpenGL library or a GL context is missing."""


def opengl_camera_pose(T_world_cam: np.ndarray) -> np.ndarray:
    """pyrender (OpenGL) camera pose (4,4) float64 of an OpenCV camera at T_world_cam (4,4)."""
    return np.asarray(T_world_cam, dtype=np.float64) @ OPENCV_TO_OPENGL


def _version_tuple(text: str) -> tuple[int, ...]:
    out = []
    for piece in text.split(".")[:3]:
        digits = "".join(ch for ch in piece if ch.isdigit())
        out.append(int(digits) if digits else 0)
    return tuple(out)


def _installed_version(dist: str) -> tuple[int, ...] | None:
    try:
        return _version_tuple(importlib.metadata.version(dist))
    except importlib.metadata.PackageNotFoundError:
        return None


def choose_gl_platform() -> str:
    """The headless PyOpenGL platform to use ("osmesa" or "egl"), set in os.environ["PYOPENGL_PLATFORM"].

    An explicit PYOPENGL_PLATFORM is kept if it is osmesa or egl. Otherwise: osmesa when libOSMesa is found
    and PyOpenGL ≥ 3.1.5 is installed, else egl when libEGL is found. Raises PyrenderUnavailableError when
    neither is usable, or when PyOpenGL was already imported without a headless platform."""
    env = os.environ.get("PYOPENGL_PLATFORM")
    if env:
        if env not in ("osmesa", "egl"):
            raise PyrenderUnavailableError(
                f"PYOPENGL_PLATFORM={env!r}: the pyrender backend renders headless and needs 'osmesa' or 'egl'")
        return env
    loaded = sys.modules.get("OpenGL.platform")
    if loaded is not None:          # PyOpenGL fixed its platform at that import: keep it if it is headless
        name = type(getattr(loaded, "PLATFORM", None)).__module__.rsplit(".", 1)[-1]
        if name not in ("osmesa", "egl"):
            raise PyrenderUnavailableError(
                f"PyOpenGL was loaded with the {name!r} platform before the pyrender backend could choose a "
                "headless one; set PYOPENGL_PLATFORM=osmesa (or egl) in the environment before starting Python")
        os.environ["PYOPENGL_PLATFORM"] = name
        return name
    pyopengl = _installed_version("PyOpenGL")
    if pyopengl is None:
        raise PyrenderUnavailableError(f"the pyrender backend needs PyOpenGL, which is not installed; {INSTALL_HINT}")
    if ctypes.util.find_library("OSMesa") and pyopengl >= MIN_PYOPENGL_FOR_OSMESA:
        choice = "osmesa"
    elif ctypes.util.find_library("EGL"):
        choice = "egl"
    else:
        raise PyrenderUnavailableError(f"no headless OpenGL library (libOSMesa or libEGL) was found; {INSTALL_HINT}")
    os.environ["PYOPENGL_PLATFORM"] = choice
    return choice


def import_pyrender():
    """Import pyrender headless (choosing the GL platform first) and return the module.

    Stock pyrender 0.1.45 uses `np.infty`, removed in numpy 2: the alias is restored for it (the pyrender2
    fork does not need it). Raises PyrenderUnavailableError if the package is missing or fails to import."""
    platform = choose_gl_platform()
    if _installed_version("pyrender2") is None and _installed_version("pyrender") is not None \
            and not hasattr(np, "infty"):
        np.infty = np.inf  # noqa: NPY201 - restores the alias that stock pyrender reads
    try:
        return importlib.import_module("pyrender")
    except ImportError as e:
        raise PyrenderUnavailableError(f"cannot import pyrender ({e}); {INSTALL_HINT}") from e
    except Exception as e:      # a broken GL library surfaces as OSError / AttributeError etc. at import
        raise PyrenderUnavailableError(f"pyrender failed to import on PYOPENGL_PLATFORM={platform} "
                                       f"({type(e).__name__}: {e}); {INSTALL_HINT}") from e


def _destroy_egl_context_only(gl_platform) -> None:
    """Destroy a pyrender EGLPlatform's context without eglTerminate: Mesa hands every EGL renderer of the
    process the same display, and terminating it breaks the contexts of the other renderers."""
    from OpenGL.EGL import eglDestroyContext

    if gl_platform._egl_display is not None and gl_platform._egl_context is not None:
        eglDestroyContext(gl_platform._egl_display, gl_platform._egl_context)
    gl_platform._egl_context = None
    gl_platform._egl_display = None


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals (F,3) float32 as wound (zero for degenerate faces)."""
    v = vertices.astype(np.float64)
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return (n / np.where(norm > 0, norm, 1.0)).astype(np.float32)


def double_sided_arrays(vertices: np.ndarray, faces: np.ndarray, smooth: bool
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (N,3) float32, unit normals (N,3) float32 and triangle indices (2F,3) uint32 of faces
    (F,3) of `vertices` (V,3) plus their reversed-winding copies with negated normals.

    smooth=False: unshared vertices (N = 6F) with face normals; smooth=True: the used vertices twice
    (N = 2V') with area-weighted vertex normals (a face's own normal where these cancel)."""
    fn = _face_normals(vertices, faces)
    if smooth:
        used, inv = np.unique(faces.reshape(-1), return_inverse=True)
        f = inv.reshape(-1, 3).astype(np.uint32)
        pos = vertices[used].astype(np.float32)
        v = pos.astype(np.float64)
        area_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])       # 2·area·normal
        vn = np.zeros_like(v)
        for k in range(3):
            np.add.at(vn, f[:, k], area_n)
        fallback = np.zeros_like(pos)
        for k in range(3):
            fallback[f[:, k]] = fn
        norm = np.linalg.norm(vn, axis=1, keepdims=True)
        nrm = np.where(norm > 1e-20, vn / np.where(norm > 0, norm, 1.0), fallback).astype(np.float32)
    else:
        pos = vertices[faces.reshape(-1)].astype(np.float32)
        nrm = np.repeat(fn, 3, axis=0)
        f = np.arange(len(pos), dtype=np.uint32).reshape(-1, 3)
    n = np.uint32(len(pos))
    back = f[:, [0, 2, 1]] + n
    return np.concatenate([pos, pos]), np.concatenate([nrm, -nrm]), np.concatenate([f, back])


def code_colors(codes: np.ndarray) -> np.ndarray:
    """Exact 8-bit SEG colours (N,3) uint8 of 24-bit codes (N,): R = bits 16–23, G = 8–15, B = 0–7."""
    c = np.asarray(codes, dtype=np.uint32)
    return np.stack([(c >> 16) & 0xFF, (c >> 8) & 0xFF, c & 0xFF], axis=-1).astype(np.uint8)


def decode_colors(rgb: np.ndarray) -> np.ndarray:
    """24-bit codes (H,W) int64 of a SEG image (H,W,3) uint8 (inverse of `code_colors`)."""
    c = rgb.astype(np.int64)
    return (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]


class PyrenderRenderer:
    """Render depth, labels, normals and PBR-lit stereo RGB of a fixed set of labelled mesh parts with pyrender.

    meshes: the parts (LabeledMesh); instance_ids: one per part (uint16; 0 = background). A part whose meta
    has "albedo_rgb" is coloured with it, others per face by label (`materials.LABEL_ALBEDO_RGB`; by
    meta["material_labels"] where given), as base colours converted from sRGB to linear.
    shading: the light direction, ambient and diffuse weights (mapped so that the gamma-encoded output has
    the raycast backend's brightness at n·l = 0 and 1), background colour and sensor noise; its `shadows`
    and texture settings are not used. shadows: pyrender's directional shadow map (off by default).
    smooth_normals: vertex normals for the lit pass (face normals otherwise). roughness: PBR roughness.
    znear_m / zfar_m: the clip planes (m); depth beyond max_depth_m reads 0. viewport_px: (W, H) of the GL
    context made at construction (on OSMesa a render at another size re-creates it once).
    Raises PyrenderUnavailableError when pyrender or a headless GL context cannot be had. Not thread-safe.
    """

    name = "pyrender"

    def __init__(self, meshes: Sequence[LabeledMesh], instance_ids: Sequence[int], *,
                 shading: ShadingParams | None = None, max_depth_m: float = DEPTH_TRUNCATION_M,
                 smooth_normals: bool = True, roughness: float = 0.85, shadows: bool = False,
                 znear_m: float = 0.005, zfar_m: float = 100.0, viewport_px: tuple[int, int] = (640, 360)) -> None:
        if len(meshes) != len(instance_ids):
            raise ValueError(f"{len(meshes)} meshes but {len(instance_ids)} instance ids")
        t0 = time.perf_counter()
        self._pr = pr = import_pyrender()
        self.platform = os.environ["PYOPENGL_PLATFORM"]
        self.shading = shading or ShadingParams()
        self.max_depth_m = float(max_depth_m)
        self.znear_m, self.zfar_m = float(znear_m), float(zfar_m)
        self.shadows = bool(shadows)
        self._smooth = bool(smooth_normals)
        parts = [(m, int(i)) for m, i in zip(meshes, instance_ids, strict=True) if m.n_faces > 0]
        self.n_parts = len(parts)
        self.n_faces = sum(m.n_faces for m, _ in parts)
        self._parts = parts
        materials, part_mat = build_materials([part_override(m.meta) for m, _ in parts])
        p = self.shading
        bg = np.asarray(p.background_rgb, dtype=np.float64) / 255.0
        ambient = float(p.ambient) ** _GAMMA
        diffuse = (float(p.ambient) + float(p.diffuse)) ** _GAMMA - ambient
        self.scene = pr.Scene(bg_color=[*bg, 1.0], ambient_light=np.full(3, ambient))
        self._pbr: dict[int, object] = {}
        self._seg_map: dict = {}
        groups_instance, groups_label = [0], [0]                 # code 0 = nothing hit
        self._groups: list[tuple[int, int, np.ndarray]] = []     # (part index, label, faces (n,3))
        for k, ((m, inst), pm) in enumerate(zip(parts, part_mat, strict=True)):
            # appearance follows the organ even where the labels do not ("whole" scenes keep the organ labels
            # in meta["material_labels"]), so a group is one (semantic label, appearance label) pair
            looks = np.asarray(m.meta.get("material_labels", m.face_labels)).astype(np.int64).reshape(-1)
            for label, look in np.unique(np.stack([m.face_labels.astype(np.int64), looks], axis=1), axis=0):
                faces = m.faces[(m.face_labels == label) & (looks == look)]
                mat_id = int(pm) if pm >= 0 else int(look)
                material = self._pbr.get(mat_id)
                if material is None:
                    base = (materials.albedo[mat_id].astype(np.float64) / 255.0) ** _GAMMA
                    material = self._pbr[mat_id] = pr.MetallicRoughnessMaterial(
                        baseColorFactor=[*base, 1.0], metallicFactor=0.0, roughnessFactor=float(roughness),
                        doubleSided=False)
                pos, nrm, idx = double_sided_arrays(m.vertices, faces, self._smooth)
                mesh = pr.Mesh([pr.Primitive(positions=pos, normals=nrm, indices=idx, material=material)])
                node = self.scene.add(mesh)
                self._groups.append((k, int(label), faces))
                self._seg_map[node] = code_colors(np.array([len(self._groups)]))[0]
                groups_instance.append(inst)
                groups_label.append(int(label))
        self._group_instance = np.array(groups_instance, dtype=np.uint16)      # (G+1,)
        self._group_label = np.array(groups_label, dtype=np.uint8)             # (G+1,)
        light_z = np.asarray(p.light_dir, dtype=np.float64)
        light_z /= np.linalg.norm(light_z)
        self.scene.add(pr.DirectionalLight(color=np.ones(3), intensity=diffuse * _PBR_DIFFUSE_SCALE),
                       pose=self._frame_with_z(light_z))                     # shines along −z = −light_dir
        camera = pr.IntrinsicsCamera(fx=1.0, fy=1.0, cx=0.0, cy=0.0, znear=self.znear_m, zfar=self.zfar_m)
        self._camera_node = self.scene.add(camera, pose=np.eye(4))
        self._normal_scene = None
        self._normal_camera_node = None
        try:
            self._gl = pr.OffscreenRenderer(int(viewport_px[0]), int(viewport_px[1]))
        except Exception as e:
            raise PyrenderUnavailableError(
                f"cannot create a headless OpenGL context on PYOPENGL_PLATFORM={self.platform} "
                f"({type(e).__name__}: {e}); {INSTALL_HINT}") from e
        if self.platform == "egl":     # pyrender terminates the shared EGL display, killing other renderers
            gl_platform = self._gl._platform
            gl_platform.delete_context = functools.partial(_destroy_egl_context_only, gl_platform)
        self.build_s = time.perf_counter() - t0

    # --- low level -----------------------------------------------------------------------------------
    @staticmethod
    def _frame_with_z(z: np.ndarray) -> np.ndarray:
        """A rigid pose (4,4) at the origin whose z axis is the unit vector z (3,)."""
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(z, x), z
        return T

    def _set_camera(self, scene, node, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics) -> None:
        cam = node.camera
        cam.fx, cam.fy, cam.cx, cam.cy = (float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx),
                                          float(intrinsics.cy))
        scene.set_pose(node, opengl_camera_pose(T_world_cam))
        self._gl.viewport_width, self._gl.viewport_height = intrinsics.width_px, intrinsics.height_px

    def _depth(self, depth: np.ndarray) -> np.ndarray:
        """pyrender linear depth (H,W) → planar depth (H,W) float32 m, 0 beyond the truncation distance."""
        d = np.array(depth, dtype=np.float32)          # a C-contiguous copy (pyrender returns a flipped view)
        d[d > self.max_depth_m] = 0.0
        return d

    def _seg(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, ...]:
        """Depth (H,W) float32 m, semantic (H,W) uint8, instance (H,W) uint16 of the left camera."""
        self._set_camera(self.scene, self._camera_node, T_world_cam, intrinsics)
        color, depth = self._gl.render(self.scene, flags=self._pr.RenderFlags.SEG, seg_node_map=self._seg_map)
        depth = self._depth(depth)
        code = decode_colors(color)
        code[(depth <= 0) | (code >= len(self._group_label))] = 0
        return depth, np.take(self._group_label, code), np.take(self._group_instance, code)

    def _rgb(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, rng: np.random.Generator | None
             ) -> np.ndarray:
        """Lit image (H,W,3) uint8 of a camera at T_world_cam (no truncation), with sensor noise if rng."""
        self._set_camera(self.scene, self._camera_node, T_world_cam, intrinsics)
        flags = self._pr.RenderFlags.NONE
        if self.shadows:
            flags |= self._pr.RenderFlags.SHADOWS_DIRECTIONAL
        color, _ = self._gl.render(self.scene, flags=flags)
        return add_sensor_noise(np.asarray(color[..., :3], dtype=np.float32), rng, self.shading.noise_sigma)

    def _build_normal_scene(self) -> None:
        """The FLAT-pass scene: unshared vertices coloured (128 + 127·n)/255 by their face normal, both windings."""
        pr = self._pr
        self._normal_scene = pr.Scene(bg_color=[0.5, 0.5, 0.5, 1.0], ambient_light=np.zeros(3))
        material = pr.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0], doubleSided=False)
        for k, _, faces in self._groups:
            pos, nrm, idx = double_sided_arrays(self._parts[k][0].vertices, faces, smooth=False)
            color = np.concatenate([(np.float32(127.0) * nrm + np.float32(128.0)) / np.float32(255.0),
                                    np.ones((len(nrm), 1), np.float32)], axis=1)
            self._normal_scene.add(pr.Mesh([pr.Primitive(positions=pos, normals=nrm, color_0=color, indices=idx,
                                                         material=material)]))
        cam = pr.IntrinsicsCamera(fx=1.0, fy=1.0, cx=0.0, cy=0.0, znear=self.znear_m, zfar=self.zfar_m)
        self._normal_camera_node = self._normal_scene.add(cam, pose=np.eye(4))

    def _normals(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, valid: np.ndarray) -> np.ndarray:
        """World-frame camera-facing unit face normals (H,W,3) float32 (0 where not valid), quantised to
        1/127 per component (≤ 0.4° off)."""
        if self._normal_scene is None:
            self._build_normal_scene()
        self._set_camera(self._normal_scene, self._normal_camera_node, T_world_cam, intrinsics)
        color, _ = self._gl.render(self._normal_scene, flags=self._pr.RenderFlags.FLAT)
        n = (color[..., :3].astype(np.float32) - np.float32(128.0)) / np.float32(127.0)
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        n = n / np.where(norm > 0, norm, np.float32(1.0))
        n[~valid] = 0.0
        return n

    # --- public --------------------------------------------------------------------------------------
    def render(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, *, rgb: bool = True,
               normals: bool = False, rng: np.random.Generator | None = None,
               baseline_m: float = STEREO_BASELINE_M) -> RenderedFrame:
        """Render the view of the left camera at T_world_cam (4,4) float64 (OpenCV convention).

        rgb=False: depth + semantic + instance only (one SEG pass). rgb=True: also the lit left and right
        images (right camera = left + baseline_m·x_cam; Gaussian sensor noise drawn from `rng` if given, none
        otherwise). normals=True: world-frame camera-facing face normals of the valid pixels (one FLAT pass)."""
        T = np.array(T_world_cam, dtype=np.float64)
        depth, semantic, instance = self._seg(T, intrinsics)
        frame = RenderedFrame(depth, semantic, instance, intrinsics.K, T, float(baseline_m))
        if rgb:
            frame.rgb_left = self._rgb(T, intrinsics, rng)
            frame.rgb_right = self._rgb(right_camera_pose(T, baseline_m), intrinsics, rng)
        if normals:
            frame.normals = self._normals(T, intrinsics, depth > 0)
        return frame

    def render_depth(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
        """Planar depth (H,W) float32 m only (0 = nothing within the truncation distance).

        One DEPTH_ONLY pass on OSMesa (no multisampling there, so identical to `render`'s depth); the SEG
        pass elsewhere, as EGL's DEPTH_ONLY pass is multisampled and would move silhouettes by sub-pixels."""
        T = np.asarray(T_world_cam, dtype=np.float64)
        if self.platform != "osmesa":
            return self._seg(T, intrinsics)[0]
        self._set_camera(self.scene, self._camera_node, T, intrinsics)
        return self._depth(self._gl.render(self.scene, flags=self._pr.RenderFlags.DEPTH_ONLY))

    def close(self) -> None:
        """Free the OpenGL context and buffers (the renderer cannot render afterwards)."""
        gl, self._gl = getattr(self, "_gl", None), None
        if gl is not None:
            gl.delete()
