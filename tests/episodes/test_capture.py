"""The episode sensor with stereo depth: points from the matcher's disparity on the renderer's target pixels,
ground truth kept for visibility and the oracle, deterministic sensor noise, and the stereo-model errors."""

import numpy as np
import pytest
from nbv_fixtures import synthetic_plant, tiny_config

from sempnbv_cli.episodes.capture import TargetCamera, episode_intrinsics, make_disparity_fn
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.geometry.ground import ground_plane_mesh
from sempnbv_cli.plants.transforms import make_T
from sempnbv_cli.scenes.build import ScenePart
from sempnbv_cli.sensors.poses import look_at
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M


def _scene():
    plant = synthetic_plant(0).transformed(make_T(np.eye(3), np.array([0.0, 0.0, 0.1])))
    parts = [ScenePart(ground_plane_mesh(2.0), 0, "ground"), ScenePart(plant, 1, "plant")]
    lo, hi = plant.bounds()
    return parts, 0.5 * (lo + hi)


def test_constant_disparity_puts_every_target_pixel_at_fx_b_over_d():
    cfg = tiny_config(width_px=320, height_px=180)
    intr = episode_intrinsics(cfg)
    parts, centre = _scene()
    T = look_at(centre + np.array([0.4, 0.0, 0.05]), centre)
    calls = []

    def constant(left, right):
        calls.append((left.shape, right.shape, left.dtype))
        return np.full(left.shape[:2], 20.0, np.float32)

    cam = TargetCamera(parts, 1, intr, cfg.depth_trunc_m, disparity_fn=constant, noise_seed=3)
    sensed, truth = cam.capture(T), cam.capture_gt(T)
    assert calls == [((180, 320, 3), (180, 320, 3), np.uint8)]
    assert len(sensed) == len(truth) > 100                  # the same target pixels (the renderer's mask)
    z_cam = (np.c_[sensed.xyz, np.ones(len(sensed))] @ np.linalg.inv(T).T)[:, 2]
    np.testing.assert_allclose(z_cam, intr.fx * STEREO_BASELINE_M / 20.0, rtol=1e-5)
    np.testing.assert_array_equal(np.sort(sensed.semantic), np.sort(truth.semantic))
    assert cam.capture(T) is sensed and len(calls) == 1     # memoised
    assert cam.simulate_capture(T) is truth                 # the oracle probes ground truth, organs included


def test_holes_and_far_disparities_drop_pixels_and_noise_is_seeded_by_pose():
    cfg = tiny_config(width_px=160, height_px=90)
    intr = episode_intrinsics(cfg)
    parts, centre = _scene()
    T = look_at(centre + np.array([0.0, 0.4, 0.1]), centre)
    images = []

    def holes(left, right):
        images.append(left.copy())
        d = np.full(left.shape[:2], np.nan, np.float32)
        d[:, ::2] = 30.0
        d[::3, ::2] = 0.001                                  # 10 m: beyond the 1.5 m truncation
        return d

    for seed in (5, 5, 6):
        TargetCamera(parts, 1, intr, cfg.depth_trunc_m, disparity_fn=holes, noise_seed=seed).capture(T)
    assert np.array_equal(images[0], images[1]) and not np.array_equal(images[0], images[2])
    cam = TargetCamera(parts, 1, intr, cfg.depth_trunc_m, disparity_fn=holes)
    sensed, truth = cam.capture(T), cam.capture_gt(T)
    assert 0 < len(sensed) < 0.5 * len(truth)


def test_sgbm_depth_lands_near_the_true_surface():
    cfg = tiny_config(width_px=320, height_px=180, depth_source="sgbm")
    parts, centre = _scene()
    T = look_at(centre + np.array([0.3, -0.25, 0.15]), centre)
    cam = TargetCamera(parts, 1, episode_intrinsics(cfg), cfg.depth_trunc_m, disparity_fn=make_disparity_fn(cfg))
    sensed, truth = cam.capture(T), cam.capture_gt(T)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(truth.xyz).query(sensed.xyz)
    assert len(sensed) > 0.5 * len(truth)
    # 320 px wide: fx·B ≈ 5.2 px·m, so one pixel of disparity is ≈ 3 cm of depth at 0.4 m; measured median 5.6 mm
    assert np.median(d) < 0.010


def test_gt_has_no_matcher_and_net_without_a_checkpoint_is_a_config_error(tmp_path):
    assert make_disparity_fn(tiny_config()) is None
    with pytest.raises(ConfigError, match="no stereo checkpoint at .*missing.pt"):
        make_disparity_fn(tiny_config(depth_source="net", stereo_ckpt=str(tmp_path / "missing.pt")))


def test_sgbm_at_the_nbv_resolution_matches_a_surface_at_a_quarter_metre():
    """1280 px wide: a plane at 0.25 m is 83 px of disparity, inside the search range the camera's fx sets."""
    import cv2

    cfg = tiny_config(width_px=1280, height_px=720, depth_source="sgbm")
    fx = episode_intrinsics(cfg).fx
    d_px = round(fx * STEREO_BASELINE_M / 0.25)
    assert d_px == 83
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (48, 1280 + d_px, 3)).astype(np.float32), (0, 0), 1.2)
    tex = np.clip(1.6 * tex - 76, 0, 255).astype(np.uint8)
    left, right = np.ascontiguousarray(tex[:, :1280]), np.ascontiguousarray(tex[:, d_px:])
    disparity = make_disparity_fn(cfg)(left, right)
    inner = disparity[8:-8, 200:-8]
    assert np.isfinite(inner).mean() > 0.9
    np.testing.assert_allclose(np.nanmedian(inner), d_px, atol=0.25)
