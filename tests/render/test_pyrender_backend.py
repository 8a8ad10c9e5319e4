"""The optional pyrender backend: helpers (always), and agreement with the raycast backend on a small labelled
scene (skipped where pyrender or a headless GL context is not available)."""

import importlib.util
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from sempnbv_cli.errors import SempnbvError
from sempnbv_cli.geometry import FLOWER, LEAF, STEM, LabeledMesh, ground_plane_mesh
from sempnbv_cli.render import RaycastRenderer
from sempnbv_cli.render.pyrender_backend import (
    PyrenderUnavailableError,
    choose_gl_platform,
    code_colors,
    decode_colors,
    double_sided_arrays,
    opengl_camera_pose,
)
from sempnbv_cli.sensors import look_at, right_camera_pose, rpi_cam3_wide

INTR = rpi_cam3_wide(320, 180)
#: The leaf seen from below in the "below" view: centre (3,) m, wound normal +z.
TOP_LEAF_CENTRE = np.array([-0.05, 0.02, 0.18])
VIEWS = {
    "above": look_at([0.30, -0.25, 0.40], [0.0, 0.0, 0.14]),
    "side": look_at([0.02, -0.45, 0.15], [0.0, 0.0, 0.14]),
    "below": look_at([-0.06, 0.0, 0.03], TOP_LEAF_CENTRE),
}
PLANT_A, PLANT_B = 1, 300            # instance ids (300 needs more than 8 bits of the SEG code)


def _labeled(tm: trimesh.Trimesh, label: int) -> LabeledMesh:
    return LabeledMesh(tm.vertices, tm.faces, np.full(len(tm.faces), label), np.zeros(len(tm.faces)))


def _disc(centre, normal, radius, label, segments=24) -> LabeledMesh:
    """A flat single-sheet disc (fan of `segments` triangles) wound counter-clockwise about `normal`."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.asarray(centre) + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)
    faces = [[0, 1 + i, 1 + (i + 1) % segments] for i in range(segments)]
    return LabeledMesh(np.vstack([centre, ring]), faces, np.full(segments, label), np.zeros(segments))


def _quad(centre, half, label) -> LabeledMesh:
    v = np.asarray(centre, float) + np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]])
    return LabeledMesh(v, [[0, 1, 2], [0, 2, 3]], [label] * 2, [0] * 2)


def _scene() -> tuple[list[LabeledMesh], list[int]]:
    """Ground (instance 0); plant A = one part with a stem cylinder and two leaf discs; plant B = a leaf quad
    and a flower disc as two parts."""
    stem = trimesh.creation.cylinder(radius=0.004, height=0.22, sections=24)
    stem.apply_translation([0.0, 0.0, 0.11])
    plant_a = LabeledMesh.concatenate([
        _labeled(stem, STEM),
        _disc([0.05, 0.0, 0.10], [0.2, 0.0, 1.0], 0.035, LEAF),
        _disc(TOP_LEAF_CENTRE, [0.0, 0.0, 1.0], 0.03, LEAF),
    ])
    leaf_b = _quad([0.08, 0.10, 0.14], 0.025, LEAF)
    flower_b = _disc([0.10, 0.06, 0.20], [-0.3, -0.5, 1.0], 0.015, FLOWER)
    return [ground_plane_mesh(1.0), plant_a, leaf_b, flower_b], [0, PLANT_A, PLANT_B, PLANT_B]


@pytest.fixture(scope="module")
def renderers():
    # not pytest.importorskip: importing pyrender here would fix PyOpenGL's platform before the backend chooses
    if importlib.util.find_spec("pyrender") is None:
        pytest.skip("pyrender is not installed (pip install 'sempnbv-cli[pyrender]')")
    from sempnbv_cli.render.pyrender_backend import PyrenderRenderer

    meshes, ids = _scene()
    try:
        pyr = PyrenderRenderer(meshes, ids, viewport_px=(INTR.width_px, INTR.height_px))
    except PyrenderUnavailableError as e:
        pytest.skip(f"pyrender backend cannot start: {e}")
    yield RaycastRenderer(meshes, ids), pyr
    pyr.close()


# --- helpers: no OpenGL needed ----------------------------------------------------------------------------
def test_importing_the_package_does_not_touch_opengl():
    code = ("import sys, sempnbv_cli, sempnbv_cli.render, sempnbv_cli.render.pyrender_backend; "
            "print([m for m in sys.modules if m.split('.')[0] in ('OpenGL', 'pyrender', 'pyglet')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_seg_colour_codes_round_trip():
    codes = np.array([0, 1, 255, 256, 65535, 65536, 123456, 2 ** 24 - 1])
    rgb = code_colors(codes)
    assert rgb.dtype == np.uint8 and rgb.shape == (8, 3)
    np.testing.assert_array_equal(decode_colors(rgb[None]), codes[None])


@pytest.mark.parametrize("smooth", [False, True])
def test_double_sided_arrays_add_reversed_faces_with_negated_normals(smooth):
    mesh = _disc([0.0, 0.0, 0.1], [0.0, 0.0, 1.0], 0.05, LEAF, segments=8)
    pos, nrm, idx = double_sided_arrays(mesh.vertices, mesh.faces, smooth)
    F, N = mesh.n_faces, len(pos) // 2
    assert idx.shape == (2 * F, 3) and idx.dtype == np.uint32 and pos.dtype == nrm.dtype == np.float32
    np.testing.assert_array_equal(pos[:N], pos[N:])
    np.testing.assert_allclose(nrm[:N], np.broadcast_to([0, 0, 1], (N, 3)), atol=1e-6)
    np.testing.assert_allclose(nrm[N:], -nrm[:N])
    np.testing.assert_array_equal(idx[F:], idx[:F][:, [0, 2, 1]] + N)
    tri = pos[idx]
    wound = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    assert np.all(wound[:F] > 0) and np.all(wound[F:] < 0)


def test_opengl_camera_pose_flips_y_and_z():
    T = look_at([0.3, -0.2, 0.4], [0.0, 0.0, 0.1])
    G = opengl_camera_pose(T)
    np.testing.assert_allclose(G[:3, 3], T[:3, 3])
    np.testing.assert_allclose(G[:3, 0], T[:3, 0])
    np.testing.assert_allclose(G[:3, 1], -T[:3, 1])            # OpenGL y up = −OpenCV y down
    np.testing.assert_allclose(-G[:3, 2], T[:3, 2])            # OpenGL looks along −z = OpenCV +z


def test_unusable_gl_platform_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("PYOPENGL_PLATFORM", "wgl")
    with pytest.raises(PyrenderUnavailableError, match="osmesa") as info:
        choose_gl_platform()
    assert isinstance(info.value, SempnbvError) and isinstance(info.value, RuntimeError)


# --- agreement with the raycast backend ---------------------------------------------------------------------
@pytest.mark.parametrize("view", sorted(VIEWS))
def test_depth_and_labels_agree_with_raycast(renderers, view):
    ray, pyr = renderers
    T = VIEWS[view]
    a = ray.render(T, INTR, rgb=False)
    b = pyr.render(T, INTR, rgb=False)
    assert b.depth.dtype == np.float32 and b.semantic.dtype == np.uint8 and b.instance.dtype == np.uint16
    assert b.depth.shape == b.semantic.shape == b.instance.shape == INTR.shape_hw
    both = (a.depth > 0) & (b.depth > 0)
    assert both.sum() > 0.5 * (a.depth > 0).sum() > 1000
    assert ((a.depth > 0) != (b.depth > 0)).mean() < 0.01
    assert np.median(np.abs(a.depth - b.depth)[both]) < 2e-3
    assert (a.semantic == b.semantic)[both].mean() >= 0.97
    assert (a.instance == b.instance)[both].mean() >= 0.97
    assert set(np.unique(b.instance[both])) >= {PLANT_A} and np.all(b.semantic[b.depth == 0] == 0)
    np.testing.assert_array_equal(pyr.render_depth(T, INTR), b.depth)


def test_leaf_seen_from_its_back_side_is_rendered(renderers):
    ray, pyr = renderers
    T = VIEWS["below"]
    assert np.dot(T[:3, 3] - TOP_LEAF_CENTRE, [0.0, 0.0, 1.0]) < 0          # the camera is behind the leaf
    a = ray.render(T, INTR, rgb=False)
    b = pyr.render(T, INTR, rgb=True)
    leaf_a = (a.semantic == LEAF) & (a.instance == PLANT_A)
    leaf_b = (b.semantic == LEAF) & (b.instance == PLANT_A)
    assert leaf_a.sum() > 2000
    assert (leaf_a & leaf_b).sum() >= 0.97 * leaf_a.sum()
    assert np.all(b.depth[leaf_b] > 0) and np.all(pyr.render_depth(T, INTR)[leaf_b] > 0)
    background = np.asarray(pyr.shading.background_rgb)
    assert np.all(np.abs(b.rgb_left[leaf_b].astype(int) - background).max(axis=1) > 20)    # drawn in RGB too


def test_stereo_rgb_normals_and_frame_fields(renderers):
    ray, pyr = renderers
    T = VIEWS["above"]
    f = pyr.render(T, INTR, rgb=True, normals=True)
    assert f.rgb_left.dtype == f.rgb_right.dtype == np.uint8 and f.rgb_left.shape == (*INTR.shape_hw, 3)
    assert f.baseline_m == 0.0381 and not np.array_equal(f.rgb_left, f.rgb_right)
    np.testing.assert_allclose(f.K, INTR.K)
    np.testing.assert_allclose(f.T_world_cam, T)
    # the right image is the left one seen from the right camera
    right = pyr.render(right_camera_pose(T), INTR, rgb=True)
    np.testing.assert_array_equal(f.rgb_right, right.rgb_left)
    # lit: the plant is darker than the sky-coloured background and distinct from the ground
    plant = f.instance > 0
    assert f.rgb_left[plant].mean() < f.rgb_left[f.depth == 0].mean()
    # sensor noise only with an rng, reproducible from its seed
    n1 = pyr.render(T, INTR, rng=np.random.default_rng(0)).rgb_left
    n2 = pyr.render(T, INTR, rng=np.random.default_rng(0)).rgb_left
    assert np.array_equal(n1, n2) and not np.array_equal(n1, f.rgb_left)
    # normals: world frame, facing the camera, as the raycast backend's (8-bit quantised here)
    g = ray.render(T, INTR, rgb=False, normals=True)
    both = (f.depth > 0) & (g.depth > 0)
    cos = np.einsum("ijk,ijk->ij", f.normals, g.normals)[both]
    assert np.median(cos) > np.cos(np.radians(0.5)) and np.mean(cos > np.cos(np.radians(2.0))) > 0.97
    assert np.all(f.normals[f.depth == 0] == 0)


def test_depth_is_truncated_beyond_1p5_m_but_still_lit(renderers):
    ray, pyr = renderers
    T = look_at([0.0, 0.0, 1.6], [0.0, 0.0, 0.0])             # the ground is 1.6 m away, the plant nearer
    f = pyr.render(T, INTR, rgb=True)
    drawn = np.abs(f.rgb_left.astype(int) - np.asarray(pyr.shading.background_rgb)).max(-1) > 20
    seen = np.isfinite(ray.cast(T, INTR).t_m)                 # any surface along the ray, untruncated
    assert (drawn == seen).mean() > 0.98                       # (EGL multisamples RGB: blended silhouettes)
    far = seen & (f.depth == 0)
    assert far.mean() > 0.3                                    # the ground: in RGB, with no depth
    assert np.all(f.semantic[f.depth == 0] == 0) and np.all(f.instance[f.depth == 0] == 0)
    assert f.depth.max() <= 1.5 and np.all(f.instance[f.depth > 0] > 0) and (f.instance == PLANT_A).sum() > 20


def test_material_labels_set_the_colour_not_the_label(renderers):
    from sempnbv_cli.render.pyrender_backend import PyrenderRenderer

    left, right = _quad([-0.03, 0.0, 0.0], 0.03, LEAF), _quad([0.03, 0.0, 0.0], 0.03, LEAF)
    whole = LabeledMesh.concatenate([left, right])               # "whole" labelling: every face a plant (2)
    whole.meta["material_labels"] = np.array([STEM, STEM, FLOWER, FLOWER])
    pyr = PyrenderRenderer([whole], [7], viewport_px=(INTR.width_px, INTR.height_px))
    f = pyr.render(look_at([0.0, 0.0, 0.2], [0.0, 0.0, 0.0]), INTR)
    pyr.close()
    hit = f.depth > 0
    assert np.all(f.semantic[hit] == LEAF) and np.all(f.instance[hit] == 7)
    u = np.nonzero(hit.any(axis=0))[0]
    a, b = f.rgb_left[hit[:, u[5]], u[5]].mean(0), f.rgb_left[hit[:, u[-5]], u[-5]].mean(0)
    assert np.abs(a - b).max() > 30                           # stem brown on the left, flower pink on the right
