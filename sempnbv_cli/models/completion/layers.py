"""AdaPoinTr building blocks in plain PyTorch: DGCNN point-proxy grouper, attention, dynamic graph attention,
geometry-aware encoder and decoder blocks, and the FC rebuild head.

Module and attribute names follow upstream ``models/AdaPoinTr.py`` and ``models/Transformer_utils.py``
so that official state dicts load unchanged. Token tensors are batch-first, (B, N, C); coordinates are
(B, N, 3) in metres.

Two exact rewrites make the edge convolutions cheap on CPUs:

* Edge features [f_nbr − f, f] times W = [W₁ | W₂] equal W₁·f_nbr + (W₂ − W₁)·f, so each point is projected
  once and only the projected neighbours are gathered.
* LeakyReLU is increasing, so max_k LeakyReLU(x_k + s) = LeakyReLU(max_k x_k + s) (graph attention), and
  after GroupNorm with per-channel scale γ/σ the max over k of γ(x_k − μ)/σ + β is taken at max_k x_k
  when γ ≥ 0 and at min_k x_k when γ < 0 (grouper). Values and gradients equal the direct computation.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sempnbv_cli.models.completion.ops import gather_points, knn_indices

__all__ = ["Attention", "CrossAttention", "DGCNNGrouper", "DecoderBlock", "DynamicGraphAttention", "EncoderBlock",
           "Mlp", "PointTransformerDecoder", "PointTransformerEncoder", "SimpleRebuildFCLayer"]

LAYER_NORM_EPS = 1e-6


def _layer_norm(dim: int) -> nn.LayerNorm:
    return nn.LayerNorm(dim, eps=LAYER_NORM_EPS)


class Mlp(nn.Module):
    """Linear → exact GELU → Linear (``fc1``, ``fc2``); dropout is 0 in every AdaPoinTr config."""

    def __init__(self, in_features: int, hidden_features: int, out_features: int | None = None):
        super().__init__()
        self.fc1 = nn.Linear(in_features, hidden_features)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden_features, out_features or in_features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Attention(nn.Module):
    """Multi-head self-attention (``qkv``, ``proj``), scale 1/√head_dim.

    ``allowed`` (N, N) bool, True where query i may attend to key j: the complement of upstream's mask
    (upstream fills masked logits with −finfo.max; here they are −inf, the same softmax when every row keeps
    at least one key)."""

    def __init__(self, dim: int, num_heads: int, qkv_bias: bool = True):
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, dim * 3, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, allowed: torch.Tensor | None = None) -> torch.Tensor:
        batch, n_tokens, channels = x.shape
        qkv = self.qkv(x).reshape(batch, n_tokens, 3, self.num_heads, channels // self.num_heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)                     # each (B, h, N, d)
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed)
        return self.proj(out.transpose(1, 2).reshape(batch, n_tokens, channels))


class CrossAttention(nn.Module):
    """Multi-head cross-attention from queries (B, N, C) to memory (B, M, C): ``q_map``, ``k_map``, ``v_map``
    and ``proj``."""

    def __init__(self, dim: int, num_heads: int, qkv_bias: bool = True):
        super().__init__()
        self.num_heads = num_heads
        self.q_map = nn.Linear(dim, dim, bias=qkv_bias)
        self.k_map = nn.Linear(dim, dim, bias=qkv_bias)
        self.v_map = nn.Linear(dim, dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        batch, n_q, channels = q.shape
        n_v = v.shape[1]
        head_dim = channels // self.num_heads
        qh = self.q_map(q).view(batch, n_q, self.num_heads, head_dim).transpose(1, 2)
        kh = self.k_map(v).view(batch, n_v, self.num_heads, head_dim).transpose(1, 2)
        vh = self.v_map(v).view(batch, n_v, self.num_heads, head_dim).transpose(1, 2)
        out = F.scaled_dot_product_attention(qh, kh, vh)
        return self.proj(out.transpose(1, 2).reshape(batch, n_q, channels))


class DynamicGraphAttention(nn.Module):
    """Graph attention over k neighbours: out_i = max_k LeakyReLU_0.2(W [v_nbr − q_i, q_i] + b) with W
    ``knn_map.0`` (C, 2C). Neighbour indices come precomputed (from the token coordinates)."""

    def __init__(self, dim: int):
        super().__init__()
        self.knn_map = nn.Sequential(nn.Linear(dim * 2, dim), nn.LeakyReLU(negative_slope=0.2))

    def forward(self, q: torch.Tensor, v: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """q (B, N, C) queries, v (B, M, C) neighbours' features, idx (B, N, k) into v → (B, N, C)."""
        linear = self.knn_map[0]
        channels = q.shape[-1]
        w_nbr = linear.weight[:, :channels]
        w_self = linear.weight[:, channels:] - w_nbr
        nbr_max = gather_points(F.linear(v, w_nbr), idx).amax(dim=2)
        return self.knn_map[1](nbr_max + F.linear(q, w_self, linear.bias))


def _check_style(style: str) -> bool:
    """True when the block style adds graph attention ('attn-graph'), False for plain 'attn'."""
    if style not in ("attn", "attn-graph"):
        raise ValueError(f"unsupported block style {style!r}; expected 'attn' or 'attn-graph'")
    return style == "attn-graph"


class EncoderBlock(nn.Module):
    """Pre-LN encoder block. 'attn': x += MHSA(LN x). 'attn-graph': x += merge_map([MHSA(LN x) ‖
    GraphAttn(LN x)]). Then x += MLP(LN x)."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, qkv_bias: bool, style: str):
        super().__init__()
        self.norm1 = _layer_norm(dim)
        self.attn = Attention(dim, num_heads, qkv_bias)
        self.has_graph = _check_style(style)
        if self.has_graph:
            self.local_attn = DynamicGraphAttention(dim)
            self.merge_map = nn.Linear(dim * 2, dim)
        self.norm2 = _layer_norm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(self, x: torch.Tensor, knn_idx: torch.Tensor | None) -> torch.Tensor:
        """x (B, N, C); knn_idx (B, N, k) into x's tokens, needed by 'attn-graph' blocks."""
        normed = self.norm1(x)
        f = self.attn(normed)
        if self.has_graph:
            f = self.merge_map(torch.cat([f, self.local_attn(normed, normed, knn_idx)], dim=-1))
        x = x + f
        return x + self.mlp(self.norm2(x))


class DecoderBlock(nn.Module):
    """Pre-LN decoder block: self part (``norm1``; MHSA, plus graph attention over the nearest queries when
    the self style is 'attn-graph', merged by ``self_attn_merge_map``), cross part (``norm_q`` on queries,
    ``norm_v`` on memory; cross-MHSA, plus graph attention over the nearest memory centres when the cross
    style is 'attn-graph', merged by ``cross_attn_merge_map``), then the MLP (``norm2``)."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, qkv_bias: bool, self_style: str,
                 cross_style: str):
        super().__init__()
        self.norm1 = _layer_norm(dim)
        self.self_attn = Attention(dim, num_heads, qkv_bias)
        self.has_self_graph = _check_style(self_style)
        if self.has_self_graph:
            self.local_self_attn = DynamicGraphAttention(dim)
            self.self_attn_merge_map = nn.Linear(dim * 2, dim)
        self.norm_q = _layer_norm(dim)
        self.norm_v = _layer_norm(dim)
        self.cross_attn = CrossAttention(dim, num_heads, qkv_bias)
        self.has_cross_graph = _check_style(cross_style)
        if self.has_cross_graph:
            self.local_cross_attn = DynamicGraphAttention(dim)
            self.cross_attn_merge_map = nn.Linear(dim * 2, dim)
        self.norm2 = _layer_norm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(self, q: torch.Tensor, v: torch.Tensor, self_idx: torch.Tensor | None,
                cross_idx: torch.Tensor | None, allowed: torch.Tensor | None) -> torch.Tensor:
        """q (B, N, C) queries, v (B, M, C) memory, self_idx (B, N, k) into q, cross_idx (B, N, k) into v,
        allowed (N, N) bool self-attention mask or None."""
        normed = self.norm1(q)
        f = self.self_attn(normed, allowed)
        if self.has_self_graph:
            f = self.self_attn_merge_map(torch.cat([f, self.local_self_attn(normed, normed, self_idx)], dim=-1))
        q = q + f
        normed_q, normed_v = self.norm_q(q), self.norm_v(v)
        f = self.cross_attn(normed_q, normed_v)
        if self.has_cross_graph:
            f = self.cross_attn_merge_map(
                torch.cat([f, self.local_cross_attn(normed_q, normed_v, cross_idx)], dim=-1))
        q = q + f
        return q + self.mlp(self.norm2(q))


class _EncoderStack(nn.Module):
    """Upstream ``TransformerEncoder``: the block list (hence the double ``blocks.blocks`` in keys)."""

    def __init__(self, blocks: list[EncoderBlock], k: int):
        super().__init__()
        self.k = k
        self.blocks = nn.ModuleList(blocks)

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        idx = knn_indices(self.k, pos, pos) if any(b.has_graph for b in self.blocks) else None
        for block in self.blocks:
            x = block(x, idx)
        return x


class PointTransformerEncoder(nn.Module):
    """Geometry-aware encoder over point proxies: tokens x (B, N, C) at centres pos (B, N, 3) → (B, N, C).
    The graph neighbourhoods (``k`` nearest centres) are computed once. ``norm`` exists in upstream's state
    dict but is never applied (kept for checkpoint compatibility; it receives no gradient)."""

    def __init__(self, dim: int, depth: int, num_heads: int, mlp_ratio: float, qkv_bias: bool,
                 styles: tuple[str, ...], k: int):
        super().__init__()
        self.blocks = _EncoderStack(
            [EncoderBlock(dim, num_heads, mlp_ratio, qkv_bias, styles[i]) for i in range(depth)], k)
        self.norm = _layer_norm(dim)

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        return self.blocks(x, pos)


class _DecoderStack(nn.Module):
    """Upstream ``TransformerDecoder``: the block list and the per-forward neighbourhoods and mask."""

    def __init__(self, blocks: list[DecoderBlock], k: int):
        super().__init__()
        self.k = k
        self.blocks = nn.ModuleList(blocks)

    def forward(self, q: torch.Tensor, v: torch.Tensor, q_pos: torch.Tensor, v_pos: torch.Tensor,
                denoise_length: int) -> torch.Tensor:
        n_queries = q.shape[1]
        n_normal = n_queries - denoise_length
        allowed = None
        self_idx = cross_idx = None
        if any(b.has_self_graph for b in self.blocks):
            if denoise_length:
                # normal queries see normal queries only; denoise queries see every query
                normal_idx = knn_indices(self.k, q_pos[:, :n_normal], q_pos[:, :n_normal])
                denoise_idx = knn_indices(self.k, q_pos, q_pos[:, n_normal:])
                self_idx = torch.cat([normal_idx, denoise_idx], dim=1)
            else:
                self_idx = knn_indices(self.k, q_pos, q_pos)
        if any(b.has_cross_graph for b in self.blocks):
            cross_idx = knn_indices(self.k, v_pos, q_pos)
        if denoise_length:
            allowed = torch.ones(n_queries, n_queries, dtype=torch.bool, device=q.device)
            allowed[:n_normal, n_normal:] = False
        for block in self.blocks:
            q = block(q, v, self_idx, cross_idx, allowed)
        return q


class PointTransformerDecoder(nn.Module):
    """Geometry-aware decoder: queries q (B, N, C) at q_pos (B, N, 3) attend to memory v (B, M, C) at v_pos
    (B, M, 3). The last ``denoise_length`` queries are denoising queries: normal queries cannot attend to
    them (global attention mask) nor take them as graph neighbours; they see everything."""

    def __init__(self, dim: int, depth: int, num_heads: int, mlp_ratio: float, qkv_bias: bool,
                 self_styles: tuple[str, ...], cross_styles: tuple[str, ...], k: int):
        super().__init__()
        self.blocks = _DecoderStack(
            [DecoderBlock(dim, num_heads, mlp_ratio, qkv_bias, self_styles[i], cross_styles[i])
             for i in range(depth)], k)

    def forward(self, q: torch.Tensor, v: torch.Tensor, q_pos: torch.Tensor, v_pos: torch.Tensor,
                denoise_length: int = 0) -> torch.Tensor:
        return self.blocks(q, v, q_pos, v_pos, denoise_length)


def _edge_conv(layer: nn.Sequential, f_q: torch.Tensor, f_k: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """One DGCNN EdgeConv: Conv2d 1×1 (no bias) on [f_nbr − f_q, f_q], GroupNorm, LeakyReLU, max over k.

    f_q (B, Nq, C) query features, f_k (B, Nk, C) key features, idx (B, Nq, k) into the keys → (B, Nq, O).
    The GroupNorm statistics run over all Nq·k edges and the group's channels, per sample."""
    conv, norm, act = layer[0], layer[1], layer[2]
    channels = f_q.shape[-1]
    weight = conv.weight.flatten(1)                                          # (O, 2C)
    w_nbr = weight[:, :channels]
    edges = gather_points(F.linear(f_k, w_nbr), idx)                         # (B, Nq, k, O)
    edges = edges + F.linear(f_q, weight[:, channels:] - w_nbr)[:, :, None]
    batch, n_q, k, out_ch = edges.shape
    groups = norm.num_groups
    per_group = out_ch // groups
    flat = edges.view(batch, n_q * k, out_ch)
    count = n_q * k * per_group
    mean = flat.sum(1).view(batch, groups, per_group).sum(-1) / count                  # (B, G)
    centred = flat - mean.repeat_interleave(per_group, dim=1)[:, None]
    var = (centred * centred).sum(1).view(batch, groups, per_group).sum(-1) / count     # (B, G), two-pass
    sign = torch.where(norm.weight >= 0, 1.0, -1.0).to(edges.dtype)          # max where γ ≥ 0, min where γ < 0
    extreme = (edges * sign).amax(dim=2) * sign                              # (B, Nq, O)
    scale = norm.weight.view(groups, per_group) * torch.rsqrt(var + norm.eps)[:, :, None]   # (B, G, O/G)
    shift = norm.bias.view(groups, per_group) - mean[:, :, None] * scale
    y = extreme.view(batch, n_q, groups, per_group) * scale[:, None] + shift[:, None]
    return F.leaky_relu(y.view(batch, n_q, out_ch), act.negative_slope)


class DGCNNGrouper(nn.Module):
    """Point proxies from the input cloud: four EdgeConv layers and two FPS steps (upstream
    ``DGCNN_Grouper``, k = 16): Conv1d 3→8; L1 on all N points (16→32); to ``center_num[0]`` FPS centres;
    L2 centres vs all points (64→64); L3 among the centres (128→64); to ``center_num[1]`` centres; L4
    (128→128). kNN runs without gradient.

    Both FPS steps are prefixes of one FPS run over the input (FPS of an FPS prefix is its own prefix),
    and the kNN of L2 and L4 are rows of those of L1 and L3, so only two kNN searches run."""

    num_features = 128

    def __init__(self, k: int = 16):
        super().__init__()
        self.k = k
        self.input_trans = nn.Conv1d(3, 8, 1)
        self.layer1 = self._edge_layer(16, 32)
        self.layer2 = self._edge_layer(64, 64)
        self.layer3 = self._edge_layer(128, 64)
        self.layer4 = self._edge_layer(128, 128)

    @staticmethod
    def _edge_layer(in_ch: int, out_ch: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(in_ch, out_ch, kernel_size=1, bias=False), nn.GroupNorm(4, out_ch),
                             nn.LeakyReLU(negative_slope=0.2))

    def forward(self, xyz: torch.Tensor, center_num: tuple[int, int], fps_idx: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3), fps_idx (B, ≥ center_num[0]) FPS indices into xyz →
        centres (B, center_num[1], 3) and features (B, center_num[1], 128)."""
        n1, n2 = center_num
        f0 = F.linear(xyz, self.input_trans.weight.squeeze(-1), self.input_trans.bias)    # (B, N, 8)
        idx_all = knn_indices(self.k, xyz, xyz)                                          # (B, N, k)
        f1 = _edge_conv(self.layer1, f0, f0, idx_all)                                    # (B, N, 32)
        sel = fps_idx[:, :n1]
        xyz1 = gather_points(xyz, sel)                                                   # (B, n1, 3)
        f2 = _edge_conv(self.layer2, gather_points(f1, sel), f1, gather_points(idx_all, sel))
        idx1 = knn_indices(self.k, xyz1, xyz1)                                           # (B, n1, k)
        f3 = _edge_conv(self.layer3, f2, f2, idx1)                                       # (B, n1, 64)
        f4 = _edge_conv(self.layer4, f3[:, :n2], f3, idx1[:, :n2])                       # (B, n2, 128)
        return xyz1[:, :n2], f4


class SimpleRebuildFCLayer(nn.Module):
    """Rebuild head: per token, [max over tokens ‖ token] (2C) → Mlp (``layer``) → ``step`` × 3 offsets.
    rec_feature (B, M, C) → (B, M, step, 3)."""

    def __init__(self, input_dims: int, step: int, hidden_dim: int = 512):
        super().__init__()
        self.step = step
        self.layer = Mlp(input_dims, hidden_dim, step * 3)

    def forward(self, rec_feature: torch.Tensor) -> torch.Tensor:
        batch, n_tokens, _ = rec_feature.shape
        pooled = rec_feature.amax(dim=1, keepdim=True).expand(-1, n_tokens, -1)
        return self.layer(torch.cat([pooled, rec_feature], dim=-1)).reshape(batch, n_tokens, self.step, 3)
