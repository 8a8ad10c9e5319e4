"""Typed per-stage configs, safe YAML loading and `--set` overrides."""

from sempnbv_cli.config.loader import load_stage_config, parse_set, read_yaml
from sempnbv_cli.config.models import PlantsConfig, PotRange, ScenesConfig

__all__ = ["PlantsConfig", "PotRange", "ScenesConfig", "load_stage_config", "parse_set", "read_yaml"]
