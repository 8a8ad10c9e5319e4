"""Stereo pairs: left/right RGB with ground-truth left-view disparity fx·B/z, its valid mask and the left
view's organ labels (so that metrics can be restricted to plant pixels)."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.render.frame import RenderedFrame


def stereo_sample(frame: RenderedFrame, max_disparity_px: float) -> dict[str, np.ndarray]:
    """left/right (H,W,3) uint8, disparity (H,W) float32 px (0 where invalid), valid (H,W) bool with
    valid = 0 < disparity < max_disparity_px (depth beyond the 1.5 m truncation has no ground truth), and
    semantic (H,W) uint8 of the left view (0 background/pot, 1 stem, 2 leaf, 3 flower)."""
    if frame.rgb_left is None or frame.rgb_right is None:
        raise ValueError("stereo_sample needs a frame rendered with rgb=True")
    disparity = frame.disparity_px().astype(np.float32)
    valid = (disparity > 0) & (disparity < max_disparity_px)
    disparity[~valid] = 0.0
    return {"left": frame.rgb_left, "right": frame.rgb_right, "disparity": disparity, "valid": valid,
            "semantic": frame.semantic.astype(np.uint8)}
