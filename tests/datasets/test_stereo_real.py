"""The real-photograph stereo set: the Middlebury pair as a STEREO file, its ground truth, and Table II on it."""

import cv2
import numpy as np
import pytest

from sempnbv_cli.datasets.stereo_real import build_stereo_real, search_range_px
from sempnbv_cli.datasets.torch_stereo import StereoH5Dataset
from sempnbv_cli.training.stereo_eval import evaluate_stereo, table_markdown

pytest.importorskip("skimage")


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    return build_stereo_real(tmp_path_factory.mktemp("real"))


def _photometric_error(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, valid: np.ndarray) -> float:
    """Mean |left(x) − right(x − d)| (grey levels) over valid pixels: the right image sampled at x − d."""
    h, w = disparity.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    grey = [cv2.cvtColor(a, cv2.COLOR_RGB2GRAY).astype(np.float32) for a in (left, right)]
    warped = cv2.remap(grey[1], xs - disparity, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1)
    ok = valid & (warped >= 0)
    return float(np.abs(grey[0] - warped)[ok].mean())


def test_the_real_pair_is_one_rectified_test_pair_whose_disparity_maps_left_onto_right(real):
    ds = StereoH5Dataset(real, "test")
    assert len(ds) == 1 and ds.image_hw == (500, 741)
    assert ds.search_range_px == search_range_px() == 80 and "Middlebury" in ds.title
    raw = ds.read(0)
    assert raw["valid"].mean() > 0.85 and not raw["semantic"].any()
    assert np.all(raw["disparity"][~raw["valid"]] == 0) and raw["disparity"].max() < search_range_px()
    # an independent check of the convention left(x) ↔ right(x − d): the true disparity aligns the images,
    # one shifted by 3 px does not
    err = _photometric_error(raw["left"], raw["right"], raw["disparity"], raw["valid"])
    off = _photometric_error(raw["left"], raw["right"], raw["disparity"] + 3.0, raw["valid"])
    assert err < 12.0 and off > 1.5 * err


def test_a_finished_file_is_kept(real):
    before = real.stat().st_mtime_ns
    assert build_stereo_real(real.parent) == real and real.stat().st_mtime_ns == before


def test_table_ii_on_real_photographs_scores_sgbm_over_the_sets_own_range(real):
    result = evaluate_stereo(real, sgbm=True)
    row = result["rows"]["SGBM (OpenCV)"]
    assert row["all"]["n_images"] == 1 and row["plant"]["n_images"] == 0
    assert row["all"]["epe_px"] < 6.0 and row["all"]["density_pct"] > 80.0
    md = table_markdown(result)
    assert md.startswith("# Stereo: Table II, real photographs")
    assert "| plant |" not in md and "Selective-IGEV" not in md
