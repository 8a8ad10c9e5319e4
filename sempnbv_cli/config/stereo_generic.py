"""Typed config of the generic procedural stereo set (`stereo_generic` section): our SceneFlow stand-in for
pre-training stereo networks before the plant pairs."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from sempnbv_cli.config.models import ExecutorFields


class StereoGenericRecipe(ExecutorFields):
    """Random textured shapes (rectangles and thin strips, ellipses, boxes, spheres) in front of a textured
    background plane, ray-cast exactly as a rectified pair with the plant set's camera and baseline; the
    run-level fields say where its shards were built."""

    pairs: int = Field(500, ge=1, le=1_000_000, description="number of stereo pairs")
    test_fraction: float = Field(0.10, ge=0.0, lt=1.0, description="share of pairs in the test split")
    seed: int = Field(0, ge=0, description="pair i is drawn from a generator seeded with (seed, i)")
    camera: Literal["rpi-cam3-wide", "authors-ue5"] = Field("rpi-cam3-wide", description="intrinsics preset")
    width_px: int = Field(480, ge=32, le=4608, description="image width, px")
    height_px: int = Field(270, ge=32, le=2592, description="image height, px")
    min_depth_m: float = Field(0.15, gt=0.01, le=5.0, description="no surface is closer than this, m")
    max_depth_m: float = Field(1.5, gt=0.05, le=20.0, description="depth truncation: farther pixels have no "
                               "ground truth (valid = False), as in the plant set, m")
    object_depth_m: tuple[float, float] = Field((0.17, 1.0), description="range of shape-centre depths, drawn "
                                                "uniformly in inverse depth (i.e. in disparity), m")
    background_depth_m: tuple[float, float] = Field((0.5, 1.4), description="depth of the background plane "
                                                    "on the optical axis, m")
    background_tilt_deg: float = Field(25.0, ge=0.0, le=60.0, description="largest tilt of the background "
                                       "plane from fronto-parallel, degrees")
    shapes: tuple[int, int] = Field((4, 12), description="number of foreground shapes per pair (inclusive)")
    shape_radius_frac: tuple[float, float] = Field((0.03, 0.22), description="apparent shape radius as a "
                                                   "fraction of the image width")
    feature_px: tuple[float, float] = Field((1.5, 12.0), description="texture feature size in pixels at the "
                                            "shape's depth (scale-aware, so texture is resolvable)")
    noise_sigma: float = Field(2.0, ge=0.0, le=50.0, description="Gaussian sensor noise per image, 0–255 units")
    max_disparity_px: float = Field(192.0, gt=0, description="valid = 0 < GT disparity < this")
    shard_pairs: int = Field(32, ge=1, le=10000, description="pairs per resumable shard")

    @model_validator(mode="after")
    def _ranges(self) -> StereoGenericRecipe:
        for name in ("object_depth_m", "background_depth_m", "shape_radius_frac", "feature_px"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"{name} must be an increasing pair of positive numbers, got {lo}, {hi}")
        if not 0 <= self.shapes[0] <= self.shapes[1]:
            raise ValueError(f"shapes must be an increasing pair of counts ≥ 0, got {self.shapes}")
        if self.object_depth_m[0] <= self.min_depth_m:
            raise ValueError(f"object_depth_m starts at {self.object_depth_m[0]} m, which must exceed "
                             f"min_depth_m = {self.min_depth_m}")
        if not (self.min_depth_m < self.background_depth_m[0] and self.background_depth_m[1] <= self.max_depth_m):
            raise ValueError(f"background_depth_m must lie in (min_depth_m, max_depth_m] = "
                             f"({self.min_depth_m}, {self.max_depth_m}]")
        return self
