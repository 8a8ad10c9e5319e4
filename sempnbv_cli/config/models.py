"""Typed configs, one per stage. Field names carry units; validation messages say what is expected."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PlantsConfig(_Strict):
    """Plant library: which procedural models exist and how they are drawn."""

    library_seed: int = Field(0, ge=0, description="seed of the whole library; the paper split is at 0")
    sheet_px: int = Field(256, ge=64, le=1024, description="size of each contact-sheet tile, pixels")


class PotRange(_Strict):
    """Ranges from which each pot's geometry is drawn (metres)."""

    top_radius_m: tuple[float, float] = (0.08, 0.11)
    height_m: tuple[float, float] = (0.12, 0.20)
    taper: tuple[float, float] = Field((0.70, 0.85), description="bottom radius / top radius")

    @model_validator(mode="after")
    def _ordered(self) -> PotRange:
        for name in ("top_radius_m", "height_m", "taper"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi):
                raise ValueError(f"{name} must be an increasing pair of positive numbers, got {lo}, {hi}")
        if self.top_radius_m[1] > 0.125:
            raise ValueError("top_radius_m above 0.125 m: pots 0.60 m apart would be too crowded")
        return self


class ScenesConfig(_Strict):
    """Scene generation: a grid of potted plants on a black tarp (paper §III.A–B)."""

    n: int = Field(96, ge=1, le=100000, description="number of scenes")
    split: Literal["train", "test"] = Field("train", description="plant-model split to draw from")
    seed: int = Field(0, ge=0)
    rows: int = Field(6, ge=1, le=50)
    cols: int = Field(7, ge=1, le=50)
    spacing_m: float = Field(0.60, ge=0.3, le=3.0)
    max_offset_m: float = Field(0.03, ge=0.0, le=0.1, description="random xy shift of each pot")
    organs_fraction: float = Field(0.5, ge=0.0, le=1.0, description="share of scenes labelled by organ")
    pot: PotRange = PotRange()
    library_seed: int = Field(0, ge=0)
