"""Per-pixel filters that keep only trustworthy stereo depth (docs/stereo.md, trustworthy fusion).

Pure array functions, vectorised (numpy / OpenCV), used by the NBV capture on stereo depth only:
- left-right consistency: a left-view disparity survives where the right view's disparity at the matched
  column agrees within a tolerance (`right_view_disparity` gets the right view from any left-view matcher by
  mirroring the pair);
- flying pixels: depth that jumps relative to its neighbours (a mixed foreground / background estimate at a
  discontinuity) is dropped.
A disparity or depth of 0 or NaN means "no measurement" throughout.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np


def _valid(a: np.ndarray) -> np.ndarray:
    return np.isfinite(a) & (a > 0)


def right_view_disparity(disparity_fn: Callable[[np.ndarray, np.ndarray], np.ndarray], left_u8: np.ndarray,
                         right_u8: np.ndarray) -> np.ndarray:
    """Right-view disparity (H,W) float32 px of a rectified pair (H,W,3) uint8, from a left-view matcher.

    Mirroring both images swaps the roles: in the mirrored pair the right image is the left one (its points
    lie at larger columns), so matcher(mirror(right), mirror(left)) mirrored back is the disparity of each
    right-image pixel: the point at right column x is at left column x + d."""
    flipped = disparity_fn(np.ascontiguousarray(right_u8[:, ::-1]), np.ascontiguousarray(left_u8[:, ::-1]))
    return np.ascontiguousarray(np.asarray(flipped, np.float32)[:, ::-1])


def left_right_consistent(disparity_left_px: np.ndarray, disparity_right_px: np.ndarray,
                          max_diff_px: float) -> np.ndarray:
    """Mask (H,W) bool of left-view disparities (H,W) float px confirmed by the right view (H,W) float px.

    The left pixel (y, x) with disparity d matches the right pixel (y, round(x − d)); it is consistent where
    that column is inside the image, the right disparity there is valid and |d − d_right| ≤ max_diff_px."""
    dl = np.asarray(disparity_left_px, np.float32)
    dr = np.asarray(disparity_right_px, np.float32)
    h, w = dl.shape
    ok = _valid(dl)
    xr = np.rint(np.arange(w, dtype=np.float32)[None, :] - np.where(ok, dl, 0.0)).astype(np.int64)
    inside = ok & (xr >= 0) & (xr < w)
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    d_match = dr[rows, np.clip(xr, 0, w - 1)]
    return inside & _valid(d_match) & (np.abs(dl - d_match) <= np.float32(max_diff_px))


def not_flying(depth_m: np.ndarray, max_rel_step: float, radius_px: int = 1) -> np.ndarray:
    """Mask (H,W) bool of valid depths (H,W) float m that are not flying pixels.

    A pixel is flying when some valid neighbour within a (2·radius_px+1)² window is nearer or farther by more
    than max_rel_step × its own depth: both sides of a depth discontinuity lose a rim of radius_px pixels,
    which drops the mixed estimates in between. Neighbours without depth are ignored (a hole is no step)."""
    z = np.asarray(depth_m, np.float32)
    ok = _valid(z)
    kernel = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    z_max = cv2.dilate(np.where(ok, z, 0.0).astype(np.float32), kernel, borderType=cv2.BORDER_REPLICATE)
    z_min = cv2.erode(np.where(ok, z, np.inf).astype(np.float32), kernel, borderType=cv2.BORDER_REPLICATE)
    step = np.float32(max_rel_step) * np.where(ok, z, 0.0)
    return ok & (z_max - z <= step) & (z - z_min <= step)


def trusted_disparity(disparity_fn: Callable[[np.ndarray, np.ndarray], np.ndarray], left_u8: np.ndarray,
                      right_u8: np.ndarray, lr_max_diff_px: float = 0.0, flying_max_rel_step: float = 0.0,
                      flying_radius_px: int = 1) -> np.ndarray:
    """Left-view disparity (H,W) float32 px of a pair (H,W,3) uint8 from `disparity_fn`, NaN where a filter
    rejects it: left-right consistency (lr_max_diff_px > 0) and then flying pixels (flying_max_rel_step > 0).
    The flying-pixel test runs on 1/d, which has the same relative steps as depth = fx·B/d."""
    disparity = np.asarray(disparity_fn(left_u8, right_u8), np.float32).copy()
    disparity[~_valid(disparity)] = np.nan
    if lr_max_diff_px > 0:
        right = right_view_disparity(disparity_fn, left_u8, right_u8)
        disparity[~left_right_consistent(disparity, right, lr_max_diff_px)] = np.nan
    if flying_max_rel_step > 0:
        inverse = np.where(_valid(disparity), 1.0 / np.where(_valid(disparity), disparity, 1.0), 0.0)
        disparity[~not_flying(inverse, flying_max_rel_step, flying_radius_px)] = np.nan
    return disparity
