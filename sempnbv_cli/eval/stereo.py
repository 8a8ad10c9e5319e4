"""Stereo disparity metrics of the paper's Table II (docs/stereo.md, Table II): Bad-x rates and EPE.

Per image, the evaluated pixels are those with a finite ground truth 0 < gt < max_disparity_px (OpenStereo's
mask), optionally intersected with the dataset's `valid` mask and a caller mask (e.g. plant pixels). A missing
prediction (non-finite or ≤ 0, such as an SGBM hole) is scored as a prediction of 0 px, i.e. an error of |gt|,
so that a sparse method cannot look better by leaving hard pixels out; `density_pct` says how many pixels had a
prediction. Bad-x is the percentage of evaluated pixels with |pred − gt| > x. Aggregation over a data set is
per image, then the mean over images (`mean_metrics`), as OpenStereo and the Middlebury/ETH3D evaluations do.
"""

from __future__ import annotations

import math

import numpy as np

#: Bad-x thresholds of the paper's Table II, px.
BAD_THRESHOLDS_PX = (0.5, 2.0, 4.0, 5.0)
#: IGEV's disparity cap: ground truth at or beyond it is not evaluated, px.
MAX_DISPARITY_PX = 192.0


def bad_key(threshold_px: float) -> str:
    """Metric key of a Bad-x threshold: 0.5 → 'bad_0.5', 2 → 'bad_2.0'."""
    return f"bad_{float(threshold_px)}"


def stereo_metrics(pred_px: np.ndarray, gt_px: np.ndarray, valid: np.ndarray | None = None,
                   max_disparity_px: float = MAX_DISPARITY_PX,
                   thresholds_px: tuple[float, ...] = BAD_THRESHOLDS_PX,
                   mask: np.ndarray | None = None) -> dict[str, float]:
    """Metrics of one image. pred_px, gt_px (H,W) float left-view disparity, px; valid, mask (H,W) bool or None.

    Returns {"bad_<x>": % of evaluated pixels with |e| > x, "epe_px": mean |e|, "density_pct": % of evaluated
    pixels with a prediction, "n_px": number of evaluated pixels}; all NaN (n_px 0) when no pixel is evaluated.
    """
    pred = np.asarray(pred_px, dtype=np.float64)
    gt = np.asarray(gt_px, dtype=np.float64)
    if pred.shape != gt.shape or gt.ndim != 2:
        raise ValueError(f"stereo_metrics: prediction {pred.shape} and ground truth {gt.shape} must be the "
                         "same (H, W) shape")
    with np.errstate(invalid="ignore"):
        evaluated = np.isfinite(gt) & (gt > 0) & (gt < max_disparity_px)
    for name, extra in (("valid", valid), ("mask", mask)):
        if extra is not None:
            extra = np.asarray(extra, dtype=bool)
            if extra.shape != gt.shape:
                raise ValueError(f"stereo_metrics: {name} {extra.shape} must have the disparity shape {gt.shape}")
            evaluated &= extra
    n = int(evaluated.sum())
    keys = [bad_key(x) for x in thresholds_px]
    if n == 0:
        return {**{k: math.nan for k in keys}, "epe_px": math.nan, "density_pct": math.nan, "n_px": 0}
    p, g = pred[evaluated], gt[evaluated]
    with np.errstate(invalid="ignore"):
        predicted = np.isfinite(p) & (p > 0)
    err = np.abs(np.where(predicted, p, 0.0) - g)
    out = {k: 100.0 * float(np.count_nonzero(err > x)) / n for k, x in zip(keys, thresholds_px)}
    out["epe_px"] = float(err.mean())
    out["density_pct"] = 100.0 * float(np.count_nonzero(predicted)) / n
    out["n_px"] = n
    return out


def mean_metrics(per_image: list[dict]) -> dict[str, float]:
    """Mean of per-image metrics over the images with n_px > 0 (per image, then mean).

    "n_px" becomes the total of evaluated pixels and "n_images" the number of images averaged; with no such
    image every other value is NaN (the default keys when the list is empty)."""
    used = [m for m in per_image if m.get("n_px", 0) > 0]
    default = [bad_key(x) for x in BAD_THRESHOLDS_PX] + ["epe_px", "density_pct"]
    keys = [k for k in per_image[0] if k != "n_px"] if per_image else default
    if not used:
        return {**{k: math.nan for k in keys}, "n_px": 0, "n_images": 0}
    out = {k: float(np.mean([m[k] for m in used])) for k in keys}
    out["n_px"] = int(sum(m["n_px"] for m in used))
    out["n_images"] = len(used)
    return out
