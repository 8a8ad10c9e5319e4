import numpy as np

from sempnbv_cli.geometry import LabeledPoints, backproject_depth, project_points, select_instance
from sempnbv_cli.sensors import look_at, rpi_cam3_wide


def test_backprojection_inverts_projection():
    intr = rpi_cam3_wide(64, 36)
    T = look_at([0.3, -0.2, 0.45], [0.0, 0.0, 0.15])
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.1, 1.4, intr.shape_hw).astype(np.float32)
    depth[rng.random(intr.shape_hw) < 0.2] = 0.0          # some pixels without a measurement
    sem = rng.integers(0, 4, intr.shape_hw).astype(np.uint8)
    ins = rng.integers(0, 7, intr.shape_hw).astype(np.uint16)
    pts = backproject_depth(depth, intr.K, T, sem, ins)
    vv, uu = np.nonzero(depth > 0)
    assert len(pts) == len(vv)
    uv, z = project_points(pts.xyz, intr.K, T)
    np.testing.assert_allclose(uv[:, 0], uu + 0.5, atol=1e-3)        # ≪ 1 px
    np.testing.assert_allclose(uv[:, 1], vv + 0.5, atol=1e-3)
    np.testing.assert_allclose(z, depth[vv, uu], atol=1e-4)           # sub-millimetre
    np.testing.assert_array_equal(pts.semantic, sem[vv, uu])
    np.testing.assert_array_equal(pts.instance, ins[vv, uu])


def test_projection_then_backprojection_recovers_world_points():
    intr = rpi_cam3_wide(640, 360)
    T = look_at([0.0, -0.4, 0.3], [0.0, 0.0, 0.1])
    rng = np.random.default_rng(1)
    world = rng.uniform(-0.1, 0.1, (500, 3)) + [0, 0, 0.1]
    uv, z = project_points(world, intr.K, T)
    # put each point's depth at its pixel and back-project the pixel centre: it lies on the pixel's ray
    # at the same depth, so within half a pixel diagonal (≈ 1 mm at 0.4 m) of the world point
    u, v = np.floor(uv).astype(int).T
    depth = np.zeros(intr.shape_hw, np.float32)
    depth[v, u] = z
    pts = backproject_depth(depth, intr.K, T)
    d = np.linalg.norm(pts.xyz[:, None, :] - world[None], axis=2).min(axis=1)
    assert d.max() < 0.5 * np.sqrt(2) * z.max() / intr.fx + 1e-5


def test_max_depth_mask_and_instance_selection():
    intr = rpi_cam3_wide(8, 6)
    depth = np.full(intr.shape_hw, 1.0, np.float32)
    depth[0, 0] = 2.0
    ins = np.zeros(intr.shape_hw, np.uint16)
    ins[2:, :] = 3
    pts = backproject_depth(depth, intr.K, np.eye(4), instance=ins, max_depth_m=1.5)
    assert len(pts) == 47
    target = select_instance(pts, 3)
    assert len(target) == 32 and np.all(target.instance == 3)
    assert isinstance(target, LabeledPoints)
    mask = np.zeros(intr.shape_hw, bool)
    mask[1, 1] = True
    assert len(backproject_depth(depth, intr.K, np.eye(4), mask=mask)) == 1
