"""Plain data types (LabeledMesh, LabeledPoints) and point-cloud / mesh operations."""

from sempnbv_cli.geometry.backproject import backproject_depth, project_points
from sempnbv_cli.geometry.chamfer import chamfer_l1, chamfer_l1_loss, chamfer_l2, directed_l1, f_score
from sempnbv_cli.geometry.fps import farthest_point_sampling
from sempnbv_cli.geometry.ground import ground_plane_mesh
from sempnbv_cli.geometry.hpr import hidden_point_removal
from sempnbv_cli.geometry.pointsets import (
    concatenate_points,
    select_instance,
    select_points,
    select_semantic,
)
from sempnbv_cli.geometry.resample import interpolate_upsample_xyz, resample_to_n, upsample_points
from sempnbv_cli.geometry.surface_sampling import sample_surface, sample_surface_density
from sempnbv_cli.geometry.types import (
    BACKGROUND,
    FLOWER,
    LABEL_COLORS,
    LABEL_NAMES,
    LEAF,
    STEM,
    LabeledMesh,
    LabeledPoints,
)
from sempnbv_cli.geometry.voxels import (
    VoxelSet,
    count_unique_voxels,
    unique_voxel_keys,
    voxel_downsample,
    voxel_indices,
    voxel_keys,
)

__all__ = [
    "BACKGROUND", "FLOWER", "LABEL_COLORS", "LABEL_NAMES", "LEAF", "STEM",
    "LabeledMesh", "LabeledPoints",
    "VoxelSet", "backproject_depth", "concatenate_points", "count_unique_voxels", "farthest_point_sampling",
    "ground_plane_mesh", "interpolate_upsample_xyz", "project_points", "resample_to_n", "sample_surface",
    "sample_surface_density", "select_instance", "select_points", "select_semantic", "unique_voxel_keys",
    "upsample_points", "voxel_downsample", "voxel_indices", "voxel_keys",
    "chamfer_l1", "chamfer_l1_loss", "chamfer_l2", "directed_l1", "f_score",
    "hidden_point_removal",
]
