import numpy as np

from sempnbv_cli.geometry.backproject import pixel_indices_batch, project_points
from sempnbv_cli.sensors.intrinsics import rpi_cam3_wide
from sempnbv_cli.sensors.poses import look_at


def test_batch_pixel_indices_against_a_per_point_pinhole():
    rng = np.random.default_rng(0)
    intr = rpi_cam3_wide(320, 180)
    poses = np.stack([look_at(np.array([0.4, 0.1, 0.3]), np.zeros(3)), look_at(np.array([0, -0.3, 0.2]), np.zeros(3))])
    pts = rng.uniform(-0.2, 0.2, (500, 3))
    pix, z = pixel_indices_batch(pts, intr.K, poses, 320, 180, 0.05, 1.5)
    for c, T in enumerate(poses):
        for n, p in enumerate(pts):
            q = np.linalg.inv(T) @ np.append(p, 1.0)
            u, v = intr.fx * q[0] / q[2] + intr.cx, intr.fy * q[1] / q[2] + intr.cy
            inside = 0.05 < q[2] < 1.5 and 0 <= u < 320 and 0 <= v < 180
            if min(abs(u - round(u)), abs(v - round(v))) < 1e-3:
                continue      # float32 camera coordinates may round across a pixel border
            assert z[c, n] == np.float32(q[2]) or abs(z[c, n] - q[2]) < 1e-6
            assert pix[c, n] == (int(np.floor(v)) * 320 + int(np.floor(u)) if inside else -1)
        uv, z64 = project_points(pts, intr.K, T)           # the single-pose twin agrees on depth
        np.testing.assert_allclose(z[c], z64, atol=1e-6)
