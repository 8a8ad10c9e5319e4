"""Typed per-stage configs, safe YAML loading and `--set` overrides."""

from sempnbv_cli.config.completion_train import CompletionTrainConfig
from sempnbv_cli.config.loader import load_stage_config, parse_set, read_yaml
from sempnbv_cli.config.models import (
    PAIR_CLASSES,
    RUN_FIELDS,
    CompletionRecipe,
    DatasetConfig,
    ExecutorFields,
    PairClass,
    PlantsConfig,
    PotRange,
    ScenesConfig,
    StereoRecipe,
    result_dump,
)

__all__ = [
    "PAIR_CLASSES", "RUN_FIELDS", "CompletionRecipe", "CompletionTrainConfig", "DatasetConfig", "ExecutorFields",
    "PairClass", "PlantsConfig", "PotRange", "ScenesConfig", "StereoRecipe",
    "load_stage_config", "parse_set", "read_yaml", "result_dump",
]
