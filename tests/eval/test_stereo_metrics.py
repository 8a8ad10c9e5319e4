import math

import numpy as np
import pytest

from sempnbv_cli.eval.stereo import bad_key, mean_metrics, stereo_metrics


def test_hand_computed_case():
    # gt: 5 evaluated pixels (10, 20, 30, 40, 50); 0 (invalid), NaN (invalid) and 200 (≥ 192 cap) are not.
    gt = np.array([[10.0, 20.0, 30.0, 0.0],
                   [40.0, 50.0, np.nan, 200.0]], dtype=np.float32)
    # errors: 0.25, 1.0, 3.0, 4.5, and a NaN hole → |gt| = 50; the unevaluated pixels get absurd predictions.
    pred = np.array([[10.25, 21.0, 27.0, 99.0],
                     [44.5, np.nan, 5.0, 1.0]], dtype=np.float32)
    m = stereo_metrics(pred, gt)
    assert m["n_px"] == 5
    # |e| = 0.25, 1, 3, 4.5, 50 → > 0.5: 4 of 5; > 2: 3; > 4: 2; > 5: 1
    assert m["bad_0.5"] == pytest.approx(80.0)
    assert m["bad_2.0"] == pytest.approx(60.0)
    assert m["bad_4.0"] == pytest.approx(40.0)
    assert m["bad_5.0"] == pytest.approx(20.0)
    assert m["epe_px"] == pytest.approx((0.25 + 1 + 3 + 4.5 + 50) / 5)
    assert m["density_pct"] == pytest.approx(80.0)


def test_nonpositive_prediction_is_a_hole():
    gt = np.full((1, 3), 8.0)
    pred = np.array([[8.0, -1.0, 0.0]])      # SGBM marks holes negative; 0 is no match either
    m = stereo_metrics(pred, gt)
    assert m["density_pct"] == pytest.approx(100.0 / 3)
    assert m["epe_px"] == pytest.approx(16.0 / 3)
    assert m["bad_5.0"] == pytest.approx(200.0 / 3)


def test_valid_and_mask_restrict_the_pixels():
    gt = np.array([[4.0, 4.0], [4.0, 4.0]])
    pred = np.array([[4.0, 5.0], [7.0, 14.0]])          # errors 0, 1, 3, 10
    valid = np.array([[True, True], [True, False]])
    plant = np.array([[False, True], [True, True]])
    m = stereo_metrics(pred, gt, valid=valid, mask=plant)  # pixels with errors 1 and 3
    assert m["n_px"] == 2
    assert m["epe_px"] == pytest.approx(2.0)
    assert m["bad_2.0"] == pytest.approx(50.0)
    assert stereo_metrics(pred, gt, max_disparity_px=4.0)["n_px"] == 0   # gt must be < the cap


def test_custom_thresholds_and_empty_image():
    gt = np.zeros((3, 3))
    m = stereo_metrics(gt, gt, thresholds_px=(1.0, 3.0))
    assert set(m) == {"bad_1.0", "bad_3.0", "epe_px", "density_pct", "n_px"}
    assert m["n_px"] == 0 and math.isnan(m["epe_px"]) and math.isnan(m["bad_1.0"])
    assert bad_key(0.5) == "bad_0.5" and bad_key(2) == "bad_2.0"


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="shape"):
        stereo_metrics(np.zeros((2, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="mask"):
        stereo_metrics(np.zeros((2, 3)), np.ones((2, 3)), mask=np.ones((3, 2), bool))


def test_mean_is_per_image_then_over_images():
    # image A: 1 pixel, error 10; image B: 3 pixels, error 0 → per-image EPE 10 and 0, mean 5 (pooled would be 2.5)
    a = stereo_metrics(np.array([[20.0]]), np.array([[10.0]]))
    b = stereo_metrics(np.full((1, 3), 10.0), np.full((1, 3), 10.0))
    empty = stereo_metrics(np.ones((2, 2)), np.zeros((2, 2)))
    m = mean_metrics([a, empty, b])
    assert m["epe_px"] == pytest.approx(5.0)
    assert m["bad_5.0"] == pytest.approx(50.0)
    assert m["n_images"] == 2 and m["n_px"] == 4
    none = mean_metrics([empty])
    assert none["n_images"] == 0 and math.isnan(none["epe_px"])
    assert math.isnan(mean_metrics([])["bad_0.5"])
