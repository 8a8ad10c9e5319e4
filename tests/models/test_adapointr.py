"""AdaPoinTr: official state-dict layout and parameter count, checkpoint loading, output shapes, adaptive and
denoising queries, gradient flow (incl. the query-ranking flag), jitter determinism, and an overfit run."""

import argparse
import time
from collections import Counter

import numpy as np
import pytest
import torch

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry import chamfer_l1, farthest_point_sampling
from sempnbv_cli.models.completion import (
    COMPLETION_CONFIGS,
    AdaPoinTr,
    build_completion_model,
    load_official_checkpoint,
)

torch.set_num_threads(1)

PAPER_PARAMETERS = 32_494_657
"""Parameters of upstream AdaPoinTr (PCN config), measured on upstream code."""

PAPER_MODULE_PARAMETERS = {
    "base_model.grouper": 29_792, "base_model.pos_embed": 50_048, "base_model.input_proj": 263_040,
    "base_model.encoder": 7_694_592, "base_model.increase_dim": 1_443_840, "base_model.coarse_pred": 2_624_000,
    "base_model.mlp_query": 2_495_872, "base_model.decoder": 15_395_328, "base_model.query_ranking": 67_073,
    "decode_head": 442_976, "increase_dim": 1_445_888, "reduce_map": 542_208,
}
"""The same, per top-level module (measured on upstream code)."""


def _official_layout() -> dict[str, tuple[int, ...]]:
    """State-dict keys and shapes of the official AdaPoinTr PCN checkpoint, written out from
    upstream's PCN config (widths 384 / MLP 768 / hard-coded 1024, 512 queries × 32 points,
    upstream Sequential indices), independently of the model code."""
    e, hid, g = 384, 768, 1024
    sd: dict[str, tuple[int, ...]] = {}

    def lin(name, out_f, in_f):
        sd[f"{name}.weight"], sd[f"{name}.bias"] = (out_f, in_f), (out_f,)

    def norm(name, dim):
        sd[f"{name}.weight"], sd[f"{name}.bias"] = (dim,), (dim,)

    bm = "base_model."
    sd[bm + "grouper.input_trans.weight"], sd[bm + "grouper.input_trans.bias"] = (8, 3, 1), (8,)
    for i, (c_in, c_out) in enumerate([(16, 32), (64, 64), (128, 64), (128, 128)], start=1):
        sd[f"{bm}grouper.layer{i}.0.weight"] = (c_out, c_in, 1, 1)             # Conv2d, no bias
        norm(f"{bm}grouper.layer{i}.1", c_out)                                   # GroupNorm(4)
    lin(bm + "pos_embed.0", 128, 3)
    lin(bm + "pos_embed.2", e, 128)
    lin(bm + "input_proj.0", 512, 128)
    lin(bm + "input_proj.2", e, 512)
    for b in range(6):
        p = f"{bm}encoder.blocks.blocks.{b}."
        norm(p + "norm1", e)
        lin(p + "attn.qkv", 3 * e, e)
        lin(p + "attn.proj", e, e)
        norm(p + "norm2", e)
        lin(p + "mlp.fc1", hid, e)
        lin(p + "mlp.fc2", e, hid)
        if b == 0:
            lin(p + "local_attn.knn_map.0", e, 2 * e)
            lin(p + "merge_map", e, 2 * e)
    norm(bm + "encoder.norm", e)
    lin(bm + "increase_dim.0", g, e)
    lin(bm + "increase_dim.2", g, g)
    lin(bm + "coarse_pred.0", g, g)
    lin(bm + "coarse_pred.2", 3 * 512, g)
    lin(bm + "mlp_query.0", g, g + 3)
    lin(bm + "mlp_query.2", g, g)
    lin(bm + "mlp_query.4", e, g)
    for b in range(8):
        p = f"{bm}decoder.blocks.blocks.{b}."
        norm(p + "norm1", e)
        lin(p + "self_attn.qkv", 3 * e, e)
        lin(p + "self_attn.proj", e, e)
        norm(p + "norm_q", e)
        norm(p + "norm_v", e)
        for m in ("q_map", "k_map", "v_map", "proj"):
            lin(p + f"cross_attn.{m}", e, e)
        norm(p + "norm2", e)
        lin(p + "mlp.fc1", hid, e)
        lin(p + "mlp.fc2", e, hid)
        if b == 0:
            lin(p + "local_self_attn.knn_map.0", e, 2 * e)
            lin(p + "self_attn_merge_map", e, 2 * e)
            lin(p + "local_cross_attn.knn_map.0", e, 2 * e)
            lin(p + "cross_attn_merge_map", e, 2 * e)
    lin(bm + "query_ranking.0", 256, 3)
    lin(bm + "query_ranking.2", 256, 256)
    lin(bm + "query_ranking.4", 1, 256)
    lin("decode_head.layer.fc1", 512, 2 * e)
    lin("decode_head.layer.fc2", 32 * 3, 512)
    sd["increase_dim.0.weight"], sd["increase_dim.0.bias"] = (g, e, 1), (g,)   # Conv1d
    norm("increase_dim.1", g)                                                   # BatchNorm1d
    sd["increase_dim.1.running_mean"], sd["increase_dim.1.running_var"] = (g,), (g,)
    sd["increase_dim.1.num_batches_tracked"] = ()
    sd["increase_dim.3.weight"], sd["increase_dim.3.bias"] = (g, g, 1), (g,)
    lin("reduce_map", e, e + g + 3)
    return sd


BN_BUFFERS = ("increase_dim.1.running_mean", "increase_dim.1.running_var", "increase_dim.1.num_batches_tracked")


def _seeded(config, seed: int) -> AdaPoinTr:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return build_completion_model(config)


@pytest.fixture(scope="module")
def paper():
    return _seeded("paper", 1)


@pytest.fixture(scope="module")
def tiny():
    return _seeded("tiny", 2)


def _cloud(batch, n=2048, seed=0, dtype=torch.float32):
    rng = np.random.default_rng(seed)
    return torch.tensor(rng.normal(size=(batch, n, 3)) * [0.05, 0.04, 0.1] + [0.0, 0.0, 0.1], dtype=dtype)


# --- layout and size -------------------------------------------------------------------------------------

def test_official_layout_table_itself_has_the_reference_counts():
    layout = _official_layout()
    assert len(layout) == 335                                                   # official: 332 parameters + 3 buffers
    assert sum(int(np.prod(s)) for k, s in layout.items() if k not in BN_BUFFERS) == PAPER_PARAMETERS


def test_paper_state_dict_names_and_shapes_equal_the_official_layout(paper):
    got = {k: tuple(v.shape) for k, v in paper.state_dict().items()}
    want = _official_layout()
    assert sorted(set(want) - set(got)) == [] and sorted(set(got) - set(want)) == []
    assert {k: s for k, s in got.items() if s != want[k]} == {}
    assert sum(p.numel() for p in paper.parameters()) == PAPER_PARAMETERS
    assert sorted(k for k, _ in paper.named_buffers()) == sorted(BN_BUFFERS)
    per_module = Counter()
    for name, p in paper.named_parameters():
        parts = name.split(".")
        per_module[".".join(parts[:2]) if parts[0] == "base_model" else parts[0]] += p.numel()
    assert dict(per_module) == PAPER_MODULE_PARAMETERS


def test_tiny_size_and_layout_prefixes(tiny):
    n = sum(p.numel() for p in tiny.parameters())
    assert 1.5e6 <= n <= 2.0e6                                                  # the issue: ≈ 1.5–2 M
    deeper = tuple(f"base_model.{part}.blocks.blocks.{b}." for part in ("encoder", "decoder") for b in range(2, 8))
    assert set(tiny.state_dict()) == {k for k in _official_layout() if not k.startswith(deeper)}   # 2 + 2 blocks
    assert tiny.state_dict()["decode_head.layer.fc2.weight"].shape == (4 * 3, 256)     # 4 points per query


# --- official checkpoints --------------------------------------------------------------------------------

def test_official_checkpoint_with_module_prefix_round_trips(paper, tmp_path):
    path = tmp_path / "AdaPoinTr_PCN.pth"
    metrics = {"F-Score": 0.8447, "CDL1": 6.528, "CDL2": 0.193}
    torch.save({"base_model": {f"module.{k}": v for k, v in paper.state_dict().items()},
                "optimizer": {"state": {}, "param_groups": [{"lr": 1e-4, "weight_decay": 5e-4, "params": [0]}]},
                "epoch": 353, "metrics": metrics, "best_metrics": metrics}, path)
    other = _seeded("paper", 99)
    assert not torch.equal(other.reduce_map.weight, paper.reduce_map.weight)
    load_official_checkpoint(other, path)
    theirs = other.state_dict()
    assert all(torch.equal(v, theirs[k]) for k, v in paper.state_dict().items())
    x = _cloud(1, seed=3)
    paper.eval()
    other.eval()
    with torch.no_grad():
        assert torch.equal(paper(x).dense, other(x).dense)
    load_official_checkpoint(other, {"model": paper.state_dict()})              # in-memory, 'model' entry


def test_checkpoint_errors_are_one_line_input_errors(tiny, tmp_path):
    corrupt = tmp_path / "corrupt.pth"
    corrupt.write_bytes(b"PK\x03\x04 definitely not a checkpoint" * 10)
    unsafe = tmp_path / "unsafe.pth"
    torch.save({"base_model": tiny.state_dict(), "args": argparse.Namespace(lr=1e-4)}, unsafe)
    paper_shaped = tmp_path / "paper_layout.pth"
    torch.save({"base_model": {k: torch.zeros(s) for k, s in _official_layout().items()}}, paper_shaped)
    cases = [(tmp_path / "missing.pth", "not found"), (corrupt, "corrupt"), (unsafe, "weights_only"),
             (paper_shaped, "do not fit")]
    for path, match in cases:
        with pytest.raises(InputError, match=match) as err:
            load_official_checkpoint(tiny, path)
        assert "\n" not in str(err.value) and str(path) in str(err.value)


# --- forward pass ----------------------------------------------------------------------------------------

def test_tiny_output_shapes_and_dtypes(tiny):
    """256 query centres × 4 rebuilt points + the 2,048 input points repeated to 15,360 = 16,384; training adds
    64 × 4 denoise points."""
    c = tiny.config
    assert (c.num_query, c.points_per_query, c.include_input, c.input_points) == (256, 4, True, 15360)
    x = _cloud(2, dtype=torch.float64)                                          # cast to the model's float32
    tiny.eval()
    with torch.no_grad():
        out = tiny(x)
    assert out.coarse.shape == (2, 256, 3) and out.dense.shape == (2, 16384, 3)
    torch.testing.assert_close(out.dense[:, 1024:3072], x.float(), rtol=0, atol=0)
    assert out.dense.dtype == torch.float32 and out.denoise_coarse is None and out.denoise_dense is None
    assert torch.isfinite(out.dense).all()
    tiny.train()
    out = tiny(x, generator=torch.Generator().manual_seed(0))
    assert out.coarse.shape == (2, 256, 3) and out.dense.shape == (2, 16384, 3)
    assert out.denoise_coarse.shape == (2, 64, 3) and out.denoise_dense.shape == (2, 64 * 4, 3)
    with pytest.raises(ValueError, match="at least 256"):
        tiny(_cloud(1, n=200))


def test_paper_output_shapes_and_gradients_match_upstream(paper):
    """Eval: 512 centres and 512 × 32 points; training: 64 denoise centres × 32 points. After one backward of
    the training loss exactly upstream's dead parameters lack a gradient: ``encoder.norm`` (never applied) and
    ``query_ranking`` (argsort only, issue #137), as measured on upstream code."""
    x = _cloud(1, seed=4)
    paper.eval()
    with torch.no_grad():
        out = paper(x)
    assert out.coarse.shape == (1, 512, 3) and out.dense.shape == (1, 16384, 3)
    paper.train()
    paper.zero_grad(set_to_none=True)
    out = paper(x, generator=torch.Generator().manual_seed(0))
    assert out.denoise_coarse.shape == (1, 64, 3) and out.denoise_dense.shape == (1, 2048, 3)
    paper.loss(out, _cloud(1, n=16384, seed=5))["total"].backward()
    no_grad = {n for n, p in paper.named_parameters() if p.grad is None}
    assert no_grad == {n for n, _ in paper.named_parameters()
                       if n.startswith(("base_model.encoder.norm.", "base_model.query_ranking."))}
    paper.zero_grad(set_to_none=True)
    paper.eval()


def test_dense_points_are_rebuilt_around_the_query_centres(tiny):
    captured = {}
    hook = tiny.decode_head.register_forward_hook(lambda m, i, o: captured.update(offsets=o))
    tiny.eval()
    try:
        with torch.no_grad():
            out = tiny(_cloud(2, seed=6))
    finally:
        hook.remove()
    offsets = captured["offsets"] / tiny.config.coord_scale                    # (B, Q, S, 3), metres
    assert offsets.shape == (2, 256, 4, 3)
    rebuilt = out.dense[:, :256 * 4]
    torch.testing.assert_close(rebuilt, (offsets + out.coarse[:, :, None]).reshape(2, -1, 3), rtol=1e-6, atol=1e-7)


def test_coord_scale_runs_the_network_on_scaled_coordinates_and_returns_metres():
    """A model with coord_scale s on x equals the same weights with coord_scale 1 on s·x, divided by s."""
    small = COMPLETION_CONFIGS["tiny"].replace(num_query=16, num_points=256, center_num=(32, 16), num_denoise=8,
                                               include_input=False)
    scaled = _seeded(small.replace(coord_scale=5.0), 7).double().eval()
    plain_model = _seeded(small.replace(coord_scale=1.0), 7).double().eval()
    plain_model.load_state_dict(scaled.state_dict())
    x = _cloud(2, n=256, seed=8, dtype=torch.float64)
    with torch.no_grad():
        a, b = scaled(x), plain_model(5.0 * x)
    torch.testing.assert_close(a.dense, b.dense / 5.0, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(a.coarse, b.coarse / 5.0, rtol=1e-9, atol=1e-12)


def test_include_input_appends_the_input_points_to_the_dense_output():
    small = COMPLETION_CONFIGS["tiny"].replace(num_query=16, num_points=256, center_num=(32, 16), num_denoise=8,
                                               input_points=0)
    with_input = _seeded(small.replace(include_input=True), 9).eval()
    without = _seeded(small.replace(include_input=False), 9).eval()
    x = _cloud(2, n=300, seed=10)
    with torch.no_grad():
        a, b = with_input(x), without(x)
    assert a.dense.shape == (2, 256 + 300, 3)
    torch.testing.assert_close(a.dense[:, 256:], x, rtol=0, atol=0)
    torch.testing.assert_close(a.dense[:, :256], b.dense, rtol=0, atol=0)


@pytest.mark.parametrize("count", [300, 900, 1000])
def test_input_points_repeats_the_input_end_to_end(count):
    """input_points k: the input, repeated whole and cut, fills k points after the rebuilt ones (k = N: once)."""
    small = COMPLETION_CONFIGS["tiny"].replace(num_query=16, num_points=256, center_num=(32, 16), num_denoise=8,
                                               include_input=True, input_points=count)
    model = _seeded(small, 9).eval()
    x = _cloud(2, n=300, seed=10)
    with torch.no_grad():
        dense = model(x).dense
    assert dense.shape == (2, 256 + count, 3) and small.kept_input_points(300) == count
    assert small.replace(input_points=0).kept_input_points(300) == 300
    assert small.replace(include_input=False).kept_input_points(300) == 0
    tail = dense[:, 256:]
    for k in range(count):
        assert torch.equal(tail[:, k], x[:, k % 300])
    with pytest.raises(ValueError, match="input_points"):
        small.replace(input_points=-1)


def test_queries_are_the_top_ranked_of_predicted_and_input_fps_points(tiny):
    """Candidates = coarse_pred's num_query points + FPS (from index 0) of the input, num_query / 2 points;
    the query centres are the num_query best by query_ranking score, best first."""
    captured = {}
    hook = tiny.base_model.coarse_pred.register_forward_hook(lambda m, i, o: captured.update(pred=o))
    x = _cloud(2, seed=7)
    tiny.eval()
    try:
        with torch.no_grad():
            out = tiny(x)
    finally:
        hook.remove()
    q, scale = tiny.config.num_query, tiny.config.coord_scale                   # the network sees x · scale
    for b in range(2):
        fps = scale * x[b, farthest_point_sampling(x[b].numpy(), q // 2)]
        candidates = torch.cat([captured["pred"][b].reshape(q, 3), fps])
        with torch.no_grad():
            scores = tiny.base_model.query_ranking(candidates)[:, 0]
        order = scores.argsort(descending=True)
        torch.testing.assert_close(out.coarse[b] * scale, candidates[order[:q]], rtol=1e-6, atol=1e-7)
        assert 0 < int((order[:q] >= q).sum()) < q // 2 + 1                      # some input points are kept


def test_denoise_queries_do_not_reach_normal_queries(tiny):
    """Attention mask + normal-only graph neighbours: the decoded normal queries are the same whatever the
    jitter and equal to the eval-mode ones, while the denoise queries change with the jitter."""
    decoded = []
    hook = tiny.base_model.decoder.register_forward_hook(lambda m, i, o: decoded.append(o.detach()))
    x = _cloud(2, seed=8)
    try:
        tiny.train()
        with torch.no_grad():
            a = tiny(x, generator=torch.Generator().manual_seed(1))
            b = tiny(x, generator=torch.Generator().manual_seed(2))
        tiny.eval()
        with torch.no_grad():
            tiny(x)
    finally:
        hook.remove()
    q = tiny.config.num_query
    assert not torch.equal(a.denoise_coarse, b.denoise_coarse)
    torch.testing.assert_close(decoded[0][:, :q], decoded[1][:, :q], rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(decoded[0][:, :q], decoded[2], rtol=1e-5, atol=1e-6)
    assert (decoded[0][:, q:] - decoded[1][:, q:]).abs().max() > 1e-4


def test_jitter_uses_the_callers_generator_or_the_models_own_never_the_global_rng():
    x = _cloud(1, seed=9)
    fps = x[0, farthest_point_sampling(x[0].numpy(), 64)]
    m1, m2 = _seeded("tiny", 3), _seeded("tiny", 3)
    m1.train()
    m2.train()
    state = torch.get_rng_state()
    with torch.no_grad():
        given = [m1(x, generator=torch.Generator().manual_seed(5)).denoise_coarse for _ in range(2)]
        own1 = [m1(x).denoise_coarse for _ in range(2)]
        own2 = [m2(x).denoise_coarse for _ in range(2)]
    assert torch.equal(torch.get_rng_state(), state)
    assert torch.equal(given[0], given[1])                                       # same seed, same jitter
    assert torch.equal(own1[0], own2[0]) and torch.equal(own1[1], own2[1])       # reproducible per construction
    assert not torch.equal(own1[0], own1[1])                                     # and advancing per call
    noise = given[0][0] - fps                                                     # the 64 FPS points, jittered
    assert float(noise.abs().max()) <= 0.05 and 0.007 < float(noise.std()) < 0.013


# --- gradients and the query-ranking flag ----------------------------------------------------------------

@pytest.mark.parametrize("ranking_grad", [True, False])
def test_every_learnable_parameter_gets_a_gradient(ranking_grad):
    """Tiny config, one backward of the training loss: every parameter except the never-applied
    ``encoder.norm`` gets a finite, non-zero gradient; ``query_ranking`` only with ``query_ranking_grad``
    (upstream's issue #137 reproduced with False)."""
    model = _seeded(COMPLETION_CONFIGS["tiny"].replace(query_ranking_grad=ranking_grad), 4).train()
    out = model(_cloud(2, seed=10), generator=torch.Generator().manual_seed(0))
    model.loss(out, _cloud(2, n=4096, seed=11))["total"].backward()
    dead = {"base_model.encoder.norm."} | (set() if ranking_grad else {"base_model.query_ranking."})
    for name, p in model.named_parameters():
        if name.startswith(tuple(dead)):
            assert p.grad is None, name
        else:
            assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().max() > 0, name


def test_query_ranking_flag_gates_queries_only_when_set():
    """With query_ranking_grad=False the scores only order the candidates (upstream), so a monotone change of
    the ranker (its last layer × 3) leaves the output unchanged; with True the scores also scale each query's
    features, so the same change alters the output. float64, because at initialisation all scores sit within
    ~1e-4 of 0.5, where float32 rounding ties and re-orders them."""
    x = _cloud(1, seed=12, dtype=torch.float64)
    for flag in (False, True):
        model = _seeded(COMPLETION_CONFIGS["tiny"].replace(query_ranking_grad=flag), 5).double().eval()
        with torch.no_grad():
            before = model(x)
            model.base_model.query_ranking[4].weight.mul_(3.0)
            model.base_model.query_ranking[4].bias.mul_(3.0)
            after = model(x)
        assert torch.equal(before.coarse, after.coarse)
        assert torch.equal(before.dense, after.dense) is (not flag)


def test_batchnorm_recalibration_averages_training_mode_statistics(tiny):
    """The head BatchNorm's running mean / variance become the average of the per-pass batch statistics of its
    input (the head Conv1d output over batch and all queries), and mode and momentum are restored."""
    feats = []
    hook = tiny.increase_dim[0].register_forward_hook(lambda m, i, o: feats.append(o.detach()))
    batches = [_cloud(2, seed=s) for s in (13, 14)]
    tiny.eval()
    try:
        tiny.recalibrate_batchnorm(batches, torch.Generator().manual_seed(3))
    finally:
        hook.remove()
    bn = tiny.increase_dim[1]
    assert not tiny.training and bn.momentum == 0.1 and len(feats) == 2
    means = torch.stack([f.mean(dim=(0, 2)) for f in feats])
    variances = torch.stack([f.var(dim=(0, 2), unbiased=True) for f in feats])
    torch.testing.assert_close(bn.running_mean, means.mean(0), rtol=1e-4, atol=1e-9)
    torch.testing.assert_close(bn.running_var, variances.mean(0), rtol=1e-3, atol=1e-12)


# --- overfitting a few plant-like pairs ------------------------------------------------------------------

def _plant_pair(rng, n_in, n_gt):
    """A plant-like cloud in metres (curved 3 mm stem, 18–26 cm tall, four drooping lanceolate leaves) as
    GT (n_gt points) and a one-sided partial view of it (n_in points, sampled with repetition)."""
    height = rng.uniform(0.18, 0.26)
    bend = rng.uniform(-0.03, 0.03, 2)
    n_stem = n_gt // 5
    t, ang = rng.uniform(0, 1, n_stem), rng.uniform(0, 2 * np.pi, n_stem)
    parts = [np.column_stack([bend[0] * t ** 2 + 0.003 * np.cos(ang), bend[1] * t ** 2 + 0.003 * np.sin(ang),
                              height * t])]
    n_leaf = (n_gt - n_stem) // 4 + 1
    for k in range(4):
        tk = 0.35 + 0.18 * k
        base = np.array([bend[0] * tk ** 2, bend[1] * tk ** 2, height * tk])
        az, tilt = rng.uniform(0, 2 * np.pi), rng.uniform(0.2, 0.6)
        length, width = rng.uniform(0.06, 0.09), rng.uniform(0.02, 0.035)
        u, v = rng.uniform(0, 1, n_leaf), rng.uniform(-1, 1, n_leaf)
        along = np.array([np.cos(az) * np.cos(tilt), np.sin(az) * np.cos(tilt), np.sin(tilt)])
        side = np.array([-np.sin(az), np.cos(az), 0.0])
        droop = -0.02 * u[:, None] ** 2 * np.array([0.0, 0.0, 1.0])
        parts.append(base + (u * length)[:, None] * along + (v * width * np.sin(np.pi * u))[:, None] * side + droop)
    gt = np.vstack(parts)[:n_gt]
    gt = gt - gt.mean(0) + rng.uniform(-0.05, 0.05, 3)
    view = np.array([*rng.normal(size=2), 0.0])
    visible = np.flatnonzero((gt - gt.mean(0)) @ (view / np.linalg.norm(view)) > -0.01)
    return gt[rng.choice(visible, n_in)].astype(np.float32), gt.astype(np.float32)


def _eval_cd_l1(model, x, gt):
    """Mean eval-mode CD-l1 (×1000, mm) of the dense output against GT, after re-estimating the head's
    BatchNorm statistics on the inputs (after a few dozen fast steps the running averages lag far behind)."""
    model.recalibrate_batchnorm([x])
    model.eval()
    with torch.no_grad():
        dense = model(x).dense.numpy()
    return float(np.mean([chamfer_l1(dense[i], gt[i].numpy()) for i in range(len(dense))]))


def _overfit(steps, max_lr, config="tiny"):
    """Train `config` on 4 fixed plant pairs (1,024-point partials, 2,048-point GT), one batch, with AdamW, a
    short warm-up from max_lr / 4 and a cosine decay to max_lr / 40; returns (CD-l1 before, CD-l1 after,
    training CPU seconds)."""
    rng = np.random.default_rng(0)
    pairs = [_plant_pair(rng, 1024, 2048) for _ in range(4)]
    x = torch.tensor(np.stack([p[0] for p in pairs]))
    gt = torch.tensor(np.stack([p[1] for p in pairs]))
    model = _seeded(config, 0)
    before = _eval_cd_l1(model, x, gt)
    opt = torch.optim.AdamW(model.parameters(), lr=max_lr, weight_decay=0.0)
    warm = max(1, steps // 10)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 0.25 + 0.75 * s / warm if s < warm else
                                              0.025 + 0.975 * 0.5 * (1 + np.cos(np.pi * (s - warm) / (steps - warm))))
    gen = torch.Generator().manual_seed(1)
    t0 = time.process_time()                        # CPU time: one thread, robust to a shared machine
    model.train()
    for _ in range(steps):
        loss = model.loss(model(x, generator=gen), gt)["total"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    seconds = time.process_time() - t0
    return before, _eval_cd_l1(model, x, gt), seconds


def test_overfit_short_run_lowers_cd_l1():
    """The shipped `tiny`: 94 % of its output repeats the input, which holds CD-l1 low from the start."""
    before, after, _ = _overfit(steps=10, max_lr=3e-3)
    assert before > 3.0                                          # untrained: the kept input carries it
    assert after < before / 1.3                                  # measured: 3.32 → 2.38 mm


#: The `tiny` network with its rebuilt points alone (no input in the output, so nothing scores for free) and as
#: many of them as GT points (256 queries × 8), for the fivefold overfit.
REBUILT_ONLY = COMPLETION_CONFIGS["tiny"].replace(include_input=False, num_points=2048)


@pytest.mark.slow
def test_overfit_four_plant_pairs_cuts_cd_l1_fivefold():
    before, after, seconds = _overfit(steps=150, max_lr=1e-3, config=REBUILT_ONLY)
    assert after < before / 5.0, (before, after)                 # measured: 17.6 → 3.01 mm (5.9×)
    assert seconds < 120.0                                       # the 2 minutes; measured ≈ 54 CPU s
