"""Stereo matchers for the captures of episodes and sessions: SGBM or the network, followed by the per-pixel
filters that keep only trustworthy depth (`fusion.depth_filters`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from sempnbv_cli.config.nbv import StereoFilters
from sempnbv_cli.config.sgbm import SGBMConfig
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.fusion.depth_filters import trusted_disparity
from sempnbv_cli.models.stereo.predict_io import DEFAULT_STEREO_CKPT

#: A stereo matcher: (left (H,W,3) uint8, right (H,W,3) uint8) → left-view disparity (H,W) float px, NaN or
#: ≤ 0 where it has none.
DisparityFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def stereo_matcher(kind: str, fx_px: float, baseline_m: float, stereo_ckpt: str | None, device: str,
                   filters: StereoFilters | None = None, sgbm: SGBMConfig | None = None) -> DisparityFn:
    """The stereo matcher `sgbm` (OpenCV SGBM of `sgbm`, default SGBMConfig(), for this fx and baseline) or `net`
    (the network of stereo_ckpt), followed by the per-pixel `filters` (fusion.depth_filters) when given and
    enabled."""
    enabled = filters is not None and filters.enabled
    matcher = _raw_matcher(kind, fx_px, baseline_m, stereo_ckpt, device,
                           filters.net_max_spread_px if enabled else 0.0, sgbm or SGBMConfig())
    if not enabled:
        return matcher

    def filtered(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return trusted_disparity(matcher, left, right, filters.lr_max_diff_px, filters.flying_max_rel_step,
                                 filters.flying_radius_px)
    return filtered


def _raw_matcher(kind: str, fx_px: float, baseline_m: float, stereo_ckpt: str | None, device: str,
                 net_max_spread_px: float, sgbm_cfg: SGBMConfig) -> DisparityFn:
    """The matcher alone; the network drops its ambiguous pixels itself when `net_max_spread_px` > 0."""
    if kind == "sgbm":
        from sempnbv_cli.models.stereo.sgbm import sgbm_disparity

        def sgbm(left: np.ndarray, right: np.ndarray) -> np.ndarray:
            return sgbm_disparity(left, right, sgbm_cfg, fx_px=fx_px, baseline_m=baseline_m)
        return sgbm
    from sempnbv_cli.models.stereo.inference import load_stereo_predictor

    predictor = load_stereo_predictor(stereo_ckpt, device)
    if net_max_spread_px <= 0:
        return predictor.predict

    def confident(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        disparity, spread = predictor.predict_with_spread(left, right)
        return np.where(spread <= net_max_spread_px, disparity, np.nan).astype(np.float32)
    return confident


def stereo_checkpoint(stereo_ckpt: str | None, field: str) -> str:
    """The stereo checkpoint of config field `field` (its value `stereo_ckpt`), or the shipped
    `data/models/stereo_tiny.pt`; a ConfigError naming the field and the file if absent."""
    path = Path(stereo_ckpt) if stereo_ckpt else DEFAULT_STEREO_CKPT
    if not path.is_file():
        raise ConfigError(f"{field}: no stereo checkpoint at {path}; train one with "
                          "`make train-default-stereo` or pass --stereo-ckpt")
    return str(path)
