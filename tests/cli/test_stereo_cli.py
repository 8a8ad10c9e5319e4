import json
import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.io.hdf5 import STEREO, open_dataset, split_length
from sempnbv_cli.io.ply import read_ply

runner = CliRunner()
CONFIGS = Path(__file__).resolve().parents[2] / "configs"
H, W, D_PX = 61, 97, 5


@pytest.fixture()
def pair(tmp_path):
    """An odd-sized textured pair (97 × 61) whose right view is the left shifted by 5 px."""
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (H, W + D_PX, 3)).astype(np.float32), (0, 0), 1.0)
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    left, right = tex[:, :W], tex[:, D_PX:]
    paths = tmp_path / "left.png", tmp_path / "right.png"
    for p, img in zip(paths, (left, right)):
        cv2.imwrite(str(p), img)
    return paths


def test_sgbm_predict_writes_disparity_depth_and_points(tmp_path, pair):
    out = tmp_path / "pred"
    r = runner.invoke(app, ["stereo", "predict", str(pair[0]), str(pair[1]), "--method", "sgbm",
                            "--fx", "200", "--baseline", "0.05", "--out", str(out),
                            "--set", "sgbm.num_disparities=32"])
    assert r.exit_code == 0, r.output
    disp = np.load(out / "disparity.npy")
    assert disp.shape == (H, W) and disp.dtype == np.float32
    inner = disp[5:-5, 5:-5]
    assert np.isfinite(inner).mean() > 0.9
    assert np.nanmedian(inner) == pytest.approx(D_PX, abs=0.1)
    png = cv2.imread(str(out / "disparity.png"))
    assert png.shape == (H, W, 3)
    depth = np.load(out / "depth.npy")
    ok = np.isfinite(disp) & (disp > 0)
    np.testing.assert_allclose(depth[ok], 200 * 0.05 / disp[ok], rtol=1e-5)
    assert (depth[~ok] == 0).all()
    elements, comments = read_ply(out / "points.ply")
    xyz = np.stack([elements["vertex"][k] for k in ("x", "y", "z")], axis=1)
    assert comments["fx_px"] == "200"
    assert len(xyz) == ok.sum() and (xyz[:, 2] > 0).all()
    np.testing.assert_allclose(np.median(xyz[:, 2]), 200 * 0.05 / D_PX, rtol=0.02)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["method"] == "sgbm" and "sgbm:" in (out / "resolved_config.yaml").read_text()


def test_predict_without_camera_writes_disparity_only(tmp_path, pair):
    out = tmp_path / "pred"
    r = runner.invoke(app, ["stereo", "predict", str(pair[0]), str(pair[1]), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "disparity.npy").is_file() and not (out / "depth.npy").exists()


def test_predict_errors(tmp_path, pair):
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((20, 40, 3), np.uint8))
    other = tmp_path / "other.png"
    cv2.imwrite(str(other), np.zeros((H, W + 1, 3), np.uint8))
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    cases = [
        ([str(pair[0]), str(other)], "one size"),
        ([str(pair[0]), str(junk)], "not a readable image"),
        ([str(pair[0]), str(tmp_path / "missing.png")], "not found"),
        ([str(small), str(small)], "too small"),
        ([str(pair[0]), str(pair[1]), "--method", "magic"], "--method 'magic'"),
        ([str(pair[0]), str(pair[1]), "--fx", "200"], "--baseline"),
        ([str(pair[0]), str(pair[1]), "--method", "net", "--ckpt", str(tmp_path / "none.pt")],
         "no stereo checkpoint at"),
    ]
    for args, message in cases:
        r = runner.invoke(app, ["stereo", "predict", *args, "--out", str(tmp_path / "o")])
        assert r.exit_code == 2, (args, r.output)
        assert message in r.output.replace("\n", ""), (args, r.output)


def test_net_method_calls_the_stereo_predictor(tmp_path, pair, monkeypatch):
    calls = {}

    class Predictor:
        def predict(self, left, right):
            calls["shapes"] = left.shape, right.shape
            return np.full(left.shape[:2], 4.0, np.float32)

    def load_stereo_predictor(ckpt, device="cpu", iters=None):
        calls["args"] = Path(ckpt), device, iters
        return Predictor()

    fake = types.ModuleType("sempnbv_cli.models.stereo.inference")
    fake.load_stereo_predictor = load_stereo_predictor
    monkeypatch.setitem(sys.modules, "sempnbv_cli.models.stereo.inference", fake)
    ckpt = tmp_path / "net.pt"
    ckpt.write_bytes(b"weights")
    out = tmp_path / "pred"
    r = runner.invoke(app, ["stereo", "predict", str(pair[0]), str(pair[1]), "--method", "net", "--ckpt", str(ckpt),
                            "--iters", "3", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert calls["args"] == (ckpt, "cpu", 3) and calls["shapes"] == ((H, W, 3), (H, W, 3))
    np.testing.assert_array_equal(np.load(out / "disparity.npy"), 4.0)


def test_gen_dataset_stereo_generic(tmp_path):
    out = tmp_path / "ds"
    r = runner.invoke(app, ["gen-dataset", "--kind", "stereo-generic", "--config", str(CONFIGS / "ci.yaml"),
                            "--n", "3", "--set", "stereo_generic.width_px=64", "--set", "stereo_generic.height_px=40",
                            "--workers", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    with open_dataset(out / "stereo_generic.h5", STEREO) as f:
        assert split_length(f, "train") + split_length(f, "test") == 3
        assert {f[s]["left"].shape[1:] for s in ("train", "test") if split_length(f, s)} == {(40, 64, 3)}
    manifest = json.loads((out / "stereo_generic.manifest.json").read_text())
    assert manifest["config"]["stereo_generic"]["pairs"] == 3
    r = runner.invoke(app, ["gen-dataset", "--kind", "generic", "--out", str(out)])
    assert r.exit_code == 2 and "--kind 'generic'" in r.output
    r = runner.invoke(app, ["gen-dataset", "--kind", "stereo-generic", "--only", "stereo", "--out", str(out)])
    assert r.exit_code == 2 and "--only" in r.output
