import math

import numpy as np
import pytest

from sempnbv_cli.sensors import CameraIntrinsics, authors_ue5, intrinsics_preset, rpi_cam3_wide


@pytest.mark.parametrize("name", ["rpi-cam3-wide", "authors-ue5"])
def test_presets_focal_length_at_640(name):
    intr = intrinsics_preset(name, 640) if name == "rpi-cam3-wide" else intrinsics_preset(name)
    assert intr.width_px == 640
    assert abs(intr.fx - 272.87) < 0.01
    assert intr.fy == intr.fx
    assert math.isclose(intr.hfov_deg, 99.09, abs_tol=0.01)


def test_rpi_default_resolution_and_principal_point():
    intr = rpi_cam3_wide()
    assert (intr.width_px, intr.height_px) == (640, 360)
    assert (intr.cx, intr.cy) == (320.0, 180.0)
    K = intr.K
    assert K.shape == (3, 3) and K.dtype == np.float64
    np.testing.assert_allclose(K, [[intr.fx, 0, 320], [0, intr.fy, 180], [0, 0, 1]])


def test_rpi_any_resolution_scales_focal_length():
    intr = rpi_cam3_wide(1152, 648)
    assert abs(intr.fx - 491.16) < 0.01            # 1152 · 2.75 / 6.45
    assert (intr.cx, intr.cy) == (576.0, 324.0)
    assert abs(intr.fx / 1152 - 0.42636) < 1e-5


def test_authors_preset():
    intr = authors_ue5()
    assert (intr.width_px, intr.height_px, intr.cx, intr.cy) == (640, 480, 320.0, 240.0)
    assert abs(intr.fx - 272.87) < 0.01 and intr.fy == intr.fx
    half = intrinsics_preset("authors-ue5", 320, 240)
    assert math.isclose(half.hfov_rad, intr.hfov_rad)


def test_preset_width_only_keeps_aspect_and_unknown_name():
    assert intrinsics_preset("rpi-cam3-wide", 1280).height_px == 720
    with pytest.raises(ValueError, match="unknown camera preset"):
        intrinsics_preset("nope")


def test_from_hfov_roundtrip():
    intr = CameraIntrinsics.from_hfov(640, 360, math.radians(99.09))
    assert math.isclose(intr.hfov_deg, 99.09, abs_tol=1e-9)
    again = CameraIntrinsics.from_K(intr.K, 640, 360)
    assert again == intr
