"""Typed per-stage configs, safe YAML loading and `--set` overrides."""

from sempnbv_cli.config.completion_train import CompletionTrainConfig
from sempnbv_cli.config.loader import load_stage_config, parse_set, read_yaml
from sempnbv_cli.config.models import (
    CompletionRecipe,
    DatasetConfig,
    PlantsConfig,
    PotRange,
    ScenesConfig,
    StereoRecipe,
)

__all__ = [
    "CompletionRecipe", "CompletionTrainConfig", "DatasetConfig", "PlantsConfig", "PotRange", "ScenesConfig",
    "StereoRecipe",
    "load_stage_config", "parse_set", "read_yaml",
]
