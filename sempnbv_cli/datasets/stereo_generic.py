"""The generic procedural stereo set, our SceneFlow stand-in: random textured shapes in front of a textured
background plane, ray-cast exactly (render/primitives.py, the analytic caster) as a rectified pair with
ground-truth left-view disparity.

Scenes live in the left camera frame (OpenCV: x right, y down, z forward); the right camera sits at
(baseline_m, 0, 0), so `T_world_cam` of every pair is the identity. The camera, baseline and disparity range are
the plant set's (`rpi-cam3-wide`, 3.81 cm, depths 0.15–1.5 m). Each pixel casts one ray through its centre
(u + 0.5, v + 0.5) with direction (x/z, y/z, 1), so the ray parameter of a hit is its planar depth z and the
ground truth is exactly fx·B/z. Shapes: rectangles (a third of them thin strips, like stems), ellipses, boxes
and spheres, sized in pixels at their depth and placed between the closest working depth and the background.
Textures are functions of a surface point in the shape's own frame (noise, stripes, checker, or nearly flat),
with Lambert shading from a random light, so both views see the same albedo; only the sensor noise differs.

Columns (the `sempnbv.stereo` schema, io/hdf5.py): `left`/`right` (H,W,3) uint8, `disparity` (H,W) float32 px
(0 where invalid), `valid` = hit & z ≤ max_depth_m & 0 < d < max_disparity_px, `semantic` (H,W) uint8 = 0 on
the background plane, 1 on a foreground shape (so "> 0" selects objects, as it selects plant pixels in the
plant set), `scene` = "generic-<index>", `T_world_cam` = I; plus `occluded` (H,W) bool: valid left pixels whose
surface point the right camera does not see (hidden by a nearer surface or outside its image), the non-occluded
mask of Middlebury/ETH3D. Pair i depends only on (seed, i): any pair can be regenerated on its own.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sempnbv_cli.config.models import result_dump
from sempnbv_cli.config.stereo_generic import StereoGenericRecipe
from sempnbv_cli.errors import InputError
from sempnbv_cli.executors import ExecutorSpec, Unit, run_units
from sempnbv_cli.io.atomic import atomic_path, write_text
from sempnbv_cli.io.hdf5 import STEREO, H5Writer, open_dataset
from sempnbv_cli.render.primitives import bounding_radius_m, cast_primitives
from sempnbv_cli.render.rays import camera_directions
from sempnbv_cli.render.shading import add_sensor_noise
from sempnbv_cli.render.texture import fractal_noise
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics, intrinsics_preset
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M

#: Foreground shape kinds and their probabilities.
SHAPE_KINDS = ("rect", "ellipse", "box", "sphere")
_KIND_P = (0.3, 0.2, 0.25, 0.25)
#: Texture patterns and their probabilities; "flat" leaves a nearly textureless surface (a hard case).
PATTERNS = ("noise", "stripes", "checker", "flat")
_PATTERN_P = (0.45, 0.2, 0.2, 0.15)
#: Semantic labels of the generic set.
BACKGROUND_LABEL, FOREGROUND_LABEL = 0, 1
#: Share of rectangles drawn as thin strips, and their width / length range.
_STRIP_P, _STRIP_ASPECT = 1.0 / 3.0, (0.03, 0.15)
#: Largest tilt of a planar shape from facing the camera (edge-on planes show no surface), radians.
_MAX_PLANE_TILT = math.radians(70.0)
#: Relative depth margin of the occlusion test: a surface nearer than z·(1 − this) hides the point.
_OCCLUSION_EPS = 1e-6
#: Tilts tried for a background plane that stays within the depth truncation (then fronto-parallel).
_BACKGROUND_TRIES = 20
#: Output file name in --out.
FILE_NAME = "stereo_generic.h5"


@dataclass(frozen=True)
class Texture:
    """A procedural albedo: colour_a + (colour_b − colour_a)·pattern(q), q the point in the shape frame (m)."""

    pattern: str
    colour_a: np.ndarray       # (3,) float32, 0–255
    colour_b: np.ndarray       # (3,) float32, 0–255
    feature_m: float           # characteristic feature size of the pattern
    direction: np.ndarray      # (3,) unit vector across the stripes (shape frame)
    sharpness: float           # stripe edge sharpness, 0.5 soft … 8 hard
    salt: int                  # selects an independent noise pattern


@dataclass(frozen=True)
class Shape:
    """One surface in the left camera frame. `axes` (3,3): columns are the shape's x, y, z axes (orthonormal);
    planar shapes lie in their x-y plane with normal z. half_m (3,): rect/ellipse (a, b, 0), box half-sides,
    sphere (r, r, r); unused for the infinite background plane (kind "plane")."""

    kind: str
    centre_m: np.ndarray
    axes: np.ndarray
    half_m: np.ndarray
    texture: Texture
    semantic: int

    @property
    def bounding_radius_m(self) -> float:
        return bounding_radius_m(self)


@dataclass(frozen=True)
class GenericScene:
    """shapes[0] is the background plane; light_dir (3,) unit vector towards the light; ambient in [0, 1)."""

    shapes: tuple[Shape, ...]
    light_dir: np.ndarray
    ambient: float


def camera(recipe: StereoGenericRecipe) -> CameraIntrinsics:
    return intrinsics_preset(recipe.camera, recipe.width_px, recipe.height_px)


def pixel_rays(intr: CameraIntrinsics) -> np.ndarray:
    """Directions (H·W,3) float64 (x/z, y/z, 1) through the pixel centres, row-major (the renderer's grid)."""
    return np.ascontiguousarray(camera_directions(intr, "float64").reshape(-1, 3))


def _frame_from_normal(normal: np.ndarray, spin: float) -> np.ndarray:
    """Orthonormal axes (3,3) with z = normal and the in-plane axes rotated by `spin` radians."""
    z = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(spin), math.sin(spin)
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=1)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (from a normalised Gaussian quaternion)."""
    w, x, y, z = rng.standard_normal(4)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _tilted_normal(rng: np.random.Generator, towards_camera: np.ndarray, max_tilt: float) -> np.ndarray:
    """A unit normal within `max_tilt` radians of `towards_camera` (unit), uniform in tilt and azimuth."""
    frame = _frame_from_normal(towards_camera, 0.0)
    tilt, azimuth = rng.uniform(0.0, max_tilt), rng.uniform(0.0, 2 * math.pi)
    local = np.array([math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)])
    return frame @ local


def _texture(rng: np.random.Generator, feature_m: float) -> Texture:
    pattern = PATTERNS[rng.choice(len(PATTERNS), p=_PATTERN_P)]
    direction = rng.standard_normal(3)
    return Texture(pattern=str(pattern), colour_a=rng.uniform(0, 255, 3).astype(np.float32),
                   colour_b=rng.uniform(0, 255, 3).astype(np.float32), feature_m=float(feature_m),
                   direction=direction / np.linalg.norm(direction), sharpness=float(rng.uniform(0.5, 8.0)),
                   salt=int(rng.integers(1, 2**31)))


def _feature_m(rng: np.random.Generator, recipe: StereoGenericRecipe, depth_m: float, fx: float) -> float:
    lo, hi = recipe.feature_px
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) * depth_m / fx


def _plane_depth(plane: Shape, direction: np.ndarray) -> float:
    """Depth at which the ray (x/z, y/z, 1) from the left camera meets the (infinite) background plane."""
    n = plane.axes[:, 2]
    denom = float(direction @ n)
    return float(plane.centre_m @ n) / denom if abs(denom) > 1e-12 else math.inf


def sample_scene(rng: np.random.Generator, recipe: StereoGenericRecipe, intr: CameraIntrinsics) -> GenericScene:
    """A random scene: a tilted background plane and `recipe.shapes` foreground shapes between the closest
    working depth and the background, their centres anywhere over (slightly beyond) the image."""
    fx, W, H = intr.fx, intr.width_px, intr.height_px
    z_bg = rng.uniform(*recipe.background_depth_m)
    corners = np.array([[(u - intr.cx) / fx, (v - intr.cy) / intr.fy, 1.0] for u in (0, W) for v in (0, H)])
    for _ in range(_BACKGROUND_TRIES):
        # the plane's depth over the image is extreme at the corners: keep all of it within the truncation
        normal = _tilted_normal(rng, np.array([0.0, 0.0, -1.0]), math.radians(recipe.background_tilt_deg))
        depths = z_bg * normal[2] / (corners @ normal)
        if (depths > 0).all() and depths.max() <= recipe.max_depth_m:
            break
    else:
        normal = np.array([0.0, 0.0, -1.0])
    background = Shape("plane", np.array([0.0, 0.0, z_bg]), _frame_from_normal(normal, rng.uniform(0, 2 * math.pi)),
                       np.zeros(3), _texture(rng, _feature_m(rng, recipe, z_bg, fx)), BACKGROUND_LABEL)
    shapes = [background]
    for _ in range(int(rng.integers(recipe.shapes[0], recipe.shapes[1] + 1))):
        kind = SHAPE_KINDS[rng.choice(len(SHAPE_KINDS), p=_KIND_P)]
        u, v = rng.uniform(-0.1 * W, 1.1 * W), rng.uniform(-0.1 * H, 1.1 * H)
        ray = np.array([(u - intr.cx) / fx, (v - intr.cy) / intr.fy, 1.0])
        # bounding radius R = k·z (k from the apparent radius in px); keep z − R ≥ min depth, z + R ≤ background
        k = rng.uniform(*recipe.shape_radius_frac) * W / fx
        z_back = _plane_depth(background, ray)
        while True:
            lo = max(recipe.object_depth_m[0], recipe.min_depth_m / (1.0 - k)) if k < 1 else math.inf
            hi = min(recipe.object_depth_m[1], z_back / (1.0 + k))
            if lo <= hi or k < 1e-3:
                break
            k *= 0.5
        if lo > hi:
            continue
        z = 1.0 / rng.uniform(1.0 / hi, 1.0 / lo)          # uniform in inverse depth, i.e. in disparity
        radius = k * z
        centre = ray * z
        if kind in ("rect", "ellipse"):
            strip = kind == "rect" and rng.random() < _STRIP_P
            aspect = rng.uniform(*_STRIP_ASPECT) if strip else rng.uniform(0.3, 1.0)
            half = radius * np.array([1.0, aspect, 0.0]) / math.hypot(1.0, aspect)
            axes = _frame_from_normal(_tilted_normal(rng, -centre / np.linalg.norm(centre), _MAX_PLANE_TILT),
                                      rng.uniform(0, 2 * math.pi))
        elif kind == "box":
            sides = rng.uniform(0.3, 1.0, 3)
            half = radius * sides / np.linalg.norm(sides)
            axes = _random_rotation(rng)
        else:
            half = np.full(3, radius)
            axes = _random_rotation(rng)
        shapes.append(Shape(str(kind), centre, axes, half, _texture(rng, _feature_m(rng, recipe, z, fx)),
                            FOREGROUND_LABEL))
    light = np.array([rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), -1.0])
    return GenericScene(tuple(shapes), light / np.linalg.norm(light), float(rng.uniform(0.25, 0.5)))


def cast(scene: GenericScene, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of each ray through the analytic caster of render/: t (M,) float64 (inf: none), shape index
    (M,) int16 (−1: none), normal (M,3)."""
    return cast_primitives(scene.shapes, origin, dirs)


def _fade(feature_m: float, footprint_m: np.ndarray, full_at: float = 2.0) -> np.ndarray:
    """Contrast weight (M,) of a pattern detail of size feature_m seen through pixels covering footprint_m of
    the surface: 1 from `full_at` pixels per detail, 0 at one pixel or less (texture level of detail: details
    finer than a pixel would alias, differently in the two views)."""
    return np.clip((feature_m / footprint_m - 1.0) / (full_at - 1.0), 0.0, 1.0).astype(np.float32)


def _pattern(tex: Texture, q: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
    """Pattern value in [0, 1] (M,) float32 at points q (M,3) of the shape frame, m, each seen at a pixel
    footprint (M,) m on the surface; details near or below the footprint fade to their mean."""
    f = tex.feature_m
    if tex.pattern == "noise":
        coarse = fractal_noise(q, ((2.5 * f, 1.0),), tex.salt) - 0.5
        fine = fractal_noise(q, ((f, 1.0),), tex.salt + 1) - 0.5
        v = 0.5 + 1.25 * (coarse * _fade(2.5 * f, footprint_m) + fine * _fade(f, footprint_m))
        return np.clip(v, 0.0, 1.0)
    grain = fractal_noise(q, ((f, 1.0),), tex.salt) - 0.5
    if tex.pattern == "stripes":
        s = np.sin((q @ tex.direction) * (math.pi / f))
        v = 0.5 * np.tanh(tex.sharpness * s) / math.tanh(tex.sharpness)
        return (0.5 + (0.85 * v + 0.15 * grain) * _fade(f, footprint_m)).astype(np.float32)
    if tex.pattern == "checker":
        cells = (np.floor(q / (2.0 * f)).astype(np.int64).sum(axis=1) & 1) - 0.5
        return (0.5 + 0.8 * cells * _fade(2.0 * f, footprint_m, 3.0)
                + 0.2 * grain * _fade(f, footprint_m)).astype(np.float32)
    return 0.5 + 0.15 * (fractal_noise(q, ((8.0 * f, 1.0),), tex.salt) - 0.5) * _fade(8.0 * f, footprint_m)


def shade(scene: GenericScene, origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, index: np.ndarray,
          normal: np.ndarray, fx_px: float) -> np.ndarray:
    """Linear RGB (M,3) float32 0–255 of the hits: texture albedo × (ambient + (1 − ambient)·max(0, n·l)), with
    the normal turned towards the ray's origin (two-sided planes). Rays that hit nothing are black.
    The pixel footprint on the surface, range·(1/fx)/cos(incidence), sets the texture's level of detail."""
    out = np.zeros((len(dirs), 3), dtype=np.float32)
    order = np.argsort(index, kind="stable")
    bounds = np.searchsorted(index[order], np.arange(len(scene.shapes) + 1))
    for k, shape in enumerate(scene.shapes):
        sel = order[bounds[k]:bounds[k + 1]]
        if len(sel) == 0:
            continue
        d = dirs[sel]
        points = origin + t[sel, None] * d
        q = (points - shape.centre_m) @ shape.axes
        if shape.kind in ("plane", "rect", "ellipse"):
            q[:, 2] = 0.0                   # on the plane: no rounding noise across a checker's z cell boundary
        n = normal[sel]
        cos_in = np.einsum("ij,ij->i", n, d)
        length = np.linalg.norm(d, axis=1)
        footprint = t[sel] * length / fx_px / np.maximum(np.abs(cos_in) / length, 0.05)
        v = _pattern(shape.texture, q, footprint)[:, None]
        albedo = shape.texture.colour_a + (shape.texture.colour_b - shape.texture.colour_a) * v
        facing = np.where(cos_in > 0, -1.0, 1.0)[:, None]
        lambert = np.maximum((n * facing) @ scene.light_dir, 0.0)
        out[sel] = albedo * (scene.ambient + (1.0 - scene.ambient) * lambert)[:, None]
    return out


def render_pair(scene: GenericScene, intr: CameraIntrinsics, recipe: StereoGenericRecipe,
                rng: np.random.Generator | None, baseline_m: float = STEREO_BASELINE_M) -> dict[str, np.ndarray]:
    """Render `scene` as a rectified pair. Returns the dataset columns left, right (H,W,3) uint8, disparity
    (H,W) float32 px (0 where invalid), valid, occluded (H,W) bool, semantic (H,W) uint8, plus depth_m (H,W)
    float64 (inf: no hit) and shape_index (H,W) int16 (−1: no hit) of the left view. Sensor noise from `rng`."""
    H, W = intr.height_px, intr.width_px
    dirs = pixel_rays(intr)
    o_left, o_right = np.zeros(3), np.array([baseline_m, 0.0, 0.0])
    t_l, idx_l, n_l = cast(scene, o_left, dirs)
    t_r, idx_r, n_r = cast(scene, o_right, dirs)
    left, right = (add_sensor_noise(shade(scene, o, dirs, t, idx, n, intr.fx).reshape(H, W, 3), rng,
                                    recipe.noise_sigma)
                   for o, t, idx, n in ((o_left, t_l, idx_l, n_l), (o_right, t_r, idx_r, n_r)))
    hit = np.isfinite(t_l)
    disparity = np.zeros(H * W)
    disparity[hit] = intr.fx * baseline_m / t_l[hit]
    valid = hit & (t_l <= recipe.max_depth_m) & (disparity > 0) & (disparity < recipe.max_disparity_px)
    # the right camera sees a valid left point if it lies inside its image and nothing nearer is on the way
    sel = np.flatnonzero(valid)
    points = t_l[sel, None] * dirs[sel]
    to_point = (points - o_right) / points[:, 2:3]
    t_block, _, _ = cast(scene, o_right, to_point)
    u_right = intr.fx * to_point[:, 0] + intr.cx
    occluded = np.zeros(H * W, dtype=bool)
    occluded[sel] = (t_block < points[:, 2] * (1.0 - _OCCLUSION_EPS)) | (u_right < 0) | (u_right >= W)
    labels = np.array([s.semantic for s in scene.shapes] + [BACKGROUND_LABEL], dtype=np.uint8)
    disparity[~valid] = 0.0
    return {"left": left, "right": right, "disparity": disparity.reshape(H, W).astype(np.float32),
            "valid": valid.reshape(H, W), "occluded": occluded.reshape(H, W),
            "semantic": labels[idx_l].reshape(H, W), "depth_m": t_l.reshape(H, W),
            "shape_index": idx_l.reshape(H, W)}


def pair_rng(recipe: StereoGenericRecipe, index: int) -> np.random.Generator:
    """The generator of pair `index` (scene and sensor noise)."""
    return np.random.default_rng([recipe.seed, index, 0])


def pair_split(recipe: StereoGenericRecipe, index: int) -> str:
    """train or test, from its own stream: changing test_fraction never changes a pair's images."""
    return "test" if np.random.default_rng([recipe.seed, index, 1]).random() < recipe.test_fraction else "train"


def generic_pair(recipe: StereoGenericRecipe, index: int) -> tuple[GenericScene, dict[str, np.ndarray]]:
    """Scene and rendered pair number `index` of the set (deterministic in (seed, index))."""
    rng = pair_rng(recipe, index)
    intr = camera(recipe)
    scene = sample_scene(rng, recipe, intr)
    return scene, render_pair(scene, intr, recipe, rng)


_COLUMNS = ("left", "right", "disparity", "valid", "occluded", "semantic")


def config_sha256(recipe: StereoGenericRecipe) -> str:
    blob = json.dumps({"stereo_generic": result_dump(recipe)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _shard_path(shard_dir: Path, shard: int) -> Path:
    return shard_dir / f"shard-{shard:05d}.npz"


def _shard_range(recipe: StereoGenericRecipe, shard: int) -> range:
    return range(shard * recipe.shard_pairs, min((shard + 1) * recipe.shard_pairs, recipe.pairs))


def _build_shard(recipe_json: dict, shard_dir: str, shard: int) -> int:
    """Worker entry point (picklable): render one shard's pairs and write them atomically; returns its size."""
    recipe = StereoGenericRecipe.model_validate(recipe_json)
    rows: dict[str, list] = {k: [] for k in (*_COLUMNS, "split", "scene")}
    for i in _shard_range(recipe, shard):
        _, sample = generic_pair(recipe, i)
        for k in _COLUMNS:
            rows[k].append(sample[k])
        rows["split"].append(pair_split(recipe, i))
        rows["scene"].append(f"generic-{i:06d}")
    arrays = {k: np.stack(rows[k]) for k in _COLUMNS}
    arrays["split"] = np.array(rows["split"], dtype="S8")
    arrays["scene"] = np.array(rows["scene"], dtype="S40")
    with atomic_path(_shard_path(Path(shard_dir), shard)) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return len(rows["split"])


def _built_with(path: Path) -> str | None:
    """config_sha256 of a finished generic-set file at `path`, None when there is none."""
    if not path.is_file():
        return None
    with open_dataset(path, STEREO) as f:
        sha = f.attrs.get("config_sha256")
    return sha.decode() if isinstance(sha, bytes) else str(sha)


def build_stereo_generic(recipe: StereoGenericRecipe, out_dir: str | Path, workers: int = 1,
                         progress: Callable[[int], None] | None = None, executor: ExecutorSpec | None = None
                         ) -> Path:
    """Build (or resume) the generic set into out_dir/stereo_generic.h5 via resumable shards in
    out_dir/stereo_generic_shards/, removed once the file is complete. One unit per shard; `executor` says where
    the units run (default: a local pool of `workers` processes). `progress(n)` is called with the number of
    pairs each finished shard holds. A finished file of the same recipe is kept as it is; a file or shards of
    another recipe make this refuse, naming them; shards that still fail after their retries raise UnitsFailed
    naming them, after the other shards are written."""
    out = Path(out_dir)
    path = out / FILE_NAME
    sha = config_sha256(recipe)
    done = _built_with(path)
    if done is not None and done != sha:
        raise InputError(f"{path} was built with a different stereo_generic config; use another --out or delete it")
    if done == sha:
        if progress is not None:
            progress(recipe.pairs)
        return path
    shard_dir = out / "stereo_generic_shards"
    shard_dir.mkdir(parents=True, exist_ok=True)
    stamp = shard_dir / "config_sha256.txt"
    if stamp.is_file() and stamp.read_text().strip() != sha:
        raise InputError(f"{shard_dir}: shards were built with a different stereo_generic config; "
                         "use another --out or delete that folder")
    write_text(stamp, sha + "\n")
    n_shards = -(-recipe.pairs // recipe.shard_pairs)
    todo = [s for s in range(n_shards) if not _shard_path(shard_dir, s).is_file()]
    for s in range(n_shards):
        if s not in todo and progress is not None:
            progress(len(_shard_range(recipe, s)))
    recipe_json = recipe.model_dump(mode="json")
    # absolute paths: a worker may run on another machine, in another working directory
    units = []
    for s in todo:
        pairs = _shard_range(recipe, s)
        units.append(Unit(f"shard {s} (pairs {pairs.start}–{pairs.stop - 1})", _build_shard,
                          (recipe_json, str(shard_dir.absolute()), s)))
    run_units(units, executor or ExecutorSpec("local", workers=max(1, workers)),
              None if progress is None else lambda _u, n: progress(n))
    _merge(recipe, shard_dir, n_shards, path, sha)
    shutil.rmtree(shard_dir)            # the file holds every pair now; the shards only served resuming
    return path


def _merge(recipe: StereoGenericRecipe, shard_dir: Path, n_shards: int, path: Path, sha: str) -> Path:
    """Concatenate the shards in pair order into one STEREO-schema HDF5 file (atomically)."""
    intr = camera(recipe)
    attrs = {"generator": "stereo-generic", "camera": recipe.camera, "baseline_m": STEREO_BASELINE_M,
             "K": intr.K, "width_px": intr.width_px, "height_px": intr.height_px, "n_pairs": recipe.pairs,
             "max_depth_m": recipe.max_depth_m, "semantic_labels": "0 background plane, 1 foreground shape"}
    eye = np.eye(4)
    with H5Writer(path, STEREO, sha, attrs) as w:
        for s in range(n_shards):
            with np.load(_shard_path(shard_dir, s)) as z:
                split = z["split"].astype(str)
                cols = {k: z[k] for k in (*_COLUMNS, "scene")}
            for name in ("train", "test"):
                sel = split == name
                if sel.any():
                    rows = {k: v[sel] for k, v in cols.items()}
                    rows["T_world_cam"] = np.broadcast_to(eye, (int(sel.sum()), 4, 4))
                    w.append(name, rows)
    return path
