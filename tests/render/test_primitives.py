from types import SimpleNamespace

import numpy as np

from sempnbv_cli.render.primitives import bounding_radius_m, cast_primitives
from sempnbv_cli.render.rays import camera_directions
from sempnbv_cli.sensors import rpi_cam3_wide


def _prim(kind, centre, half, axes=None):
    return SimpleNamespace(kind=kind, centre_m=np.asarray(centre, float), half_m=np.asarray(half, float),
                           axes=np.eye(3) if axes is None else axes)


def test_nearest_hit_wins_and_depth_is_exact_on_the_axis():
    sphere = _prim("sphere", [0, 0, 0.5], [0.1] * 3)
    disc = _prim("ellipse", [0, 0, 0.3], [0.02, 0.01, 0])
    plane = _prim("plane", [0, 0, 1.0], [0, 0, 0], np.diag([1.0, -1.0, -1.0]))
    dirs = np.array([[0.0, 0, 1], [0.1, 0, 1], [0.5, 0.5, 1]])
    t, index, normal = cast_primitives((plane, sphere, disc), np.zeros(3), dirs)
    np.testing.assert_array_equal(index, [2, 1, 0])            # disc before sphere before plane
    assert t[0] == 0.3 and t[2] == 1.0
    hit = dirs[1] * t[1]
    assert abs(np.linalg.norm(hit - sphere.centre_m) - 0.1) < 1e-12
    np.testing.assert_allclose(normal[1], (hit - sphere.centre_m) / 0.1, atol=1e-12)
    assert bounding_radius_m(sphere) == 0.1
    assert cast_primitives((sphere,), np.zeros(3), np.array([[1.0, 0, 1]]))[1][0] == -1


def test_float64_directions_are_the_float32_grid_before_rounding():
    intr = rpi_cam3_wide(64, 36)
    d64, d32 = camera_directions(intr, "float64"), camera_directions(intr)
    assert d64.dtype == np.float64 and d32.dtype == np.float32
    np.testing.assert_array_equal(d64.astype(np.float32), d32)
    assert (d64[..., 2] == 1.0).all()
