"""Parameters of OpenCV's semi-global block matching (`models.stereo.sgbm`), the config of every stage that
matches with SGBM: `stereo predict` and `eval-stereo` (section `sgbm`), NBV episodes (`nbv.sgbm`) and robot
sessions (`fuse.sgbm`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator


class SGBMConfig(BaseModel):
    """Parameters of `cv2.StereoSGBM` plus the depth range that sets its disparity search."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    block_size: int = Field(5, ge=1, le=11, description="matching window side (odd), px; 3–5 keep stems thin")
    min_depth_m: float = Field(0.15, gt=0.0, le=10.0, description="closest depth to match when fx and baseline "
                               "are given: numDisparities = ceil16(fx·B / min_depth_m)")
    num_disparities: int = Field(64, ge=16, le=1024, description="disparity search range (a multiple of 16) "
                                 "used when fx or the baseline is not given, px")
    min_disparity: int = Field(0, ge=0, le=1024, description="smallest disparity searched, px")
    p1_per_channel_px2: int = Field(8, ge=0, description="P1 = this × 3 channels × block_size² (small jumps)")
    p2_per_channel_px2: int = Field(32, ge=1, description="P2 = this × 3 channels × block_size² (large jumps); "
                                    "must exceed the P1 factor")
    uniqueness_ratio_pct: int = Field(10, ge=0, le=100, description="best cost must beat the second best by "
                                      "this margin, %")
    speckle_window_size_px: int = Field(100, ge=0, description="blobs smaller than this many pixels whose "
                                        "disparity varies by at most speckle_range_px are removed; 0 disables")
    speckle_range_px: int = Field(2, ge=1, le=16, description="disparity variation inside a speckle blob, px")
    disp12_max_diff_px: int = Field(1, ge=-1, description="left-right consistency tolerance, px; < 0 disables")
    pre_filter_cap: int = Field(63, ge=1, le=63, description="clip of the prefiltered x-derivative")
    mode: Literal["sgbm", "hh", "3way", "hh4"] = Field(
        "hh", description="sgbm: 5 paths; hh: all 8 paths (best quality); 3way: fastest; hh4: 4 paths")
    pad_left: bool = Field(True, description="pad the images on the left by the search range so that the "
                           "left-most columns get matched too")

    @field_validator("block_size")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"block_size must be odd, got {v}")
        return v

    @field_validator("num_disparities")
    @classmethod
    def _multiple_of_16(cls, v: int) -> int:
        if v % 16:
            raise ValueError(f"num_disparities must be a multiple of 16, got {v}")
        return v

    @field_validator("p2_per_channel_px2")
    @classmethod
    def _p2_above_p1(cls, v: int, info) -> int:
        p1 = info.data.get("p1_per_channel_px2")
        if p1 is not None and v <= p1:
            raise ValueError(f"must exceed p1_per_channel_px2 = {p1} (OpenCV needs P2 > P1), got {v}")
        return v
