"""Selecting and combining labelled point clouds (LabeledPoints)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sempnbv_cli.geometry.types import LabeledPoints


def even_indices(n: int, m: int) -> np.ndarray:
    """m evenly spread indices (m,) int64 of 0 … n−1, first and last included; all n of them when n ≤ m. Where a
    stage keeps a fixed share of rows or points, so that what it keeps covers the whole range deterministically."""
    return np.arange(n, dtype=np.int64) if n <= m else np.linspace(0, n - 1, m).round().astype(np.int64)


def select_points(points: LabeledPoints, index: np.ndarray) -> LabeledPoints:
    """The subset given by a boolean mask (N,) or an integer index array."""
    rgb = points.rgb[index] if points.rgb is not None else None
    return LabeledPoints(points.xyz[index], points.semantic[index], points.instance[index], rgb)


def select_instance(points: LabeledPoints, instance_id: int | Sequence[int]) -> LabeledPoints:
    """The points of one plant (or several) by instance id: target-plant extraction."""
    ids = np.atleast_1d(np.asarray(instance_id))
    mask = points.instance == ids[0] if len(ids) == 1 else np.isin(points.instance, ids)
    return select_points(points, mask)


def select_semantic(points: LabeledPoints, labels: int | Sequence[int]) -> LabeledPoints:
    """The points whose semantic label is in `labels`."""
    return select_points(points, np.isin(points.semantic, np.atleast_1d(np.asarray(labels))))


def concatenate_points(clouds: Sequence[LabeledPoints]) -> LabeledPoints:
    """Stack clouds; rgb is kept only if every cloud has it."""
    if not clouds:
        return LabeledPoints(np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    rgb = (np.concatenate([c.rgb for c in clouds]) if all(c.rgb is not None for c in clouds) else None)
    return LabeledPoints(np.concatenate([c.xyz for c in clouds]), np.concatenate([c.semantic for c in clouds]),
                         np.concatenate([c.instance for c in clouds]), rgb)
