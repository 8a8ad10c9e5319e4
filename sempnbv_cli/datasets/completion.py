"""Completion pairs (paper §III.B): eight partial clouds of one plant (class) and its complete cloud.

The complete cloud is the concatenation of the partials, voxel-downsampled, then farthest-point-downsampled
or linear-interpolation-upsampled to exactly 16,384 points; partials are FPS-downsampled to 2,000 when
larger and discarded below 200 points; a pair is translated by one random offset inside a 10 cm box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sempnbv_cli.config.models import CompletionRecipe
from sempnbv_cli.geometry.fps import farthest_point_sampling
from sempnbv_cli.geometry.pointsets import concatenate_points, select_points
from sempnbv_cli.geometry.resample import resample_to_n
from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM, LabeledPoints
from sempnbv_cli.geometry.voxels import voxel_downsample

PARTIALS_PER_PAIR = 8
#: Which semantic labels each pair class keeps.
CLASS_LABELS = {"whole": (STEM, LEAF, FLOWER), "stem": (STEM,), "leaf": (LEAF,), "flower": (FLOWER,)}


@dataclass
class CompletionPair:
    """One training pair, already translated by `offset` (3,) m from the plant's centre.

    complete (N,3) float32, complete_semantic (N,) uint8; partial (8,P,3) float32 zero-padded,
    partial_semantic (8,P) uint8, partial_count (8,) int32 valid points per partial."""

    cls: str
    complete: np.ndarray
    complete_semantic: np.ndarray
    partial: np.ndarray
    partial_semantic: np.ndarray
    partial_count: np.ndarray
    offset: np.ndarray
    centre_world: np.ndarray


def class_points(points: LabeledPoints, cls: str) -> LabeledPoints:
    """The points of a pair class (whole plant, or one organ)."""
    return select_points(points, np.isin(points.semantic, CLASS_LABELS[cls]))


#: FPS runs on at most this many times the target count; coarser voxels get a large cloud there first.
MAX_FPS_INPUT_RATIO = 1.5


def downsample_complete(points: LabeledPoints, recipe: CompletionRecipe) -> LabeledPoints:
    """Voxel-downsample the concatenated partials at `complete_voxel_m`; if that still leaves more than
    1.5 × the target count, once more with voxels grown by √(count / (1.5 × target)) (point count on a
    surface falls with the voxel area), so that the FPS after it stays cheap."""
    out = voxel_downsample(points, recipe.complete_voxel_m)
    limit = MAX_FPS_INPUT_RATIO * recipe.complete_points
    if len(out) > limit:
        out = voxel_downsample(points, recipe.complete_voxel_m * float(np.sqrt(len(out) / limit)))
    return out


def make_pairs(views: list[LabeledPoints], cls: str, recipe: CompletionRecipe, rng: np.random.Generator
               ) -> list[CompletionPair]:
    """The pairs of class `cls` from one plant's per-view clouds (world frame, target plant only): the views
    with at least `min_partial_points` points of that class, in order, taken in groups of 8; at most
    `pairs_per_plant` pairs, fewer when there are not enough such views."""
    partials = [p for p in (class_points(v, cls) for v in views) if len(p) >= recipe.min_partial_points]
    n = min(recipe.pairs_per_plant, len(partials) // PARTIALS_PER_PAIR)
    return [make_pair(partials[g * PARTIALS_PER_PAIR:(g + 1) * PARTIALS_PER_PAIR], cls, recipe, rng)
            for g in range(n)]


def make_pair(partials: list[LabeledPoints], cls: str, recipe: CompletionRecipe, rng: np.random.Generator
              ) -> CompletionPair:
    """One pair from exactly 8 partial clouds of one class: the complete cloud is their concatenation,
    voxel-downsampled and brought to `complete_points`; partials are FPS-downsampled to `partial_points`."""
    if len(partials) != PARTIALS_PER_PAIR:
        raise ValueError(f"a pair needs {PARTIALS_PER_PAIR} partials, got {len(partials)}")
    complete = downsample_complete(concatenate_points(partials), recipe)
    complete = resample_to_n(complete, recipe.complete_points, rng)
    lo, hi = complete.xyz.min(axis=0), complete.xyz.max(axis=0)
    centre = 0.5 * (lo.astype(np.float64) + hi)
    offset = rng.uniform(-0.5, 0.5, 3) * recipe.offset_box_m
    shift = (offset - centre).astype(np.float32)
    P = recipe.partial_points
    part_xyz = np.zeros((PARTIALS_PER_PAIR, P, 3), np.float32)
    part_sem = np.zeros((PARTIALS_PER_PAIR, P), np.uint8)
    counts = np.zeros(PARTIALS_PER_PAIR, np.int32)
    for i, p in enumerate(partials):
        if len(p) > P:
            p = select_points(p, farthest_point_sampling(p.xyz, P))
        counts[i] = len(p)
        part_xyz[i, : len(p)] = p.xyz + shift
        part_sem[i, : len(p)] = p.semantic
    return CompletionPair(cls, complete.xyz + shift, complete.semantic, part_xyz, part_sem, counts,
                          offset.astype(np.float32), centre.astype(np.float32))
