"""Camera intrinsics presets, the stereo rig, look-at poses and view samplers (hemisphere, grids)."""

from sempnbv_cli.sensors.intrinsics import (
    INTRINSICS_PRESETS,
    CameraIntrinsics,
    authors_ue5,
    intrinsics_preset,
    rpi_cam3_wide,
)
from sempnbv_cli.sensors.poses import (
    camera_centre,
    extrinsic_from_pose,
    invert_rigid,
    look_at,
    look_at_batch,
    optical_axis,
)
from sempnbv_cli.sensors.samplers import (
    AIM_CUBE_M,
    VIEW_RADIUS_M,
    hemisphere_grid,
    hemisphere_grid_poses,
    sample_dataset_views,
    sample_hemisphere_points,
    spherical_to_cartesian,
    top_down_pose,
)
from sempnbv_cli.sensors.stereo import (
    DEPTH_TRUNCATION_M,
    STEREO_BASELINE_M,
    StereoRig,
    depth_from_disparity,
    disparity_from_depth,
    right_camera_pose,
)

__all__ = [
    "AIM_CUBE_M", "DEPTH_TRUNCATION_M", "INTRINSICS_PRESETS", "STEREO_BASELINE_M", "VIEW_RADIUS_M",
    "CameraIntrinsics", "StereoRig", "authors_ue5", "camera_centre", "depth_from_disparity",
    "disparity_from_depth", "extrinsic_from_pose", "hemisphere_grid", "hemisphere_grid_poses",
    "intrinsics_preset", "invert_rigid", "look_at", "look_at_batch", "optical_axis", "right_camera_pose",
    "rpi_cam3_wide", "sample_dataset_views", "sample_hemisphere_points", "spherical_to_cartesian",
    "top_down_pose",
]
