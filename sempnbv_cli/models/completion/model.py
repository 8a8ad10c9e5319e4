"""AdaPoinTr (Yu et al., TPAMI 2023) in plain PyTorch: adaptive-query point-cloud completion.

Pipeline for an input cloud xyz (B, N, 3) in metres (N = 2048 typically):

1. ``base_model.grouper`` (DGCNN) → ``center_num[1]`` proxy centres with 128-d features.
2. Tokens = ``input_proj`` (features) + ``pos_embed`` (centre xyz); ``encoder`` (block 0 adds graph
   attention over the ``graph_k`` nearest centres).
3. ``increase_dim`` per token, max over tokens → global feature (B, global_feature_dim).
4. Adaptive queries: ``coarse_pred`` predicts ``num_query`` points, FPS of the input adds ``num_query // 2``;
   ``query_ranking`` scores the candidates and the top ``num_query`` become the query centres (the coarse
   output). Training adds ``num_denoise`` jittered input-FPS points as denoising queries.
5. ``mlp_query`` ([global ‖ xyz]) → query features; ``decoder`` (self- and cross-attention, graph attention
   in block 0; denoising queries masked from normal ones).
6. Rebuild head: head ``increase_dim`` + max → global vector; ``reduce_map`` of [global ‖ query ‖ xyz];
   ``decode_head`` emits ``num_points / num_query`` offsets around each query centre → dense cloud.

Every FPS call of upstream (grouper level 1 and level 2, input query candidates, denoise centres) is a
prefix of one deterministic FPS run over the input, so that run happens once.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import nn

from sempnbv_cli.geometry.chamfer import chamfer_l1_loss
from sempnbv_cli.models.completion.config import COMPLETION_CONFIGS, AdaPoinTrConfig
from sempnbv_cli.models.completion.layers import (
    DGCNNGrouper,
    PointTransformerDecoder,
    PointTransformerEncoder,
    SimpleRebuildFCLayer,
)
from sempnbv_cli.models.completion.ops import furthest_point_sample, gather_points, jitter_points, knn_indices

__all__ = ["AdaPoinTr", "CompletionOutput", "PCTransformer", "build_completion_model", "load_official_checkpoint"]


class CompletionOutput(NamedTuple):
    """Model outputs, metres. ``denoise_*`` are set in training mode only."""

    coarse: torch.Tensor
    """(B, num_query, 3) query centres (the selected coarse cloud)."""
    dense: torch.Tensor
    """(B, num_points, 3) completed cloud: ``points_per_query`` points around each query centre, query-major;
    with ``include_input`` (B, num_points + N, 3), the input points last."""
    denoise_coarse: torch.Tensor | None
    """(B, num_denoise, 3) jittered input-FPS centres of the denoising queries, or None in eval mode."""
    denoise_dense: torch.Tensor | None
    """(B, num_denoise · points_per_query, 3) points rebuilt around them, or None in eval mode."""


def tile_points(xyz: torch.Tensor, count: int) -> torch.Tensor:
    """xyz (B,N,3) repeated end to end and cut to (B,count,3); count 0 returns xyz unchanged."""
    if count == 0 or count == xyz.shape[1]:
        return xyz
    return xyz.repeat(1, -(-count // xyz.shape[1]), 1)[:, :count]


def _init_weights(module: nn.Module) -> None:
    """Upstream ``_init_weights``: Linear weights trunc-normal (std 0.02, cut at ±2), zero biases; LayerNorm
    weight 1, bias 0."""
    if isinstance(module, nn.Linear):
        nn.init.trunc_normal_(module.weight, std=0.02, a=-2.0, b=2.0)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


def _mlp(*widths: int) -> nn.Sequential:
    """Linear layers of the given widths with exact GELU between them (Sequential indices 0, 2, 4, …)."""
    layers: list[nn.Module] = []
    for i, (w_in, w_out) in enumerate(zip(widths[:-1], widths[1:])):
        if i:
            layers.append(nn.GELU())
        layers.append(nn.Linear(w_in, w_out))
    return nn.Sequential(*layers)


class PCTransformer(nn.Module):
    """Upstream ``PCTransformer`` (the ``base_model``): grouper, encoder, adaptive query generation and
    decoder. All its Linear and LayerNorm layers get :func:`_init_weights`."""

    def __init__(self, config: AdaPoinTrConfig):
        super().__init__()
        c = config
        self.config = c
        self.grouper = DGCNNGrouper(k=c.grouper_k)
        self.pos_embed = _mlp(3, c.pos_embed_hidden, c.encoder_dim)
        self.input_proj = _mlp(DGCNNGrouper.num_features, c.input_proj_hidden, c.encoder_dim)
        self.encoder = PointTransformerEncoder(c.encoder_dim, c.encoder_depth, c.encoder_heads, c.mlp_ratio,
                                               c.qkv_bias, c.encoder_block_styles, c.graph_k)
        self.increase_dim = _mlp(c.encoder_dim, c.global_hidden, c.global_feature_dim)
        self.coarse_pred = _mlp(c.global_feature_dim, c.coarse_hidden, 3 * c.num_query)
        self.mlp_query = _mlp(c.global_feature_dim + 3, c.query_hidden, c.query_hidden, c.decoder_dim)
        self.mem_link = (nn.Identity() if c.decoder_dim == c.encoder_dim
                         else nn.Linear(c.encoder_dim, c.decoder_dim))
        self.decoder = PointTransformerDecoder(c.decoder_dim, c.decoder_depth, c.decoder_heads, c.mlp_ratio,
                                               c.qkv_bias, c.decoder_self_block_styles,
                                               c.decoder_cross_block_styles, c.graph_k)
        self.query_ranking = nn.Sequential(*_mlp(3, c.ranking_hidden, c.ranking_hidden, 1), nn.Sigmoid())
        self.apply(_init_weights)

    def _ranking_scores(self, xyz: torch.Tensor) -> torch.Tensor:
        return self.query_ranking(xyz.detach() if self.config.query_ranking_grad else xyz)

    @staticmethod
    def _apply_gate(q: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
        """Query features (B, Q', C) scaled by their ranking scores (B, Q', 1) (``query_ranking_grad``)."""
        return q * gate

    def forward(self, xyz: torch.Tensor, generator: torch.Generator | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, int]:
        """xyz (B, N, 3) → decoded query features (B, Q', C), query centres (B, Q', 3) and the number of
        trailing denoising queries (Q' = num_query + that number; 0 in eval mode). `generator` draws the
        denoising jitter; it is required in training mode and unused in eval mode."""
        c = self.config
        batch = xyz.shape[0]
        fps_idx = furthest_point_sample(xyz, c.fps_count, skip_near_origin=c.fps_skip_near_origin)
        centres, proxy_features = self.grouper(xyz, c.center_num, fps_idx)
        x = self.encoder(self.input_proj(proxy_features) + self.pos_embed(centres), centres)
        global_feature = self.increase_dim(x).amax(dim=1)                                   # (B, G)

        input_fps = gather_points(xyz, fps_idx[:, :max(c.num_query // 2, c.num_denoise)])
        candidates = torch.cat([self.coarse_pred(global_feature).reshape(batch, -1, 3),
                                input_fps[:, :c.num_query // 2]], dim=1)                    # (B, 1.5 Q, 3)
        scores = self._ranking_scores(candidates)                                          # (B, 1.5 Q, 1)
        order = torch.argsort(scores, dim=1, descending=True)[:, :c.num_query]              # (B, Q, 1)
        coarse = torch.gather(candidates, 1, order.expand(-1, -1, 3))
        gate = torch.gather(scores, 1, order) if c.query_ranking_grad else None

        denoise_length = 0
        if self.training:
            if generator is None:
                raise ValueError("training-mode forward needs a torch.Generator for the denoising jitter")
            noisy = jitter_points(input_fps[:, :c.num_denoise], c.denoise_noise_std_m * c.coord_scale,
                                  c.denoise_noise_clip_m * c.coord_scale, generator)
            coarse = torch.cat([coarse, noisy], dim=1)
            denoise_length = c.num_denoise
            if gate is not None:
                gate = torch.cat([gate, self._ranking_scores(noisy)], dim=1)

        q = self.mlp_query(torch.cat([global_feature[:, None].expand(-1, coarse.shape[1], -1), coarse], dim=-1))
        if gate is not None:
            q = self._apply_gate(q, gate)
        q = self.decoder(q, self.mem_link(x), coarse, centres, denoise_length)
        return q, coarse, denoise_length


class AdaPoinTr(nn.Module):
    """AdaPoinTr completion network with upstream's state-dict layout (``base_model.…``, ``decode_head.…``,
    ``increase_dim.…``, ``reduce_map.…``). The head modules keep PyTorch's default initialisation, as
    upstream (only ``base_model`` is re-initialised).

    ``forward`` maps a partial cloud (B, N, 3) in metres to a :class:`CompletionOutput`; in training mode it
    also returns the denoising outputs used by :meth:`loss`.

    The denoising jitter (training mode only) never touches torch's global RNG: it comes from the
    ``generator`` passed to :meth:`forward` or, without one, from the model's own CPU generator
    ``denoise_generator`` (seeded with `denoise_seed` at construction, advancing with every training-mode
    forward). Training loops that must resume bit-exactly pass a generator derived from (seed, step)."""

    def __init__(self, config: AdaPoinTrConfig, denoise_seed: int = 0):
        super().__init__()
        self.config = config
        self.denoise_generator = torch.Generator().manual_seed(denoise_seed)
        dim = config.decoder_dim
        self.base_model = PCTransformer(config)
        self.decode_head = SimpleRebuildFCLayer(dim * 2, step=config.points_per_query,
                                                hidden_dim=config.rebuild_hidden)
        self.increase_dim = nn.Sequential(nn.Conv1d(dim, config.head_global_dim, 1),
                                          nn.BatchNorm1d(config.head_global_dim),
                                          nn.LeakyReLU(negative_slope=0.2),
                                          nn.Conv1d(config.head_global_dim, config.head_global_dim, 1))
        self.reduce_map = nn.Linear(dim + config.head_global_dim + 3, dim)

    def forward(self, xyz: torch.Tensor, generator: torch.Generator | None = None) -> CompletionOutput:
        """xyz (B, N, 3) float metres, N ≥ ``config.fps_count`` → :class:`CompletionOutput`. `generator`
        (any device) draws the training-mode denoising jitter; None uses ``self.denoise_generator``."""
        c = self.config
        if xyz.ndim != 3 or xyz.shape[-1] != 3:
            raise ValueError(f"xyz must have shape (B, N, 3), got {tuple(xyz.shape)}")
        if xyz.shape[1] < max(c.fps_count, c.grouper_k):
            raise ValueError(f"the {c.num_query}-query model needs at least {max(c.fps_count, c.grouper_k)} "
                             f"input points, got {xyz.shape[1]}")
        xyz = xyz.to(self.reduce_map.weight.dtype)
        scale = c.coord_scale
        q, centres, denoise_length = self.base_model(xyz * scale if scale != 1.0 else xyz,
                                                     generator if generator is not None
                                                     else self.denoise_generator)
        batch, n_queries, _ = q.shape
        head_global = self.increase_dim(q.transpose(1, 2)).amax(dim=2)                     # (B, G)
        rebuild = torch.cat([head_global[:, None].expand(-1, n_queries, -1), q, centres], dim=-1)
        points = self.decode_head(self.reduce_map(rebuild)) + centres[:, :, None]           # (B, Q', S, 3)
        if scale != 1.0:
            points, centres = points / scale, centres / scale
        n_normal = n_queries - denoise_length
        dense = points[:, :n_normal].reshape(batch, -1, 3)
        if c.include_input:
            dense = torch.cat([dense, tile_points(xyz, c.input_points)], dim=1)
        if not denoise_length:
            return CompletionOutput(centres, dense, None, None)
        return CompletionOutput(centres[:, :n_normal], dense, centres[:, n_normal:],
                                points[:, n_normal:].reshape(batch, -1, 3))

    def recalibrate_batchnorm(self, partials: Iterable[torch.Tensor], generator: torch.Generator | None = None
                              ) -> None:
        """Re-estimate the head BatchNorm's running statistics as the plain average over training-mode passes
        on `partials` (each (B, N, 3), metres), without gradient; the mode and momentum are restored.

        Why: the head's BatchNorm sees features whose variance is tiny (≈ 1e-8 for plant clouds in metres),
        so after a short or fast training run the running averages (initial variance 1, momentum 0.1; or
        upstream's 0.9 early on, one step behind) differ from the current features by more than their
        spread, and eval-mode outputs degrade badly until the statistics are re-estimated."""
        bn = self.increase_dim[1]
        was_training, momentum = self.training, bn.momentum
        generator = generator if generator is not None else torch.Generator().manual_seed(0)
        bn.reset_running_stats()
        bn.momentum = None
        self.train()
        try:
            with torch.no_grad():
                for xyz in partials:
                    self(xyz.to(self.reduce_map.weight.device), generator=generator)
        finally:
            bn.momentum = momentum
            self.train(was_training)

    def loss(self, out: CompletionOutput, gt: torch.Tensor) -> dict[str, torch.Tensor]:
        """Upstream ``get_loss``, CD-l1 in metres without × 1000; gt (B, M, 3), M ≥ ``points_per_query``.

        * ``coarse``: CD-l1(out.coarse, gt); ``dense``: CD-l1(out.dense, gt).
        * ``denoise``: CD-l1(out.denoise_dense, target), target = the ``points_per_query`` nearest gt points
          of each denoising centre, pooled; **without** upstream's factor 0.5 (upstream's logged
          ``loss_denoised`` is 0.5 × this). Zero when ``out`` came from eval mode.
        * ``total`` = coarse + dense + 0.5 × denoise (upstream's loss_recon + loss_denoised)."""
        if gt.ndim != 3 or gt.shape[-1] != 3 or gt.shape[0] != out.dense.shape[0]:
            raise ValueError(f"gt must have shape (B={out.dense.shape[0]}, M, 3), got {tuple(gt.shape)}")
        gt = gt.to(out.dense.dtype)
        coarse = chamfer_l1_loss(out.coarse, gt)
        dense = chamfer_l1_loss(out.dense, gt)
        if out.denoise_coarse is None or out.denoise_dense is None:
            denoise = torch.zeros((), dtype=dense.dtype, device=dense.device)
        else:
            idx = knn_indices(self.config.points_per_query, gt, out.denoise_coarse)             # (B, D, S)
            target = gather_points(gt, idx).reshape(gt.shape[0], -1, 3)
            denoise = chamfer_l1_loss(out.denoise_dense, target)
        return {"coarse": coarse, "dense": dense, "denoise": denoise, "total": coarse + dense + 0.5 * denoise}


def build_completion_model(config: str | AdaPoinTrConfig, denoise_seed: int = 0) -> AdaPoinTr:
    """An untrained :class:`AdaPoinTr` from a config name (``"tiny"``, ``"paper"``) or an
    :class:`AdaPoinTrConfig`; weights come from torch's global RNG (seed it, or fork it, to reproduce)."""
    if isinstance(config, str):
        if config not in COMPLETION_CONFIGS:
            raise ValueError(f"unknown completion config {config!r}; choose one of {sorted(COMPLETION_CONFIGS)}")
        config = COMPLETION_CONFIGS[config]
    if not isinstance(config, AdaPoinTrConfig):
        raise TypeError(f"config must be a name or an AdaPoinTrConfig, got {type(config).__name__}")
    return AdaPoinTr(config, denoise_seed=denoise_seed)


def load_official_checkpoint(model: AdaPoinTr, checkpoint: str | Path | Mapping[str, Any]) -> None:
    """Load an official PoinTr/AdaPoinTr checkpoint into model, strictly: a path to ``ckpt-*.pth`` /
    ``AdaPoinTr_PCN.pth``, the dict it holds ({'base_model': state dict, 'optimizer', 'epoch', 'metrics',
    'best_metrics'}, or {'model': …}), or a bare state dict; DataParallel's ``module.`` prefix is stripped,
    as upstream ``load_model``.

    Files are read with ``torch.load(weights_only=True)`` (official checkpoints hold only tensors, dicts and
    Python numbers); a missing, corrupt or pickled-object file, or weights that do not fit the model, raise
    :class:`~sempnbv_cli.errors.InputError` with a one-line message. Shapes fit only the ``paper`` config (or
    one with the checkpoint's sizes); run it with ``query_ranking_grad=False`` and ``fps_skip_near_origin=True``
    to reproduce upstream outputs."""
    from sempnbv_cli.models.completion.checkpoint import extract_state_dict, load_weights
    from sempnbv_cli.models.weights import torch_load

    source = str(checkpoint) if isinstance(checkpoint, str | Path) else "checkpoint"
    data = torch_load(checkpoint) if isinstance(checkpoint, str | Path) else checkpoint
    load_weights(model, extract_state_dict(data, source), source)
