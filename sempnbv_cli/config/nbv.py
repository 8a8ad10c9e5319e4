"""Typed config of the NBV stage (`sempnbv run-nbv`): episodes, planner options, arm and metrics."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from sempnbv_cli.config.sgbm import SGBMConfig

#: What the predictive planners get as P_p (planners.completers).
CompleterMode = Literal["model", "truth", "none"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PlannerOptions(_Strict):
    """Options shared by the planners (docs/planners.md); each planner reads the ones it needs."""

    even_grid: Literal["paper", "authors-code"] = Field(
        "paper", description="even-space grid: the paper's text (full circle) or the authors' code (90° wedge)")
    even_jitter: bool = Field(True, description="jitter the even-space look-at point (±5 cm xy, 0–10 cm z)")
    radius_search: Literal["faithful", "log-grid"] = Field(
        "log-grid", description="HPR radius search of WholeNBV/SemP-NBV: the authors' 10-step rule or a log grid")
    log_grid_points: int = Field(9, ge=3, le=33, description="radii in the log grid 10 … 1e5 m")
    log_grid_refine: int = Field(4, ge=0, le=16, description="refinement radii around the best grid radius")
    min_segment_points: int = Field(200, ge=1, description="an organ needs this many observed points (paper: 200)")
    ratio: Literal["reconstructed", "predicted"] = Field(
        "reconstructed", description="SemP-NBV organ choice: |P_n|/|P_i| (authors' code) or |P_n|/|P_p| (paper)")
    pn_margin_m: float = Field(0.002, ge=0.0, le=0.05, description="P_n margin (2 mm in the authors' code)")
    pn_voxel_m: float = Field(0.001, gt=0.0, le=0.02, description="P_n voxel size")
    pn_max_points: int = Field(1500, ge=0, le=100000, description="FPS-reduce P_n to this many points before the "
                               "HPR search (0 = no cap, as the authors); the hull cost grows with |P_n|")
    hpr_occluder_max_points: int = Field(
        1000, ge=0, le=100000, description="FPS-reduce the observed cloud P_i (≤ 2,000 points, the completion "
        "input) to this many occluders for the HPR search (0 = all, as the authors): HPR is ≈ 90 % of the planning "
        "time and its hulls grow with |P_i| + |P_n|, while a 1,000-point P_i still outlines the observed surface")
    revisit_min_deg: float = Field(20.0, ge=0.0, le=90.0, description="predictive planners skip candidates whose "
                                   "direction from the plant point is within this angle of a captured view "
                                   "(0 = the authors' planner, which may re-pick a view it has taken)")
    volumetric_voxel_m: float = Field(0.005, gt=0.0, le=0.05, description="voxel size of the volumetric map")
    oracle_extra_candidates: int = Field(0, ge=0, le=2000,
                                         description="random hemisphere poses added to the oracle's grid")
    oracle_stem_weight: float = Field(4.0, ge=1.0, le=100.0, description="oracle:stem: a new stem voxel counts "
                                      "this much, any other new voxel 1 (the organ-aware oracle)")
    oracle_stem_aims: int = Field(0, ge=0, le=8, description="oracle:rich and oracle:stem: aim points besides the "
                                  "plant point, the centroids of this many clusters of the true stem that the "
                                  "plant-point candidates see (the counterpart of sim_stem_aims, fixed per "
                                  "episode)")
    completer: CompleterMode = Field(
        "model", description="what the predictive planners get as P_p: the completion checkpoint (model), dense "
        "samples of the target's true surface (truth), or the observed cloud alone (none); a planner spec may "
        "override it (whole/truth)")
    candidate_radii_m: list[float] = Field(
        [0.40, 0.30, 0.25], min_length=1, description="camera distances of the rich candidate set (sim planner, "
        "oracle:rich): every direction of the 5 × 16 grid and the top-down view at each")
    aim_radii_m: list[float] = Field(
        [], description="camera distances of the extra aims' candidates (sim_missing_aims, sim_stem_aims, "
        "oracle_stem_aims): every direction at each; empty = candidate_radii_m. The plant point keeps "
        "candidate_radii_m")
    clearance_m: float = Field(0.03, ge=0.0, le=0.3, description="rich candidates: the camera keeps this distance "
                               "from every observed and predicted plant point and the neighbours' observed points "
                               "(oracle:rich: from the true meshes)")
    sim_voxel_m: float = Field(0.004, gt=0.0, le=0.02, description="sim planner: voxel of the occupancy map, the "
                               "occluders and the missing-surface targets")
    sim_organ_weight: float = Field(1.0, ge=0.0, le=4.0, description="sim planner: organ weight exponent; a "
                                    "target of an organ holding a share s of the observed voxels weighs "
                                    "(1 / (n_organs · s)) ** this (0 = every voxel alike)")
    sim_missing_aims: int = Field(0, ge=0, le=8, description="sim planner: aim points besides the plant point, the "
                                  "centroids of this many weighted clusters of what is still missing (each adds "
                                  "every direction × aim_radii_m; oracle:rich keeps the plant point alone)")
    sim_stem_aims: int = Field(0, ge=0, le=8, description="sim planner (both variants): aim points at the "
                               "centroids of this many weighted clusters of the stem-labelled targets, the plant's "
                               "inner frame (each adds every direction × aim_radii_m; oracle:rich has its own, "
                               "oracle_stem_aims)")
    sim_organ_source: Literal["observed", "completer"] = Field(
        "observed", description="sim planner: a predicted target's organ: that of its nearest observed voxel "
        "(observed), or the completer's own label where it has one (completer: --completer truth knows the true "
        "organs; the ablation of a completion that predicts organ labels)")
    sim_organ_weight_max: float = Field(4.0, ge=1.0, le=100.0, description="sim planner: organ weights are clipped "
                                        "to 1/this … this")
    sim_predicted_voxel_m: float = Field(0.002, gt=0.0, le=0.02, description="sim planner: voxel of the "
                                         "predicted-missing targets (the metric's finest), so that surface "
                                         "missing inside a partly observed map voxel still counts")
    sim_predicted_weight: float = Field(1.0, ge=0.0, le=10.0, description="sim planner: weight of a predicted "
                                        "missing voxel against an unknown frontier voxel")
    sim_predicted_blockers: Literal["targets", "prediction", "surfels"] = Field(
        "surfels", description="sim planner: what of the prediction hides what lies behind it: the map voxels "
        "(sim_voxel_m) of the predicted-missing targets (targets), the sim_predicted_voxel_m voxels of the "
        "whole prediction P_p outside the observed map voxels (prediction), or the same points of P_p as small "
        "squares in their tangent planes, which a ray grazing the surface passes (surfels)")
    sim_max_targets: int = Field(6000, ge=100, le=100000, description="sim planner: targets scored per view "
                                 "(an even subsample above; the scores are scaled back)")
    sim_stop_gain: float = Field(0.002, ge=0.0, le=1.0, description="sim planner's stopping rule: stop when the "
                                 "best view's predicted gain is below this share of the observed voxels")


class StereoFilters(_Strict):
    """What the fusion keeps of stereo depth (docs/stereo.md, trustworthy fusion); ground-truth depth ignores
    these. Each step is off at 0."""

    enabled: bool = Field(True, description="apply the filters below to stereo captures (false: keep every "
                          "matched pixel, as before)")
    lr_max_diff_px: float = Field(1.0, ge=0.0, le=16.0, description="left-right consistency: match the "
                                  "mirrored pair too and keep a disparity where the right view agrees within "
                                  "this many px (0 = off; doubles the matching time)")
    net_max_spread_px: float = Field(0.0, ge=0.0, le=64.0, description="depth_source net: drop pixels whose "
                                     "initial disparity distribution (the geometry volume's softmax) has a "
                                     "standard deviation above this, px (0 = off)")
    flying_max_rel_step: float = Field(0.02, ge=0.0, le=1.0, description="flying pixels: drop a pixel when a "
                                       "neighbour's depth differs by more than this share of its own (0 = off)")
    flying_radius_px: int = Field(1, ge=1, le=8, description="flying pixels: neighbourhood radius, px")
    min_views: int = Field(1, ge=1, le=16, description="multi-view consistency: a fused voxel counts once this "
                           "many distinct views put a point into its consistency cell (1 = off: on the tune scene "
                           "2 views raised precision at 5 mm to ≥ 99 % but cost 9–12 pp of coverage, as much of "
                           "a plant is seen by one view of eight)")
    consistency_voxel_m: float = Field(0.004, gt=0.0, le=0.05, description="multi-view consistency: side of the "
                                       "world-anchored cell in which views must agree (a voxel belongs to the "
                                       "cell of its centre)")


class ArmConfig(_Strict):
    """xArm6 mounted upside down above the plant centre (docs/robot.md)."""

    mount_height_m: float = Field(0.9, gt=0.0, le=3.0, description="arm base above the plant centre")
    joint_speed_rad_s: float = Field(2.14, gt=0.0)
    joint_accel_rad_s2: float = Field(10.0, gt=0.0)
    ik_seeds: int = Field(8, ge=1, le=64, description="IK restarts per pose")
    ik_branch: Literal["nearest", "random"] = Field("nearest", description="which IK solution the arm moves to")
    check_reachability: bool = Field(True, description="reject camera poses the arm cannot reach")


class NBVConfig(_Strict):
    """NBV episodes: for each plant × planner × seed, view 1 top-down at 0.40 m, then plan → move → capture."""

    planners: list[str] = Field(["even:11", "whole", "semp"], min_length=1,
                                description="planner specs, e.g. even:11, random, pred:r1000, whole, semp, oracle")
    views: int = Field(8, ge=1, le=80, description="images per episode, the top-down view included")
    visibility: bool = Field(True, description="render each plant's 81 candidate views once, for the coverage of "
                             "the GT they can see (coverage_visible_*) and the greedy bounds (bounds.csv); false "
                             "skips those renders (≈ 30 s per plant at 1280 × 720) and leaves both empty")
    stop_early: bool = Field(False, description="end an episode when its planner's stopping rule fires (sim); "
                             "off: every episode takes `views` images and the report shows where it would stop")
    seeds: int = Field(3, ge=1, le=100, description="seeds per plant (each re-rolls the plant's yaw and neighbours)")
    seed: int = Field(0, ge=0, description="base seed")
    scene: str = Field("test", description="'test' (built-in test scene) or a scene JSON path")
    plants: list[str] = Field([], description="imported plant meshes (PLY/OBJ/GLB) to run on instead of a scene")
    species: list[str] = Field([], description="only these species (default: all plants of the scene)")
    plant_pot: bool = Field(True, description="imported plants (--plants) stand on a pot; false: alone on the ground")
    radius_m: float = Field(0.40, gt=0.05, le=2.0, description="camera distance from the plant centre")
    camera: str = Field("rpi-cam3-wide", description="camera preset")
    width_px: int = Field(640, ge=32, le=4096)
    height_px: int = Field(360, ge=32, le=4096)
    depth_source: Literal["gt", "sgbm", "net"] = Field(
        "gt", description="depth of the captures: the renderer's (gt), or stereo disparity of the rendered RGB pair "
        "from OpenCV SGBM (sgbm) or the learned stereo network (net)")
    stereo_ckpt: str | None = Field(None, description="stereo checkpoint for depth_source net; default: the shipped "
                                    "data/models/stereo_tiny.pt")
    depth_trunc_m: float = Field(1.5, gt=0.0, le=10.0)
    fuse_voxel_m: float = Field(0.001, gt=0.0, le=0.01, description="voxel size of the fused cloud")
    metric_voxels_m: list[float] = Field([0.002, 0.005], min_length=1, description="observed/coverage voxel sizes")
    gt_points_per_m2: float = Field(2.0e6, gt=0.0, description="density of the GT surface samples")
    ckpt: str | None = Field(None, description="completion checkpoint; default: the shipped model")
    device: str = Field("cpu", description="torch device of the completion and stereo networks: cpu or cuda")
    threads: int = Field(1, ge=1, le=64, description="CPU threads per worker: the completion model, rendering "
                         "and the planners' ray casting")
    workers: int = Field(0, ge=0, le=256, description="parallel episodes (0 = all cores)")
    executor: Literal["local", "dask"] = Field(
        "local", description="where the episodes run: local processes, or a Dask cluster (results are identical)")
    address: str | None = Field(None, description="Dask scheduler tcp://HOST:PORT for executor dask (default: a "
                                "local cluster of `workers` processes); its workers must see the run folder")
    retries: int = Field(2, ge=0, le=10, description="re-runs of a failed unit before the run reports it")
    stereo_filters: StereoFilters = StereoFilters()
    sgbm: SGBMConfig = Field(SGBMConfig(), description="depth_source sgbm: the parameters of OpenCV's matcher "
                             "(the sgbm section of stereo predict and eval-stereo)")
    options: PlannerOptions = PlannerOptions()
    arm: ArmConfig = ArmConfig()
