"""IGEV-family stereo network: shapes and sign, sizes, the geometry-volume lookups, padding, inference API."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from sempnbv_cli.errors import InputError
from sempnbv_cli.models.stereo.checkpoint import save_checkpoint
from sempnbv_cli.models.stereo.config import STEREO_CONFIGS, IGEVConfig
from sempnbv_cli.models.stereo.igev import (
    Conv3d,
    StereoOutput,
    build_gwc_volume,
    build_stereo_model,
    context_upsample,
    normalize,
    sample_linear,
)
from sempnbv_cli.models.stereo.inference import StereoPredictor, load_stereo_predictor
from sempnbv_cli.models.stereo.padding import InputPadder
from sempnbv_cli.models.weights import plain

torch.set_num_threads(1)


def _model(name: str = "tiny", seed: int = 0):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build_stereo_model(name)


def _images(b: int, h: int, w: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    left = torch.rand((b, 3, h, w), generator=g) * 255
    return normalize(left), normalize(torch.roll(left, -5, dims=3))


def n_params(m: torch.nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def test_tiny_training_output_is_a_list_of_full_resolution_iterates_with_positive_init():
    model = _model().train()
    left, right = _images(2, 64, 128)
    out = model(left, right)
    cfg = STEREO_CONFIGS["tiny"]
    assert isinstance(out, StereoOutput) and len(out.disparities) == cfg.train_iters
    assert out.init_disparity.shape == (2, 1, 64, 128)
    assert all(d.shape == (2, 1, 64, 128) for d in out.disparities)
    # d0 is a soft-argmax over max_disp/4 bins, convex-upsampled ×4: inside [0, max_disp − 4] px
    assert float(out.init_disparity.detach().min()) >= 0.0
    assert float(out.init_disparity.detach().max()) <= cfg.max_disp - 4 + 1e-3
    assert model(left, right, iters=2).disparities.__len__() == 2
    # gradients reach the feature net, the cost-volume hourglass and the update block
    (out.init_disparity.mean() + out.disparities[-1].mean()).backward()
    for name in ("feature.stem.0.weight", "cost_agg.conv1.0.conv.weight", "update.gru04.convq.weight",
                 "cnet.conv1.0.weight", "spx_gru.weight"):
        assert dict(model.named_parameters())[name].grad.abs().sum() > 0, name


def test_eval_mode_returns_the_last_iterate_only():
    model = _model().eval()
    left, right = _images(1, 64, 96, seed=1)
    with torch.no_grad():
        final = model(left, right, iters=3, test_mode=True)
        seq = model(left, right, iters=3)
    assert final.shape == (1, 1, 64, 96)
    assert torch.allclose(final, seq.disparities[-1], atol=1e-5)
    with pytest.raises(ValueError, match="multiple of 32"):
        model(*_images(1, 60, 96), iters=1)


def test_parameter_counts_of_tiny_and_paper_and_paper_forward():
    tiny, paper = _model("tiny"), _model("paper")
    assert 1.0e6 <= n_params(tiny) <= 4.0e6
    assert 12.6e6 <= n_params(paper) <= 13.6e6          # Selective-IGEV: 13.14 M (docs/stereo.md)
    cfg = STEREO_CONFIGS["paper"]
    assert (cfg.max_disp, cfg.hidden_dim, cfg.gru_levels, cfg.gru_type) == (192, 128, 3, "selective")
    assert (cfg.train_iters, cfg.valid_iters) == (22, 32)
    with torch.no_grad():
        d = paper.eval()(*_images(1, 64, 64, seed=2), iters=1, test_mode=True)
    assert d.shape == (1, 1, 64, 64) and torch.isfinite(d).all()


def test_config_validation():
    with pytest.raises(ValueError, match="multiple of 32"):
        IGEVConfig(max_disp=100)
    with pytest.raises(ValueError, match="groups"):
        IGEVConfig(gwc_groups=7)
    with pytest.raises(ValueError, match="unknown stereo model"):
        build_stereo_model("huge")


def test_sample_linear_matches_grid_sample_with_zero_padding():
    g = torch.Generator().manual_seed(0)
    vol = torch.randn((2, 3, 10, 4, 5), generator=g)
    x = torch.rand((2, 7, 4, 5), generator=g) * 14 - 2          # also off both ends
    got = sample_linear(vol, x)
    # reference: upstream's per-pixel 1-D grid_sample (align_corners=True, zeros outside)
    b, c, d, h, w = vol.shape
    img = vol.permute(0, 3, 4, 1, 2).reshape(b * h * w, c, 1, d)
    xs = x.permute(0, 2, 3, 1).reshape(b * h * w, 1, -1, 1)
    grid = torch.cat([2 * xs / (d - 1) - 1, torch.zeros_like(xs)], -1)
    ref = F.grid_sample(img, grid, align_corners=True).reshape(b, h, w, c, -1).permute(0, 3, 4, 1, 2)
    assert torch.allclose(got, ref.reshape(b, c * x.shape[1], h, w), atol=1e-5)


def test_gwc_volume_matches_a_direct_computation():
    g = torch.Generator().manual_seed(1)
    left, right = torch.randn((1, 8, 3, 9), generator=g), torch.randn((1, 8, 3, 9), generator=g)
    vol = build_gwc_volume(left, right, 4, 2)
    assert vol.shape == (1, 2, 4, 3, 9)
    y, x, d, grp = 1, 6, 3, 1
    direct = (left[0, 4:8, y, x] * right[0, 4:8, y, x - d]).mean()
    assert torch.isclose(vol[0, grp, d, y, x], direct)
    assert torch.all(vol[:, :, 3, :, :3] == 0)                 # x − d off the image


def test_convex_upsampling_keeps_a_constant_disparity():
    disp = torch.full((1, 1, 4, 6), 2.5)
    w = torch.softmax(torch.randn((1, 9, 16, 24), generator=torch.Generator().manual_seed(2)), 1)
    up = context_upsample(disp, w)
    assert up.shape == (1, 1, 16, 24)
    # interior pixels: a convex combination of equal neighbours (borders mix in unfold's zero padding)
    assert torch.allclose(up[..., 4:-4, 4:-4], torch.full_like(up[..., 4:-4, 4:-4], 2.5), atol=1e-5)


def test_onednn_conv3d_equals_the_reference_convolution_for_batch_one():
    conv = Conv3d(4, 6, 3, 2, 1, bias=False)
    x = torch.randn((1, 4, 6, 8, 10), generator=torch.Generator().manual_seed(3), requires_grad=True)
    y = conv(x)
    ref = F.conv3d(x, conv.weight, None, 2, 1)
    assert torch.allclose(y, ref, atol=1e-5)
    g1 = torch.autograd.grad(y.sum(), conv.weight)[0]
    g2 = torch.autograd.grad(ref.sum(), conv.weight)[0]
    assert torch.allclose(g1, g2, atol=1e-4)


@pytest.mark.parametrize("hw", [(37, 53), (64, 96), (1, 33)])
def test_input_padder_round_trip_on_odd_sizes(hw):
    x = torch.arange(2 * hw[0] * hw[1], dtype=torch.float32).reshape(1, 2, *hw)
    padder = InputPadder(x.shape)
    (p,) = padder.pad(x)
    assert p.shape[-2] % 32 == 0 and p.shape[-1] % 32 == 0 and p.shape[-2:] == padder.padded_hw
    assert p.shape[-2] - hw[0] < 32 and p.shape[-1] - hw[1] < 32
    assert torch.equal(padder.unpad(p), x)
    l, r, t, b = padder.pad_lrtb
    assert abs(l - r) <= 1 and abs(t - b) <= 1
    # replicate: the first padded column repeats the image's first column
    if l:
        assert torch.equal(p[..., t:t + hw[0], 0], x[..., 0])
    with pytest.raises(ValueError, match="expected"):
        padder.unpad(x if any(padder.pad_lrtb) else x[..., :-1])


def test_predictor_pads_any_size_and_matches_the_padded_forward(tmp_path):
    model = _model("tiny", seed=4)
    ckpt = save_checkpoint(tmp_path / "net.pt", {"model_name": "tiny", "model_config": plain(STEREO_CONFIGS["tiny"]),
                                                 "model_state": model.state_dict(), "step": 0})
    pred = load_stereo_predictor(ckpt, iters=2)
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (45, 70, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    d = pred.predict(left, right)
    assert d.shape == (45, 70) and d.dtype == np.float32 and np.isfinite(d).all()
    padder = InputPadder((45, 70))
    with torch.no_grad():
        tl, tr = padder.pad(*(normalize(torch.from_numpy(a).permute(2, 0, 1)[None]) for a in (left, right)))
        ref = padder.unpad(model.eval()(tl, tr, iters=2, test_mode=True))[0, 0].numpy()
    np.testing.assert_allclose(d, ref, atol=1e-5)
    assert StereoPredictor(model).iters == STEREO_CONFIGS["tiny"].valid_iters
    with pytest.raises(InputError, match="same size"):
        pred.predict(left, right[:, :-1])
    with pytest.raises(InputError, match="smaller than"):
        pred.predict(left[:20], right[:20])


def test_spread_is_the_std_of_the_geometry_volume_distribution_and_leaves_the_disparity_unchanged():
    model = _model("tiny", seed=2).eval()
    left, right = _images(1, 64, 96, seed=3)
    logits = []
    hook = model.classifier.register_forward_hook(lambda m, i, o: logits.append(o.detach()))
    with torch.no_grad():
        disp, spread = model(left, right, iters=2, test_mode=True, with_spread=True)
        plain_disp = model(left, right, iters=2, test_mode=True)
    hook.remove()
    assert torch.equal(disp, plain_disp) and spread.shape == disp.shape == (1, 1, 64, 96)
    p = torch.softmax(logits[0][0, 0].double(), 0)            # (bins, 16, 24) at 1/4 resolution
    bins = p.shape[0]
    for y, x in ((0, 0), (5, 7), (15, 23)):
        mean = sum(k * p[k, y, x] for k in range(bins))
        std = float(torch.sqrt(sum((k - mean) ** 2 * p[k, y, x] for k in range(bins))))
        block = spread[0, 0, 4 * y: 4 * y + 4, 4 * x: 4 * x + 4]
        np.testing.assert_allclose(block.numpy(), 4.0 * std, rtol=1e-4)   # px at full resolution
    pred = StereoPredictor(model, iters=2)
    left_u8 = np.random.default_rng(1).integers(0, 256, (40, 60, 3), dtype=np.uint8)
    d, s = pred.predict_with_spread(left_u8, np.roll(left_u8, -2, axis=1))
    np.testing.assert_array_equal(d, pred.predict(left_u8, np.roll(left_u8, -2, axis=1)))
    assert s.shape == (40, 60) and s.dtype == np.float32 and (s >= 0).all()
