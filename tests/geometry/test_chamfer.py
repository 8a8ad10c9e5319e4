"""Chamfer L1/L2, F-Score and the batched training loss against an independent float64 brute force."""

import numpy as np
import pytest
import torch

from sempnbv_cli.geometry import chamfer_l1, chamfer_l1_loss, chamfer_l2, directed_l1, f_score
from sempnbv_cli.geometry.chamfer import nearest_neighbor_indices

torch.set_num_threads(1)


def _clouds(n=300, m=200, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 3)) * [0.10, 0.05, 0.15]
    b = rng.normal(size=(m, 3)) * [0.12, 0.05, 0.10] + [0.01, 0.0, 0.02]
    return a, b


def _brute_sq_dists(a, b):
    """Full float64 distance matrix → directed squared NN distances a→b and b→a."""
    d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return d.min(axis=1), d.min(axis=0)


def _brute_metrics(a, b, th=0.01):
    dab, dba = _brute_sq_dists(a, b)
    cd1 = (np.sqrt(dab).mean() + np.sqrt(dba).mean()) / 2 * 1000
    cd2 = (dab.mean() + dba.mean()) * 1000
    p, r = (np.sqrt(dab) < th).mean(), (np.sqrt(dba) < th).mean()
    f = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return cd1, cd2, f


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numpy_metrics_equal_brute_force(seed):
    a, b = _clouds(seed=seed)
    cd1, cd2, f = _brute_metrics(a, b)
    assert isinstance(chamfer_l1(a, b), float) and isinstance(f_score(a, b), float)
    assert chamfer_l1(a, b) == pytest.approx(cd1, rel=1e-5)
    assert chamfer_l2(a, b) == pytest.approx(cd2, rel=1e-5)
    assert 0.0 < f < 1.0                                  # the threshold actually separates points here
    assert f_score(a, b) == pytest.approx(f, rel=1e-5)
    assert f_score(a, b, threshold=0.05) == pytest.approx(_brute_metrics(a, b, 0.05)[2], rel=1e-5)


def test_directed_halves_equal_brute_force_and_average_to_cd_l1():
    a, b = _clouds(seed=4)
    dab, dba = _brute_sq_dists(a, b)
    acc, comp = directed_l1(a, b)
    assert acc == pytest.approx(np.sqrt(dab).mean() * 1000, rel=1e-6)
    assert comp == pytest.approx(np.sqrt(dba).mean() * 1000, rel=1e-6)
    assert (acc + comp) / 2 == pytest.approx(chamfer_l1(a, b), rel=1e-9)
    assert directed_l1(b, a) == pytest.approx((comp, acc), rel=1e-9)       # swapping the clouds swaps the halves
    with pytest.raises(TypeError, match="NumPy"):
        directed_l1(torch.tensor(a), b)


def test_torch_metrics_equal_brute_force_and_keep_dtype():
    a, b = _clouds(seed=3)
    cd1, cd2, f = _brute_metrics(a, b)
    for dtype, rel in ((torch.float64, 1e-5), (torch.float32, 1e-5)):
        ta, tb = torch.tensor(a, dtype=dtype), torch.tensor(b, dtype=dtype)
        out = chamfer_l1(ta, tb)
        assert isinstance(out, torch.Tensor) and out.ndim == 0 and out.dtype == dtype
        assert float(out) == pytest.approx(cd1, rel=rel)
        assert float(chamfer_l2(ta, tb)) == pytest.approx(cd2, rel=rel)
        fs = f_score(ta, tb)
        assert isinstance(fs, torch.Tensor) and fs.dtype == dtype and float(fs) == pytest.approx(f, rel=1e-6)
    assert float(chamfer_l1(torch.tensor(a), b)) == pytest.approx(cd1, rel=1e-5)      # mixed inputs


def test_definitions_on_a_hand_checked_case():
    # gt: two points 1 m apart on x; pred: one point 3 mm above the first gt point
    gt = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    pred = np.array([[0.0, 0.0, 0.003]])
    # pred→gt: 0.003; gt→pred: 0.003 and √(1 + 0.003²)
    far = np.sqrt(1 + 0.003 ** 2)
    assert chamfer_l1(pred, gt) == pytest.approx((0.003 + (0.003 + far) / 2) / 2 * 1000)
    assert chamfer_l2(pred, gt) == pytest.approx((0.003 ** 2 + (0.003 ** 2 + far ** 2) / 2) * 1000)
    # precision 1, recall 1/2 → F = 2/3; with the threshold below 3 mm both are 0 → F = 0
    assert f_score(pred, gt) == pytest.approx(2 / 3)
    assert f_score(pred, gt, threshold=0.003) == 0.0      # strict <
    assert chamfer_l1(gt, gt) == 0.0 and f_score(gt, gt) == 1.0


def test_ignore_zeros_drops_exact_zero_sum_points_only():
    a, b = _clouds(seed=4)
    padded = np.vstack([a, np.zeros((50, 3)), [[0.1, -0.1, 0.0]]])      # zero padding + a real zero-sum point
    assert chamfer_l1(padded, b, ignore_zeros=True) == pytest.approx(chamfer_l1(a, b), rel=1e-12)
    assert chamfer_l1(padded, b) != pytest.approx(chamfer_l1(a, b))
    assert float(chamfer_l2(torch.tensor(padded), torch.tensor(b), ignore_zeros=True)) == pytest.approx(
        chamfer_l2(a, b), rel=1e-9)


def test_torch_gradients_equal_brute_force():
    a, b = _clouds(n=120, m=90, seed=5)
    ta = torch.tensor(a, requires_grad=True)
    tb = torch.tensor(b, requires_grad=True)
    (chamfer_l1(ta, tb) + 3.0 * chamfer_l2(ta, tb)).backward()

    ra = torch.tensor(a, requires_grad=True)
    rb = torch.tensor(b, requires_grad=True)
    d = ((ra[:, None, :] - rb[None, :, :]) ** 2).sum(-1)
    dab, dba = d.min(dim=1).values, d.min(dim=0).values
    ref = (dab.sqrt().mean() + dba.sqrt().mean()) / 2 * 1000 + 3.0 * (dab.mean() + dba.mean()) * 1000
    ref.backward()
    torch.testing.assert_close(ta.grad, ra.grad, rtol=1e-5, atol=1e-8)
    torch.testing.assert_close(tb.grad, rb.grad, rtol=1e-5, atol=1e-8)


def test_batched_loss_value_and_gradient_equal_brute_force():
    rng = np.random.default_rng(6)
    pred = torch.tensor(rng.normal(size=(3, 150, 3)) * 0.1, requires_grad=True)
    gt = torch.tensor(rng.normal(size=(3, 110, 3)) * 0.1, requires_grad=True)
    loss = chamfer_l1_loss(pred, gt)
    assert loss.ndim == 0
    loss.backward()

    rp = pred.detach().clone().requires_grad_(True)
    rg = gt.detach().clone().requires_grad_(True)
    d = ((rp[:, :, None, :] - rg[:, None, :, :]) ** 2).sum(-1)        # (B, N, M)
    ref = (d.min(dim=2).values.sqrt().mean() + d.min(dim=1).values.sqrt().mean()) / 2
    ref.backward()
    assert loss.item() == pytest.approx(ref.item(), rel=1e-5)
    per_sample = np.mean([chamfer_l1(pred[i].detach().numpy(), gt[i].detach().numpy()) for i in range(3)])
    assert loss.item() * 1000 == pytest.approx(per_sample, rel=1e-5)    # batch mean of the metric / 1000
    torch.testing.assert_close(pred.grad, rp.grad, rtol=1e-5, atol=1e-9)
    torch.testing.assert_close(gt.grad, rg.grad, rtol=1e-5, atol=1e-9)


def test_coincident_points_have_finite_zero_gradient():
    a = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], requires_grad=True)
    loss = chamfer_l1_loss(a[None], a.detach()[None])
    loss.backward()
    assert torch.isfinite(a.grad).all() and float(a.grad.abs().max()) == 0.0
    assert loss.item() == pytest.approx(1e-6, rel=1e-3)                 # √ε = 1 µm per coincident pair


def test_nearest_neighbor_indices_match_brute_force():
    rng = np.random.default_rng(7)
    a = torch.tensor(rng.random((2, 500, 3)), dtype=torch.float32)
    b = torch.tensor(rng.random((2, 400, 3)), dtype=torch.float32)
    idx_ab, idx_ba = nearest_neighbor_indices(a, b)
    assert idx_ab.shape == (2, 500) and idx_ba.shape == (2, 400) and idx_ab.dtype == torch.int64
    d = ((a.double()[:, :, None] - b.double()[:, None]) ** 2).sum(-1)
    torch.testing.assert_close(torch.gather(d, 2, idx_ab[..., None])[..., 0], d.min(dim=2).values)
    torch.testing.assert_close(torch.gather(d, 1, idx_ba[:, None])[:, 0], d.min(dim=1).values)


def test_bad_shapes_raise():
    a, b = _clouds()
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        chamfer_l1(a[:, :2], b)
    with pytest.raises(ValueError, match="empty"):
        chamfer_l2(a[:0], b)
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        chamfer_l1_loss(torch.tensor(a), torch.tensor(b))
    with pytest.raises(ValueError, match="batch sizes"):
        chamfer_l1_loss(torch.zeros(2, 5, 3), torch.zeros(3, 5, 3))
