"""Typed configs of the robot stages (docs/robot.md, sessions): `fuse` (section `fuse`), `plan-view`
(`plan_view`) and `import-bag` (`import_bag`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from sempnbv_cli.config.nbv import ArmConfig, PlannerOptions, StereoFilters
from sempnbv_cli.config.sgbm import SGBMConfig

#: The stereo rig's baseline (sensors.stereo.STEREO_BASELINE_M; config imports nothing but errors).
DEFAULT_BASELINE_M = 0.0381


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FuseConfig(_Strict):
    """One capture into a session: the camera, the stereo matcher for image pairs, the fusion grid."""

    camera: str = Field("rpi-cam3-wide", description="camera preset, scaled to the image size; fx, fy, cx, cy "
                        "override it")
    fx: float | None = Field(None, gt=0.0, description="focal length x (px); default: the preset's")
    fy: float | None = Field(None, gt=0.0, description="focal length y (px); default: the preset's")
    cx: float | None = Field(None, description="principal point x (px, pixel centres at u + 0.5)")
    cy: float | None = Field(None, description="principal point y (px)")
    baseline_m: float = Field(DEFAULT_BASELINE_M, gt=0.0, le=1.0, description="stereo baseline (right camera = "
                              "left + baseline along the left camera's +x)")
    stereo: Literal["sgbm", "net"] = Field("sgbm", description="matcher of left/right image pairs")
    stereo_ckpt: str | None = Field(None, description="stereo checkpoint for stereo net; default: the shipped "
                                    "data/models/stereo_tiny.pt")
    device: str = Field("cpu", description="torch device of the stereo network")
    stereo_filters: StereoFilters = Field(StereoFilters(), description="per-pixel filters of image-pair depth, as "
                                          "in the episodes; min_views (multi-view agreement) applies to every "
                                          "capture and is fixed per session")
    sgbm: SGBMConfig = Field(SGBMConfig(), description="stereo sgbm: the parameters of OpenCV's matcher, as nbv.sgbm")
    depth_trunc_m: float = Field(1.5, gt=0.0, le=10.0, description="depth beyond this is no measurement")
    fuse_voxel_m: float = Field(0.001, gt=0.0, le=0.01, description="voxel size of the fused cloud (fixed per "
                                "session)")
    instance: int = Field(1, ge=1, le=65535, description="instance id of the fused target cloud")


class PlanViewConfig(_Strict):
    """The next view of a session: the planner, the plant point, the arm."""

    planner: str = Field("semp", description="planner spec, e.g. even:11, whole, semp, sim")
    views: int = Field(8, ge=2, le=80, description="images of the whole acquisition, the first included "
                       "(even:n has its own count)")
    radius_m: float = Field(0.40, gt=0.05, le=2.0, description="camera distance from the plant point")
    centre_m: list[float] | None = Field(None, min_length=3, max_length=3, description="plant point x, y, z "
                                         "(m, world); default: the bounding-box centre of the fused cloud")
    seed: int = Field(0, ge=0, description="seed of the planner's random stream (with plant_id)")
    plant_id: str = Field("session", description="plant name seeding the planner's random stream (run-nbv: the "
                          "episode's plant id)")
    ckpt: str | None = Field(None, description="completion checkpoint; default: the shipped model")
    device: str = Field("cpu", description="torch device of the completion network")
    threads: int = Field(1, ge=1, le=64, description="CPU threads: the completion model and the planner's ray casting")
    use_arm: bool = Field(True, description="check reachability and solve IK with the arm model (off: every pose "
                          "is accepted, no joints)")
    on_unreachable: Literal["stay", "raise"] = Field(
        "stay", description="no reachable candidate: stay at the last pose and re-capture (the authors' "
        "behaviour), or raise NoReachableView")
    options: PlannerOptions = PlannerOptions()
    arm: ArmConfig = ArmConfig()


class BagConfig(_Strict):
    """A recorded ROS1/ROS2 bag → a session: topics, frames, timestamp pairing."""

    left: str | None = Field(None, description="left rectified image topic (sensor_msgs/Image)")
    right: str | None = Field(None, description="right rectified image topic")
    depth: str | None = Field(None, description="depth image topic (32FC1 m or 16UC1 mm), instead of a pair")
    camera_info: str | None = Field(None, description="camera info topic (sensor_msgs/CameraInfo)")
    labels: str | None = Field(None, description="semantic label image topic (mono8, 1 stem 2 leaf 3 flower)")
    target_mask: str | None = Field(None, description="target mask image topic (mono8, nonzero = target)")
    obstacle_mask: str | None = Field(None, description="neighbouring-plants mask image topic (mono8)")
    tf_frame: str | None = Field(None, description="the camera's optical frame in /tf (OpenCV axes)")
    world_frame: str = Field("world", description="the world frame in /tf (z up)")
    tolerance_s: float = Field(0.005, ge=0.0, le=10.0, description="largest timestamp gap when pairing images "
                               "with each other and with /tf")
