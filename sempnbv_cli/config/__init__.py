"""Typed per-stage configs, safe YAML loading and `--set` overrides."""

from sempnbv_cli.config.loader import load_stage_config, parse_set, read_yaml
from sempnbv_cli.config.models import (
    CompletionRecipe,
    DatasetConfig,
    PlantsConfig,
    PotRange,
    ScenesConfig,
    StereoRecipe,
)
from sempnbv_cli.config.training import CompletionTrainConfig

__all__ = [
    "CompletionRecipe", "CompletionTrainConfig", "DatasetConfig", "PlantsConfig", "PotRange", "ScenesConfig",
    "StereoRecipe",
    "load_stage_config", "parse_set", "read_yaml",
]
