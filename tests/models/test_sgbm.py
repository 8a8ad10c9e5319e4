import cv2
import numpy as np
import pytest

from sempnbv_cli.config.sgbm import SGBMConfig
from sempnbv_cli.datasets.stereo import stereo_sample
from sempnbv_cli.errors import InputError
from sempnbv_cli.eval.stereo import stereo_metrics
from sempnbv_cli.models.stereo.sgbm import search_range_px, sgbm_disparity
from sempnbv_cli.plants.library import PlantCache
from sempnbv_cli.render.raycast import RaycastRenderer
from sempnbv_cli.scenes.build import build_scene
from sempnbv_cli.scenes.generate import builtin_test_scene
from sempnbv_cli.sensors.intrinsics import rpi_cam3_wide
from sempnbv_cli.sensors.samplers import sample_dataset_views
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M


def _shifted_pair(disparity_px: float, h: int = 90, w: int = 160, seed: int = 0):
    """A random colour texture (blurred noise) and the same texture shifted left by `disparity_px` (the right
    view of a fronto-parallel plane), resampled with bicubic interpolation."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + 64, 3)).astype(np.float32), (0, 0), 1.0)
    tex = (tex - tex.min()) / (tex.max() - tex.min()) * 255
    xs = np.arange(w + 64, dtype=np.float32)[None, :].repeat(h, 0)
    ys = np.arange(h, dtype=np.float32)[:, None].repeat(w + 64, 1)
    # right(u) = left(u + d): a point at column u in the left view is at u − d in the right view
    right = cv2.remap(tex, xs + np.float32(disparity_px), ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    to_u8 = lambda a: np.clip(a[:, :w], 0, 255).round().astype(np.uint8)  # noqa: E731
    return to_u8(tex), to_u8(right)


@pytest.mark.parametrize(("d_px", "matched_epe_px"), [(6.0, 0.02), (11.25, 0.2)])
def test_fronto_parallel_texture_gives_subpixel_disparity(d_px, matched_epe_px):
    # measured: mean |e| over matched pixels 0.002 px at 6 px, 0.09 px at 11.25 px (SGBM's parabola fit
    # pulls fractional disparities towards whole pixels); about 1 % holes at 11.25 px
    left, right = _shifted_pair(d_px)
    disp = sgbm_disparity(left, right, SGBMConfig(num_disparities=32))
    assert disp.shape == left.shape[:2] and disp.dtype == np.float32
    inner = np.zeros(disp.shape, bool)
    inner[4:-4, int(np.ceil(d_px)) + 4:-4] = True  # the block window needs its neighbourhood in both views
    m = stereo_metrics(disp, np.full(disp.shape, d_px), mask=inner)
    assert m["density_pct"] > 97.0
    assert m["bad_0.5"] < 3.0
    matched = inner & np.isfinite(disp)
    assert np.abs(disp[matched] - d_px).mean() < matched_epe_px


def test_left_padding_matches_the_left_strip():
    left, right = _shifted_pair(6.0)
    padded = sgbm_disparity(left, right, SGBMConfig(num_disparities=32))
    plain = sgbm_disparity(left, right, SGBMConfig(num_disparities=32, pad_left=False))
    strip = (slice(4, -4), slice(8, 32))            # columns whose match is inside the right image
    assert np.isnan(plain[strip]).mean() > 0.9
    assert np.isfinite(padded[strip]).mean() > 0.95
    np.testing.assert_allclose(padded[strip], 6.0, atol=0.5)
    # columns whose match would lie left of the right image have no disparity (not a match in the padding)
    assert np.isnan(padded[4:-4, :6]).all()


def test_search_range_comes_from_the_closest_depth():
    cfg = SGBMConfig(min_depth_m=0.15)
    fx = rpi_cam3_wide(640, 360).fx                 # fx·B = 10.40 px·m → 69.3 px at 0.15 m → 80
    assert search_range_px(cfg, fx, STEREO_BASELINE_M) == 80
    assert search_range_px(cfg) == cfg.num_disparities
    assert search_range_px(SGBMConfig(min_depth_m=1.0), fx, STEREO_BASELINE_M) == 16


def test_config_and_input_validation():
    with pytest.raises(ValueError, match="odd"):
        SGBMConfig(block_size=4)
    with pytest.raises(ValueError, match="multiple of 16"):
        SGBMConfig(num_disparities=40)
    with pytest.raises(ValueError, match="P2 > P1"):
        SGBMConfig(p1_per_channel_px2=32, p2_per_channel_px2=8)
    img = np.zeros((40, 50, 3), np.uint8)
    with pytest.raises(InputError, match="differ in size"):
        sgbm_disparity(img, np.zeros((40, 52, 3), np.uint8))
    with pytest.raises(InputError, match="uint8"):
        sgbm_disparity(img.astype(np.float32), img)
    with pytest.raises(InputError, match="too narrow"):
        sgbm_disparity(img, img, SGBMConfig(num_disparities=48, pad_left=False))
    assert sgbm_disparity(img, img, SGBMConfig(num_disparities=48)).shape == (40, 50)


#: Plant-pixel metrics of the default SGBM on the rendered pair below, measured 2026-12 (holes scored as |gt|):
#: EPE 4.07 px, Bad-2 35 %, Bad-0.5 60 %, density 82 %; EPE over matched pixels only 1.6 px.
PLANT_EPE_BOUND_PX = 5.5


def test_rendered_plant_pair_is_matched_on_plant_pixels():
    spec = builtin_test_scene()
    geom = build_scene(spec, PlantCache(None))
    renderer = RaycastRenderer([p.mesh for p in geom.parts], [p.instance for p in geom.parts], nthreads=1)
    rng = np.random.default_rng(0)
    intr = rpi_cam3_wide(320, 180)
    T = sample_dataset_views(rng, 1, geom.plant(1).bbox_centre(), 0.40, 0.10)[0]
    s = stereo_sample(renderer.render(T, intr, rgb=True, rng=rng), 192.0)
    plant = s["semantic"] > 0
    assert plant.mean() > 0.05
    disp = sgbm_disparity(s["left"], s["right"], SGBMConfig(), intr.fx, STEREO_BASELINE_M)
    m = stereo_metrics(disp, s["disparity"], s["valid"], mask=plant)
    assert m["epe_px"] < PLANT_EPE_BOUND_PX
    assert m["bad_2.0"] < 45.0
    assert m["density_pct"] > 70.0
    matched = plant & s["valid"] & np.isfinite(disp)
    assert np.abs(disp - s["disparity"])[matched].mean() < 2.2
