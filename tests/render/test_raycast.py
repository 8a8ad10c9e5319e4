import numpy as np
import pytest
import trimesh

from sempnbv_cli.geometry import LabeledMesh, ground_plane_mesh
from sempnbv_cli.render import RENDER_BACKENDS, RaycastRenderer, make_renderer, pinhole_rays
from sempnbv_cli.sensors import extrinsic_from_pose, look_at, right_camera_pose, rpi_cam3_wide

INTR = rpi_cam3_wide(160, 90)


def _quad(centre, ax_u, ax_v, half_u, half_v, labels=(2, 2), instance_organ=0):
    c, u, v = (np.asarray(a, float) for a in (centre, ax_u, ax_v))
    verts = [c - half_u * u - half_v * v, c + half_u * u - half_v * v, c + half_u * u + half_v * v,
             c - half_u * u + half_v * v]
    return LabeledMesh(np.array(verts), [[0, 1, 2], [0, 2, 3]], list(labels), [instance_organ] * 2)


def _fronto_parallel_plane(T, dist_m, half=5.0, labels=(2, 2)):
    R = T[:3, :3]
    return _quad(T[:3, 3] + dist_m * R[:, 2], R[:, 0], R[:, 1], half, half, labels)


def test_rays_match_open3d_create_rays_pinhole():
    import open3d as o3d

    T = look_at([0.3, -0.2, 0.4], [0, 0, 0.1])
    ours = pinhole_rays(INTR, T)
    ref = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(INTR.K), o3d.core.Tensor(extrinsic_from_pose(T)), INTR.width_px, INTR.height_px).numpy()
    np.testing.assert_allclose(ours, ref, atol=2e-6)


def test_depth_of_a_plane_perpendicular_to_the_axis_is_exact():
    T = look_at([0.21, -0.33, 0.47], [0.0, 0.05, 0.1])
    r = RaycastRenderer([_fronto_parallel_plane(T, 0.4321)], [1])
    f = r.render(T, INTR, rgb=False)
    assert f.depth.dtype == np.float32 and f.depth.shape == (90, 160)
    assert np.all(f.depth > 0)
    np.testing.assert_allclose(f.depth, 0.4321, atol=2e-6)
    # straight-down view of the ground plane from height 0.6 m
    down = look_at([0.05, 0.02, 0.6], [0.05, 0.02, 0.0])
    g = RaycastRenderer([ground_plane_mesh()], [0]).render(down, INTR, rgb=False)
    np.testing.assert_allclose(g.depth, 0.6, atol=2e-6)
    pts = g.to_points()
    np.testing.assert_allclose(pts.xyz[:, 2], 0.0, atol=1e-6)           # back-projection closes the loop


def test_sphere_depth_within_tessellation_error():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    centre = np.array([0.02, -0.01, 0.15])
    sphere.apply_translation(centre)
    mesh = LabeledMesh(sphere.vertices, sphere.faces, np.full(len(sphere.faces), 3), np.zeros(len(sphere.faces)))
    # inscribed radius: the smallest distance from the centre to a face plane
    n = sphere.face_normals
    r_in = float(np.min(np.abs(np.einsum("ij,ij->i", n, sphere.triangles[:, 0] - centre))))
    assert 0.05 > r_in > 0.0495
    T = look_at([0.25, -0.2, 0.3], centre)
    f = RaycastRenderer([mesh], [1]).render(T, INTR, rgb=False)
    pts = f.to_points()
    assert len(pts) > 300
    rad = np.linalg.norm(pts.xyz - centre, axis=1)
    assert rad.min() > r_in - 1e-5 and rad.max() < 0.05 + 1e-5
    assert np.all(pts.semantic == 3) and np.all(pts.instance == 1)
    # analytic first intersection of each hit ray with the true sphere: planar depth within the error
    rays = pinhole_rays(INTR, T).reshape(-1, 6)[f.depth.ravel() > 0]
    o, d = rays[:, :3].astype(float), rays[:, 3:].astype(float)
    b = np.einsum("ij,ij->i", d, o - centre)
    a = np.einsum("ij,ij->i", d, d)
    c = np.einsum("ij,ij->i", o - centre, o - centre) - 0.05 ** 2
    disc = np.maximum(b * b - a * c, 0.0)
    t_true = (-b - np.sqrt(disc)) / a
    err = f.depth.ravel()[f.depth.ravel() > 0] - t_true
    inner = disc > 0.2 * a * 0.05 ** 2            # away from the silhouette, where the error is radial
    assert np.all(err[inner] >= -1e-5) and np.all(err[inner] < 2 * (0.05 - r_in))


def test_semantic_and_instance_match_the_face_hit():
    # two quads side by side at z = 0: left one with a single label, right one with a label per face
    left = _quad([-0.1, 0, 0], [1, 0, 0], [0, 1, 0], 0.1, 0.1, labels=(1, 1))
    right = _quad([0.1, 0, 0], [1, 0, 0], [0, 1, 0], 0.1, 0.1, labels=(3, 2))
    T = look_at([0.0, 0.0, 0.5], [0.0, 0.0, 0.0])
    r = RaycastRenderer([left, right], [2, 5])
    f = r.render(T, INTR, rgb=False)
    pts = f.to_points()
    x, y = pts.xyz[:, 0], pts.xyz[:, 1]
    inside = (np.abs(x) < 0.2) & (np.abs(y) < 0.1)
    assert inside.sum() == len(pts) > 1000           # everything hit is on a quad
    on_left = x < 0
    margin = np.abs(x) > 1e-3                        # avoid the shared edge
    assert np.all(pts.instance[on_left & margin] == 2) and np.all(pts.semantic[on_left & margin] == 1)
    # right quad: face 0 = (v0, v1, v2) lies below the diagonal from (0,-0.1) to (0.2,0.1)
    below = (y - (x - 0.1)) < 0
    rr = ~on_left & margin & (np.abs(y - (x - 0.1)) > 1e-3)
    assert np.all(pts.instance[rr] == 5)
    np.testing.assert_array_equal(pts.semantic[rr], np.where(below[rr], 3, 2))
    # outside the quads: nothing hit, all zero
    miss = f.depth == 0
    assert miss.any() and np.all(f.semantic[miss] == 0) and np.all(f.instance[miss] == 0)
    assert f.semantic.dtype == np.uint8 and f.instance.dtype == np.uint16


def test_truncation_beyond_1p5_m():
    T = look_at([0, 0, 0], [0, 0, -1])
    r = RaycastRenderer([_fronto_parallel_plane(T, 1.6)], [1])
    f = r.render(T, INTR, rgb=True)
    assert np.all(f.depth == 0) and np.all(f.semantic == 0) and np.all(f.instance == 0)
    assert f.rgb_left.std() > 1.0                     # still seen (shaded) in the RGB images


def test_stereo_disparity_matches_right_view():
    fx_b = INTR.fx * 0.0381
    T = look_at([0.0, 0.0, 0.5], [0.0, 0.0, 0.0])
    far, near = fx_b / 10.0, fx_b / 20.0             # integer disparities 10 px and 20 px
    back = _fronto_parallel_plane(T, far)
    card = _quad(T[:3, 3] + near * T[:3, 2], T[:3, 0], T[:3, 1], 0.05, 0.03, labels=(3, 3))
    r = RaycastRenderer([back, card], [0, 1])
    f = r.render(T, INTR, rgb=True, normals=True)
    disp = np.rint(f.disparity_px()).astype(int)
    assert set(np.unique(disp)) == {10, 20}
    right_depth = r.render(right_camera_pose(T), INTR, rgb=False).depth
    v, u = np.nonzero(f.depth > 0)
    ur = u - disp[v, u]
    ok = ur >= 0
    match = np.isclose(right_depth[v[ok], ur[ok]], f.depth[v[ok], u[ok]], atol=1e-5)
    assert match.mean() > 0.97                       # all but the occlusion band next to the card
    # photo-consistency: with no sensor noise, the right image is the left one shifted by the disparity
    lb = f.rgb_left[f.instance == 0].astype(int)
    assert lb.std() > 2.0                            # textured
    vo, uo, uro = v[ok][match], u[ok][match], ur[ok][match]       # pixels seen by both cameras
    diff = np.abs(f.rgb_right[vo, uro].astype(int) - f.rgb_left[vo, uo].astype(int))
    assert np.percentile(diff, 99) <= 1
    assert (f.instance[vo, uo] == 1).sum() > 500 and (f.instance[vo, uo] == 0).sum() > 5000
    assert np.array_equal(f.rgb_left, r.render(T, INTR, rgb=True).rgb_left)   # deterministic without rng
    np.testing.assert_allclose(f.normals[f.depth > 0], np.broadcast_to(-T[:3, 2], (int((f.depth > 0).sum()), 3)),
                               atol=1e-6)           # world normals face the camera


def test_sensor_noise_from_rng_and_frame_fields():
    T = look_at([0.3, 0.0, 0.4], [0.0, 0.0, 0.0])
    r = make_renderer([ground_plane_mesh()], [0])
    a = r.render(T, INTR, rng=np.random.default_rng(0))
    b = r.render(T, INTR, rng=np.random.default_rng(0))
    c = r.render(T, INTR, rng=np.random.default_rng(1))
    assert np.array_equal(a.rgb_left, b.rgb_left) and not np.array_equal(a.rgb_left, c.rgb_left)
    assert a.rgb_left.dtype == np.uint8 and a.rgb_right.shape == (90, 160, 3)
    assert a.normals is None and a.baseline_m == 0.0381
    np.testing.assert_allclose(a.K, INTR.K)
    np.testing.assert_allclose(a.T_world_cam, T)
    fast = r.render(T, INTR, rgb=False)
    assert fast.rgb_left is None and fast.rgb_right is None
    assert "raycast" in RENDER_BACKENDS
    with pytest.raises(ValueError, match="unknown render backend"):
        make_renderer([], [], backend="nope")


def test_shadows_darken_occluded_ground():
    light = np.array([0.35, -0.45, 0.82]) / np.linalg.norm([0.35, -0.45, 0.82])
    blocker = _quad(0.1 * light / light[2], [1, 0, 0], [0, 1, 0], 0.02, 0.02, labels=(2, 2))   # above (0,0,0)
    T = look_at([0.0, 0.0, 0.3], [0.0, 0.0, 0.0])
    r = RaycastRenderer([ground_plane_mesh(), blocker], [0, 1])
    f = r.render(T, INTR, rgb=True)
    uv_shadow = np.array([INTR.cx, INTR.cy]).astype(int)        # the ground point under the blocker's shadow
    gray = f.rgb_left.astype(float).mean(axis=2)
    ground = f.instance == 0
    assert gray[uv_shadow[1], uv_shadow[0]] < 0.8 * np.median(gray[ground])
