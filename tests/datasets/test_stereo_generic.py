import cv2
import numpy as np
import pytest

from sempnbv_cli.config.stereo_generic import StereoGenericRecipe
from sempnbv_cli.datasets.stereo_generic import (
    FILE_NAME,
    GenericScene,
    Shape,
    Texture,
    build_stereo_generic,
    camera,
    generic_pair,
    pixel_rays,
    render_pair,
)
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.hdf5 import STEREO, open_dataset, split_length
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M

SMALL = StereoGenericRecipe(pairs=5, width_px=96, height_px=54, shard_pairs=2, test_fraction=0.4)


def _texture(pattern="noise", feature_m=0.01):
    return Texture(pattern, np.array([30.0, 60, 90], np.float32), np.array([220.0, 200, 40], np.float32),
                   feature_m, np.array([1.0, 0, 0]), 4.0, 7)


def _hand_scene():
    """A fronto-parallel background plane at z = 1 m and a sphere of radius 0.1 m centred at z = 0.5 m."""
    plane = Shape("plane", np.array([0.0, 0, 1.0]), np.diag([1.0, -1.0, -1.0]), np.zeros(3), _texture(), 0)
    sphere = Shape("sphere", np.array([0.0, 0, 0.5]), np.eye(3), np.full(3, 0.1), _texture("stripes", 0.005), 1)
    return GenericScene((plane, sphere), np.array([0.0, 0, -1.0]), 0.3)


def _surface_residual(shape: Shape, p: np.ndarray) -> np.ndarray:
    """Independent implicit-surface test: 0 for points (M,3) on the shape (m)."""
    q = (p - shape.centre_m) @ shape.axes
    if shape.kind == "sphere":
        return np.linalg.norm(p - shape.centre_m, axis=1) - shape.half_m[0]
    if shape.kind == "box":
        return np.abs(q / shape.half_m).max(axis=1) - 1.0
    a, b = shape.half_m[:2]
    if shape.kind == "plane":
        inside = np.ones(len(q), bool)
    elif shape.kind == "rect":
        inside = (np.abs(q[:, 0]) <= a + 1e-9) & (np.abs(q[:, 1]) <= b + 1e-9)
    else:
        inside = (q[:, 0] / a) ** 2 + (q[:, 1] / b) ** 2 <= 1 + 1e-9
    return np.where(inside, np.abs(q[:, 2]), np.inf)


def test_hand_scene_disparity_is_fx_b_over_z():
    recipe = SMALL.model_copy(update={"noise_sigma": 0.0})
    intr = camera(recipe)
    s = render_pair(_hand_scene(), intr, recipe, None)
    fxb = intr.fx * STEREO_BASELINE_M
    bg = s["semantic"] == 0
    assert bg.any() and s["valid"].all()
    np.testing.assert_allclose(s["disparity"][bg], fxb / 1.0, rtol=1e-6)
    # sphere pixels: nearest root of |t·D − c| = r along the unit ray, worked out independently here
    d = pixel_rays(intr).reshape(54, 96, 3)[~bg]
    unit = d / np.linalg.norm(d, axis=1, keepdims=True)
    c = np.array([0.0, 0, 0.5])
    along = unit @ c
    dist = along - np.sqrt(along**2 - (c @ c - 0.01))
    z = dist * unit[:, 2]
    np.testing.assert_allclose(s["disparity"][~bg], fxb / z, rtol=1e-5)
    assert (z >= 0.4 - 1e-9).all() and z.min() < 0.401      # the sphere's front is at 0.4 m on the axis
    # the right camera (to the right) cannot see the background just left of the sphere
    row = 27
    occ = np.flatnonzero(s["occluded"][row])
    sphere_cols = np.flatnonzero(~bg[row])
    assert occ.size and occ.max() < sphere_cols.min() + 1
    # and the left-most columns whose match would fall outside the right image are occluded too
    u = np.arange(96) + 0.5
    np.testing.assert_array_equal(s["occluded"][0], u - s["disparity"][0] < 0)


@pytest.fixture(scope="module")
def random_pairs():
    return [generic_pair(SMALL, i) for i in range(4)]


def test_gt_disparity_matches_the_analytic_scene(random_pairs):
    intr = camera(SMALL)
    rng = np.random.default_rng(1)
    for scene, s in random_pairs:
        hit = np.flatnonzero(s["shape_index"].reshape(-1) >= 0)
        picks = rng.choice(hit, 200, replace=False)
        z = s["depth_m"].reshape(-1)[picks]
        points = pixel_rays(intr)[picks] * z[:, None]
        for k in np.unique(s["shape_index"].reshape(-1)[picks]):
            mine = s["shape_index"].reshape(-1)[picks] == k
            assert np.abs(_surface_residual(scene.shapes[k], points[mine])).max() < 1e-7
        valid = s["valid"].reshape(-1)[picks]
        np.testing.assert_allclose(s["disparity"].reshape(-1)[picks][valid],
                                   (intr.fx * STEREO_BASELINE_M / z)[valid], rtol=1e-6)
        assert (s["disparity"][~s["valid"]] == 0).all()
        assert ((s["depth_m"] >= SMALL.min_depth_m) & (s["depth_m"][s["valid"]] <= SMALL.max_depth_m).all()).all()
        assert set(np.unique(s["semantic"])) <= {0, 1}
        assert ((s["semantic"] == 0) == (s["shape_index"] == 0)).all()


def _warp_right_to_left(right: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    h, w = disparity.shape
    xs = np.arange(w, dtype=np.float32)[None, :] - disparity.astype(np.float32)
    ys = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    return cv2.remap(right.astype(np.float32), xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def test_right_view_warped_by_gt_matches_left_on_visible_pixels():
    recipe = StereoGenericRecipe(width_px=160, height_px=90, noise_sigma=0.0)
    for i in range(3):
        _, s = generic_pair(recipe, i)
        visible = s["valid"] & ~s["occluded"]
        # keep away from depth edges, where linear interpolation mixes two surfaces
        jump = cv2.morphologyEx(s["disparity"], cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 1.0
        visible &= cv2.dilate(jump.astype(np.uint8), np.ones((3, 3), np.uint8)) == 0
        assert visible.mean() > 0.3
        err = np.abs(_warp_right_to_left(s["right"], s["disparity"]) - s["left"]).max(axis=2)[visible]
        off = np.abs(_warp_right_to_left(s["right"], s["disparity"] + 1.0) - s["left"]).max(axis=2)[visible]
        # measured on these pairs: median ≤ 2, 90 % ≤ 7, 99 % ≤ 35 levels; without the occlusion mask the 99 %
        # quantile is 73–145 (the warp shows the occluder), so the last bound checks the mask too
        assert np.median(err) < 3.0 and np.quantile(err, 0.9) < 12.0 and np.quantile(err, 0.99) < 60.0
        assert np.mean(err) < 0.5 * np.mean(off)


def test_pairs_are_deterministic_and_independent(random_pairs):
    _, again = generic_pair(SMALL, 2)
    for k in ("left", "right", "disparity", "valid", "occluded", "semantic"):
        np.testing.assert_array_equal(again[k], random_pairs[2][1][k])
    other = generic_pair(SMALL.model_copy(update={"seed": 1}), 2)[1]
    assert not np.array_equal(other["left"], again["left"])
    # a change of the split share never changes a pair's images
    moved = generic_pair(SMALL.model_copy(update={"test_fraction": 0.9}), 2)[1]
    np.testing.assert_array_equal(moved["left"], again["left"])


def _read(path):
    with open_dataset(path, STEREO) as f:
        return {s: {k: f[s][k][:] for k in f[s]} for s in ("train", "test") if split_length(f, s)}, dict(f.attrs)


def test_build_writes_a_readable_file(tmp_path, random_pairs):
    ticks = []
    path = build_stereo_generic(SMALL, tmp_path, progress=ticks.append)
    assert path == tmp_path / FILE_NAME and sum(ticks) == SMALL.pairs
    assert not (tmp_path / "stereo_generic_shards").exists()
    data, attrs = _read(path)
    assert sum(len(v["scene"]) for v in data.values()) == SMALL.pairs and set(data) == {"train", "test"}
    assert attrs["baseline_m"] == pytest.approx(STEREO_BASELINE_M) and attrs["width_px"] == 96
    np.testing.assert_allclose(attrs["K"], camera(SMALL).K)
    for split in data.values():
        assert split["left"].shape[1:] == (54, 96, 3) and split["left"].dtype == np.uint8
        assert split["disparity"].dtype == np.float32 and split["valid"].dtype == bool
        np.testing.assert_array_equal(split["T_world_cam"], np.broadcast_to(np.eye(4), (len(split["scene"]), 4, 4)))
    rows = {name.decode(): (s, j) for s, split in data.items() for j, name in enumerate(split["scene"])}
    s, j = rows["generic-000002"]
    np.testing.assert_array_equal(data[s]["left"][j], random_pairs[2][1]["left"])
    np.testing.assert_array_equal(data[s]["occluded"][j], random_pairs[2][1]["occluded"])
    # a finished file of the same recipe is kept; another recipe is refused
    stamp = path.stat().st_mtime_ns
    build_stereo_generic(SMALL, tmp_path)
    assert path.stat().st_mtime_ns == stamp
    with pytest.raises(InputError, match="different stereo_generic config"):
        build_stereo_generic(SMALL.model_copy(update={"seed": 3}), tmp_path)


def test_killed_build_resumes_to_the_same_file(tmp_path):
    full = build_stereo_generic(SMALL, tmp_path / "full")

    def die_after_first(_n, seen=[]):  # noqa: B006 - counts calls across the run
        seen.append(_n)
        if len(seen) == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_stereo_generic(SMALL, tmp_path / "resumed", progress=die_after_first)
    assert not (tmp_path / "resumed" / FILE_NAME).exists()
    assert len(list((tmp_path / "resumed" / "stereo_generic_shards").glob("shard-*.npz"))) == 1
    resumed = build_stereo_generic(SMALL, tmp_path / "resumed")
    a, _ = _read(full)
    b, _ = _read(resumed)
    for s in a:
        for k in a[s]:
            np.testing.assert_array_equal(a[s][k], b[s][k])


def test_recipe_validation():
    with pytest.raises(ValueError, match="min_depth_m"):
        StereoGenericRecipe(min_depth_m=0.2, object_depth_m=(0.18, 1.0))
    with pytest.raises(ValueError, match="increasing"):
        StereoGenericRecipe(feature_px=(5.0, 2.0))
    with pytest.raises(ValueError, match="background_depth_m"):
        StereoGenericRecipe(background_depth_m=(0.5, 2.0))


def test_depth_agrees_with_the_mesh_renderer_on_a_box_before_a_plane():
    """The analytic caster of the generic set and the Embree mesh renderer see the same box and tilted plane
    (both exact as triangles): same surface per pixel, same planar depth up to float32 vertices and hits."""
    from sempnbv_cli.geometry import LabeledMesh
    from sempnbv_cli.render import RaycastRenderer
    from sempnbv_cli.render.primitives import cast_primitives

    intr = camera(SMALL)
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    box_axes = q * np.sign(np.linalg.det(q))
    plane_axes = np.linalg.qr(np.array([[1.0, 0, 0.2], [0, -1.0, 0.1], [0, 0, -1.0]]))[0]
    plane = Shape("plane", np.array([0.0, 0, 1.0]), plane_axes, np.zeros(3), _texture(), 0)
    box = Shape("box", np.array([0.03, -0.02, 0.35]), box_axes, np.array([0.08, 0.05, 0.06]), _texture(), 1)
    t, index, _ = cast_primitives((plane, box), np.zeros(3), pixel_rays(intr))

    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    box_faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                 [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    box_mesh = LabeledMesh(box.centre_m + (corners * box.half_m) @ box.axes.T, box_faces, [1] * 12, [0] * 12)
    u, v = plane.axes[:, 0] * 5.0, plane.axes[:, 1] * 5.0
    quad = np.array([plane.centre_m - u - v, plane.centre_m + u - v, plane.centre_m + u + v, plane.centre_m - u + v])
    plane_mesh = LabeledMesh(quad, [[0, 1, 2], [0, 2, 3]], [0, 0], [0, 0])
    hits = RaycastRenderer([plane_mesh, box_mesh], [0, 1], nthreads=1).cast(np.eye(4), intr)
    mesh_index = np.where(np.isfinite(hits.t_m), hits.geometry.astype(np.int64), -1).reshape(-1)

    assert (index == 1).mean() > 0.05 and (index == 0).mean() > 0.3
    same = mesh_index == index
    assert (~same).sum() <= 0.002 * len(index)      # at most a ray grazing an edge within float32 rounding
    np.testing.assert_allclose(hits.t_m.reshape(-1)[same], t[same], atol=1e-5)
