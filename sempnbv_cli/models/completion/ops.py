"""Pure-torch replacements for the pointnet2_ops CUDA kernels AdaPoinTr calls, plus its kNN helpers.

All index computations run without gradient; gathers are differentiable with respect to the gathered
values. Shapes are batch-first, points last-but-one: (B, N, 3) coordinates in metres, (B, N, C) features.
"""

from __future__ import annotations

import torch

__all__ = ["FPS_ORIGIN_SKIP_M2", "furthest_point_sample", "gather_points", "jitter_points", "knn_indices",
           "square_distance"]

FPS_ORIGIN_SKIP_M2 = 1e-3
"""pointnet2_ops' FPS skips points with x² + y² + z² ≤ this (m²), i.e. within 31.6 mm of the origin."""


def furthest_point_sample(xyz: torch.Tensor, n_samples: int, skip_near_origin: bool = False) -> torch.Tensor:
    """Indices (B, n_samples) int64 of greedy farthest-point samples of xyz (B, N, 3), as pointnet2_ops'
    ``furthest_point_sample``: deterministic, starting at index 0, running squared distances initialised
    to 1e10 and updated with the kernel's formula (x2 − x1)² + (y2 − y1)² + (z2 − z1)²; ties go to the
    lowest index. With ``skip_near_origin`` points within √1e-3 m of the origin are never picked after
    index 0 (the kernel's ``mag <= 1e-3`` test); if every remaining point is skipped, index 0 repeats, as in
    the kernel. Exact float ties may resolve differently in the kernel's thread-strided reduction. If
    n_samples exceeds N, indices repeat. Every prefix of the result is itself an FPS sample.

    The loop runs n_samples − 1 steps of six small vectorised ops over the whole batch (≈ 5 ms for
    2048 → 256 on one core)."""
    if xyz.ndim != 3 or xyz.shape[-1] != 3:
        raise ValueError(f"xyz must have shape (B, N, 3), got {tuple(xyz.shape)}")
    batch, n_points, _ = xyz.shape
    with torch.no_grad():
        planes = xyz.detach().transpose(1, 2).contiguous()                  # (B, 3, N)
        min_sq_dist = planes.new_full((batch, n_points), 1e10)
        if skip_near_origin:
            near_origin = (planes * planes).sum(1) <= FPS_ORIGIN_SKIP_M2
            min_sq_dist.masked_fill_(near_origin, -float("inf"))
        idx = torch.zeros(batch, n_samples, dtype=torch.long, device=xyz.device)
        diff = torch.empty_like(planes)
        sq_dist = torch.empty_like(min_sq_dist)
        last = torch.zeros(batch, 3, 1, dtype=torch.long, device=xyz.device)
        for i in range(1, n_samples):
            torch.sub(planes, torch.gather(planes, 2, last), out=diff)
            diff.square_()
            torch.sum(diff, 1, out=sq_dist)
            torch.minimum(min_sq_dist, sq_dist, out=min_sq_dist)
            pick = min_sq_dist.argmax(dim=1, keepdim=True)                  # (B, 1)
            idx[:, i:i + 1] = pick
            last = pick[:, :, None].expand(batch, 3, 1)
    return idx


def square_distance(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """Squared distances (B, N, M) between src (B, N, C) and dst (B, M, C), by upstream's expanded formula
    |src|² + |dst|² − 2 src·dst."""
    return _ranking_distance(src, dst) + (src * src).sum(-1)[:, :, None]


def _ranking_distance(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """|dst|² − 2 src·dst (B, N, M): the squared distance less the per-row constant |src|², which leaves
    each row's order unchanged; one fused batched matmul."""
    return torch.baddbmm((dst * dst).sum(-1)[:, None, :], src, dst.transpose(1, 2), alpha=-2.0)


def knn_indices(k: int, keys_xyz: torch.Tensor, queries_xyz: torch.Tensor) -> torch.Tensor:
    """Indices (B, N, k) int64 into keys_xyz (B, M, 3) of the k nearest keys of each query (B, N, 3), in no
    particular order (upstream's ``knn_point``: ``topk(largest=False, sorted=False)``); no gradient."""
    if k > keys_xyz.shape[1]:
        raise ValueError(f"k = {k} neighbours requested among only {keys_xyz.shape[1]} points")
    with torch.no_grad():
        order = _ranking_distance(queries_xyz.detach(), keys_xyz.detach())
        return order.topk(k, dim=-1, largest=False, sorted=False).indices


def gather_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Rows of points (B, N, C) at idx (B, *S) int64 → (B, *S, C); differentiable with respect to points."""
    batch, n_points, channels = points.shape
    offsets = torch.arange(batch, device=idx.device).view((batch,) + (1,) * (idx.ndim - 1)) * n_points
    flat = points.reshape(batch * n_points, channels).index_select(0, (idx + offsets).reshape(-1))
    return flat.view(*idx.shape, channels)


def jitter_points(xyz: torch.Tensor, std_m: float, clip_m: float, generator: torch.Generator) -> torch.Tensor:
    """xyz (B, N, 3) plus i.i.d. Gaussian noise of `std_m` metres clipped to ±`clip_m` (upstream
    ``misc.jitter_points``); returns a new tensor.

    The noise comes from `generator` only (never torch's global RNG), drawn on the generator's device and
    then moved to xyz's, so a CPU generator gives the same jitter whatever device the model runs on."""
    noise = torch.randn(xyz.shape, generator=generator, dtype=xyz.dtype, device=generator.device)
    return xyz + (noise.to(xyz.device) * std_m).clamp_(-clip_m, clip_m)
