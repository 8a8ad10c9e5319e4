"""Metrics: reconstruction metrics of NBV episodes (world-anchored observed voxels, GT coverage, efficiency;
`coverage`), the oracle's upper bounds (`bounds`), stereo disparity metrics (`stereo`) and the report
summaries (`summary`)."""

from sempnbv_cli.eval.bounds import GREEDY_RATIO, greedy_bound, online_bound
from sempnbv_cli.eval.coverage import METRIC_VOXELS_M, CoverageTracker, evaluate_views, voxel_suffix
from sempnbv_cli.eval.summary import (
    MeanCI,
    equivalent_views,
    improvement_pct,
    mean_ci,
    mean_efficiency,
    mean_improvement_pct,
)

__all__ = [
    "GREEDY_RATIO",
    "METRIC_VOXELS_M",
    "CoverageTracker",
    "MeanCI",
    "equivalent_views",
    "evaluate_views",
    "greedy_bound",
    "improvement_pct",
    "mean_ci",
    "mean_efficiency",
    "mean_improvement_pct",
    "online_bound",
    "voxel_suffix",
]
