"""AdaPoinTr's pure-torch ops and the algebraic rewrites in its layers, against direct computations."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from sempnbv_cli.models.completion.layers import DGCNNGrouper, DynamicGraphAttention, _edge_conv
from sempnbv_cli.models.completion.ops import (
    FPS_ORIGIN_SKIP_M2,
    furthest_point_sample,
    gather_points,
    jitter_points,
    knn_indices,
)

torch.set_num_threads(1)


def _brute_fps(xyz, n, skip=None):
    """Greedy farthest-point sampling in float64 with the direct distance formula, from index 0;
    `skip` (N,) bool marks points never picked after index 0."""
    d = np.full(len(xyz), np.inf)
    if skip is not None:
        d[skip] = -np.inf
    idx = [0]
    for _ in range(n - 1):
        d = np.minimum(d, ((xyz - xyz[idx[-1]]) ** 2).sum(1))
        idx.append(int(np.argmax(d)))
    return np.array(idx)


def test_fps_equals_brute_force_greedy_and_prefixes_are_fps():
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(2, 700, 3)) * [0.1, 0.05, 0.2]
    idx = furthest_point_sample(torch.tensor(xyz), 96)
    assert idx.shape == (2, 96) and idx.dtype == torch.int64
    for b in range(2):
        np.testing.assert_array_equal(idx[b].numpy(), _brute_fps(xyz[b], 96))
        # FPS of the first 96 picks, 40 samples: the first 40 picks (what the grouper relies on)
        sub = xyz[b][idx[b].numpy()]
        np.testing.assert_array_equal(idx[b].numpy()[_brute_fps(sub, 40)], idx[b, :40].numpy())


def test_fps_skip_near_origin_reproduces_the_cuda_kernel_quirk():
    rng = np.random.default_rng(1)
    xyz = rng.normal(size=(1, 500, 3)) * 0.025                      # many points within 31.6 mm of 0
    skip = (xyz[0] ** 2).sum(1) <= FPS_ORIGIN_SKIP_M2
    assert 50 < skip.sum() < 450
    idx = furthest_point_sample(torch.tensor(xyz), 64, skip_near_origin=True)[0].numpy()
    assert not skip[idx[1:]].any()
    np.testing.assert_array_equal(idx, _brute_fps(xyz[0], 64, skip))
    plain = furthest_point_sample(torch.tensor(xyz), 64)[0].numpy()
    np.testing.assert_array_equal(plain, _brute_fps(xyz[0], 64))


def test_knn_and_gather_equal_brute_force():
    rng = np.random.default_rng(2)
    keys = torch.tensor(rng.random((2, 300, 3)))
    queries = torch.tensor(rng.random((2, 50, 3)))
    idx = knn_indices(8, keys, queries)
    assert idx.shape == (2, 50, 8)
    d = ((queries[:, :, None] - keys[:, None]) ** 2).sum(-1)
    want = d.argsort(dim=-1)[..., :8]
    assert torch.equal(idx.sort(-1).values, want.sort(-1).values)
    feats = torch.tensor(rng.normal(size=(2, 300, 5)), requires_grad=True)
    got = gather_points(feats, idx)
    ref = torch.stack([feats[b][idx[b]] for b in range(2)])
    assert torch.equal(got, ref)
    got.sum().backward()
    counts = torch.stack([torch.bincount(idx[b].reshape(-1), minlength=300) for b in range(2)])
    assert torch.equal(feats.grad, counts[..., None].double().expand(-1, -1, 5))
    with pytest.raises(ValueError, match="neighbours"):
        knn_indices(301, keys, queries)


def test_jitter_comes_from_the_generator_only():
    xyz = torch.zeros(3, 4000, 3)
    state = torch.get_rng_state()
    a = jitter_points(xyz, 0.01, 0.05, torch.Generator().manual_seed(7))
    b = jitter_points(xyz, 0.01, 0.05, torch.Generator().manual_seed(7))
    c = jitter_points(xyz, 0.01, 0.05, torch.Generator().manual_seed(8))
    assert torch.equal(torch.get_rng_state(), state)
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert float(a.std()) == pytest.approx(0.01, rel=0.03)
    clipped = jitter_points(xyz, 0.01, 0.015, torch.Generator().manual_seed(7))
    assert float(clipped.abs().max()) == pytest.approx(0.015)              # clip is ±clip_m exactly


def _direct_edge_conv(layer, f_q, f_k, idx):
    """Upstream get_graph_feature + layer + max: edges (B, 2C, Nq, k) = [f_nbr − f_q, f_q]."""
    nbr = gather_points(f_k, idx)                                           # (B, Nq, k, C)
    q = f_q[:, :, None].expand_as(nbr)
    edges = torch.cat([nbr - q, q], dim=-1).permute(0, 3, 1, 2)
    return layer(edges).amax(dim=-1).transpose(1, 2)


def test_edge_conv_rewrite_equals_direct_edge_features_with_signed_groupnorm_scale():
    torch.manual_seed(0)
    grouper = DGCNNGrouper().double()
    layer = grouper.layer2
    with torch.no_grad():       # γ < 0 exercises the min branch; γ = 0 exactly (a tie of subgradients) is avoided
        layer[1].weight.copy_(torch.linspace(-1.5, 2.0, 64, dtype=torch.float64) + 0.01)
        layer[1].bias.normal_()
    f_k = torch.randn(2, 120, 32, dtype=torch.float64, requires_grad=True)
    f_q = torch.randn(2, 30, 32, dtype=torch.float64, requires_grad=True)
    idx = torch.randint(0, 120, (2, 30, 16))
    got = _edge_conv(layer, f_q, f_k, idx)
    ref = _direct_edge_conv(layer, f_q, f_k, idx)
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)
    w = torch.randn_like(ref)
    g_got = torch.autograd.grad((got * w).sum(), [f_q, f_k, layer[0].weight, layer[1].weight])
    g_ref = torch.autograd.grad((ref * w).sum(), [f_q, f_k, layer[0].weight, layer[1].weight])
    for a, b in zip(g_got, g_ref):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-11)


def test_graph_attention_rewrite_equals_upstream_formula():
    torch.manual_seed(1)
    attn = DynamicGraphAttention(24).double()
    q = torch.randn(2, 40, 24, dtype=torch.float64, requires_grad=True)
    v = torch.randn(2, 60, 24, dtype=torch.float64, requires_grad=True)
    idx = torch.randint(0, 60, (2, 40, 8))
    got = attn(q, v, idx)
    nbr = gather_points(v, idx)
    qq = q[:, :, None].expand_as(nbr)
    ref = attn.knn_map(torch.cat([nbr - qq, qq], dim=-1)).amax(dim=2)
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)
    g_got = torch.autograd.grad(got.square().sum(), [q, v, attn.knn_map[0].weight])
    g_ref = torch.autograd.grad(ref.square().sum(), [q, v, attn.knn_map[0].weight])
    for a, b in zip(g_got, g_ref):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-11)


def test_grouper_equals_upstream_two_fps_pipeline():
    """The grouper's shared-FPS / shared-kNN shortcuts against upstream's sequence of separate FPS and kNN
    calls (FPS 2048→n1, then FPS of those n1 → n2), run in float64 with direct edge features."""
    torch.manual_seed(2)
    grouper = DGCNNGrouper().double()
    xyz = torch.randn(2, 400, 3, dtype=torch.float64) * 0.1
    n1, n2 = 96, 48
    centres, feats = grouper(xyz, (n1, n2), furthest_point_sample(xyz, n1))

    f = F.conv1d(xyz.transpose(1, 2), grouper.input_trans.weight, grouper.input_trans.bias).transpose(1, 2)
    f = _direct_edge_conv(grouper.layer1, f, f, knn_indices(16, xyz, xyz))
    sel1 = furthest_point_sample(xyz, n1)
    xyz1 = gather_points(xyz, sel1)
    f = _direct_edge_conv(grouper.layer2, gather_points(f, sel1), f, knn_indices(16, xyz, xyz1))
    f = _direct_edge_conv(grouper.layer3, f, f, knn_indices(16, xyz1, xyz1))
    sel2 = furthest_point_sample(xyz1, n2)
    xyz2 = gather_points(xyz1, sel2)
    f = _direct_edge_conv(grouper.layer4, gather_points(f, sel2), f, knn_indices(16, xyz1, xyz2))
    torch.testing.assert_close(centres, xyz2, rtol=0, atol=0)
    torch.testing.assert_close(feats, f, rtol=1e-10, atol=1e-12)
    assert feats.shape == (2, n2, DGCNNGrouper.num_features)
