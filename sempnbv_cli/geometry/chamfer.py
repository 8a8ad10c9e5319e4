"""Chamfer distances and F-Score with PoinTr's definitions and scaling, on CPUs.

Nearest neighbours come from SciPy KD-trees (float64, one worker), always without gradient. The torch
paths then re-gather the matched points and recompute the distances with autograd, so gradients flow
through the nearest-neighbour pairs only, exactly as in PoinTr's CUDA Chamfer kernel.

Definitions (``utils/metrics.py`` and ``extensions/chamfer_dist`` of PoinTr), with d(p, Q) the squared
Euclidean distance from p to its nearest neighbour in Q, in m²:

* CD-l1 = (mean_i √d(a_i, B) + mean_j √d(b_j, A)) / 2 × 1000  (note the halving)
* CD-l2 = (mean_i d(a_i, B) + mean_j d(b_j, A)) × 1000  (summed, not halved)
* F-Score@threshold: precision = share of predicted points closer than `threshold` (metres, strict <) to
  the ground truth, recall = share of ground-truth points closer than `threshold` to the prediction,
  F = 2PR / (P + R), or 0 when P + R = 0.

The training loss :func:`chamfer_l1_loss` is the batched CD-l1 without the × 1000, as PoinTr's
``ChamferDistanceL1`` used by ``get_loss``. In every differentiable square root an ε of
:data:`SQRT_EPS_M2` is added to the squared distance (upstream has none, so its gradient is infinite at
d = 0); with ε = 1e-12 m² a coincident pair contributes 1 µm instead of 0.

torch is imported lazily, so importing this module (and ``sempnbv_cli.geometry``) stays NumPy-only.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

if TYPE_CHECKING:
    import torch

__all__ = ["SQRT_EPS_M2", "chamfer_l1", "chamfer_l1_loss", "chamfer_l2", "directed_l1", "f_score",
           "nearest_neighbor_indices"]

SQRT_EPS_M2 = 1e-12
"""ε added inside every differentiable square root, m²."""

def _is_tensor(x: object) -> bool:
    """True for a torch tensor; never imports torch (a tensor cannot exist before torch is imported)."""
    torch_module = sys.modules.get("torch")
    return torch_module is not None and isinstance(x, torch_module.Tensor)


def _check_cloud(x: np.ndarray | torch.Tensor, name: str, batched: bool) -> None:
    want = 3 if batched else 2
    if x.ndim != want or x.shape[-1] != 3:
        shape = "(B, N, 3)" if batched else "(N, 3)"
        raise ValueError(f"{name} must have shape {shape}, got {tuple(x.shape)}")
    if x.shape[-2] == 0:
        raise ValueError(f"{name} is empty: Chamfer distances need at least one point per cloud")


def _kdtree_nn(query_xyz: np.ndarray, ref_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances (N,) float64 in metres and indices (N,) int64 of the nearest point of ref_xyz (M,3) to each
    point of query_xyz (N,3)."""
    dist_m, idx = cKDTree(ref_xyz).query(query_xyz, k=1, workers=1)
    return dist_m, idx.astype(np.int64)


def nearest_neighbor_indices(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest-neighbour indices both ways, without gradient: for a (B,N,3) and b (B,M,3) returns
    idx_ab (B,N) int64 (the point of b nearest to each a_i) and idx_ba (B,M) int64 (the point of a nearest
    to each b_j), from two float64 KD-trees per sample (≈ 45 ms for 16,384 vs 16,384 points on one core;
    a brute-force argmin is slower from ~10⁴ pairs on)."""
    import torch

    _check_cloud(a, "a", batched=True)
    _check_cloud(b, "b", batched=True)
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"batch sizes differ: a has {a.shape[0]}, b has {b.shape[0]}")
    with torch.no_grad():
        a_np = a.detach().cpu().numpy()
        b_np = b.detach().cpu().numpy()
        idx_ab = np.stack([_kdtree_nn(a_np[i], b_np[i])[1] for i in range(len(a_np))])
        idx_ba = np.stack([_kdtree_nn(b_np[i], a_np[i])[1] for i in range(len(a_np))])
    return torch.from_numpy(idx_ab).to(a.device), torch.from_numpy(idx_ba).to(a.device)


def _matched_sq_dists(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable squared nearest-neighbour distances, m²: (B,N) from a to b and (B,M) from b to a."""
    import torch

    idx_ab, idx_ba = nearest_neighbor_indices(a, b)
    nn_of_a = torch.gather(b, 1, idx_ab[:, :, None].expand(-1, -1, 3))
    nn_of_b = torch.gather(a, 1, idx_ba[:, :, None].expand(-1, -1, 3))
    return ((a - nn_of_a) ** 2).sum(-1), ((b - nn_of_b) ** 2).sum(-1)


def _drop_zero_points(x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """PoinTr's ``ignore_zeros``: drop points whose x + y + z is exactly 0 (meant for zero padding)."""
    return x[x.sum(-1) != 0]


def _as_pair(a, b) -> tuple[np.ndarray, np.ndarray] | tuple[torch.Tensor, torch.Tensor]:
    """Both inputs as float64 NumPy arrays, or both as tensors when either is one (the tensor's dtype and
    device win)."""
    if _is_tensor(a) or _is_tensor(b):
        import torch

        ref = a if _is_tensor(a) else b
        dtype = ref.dtype if ref.is_floating_point() else torch.float32
        return (torch.as_tensor(a, dtype=dtype, device=ref.device),
                torch.as_tensor(b, dtype=dtype, device=ref.device))
    return np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)


def _prepared_pair(a, b, ignore_zeros: bool):
    """Both clouds as one array type, validated as single (N,3) clouds, zero points dropped if asked."""
    a, b = _as_pair(a, b)
    _check_cloud(a, "a", batched=False)
    _check_cloud(b, "b", batched=False)
    if ignore_zeros:
        a, b = _drop_zero_points(a), _drop_zero_points(b)
        _check_cloud(a, "a without zero points", batched=False)
        _check_cloud(b, "b without zero points", batched=False)
    return a, b


def chamfer_l1(a, b, *, ignore_zeros: bool = False) -> float | torch.Tensor:
    """PoinTr's CD-l1 × 1000 between clouds a (N,3) and b (M,3) in metres: the mean of the two directed mean
    nearest-neighbour distances, × 1000 (so millimetres for metric clouds).

    NumPy inputs give a float (exact float64 KD-tree distances); a torch input gives a 0-d tensor that is
    differentiable with respect to both clouds (ε = :data:`SQRT_EPS_M2` inside the square root).
    ``ignore_zeros=True`` reproduces PoinTr's metric path at batch 1, which drops points whose coordinates sum
    to exactly 0 before matching."""
    a, b = _prepared_pair(a, b, ignore_zeros)
    if _is_tensor(a):
        d_ab, d_ba = _matched_sq_dists(a[None], b[None])
        return ((d_ab + SQRT_EPS_M2).sqrt().mean() + (d_ba + SQRT_EPS_M2).sqrt().mean()) * 500.0
    return float((_kdtree_nn(a, b)[0].mean() + _kdtree_nn(b, a)[0].mean()) * 500.0)


def directed_l1(pred, gt, *, ignore_zeros: bool = False) -> tuple[float, float]:
    """The two halves of CD-l1 for NumPy clouds pred (N,3) and gt (M,3) in metres, each × 1000 (mm):
    (accuracy = mean distance from a predicted point to gt, completeness = mean distance from a gt point to
    the prediction); CD-l1 is their mean. They tell a cloud with misplaced points from one with holes."""
    a, b = _prepared_pair(pred, gt, ignore_zeros)
    if _is_tensor(a):
        raise TypeError("directed_l1 takes NumPy clouds")
    return float(_kdtree_nn(a, b)[0].mean() * 1000.0), float(_kdtree_nn(b, a)[0].mean() * 1000.0)


def chamfer_l2(a, b, *, ignore_zeros: bool = False) -> float | torch.Tensor:
    """PoinTr's CD-l2 × 1000 between clouds a (N,3) and b (M,3) in metres: the sum (not the mean) of the two
    directed mean squared nearest-neighbour distances in m², × 1000.

    Float for NumPy inputs, differentiable 0-d tensor for torch inputs; ``ignore_zeros`` as in
    :func:`chamfer_l1`."""
    a, b = _prepared_pair(a, b, ignore_zeros)
    if _is_tensor(a):
        d_ab, d_ba = _matched_sq_dists(a[None], b[None])
        return (d_ab.mean() + d_ba.mean()) * 1000.0
    return float(((_kdtree_nn(a, b)[0] ** 2).mean() + (_kdtree_nn(b, a)[0] ** 2).mean()) * 1000.0)


def f_score(pred, gt, threshold: float = 0.01) -> float | torch.Tensor:
    """PoinTr's F-Score between pred (N,3) and gt (M,3) at `threshold` metres (1 cm by default), a fraction in
    [0, 1]: F = 2PR / (P + R) with P the share of predicted points within < threshold of gt and R the share of
    gt points within < threshold of pred; 0 when both are 0.

    Float for NumPy inputs; a 0-d tensor (dtype and device of the torch input, no gradient: the score is a
    count) for torch inputs."""
    p, g = _as_pair(pred, gt)
    _check_cloud(p, "pred", batched=False)
    _check_cloud(g, "gt", batched=False)
    as_tensor = _is_tensor(p)
    p_np = p.detach().cpu().double().numpy() if as_tensor else p
    g_np = g.detach().cpu().double().numpy() if as_tensor else g
    precision = float((_kdtree_nn(p_np, g_np)[0] < threshold).mean())
    recall = float((_kdtree_nn(g_np, p_np)[0] < threshold).mean())
    score = 2.0 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    if as_tensor:
        import torch

        return torch.tensor(score, dtype=p.dtype, device=p.device)
    return score


def chamfer_l1_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Batched CD-l1 training loss, metres, without × 1000: pred (B,N,3), gt (B,M,3) → 0-d tensor
    (mean_{b,i} √d(pred_bi, gt_b) + mean_{b,j} √d(gt_bj, pred_b)) / 2, i.e. the batch mean of per-sample
    CD-l1 / 1000, as PoinTr's ``ChamferDistanceL1``. Differentiable in both arguments through the
    nearest-neighbour pairs (ε = :data:`SQRT_EPS_M2` inside the square root)."""
    _check_cloud(pred, "pred", batched=True)
    _check_cloud(gt, "gt", batched=True)
    d_pg, d_gp = _matched_sq_dists(pred, gt)
    return ((d_pg + SQRT_EPS_M2).sqrt().mean() + (d_gp + SQRT_EPS_M2).sqrt().mean()) * 0.5
