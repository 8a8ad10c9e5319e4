"""Typed configs, one per stage. Field names carry units; validation messages say what is expected."""

from __future__ import annotations

from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

#: The completion pair classes: the whole plant, then its organs in label order (stem 1, leaf 2, flower 3).
PairClass = Literal["whole", "stem", "leaf", "flower"]
PAIR_CLASSES: tuple[str, ...] = get_args(PairClass)

#: Fields that say where and how a stage runs, never what it computes: result hashes leave them out, so a
#: run resumed with another --workers or --executor keeps what was done.
RUN_FIELDS = ("device", "threads", "workers", "executor", "address", "retries")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def result_dump(cfg: BaseModel) -> dict[str, Any]:
    """`cfg` as JSON-able data without its `RUN_FIELDS`: what a result hash covers."""
    return cfg.model_dump(mode="json", exclude=set(RUN_FIELDS) & set(type(cfg).model_fields))


class ExecutorFields(_Strict):
    """Run-level fields of a stage whose units (scenes, shards, episodes) run in parallel processes."""

    workers: int = Field(0, ge=0, le=256, description="parallel processes, one unit (scene, shard) each; "
                         "0 = all cores")
    executor: Literal["local", "dask"] = Field(
        "local", description="where the units run: local (processes of this machine) or dask (a Dask cluster: "
        "address, or a local one of workers processes); the files are identical")
    address: str | None = Field(None, description="Dask scheduler tcp://HOST:PORT for executor dask; its "
                                "workers must see the output folder and the plant cache at the same paths")
    retries: int = Field(2, ge=0, le=10, description="re-runs of a failed unit before the stage reports it")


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
    seed: int = Field(0, ge=0, description="random seed of the scenes' plants, yaw and offsets")
    rows: int = Field(6, ge=1, le=50)
    cols: int = Field(7, ge=1, le=50)
    spacing_m: float = Field(0.60, ge=0.3, le=3.0)
    max_offset_m: float = Field(0.03, ge=0.0, le=0.1, description="random xy shift of each pot")
    organs_fraction: float = Field(0.5, ge=0.0, le=1.0, description="share of scenes labelled by organ")
    pot: PotRange = PotRange()
    library_seed: int = Field(0, ge=0)


class CompletionRecipe(_Strict):
    """Partial/complete pairs (paper §III.B)."""

    views_per_plant: int = Field(12, ge=8, le=128, description="random views rendered per plant; consecutive "
                                 "groups of 8 with enough points of a class make that class's pairs")
    pairs_per_plant: int = Field(1, ge=1, le=16, description="pairs per plant and class (the paper's 15,349 "
                                 "pairs from 96 × 42 plants are about two per plant)")
    min_partial_points: int = Field(200, ge=1, description="partials with fewer points are discarded")
    partial_points: int = Field(2000, ge=100, description="partials are FPS-downsampled to this")
    complete_points: int = Field(16384, ge=1024, description="complete clouds have exactly this many points")
    complete_voxel_m: float = Field(0.002, gt=0, le=0.02, description="voxel downsampling before FPS")
    offset_box_m: float = Field(0.10, ge=0, le=1.0, description="side of the random-translation box")
    classes: tuple[PairClass, ...] = Field(PAIR_CLASSES, description="pair classes to build (organ classes "
                                           "only in scenes labelled by organ)")

    @model_validator(mode="after")
    def _enough_views(self) -> CompletionRecipe:
        if self.views_per_plant < 8 * self.pairs_per_plant:
            raise ValueError(f"views_per_plant must be at least 8 × pairs_per_plant = {8 * self.pairs_per_plant}")
        return self


class StereoRecipe(_Strict):
    """Stereo pairs: left/right RGB and ground-truth disparity of random dataset views."""

    pairs_per_scene: int = Field(12, ge=0, le=10000, description="stereo captures per scene")
    test_fraction: float = Field(0.10, ge=0.0, lt=1.0)
    max_disparity_px: float = Field(192.0, gt=0, description="valid = 0 < GT disparity < this")


class DatasetConfig(ExecutorFields):
    """The data factory: scenes → renders → completion pairs and stereo pairs."""

    seed: int = Field(0, ge=0, description="seed of the dataset's views and pairs")
    kinds: tuple[Literal["completion", "stereo"], ...] = Field(("completion", "stereo"),
                                                               description="which datasets to build")
    camera: Literal["rpi-cam3-wide", "authors-ue5"] = "rpi-cam3-wide"
    width_px: int | None = Field(None, ge=32, le=4608, description="image width (default: the preset's)")
    height_px: int | None = Field(None, ge=32, le=2592)
    view_radius_m: float = Field(0.40, gt=0.05, le=2.0, description="camera distance from the plant centre")
    aim_cube_m: float = Field(0.10, ge=0, le=1.0, description="cameras aim at a random point of this cube")
    model_splits: tuple[float, float, float] = Field((0.70, 0.15, 0.15),
                                                     description="train/val/test shares of the plant models")
    completion: CompletionRecipe = CompletionRecipe()
    stereo: StereoRecipe = StereoRecipe()

    @model_validator(mode="after")
    def _splits_sum_to_one(self) -> DatasetConfig:
        if abs(sum(self.model_splits) - 1.0) > 1e-6 or min(self.model_splits) < 0:
            raise ValueError(f"model_splits must be three non-negative shares summing to 1, got {self.model_splits}")
        if not self.kinds:
            raise ValueError("kinds must name completion, stereo or both")
        return self
