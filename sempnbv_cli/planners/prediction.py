"""Completion input and predicted-new points P_n of the predictive planners (docs/planners.md, WholeNBV).

Input pipeline (the authors' `PredictPointCloud`): voxel-downsample at 2.5 mm, keep points with at least 4
other points within 2.5 cm, FPS to 2,000 points → P_i; `Completer.predict(P_i)` → P_p (16,384 points).
P_n (`pred_filter`): a predicted point is new if its distance to P_i exceeds the distance to its nearest
other predicted point by more than the margin (2 mm): the paper's Nearest(p, P_p) < Nearest(p, P_i) with a
margin; then points without another P_n point within 1.5 cm are dropped, and P_n is voxelised at 1 mm.
Voxel grids are the project's world-anchored ones (`geometry.voxels`), not Open3D's min-bound-anchored grid.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.geometry.fps import farthest_point_sampling
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import voxel_downsample, voxel_keys

#: Voxel size of the completion input (authors: 2.5 mm).
INPUT_VOXEL_M = 0.0025
#: Radius outlier removal of the input: at least this many other points within INPUT_OUTLIER_RADIUS_M (the
#: authors' Open3D `RemoveRadiusOutliers(4, 0.025)`, whose count includes the point itself and must exceed 4).
INPUT_OUTLIER_NEIGHBOURS = 4
INPUT_OUTLIER_RADIUS_M = 0.025
#: Completion inputs are FPS-reduced to this many points (paper §III.B).
MAX_INPUT_POINTS = 2000
#: Radius outlier removal of P_n: Open3D tensor `remove_radius_outliers(2, 0.015)`, whose count of 2
#: includes the point itself, i.e. at least one other P_n point within 1.5 cm.
PN_OUTLIER_NEIGHBOURS = 1
PN_OUTLIER_RADIUS_M = 0.015


def radius_outlier_mask(points_xyz: np.ndarray, min_neighbours: int, radius_m: float) -> np.ndarray:
    """(N,) bool: does each point have at least `min_neighbours` *other* points within `radius_m`?

    Open3D's legacy `remove_radius_outlier(nb_points=k, radius)` keeps the points with `k` others, the tensor
    API's `remove_radius_outliers(nb_points=k, radius)` those with `k − 1` others (its count includes the point)."""
    xyz = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    if len(xyz) <= min_neighbours:
        return np.zeros(len(xyz), dtype=bool)
    if min_neighbours <= 0:
        return np.ones(len(xyz), dtype=bool)
    # two points in one cube of side radius/√3 lie within the radius, so a point whose cube holds more than
    # min_neighbours points passes; only the others need the k-NN query (the k-th nearest other point within
    # the radius ⇔ at least k others), against the points of their cube and its 26 neighbours
    _, cell, count = np.unique(voxel_keys(xyz, radius_m / np.sqrt(3.0) * (1 - 1e-9)), return_inverse=True,
                               return_counts=True)
    keep = count[cell] > min_neighbours
    doubt = np.flatnonzero(~keep)
    if len(doubt):
        near = cKDTree(xyz).query(xyz[doubt], k=min_neighbours + 1)[0]
        keep[doubt] = near[:, min_neighbours] <= radius_m
    return keep


def voxel_downsample_xyz(points_xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point (the centroid) per occupied world-anchored voxel: (N,3) → (M,3) float64."""
    xyz = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    if len(xyz) == 0:
        return np.zeros((0, 3))
    n = len(xyz)
    pts = LabeledPoints(xyz, np.zeros(n, np.uint8), np.zeros(n, np.uint16))
    return voxel_downsample(pts, voxel_m, label_mode="first").xyz.astype(np.float64)


def completion_input(points_xyz: np.ndarray) -> np.ndarray:
    """P_i: the observed cloud (N,3) m → voxelised at 2.5 mm, radius-outlier-filtered, FPS to ≤ 2,000 points;
    (M,3) float64, possibly empty."""
    xyz = voxel_downsample_xyz(points_xyz, INPUT_VOXEL_M)
    xyz = xyz[radius_outlier_mask(xyz, INPUT_OUTLIER_NEIGHBOURS, INPUT_OUTLIER_RADIUS_M)]
    if len(xyz) > MAX_INPUT_POINTS:
        xyz = xyz[farthest_point_sampling(xyz, MAX_INPUT_POINTS)]
    return xyz


def predict_complete(completer: Any, input_xyz: np.ndarray, organ: int | None = None) -> np.ndarray:
    """P_p = completer.predict(P_i, organ) as (K,3) float64 m (world frame); `organ` (1 stem, 2 leaf, 3 flower)
    when P_i is one organ's cloud, None for the whole plant."""
    pred = completer.predict(np.asarray(input_xyz, dtype=np.float64), organ=organ)
    return np.asarray(pred, dtype=np.float64).reshape(-1, 3)


def new_point_mask(pred_xyz: np.ndarray, input_xyz: np.ndarray, margin_m: float) -> np.ndarray:
    """(K,) bool: predicted points p with Nearest(p, P_i) > Nearest(p, P_p∖{p}) + margin_m."""
    pred = np.asarray(pred_xyz, dtype=np.float64).reshape(-1, 3)
    inp = np.asarray(input_xyz, dtype=np.float64).reshape(-1, 3)
    if len(pred) == 0:
        return np.zeros(0, dtype=bool)
    if len(inp) == 0:
        return np.ones(len(pred), dtype=bool)
    d_input = cKDTree(inp).query(pred, k=1)[0]
    if len(pred) == 1:
        return d_input > margin_m
    d_pred = cKDTree(pred).query(pred, k=2)[0][:, 1]      # nearest *other* predicted point
    return d_input > d_pred + margin_m


def predicted_new_points(pred_xyz: np.ndarray, input_xyz: np.ndarray, margin_m: float,
                         voxel_m: float) -> np.ndarray:
    """P_n (M,3) float64: the new-point rule with `margin_m`, radius outlier removal (one other P_n point
    within 1.5 cm), then voxelised at `voxel_m`."""
    pred = np.asarray(pred_xyz, dtype=np.float64).reshape(-1, 3)
    pn = pred[new_point_mask(pred, input_xyz, margin_m)]
    pn = pn[radius_outlier_mask(pn, PN_OUTLIER_NEIGHBOURS, PN_OUTLIER_RADIUS_M)]
    return voxel_downsample_xyz(pn, voxel_m)
