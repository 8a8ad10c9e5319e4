"""`sempnbv fuse`, `plan-view`, `import-bag` and `export-episode`: sempnbv on a real robot (docs/robot.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sempnbv_cli.cli.common import CacheOpt, ConfigOpt, NoCacheOpt, SetOpt, cache_dir, out_console, user_errors
from sempnbv_cli.cli.flags import ConfigFlags, Flag, Overrides, config_command
from sempnbv_cli.config.robot import BagConfig, FuseConfig, PlanViewConfig
from sempnbv_cli.errors import InputError

FUSE_FLAGS = ConfigFlags(
    FuseConfig, "fuse",
    Flag("camera"), Flag("fx"), Flag("fy"), Flag("cx"), Flag("cy"), Flag("baseline_m", ("--baseline",)),
    Flag("stereo"), Flag("stereo_ckpt", metavar="PATH"), Flag("device"), Flag("depth_trunc_m"),
    Flag("fuse_voxel_m", ("--voxel",)),
)
#: import-bag takes the camera from the bag's camera info.
BAG_FUSE_FLAGS = ConfigFlags(FuseConfig, "fuse", Flag("stereo"), Flag("stereo_ckpt", metavar="PATH"),
                             Flag("device"), Flag("depth_trunc_m"), Flag("fuse_voxel_m", ("--voxel",)))
PLAN_FLAGS = ConfigFlags(
    PlanViewConfig, "plan_view",
    Flag("planner", ("--planner", "-p"), metavar="SPEC"), Flag("views"), Flag("radius_m", ("--radius",)),
    Flag("seed"), Flag("plant_id"), Flag("ckpt", metavar="PATH"), Flag("use_arm", ("--arm",)),
    Flag("on_unreachable"), Flag("options.completer", ("--completer",)), Flag("device"), Flag("threads"),
)
BAG_FLAGS = ConfigFlags(
    BagConfig, "import_bag",
    Flag("left", metavar="TOPIC"), Flag("right", metavar="TOPIC"), Flag("depth", metavar="TOPIC"),
    Flag("camera_info", metavar="TOPIC"), Flag("labels", metavar="TOPIC"), Flag("target_mask", metavar="TOPIC"),
    Flag("obstacle_mask", metavar="TOPIC"), Flag("tf_frame", metavar="FRAME"), Flag("world_frame", metavar="FRAME"),
    Flag("tolerance_s", ("--tolerance",)),
)

SessionArg = Annotated[Path, typer.Argument(help="Session folder (created by the first fuse).")]


def _fuse(
    ctx: typer.Context,
    session: SessionArg,
    pose: Annotated[Path, typer.Option(help="T_world_cam of the left camera: .json (a next_view.json or "
                                       "{T_world_cam}), .npy or a text file of 16 numbers.")],
    depth: Annotated[Path | None, typer.Option(help="Depth image .npy (H,W) m (0 = none).")] = None,
    disparity: Annotated[Path | None, typer.Option(help="Disparity image .npy (H,W) px.")] = None,
    left: Annotated[Path | None, typer.Option(help="Left rectified image (PNG/JPEG).")] = None,
    right: Annotated[Path | None, typer.Option(help="Right rectified image.")] = None,
    labels: Annotated[Path | None, typer.Option(help="Semantic id per pixel (.png/.npy): 1 stem, 2 leaf, "
                                                "3 flower.")] = None,
    target_mask: Annotated[Path | None, typer.Option(help="Target plant mask (.png/.npy, nonzero = target); "
                                                     "default: every pixel.")] = None,
    obstacle_mask: Annotated[Path | None, typer.Option(help="Neighbouring plants' mask (obstacles).")] = None,
    stamp: Annotated[float | None, typer.Option(help="Capture time (s).")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    overrides: Overrides | None = None,
) -> None:
    """Fuse one capture into a session's cloud (SESSION/fused.ply): depth, disparity or a stereo pair, the pose,
    optional labels and masks. The capture is kept in SESSION/captures/ so the cloud can be rebuilt."""
    with user_errors(ctx):
        cfg = FUSE_FLAGS.load(config, set_, overrides or {})
        from sempnbv_cli.io.images import read_array
        from sempnbv_cli.sessions.session import Session, fuse_intrinsics, read_pose_file

        T = read_pose_file(pose)
        paths = {"depth_m": depth, "disparity_px": disparity, "left": left, "right": right, "semantic": labels,
                 "target_mask": target_mask, "obstacle_mask": obstacle_mask}
        paths = {k: p for k, p in paths.items() if p is not None}
        images = {k: read_array(p) for k, p in paths.items()}
        ref = next((images[k] for k in ("depth_m", "disparity_px", "left") if k in images), None)
        if ref is None:
            raise InputError("fuse: give --depth, --disparity or --left and --right")
        intr = fuse_intrinsics(cfg, ref.shape[1], ref.shape[0])
        res = Session.open(session, cfg).fuse(T, intr.K, **images, stamp_s=stamp, names={
            **{k: str(p) for k, p in paths.items()}, "T_world_cam": str(pose)},
            files={k: p for k, p in paths.items()})
        what = ("already the last capture: nothing changed" if res.duplicate
                else f"{res.n_points} points, {res.new_voxels} new voxels")
        out_console.print(f"capture {res.index}: {what}; cloud: {session / 'fused.ply'} ({res.fused_points} "
                          "points)", highlight=False)


fuse = config_command(_fuse, FUSE_FLAGS)


def _plan_view(
    ctx: typer.Context,
    session: SessionArg,
    out: Annotated[Path | None, typer.Option(help="next_view.json (default SESSION/next_view.json); the "
                                             "predicted cloud goes beside it as <name>_predicted.ply.")] = None,
    centre: Annotated[str | None, typer.Option(help="Plant point x,y,z (m, world) (config: plan_view.centre_m; "
                                               "default: the fused cloud's bounding-box centre).")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    overrides: Overrides | None = None,
) -> None:
    """Plan the next view of a session with the planners of run-nbv: T_world_cam, camera position, look-at
    point, xArm6 joints with reachability, diagnostics and timings in next_view.json."""
    with user_errors(ctx):
        extra = {"centre_m": _parse_point(centre)} if centre is not None else None
        cfg = PLAN_FLAGS.load(config, set_, overrides or {}, extra=extra)
        from sempnbv_cli.sessions.session import Session

        view = Session.open(session).plan(cfg)
        files = view.write(out or session / "next_view.json")
        state = "move" if view.moved else "stay (no reachable candidate): re-capture at the last pose"
        joints = "" if view.q_rad is None else f", IK {'ok' if view.ik_ok else 'FAILED'}"
        out_console.print(f"step {view.step} ({view.planner}): {state}{joints}; "
                          f"{', '.join(str(f) for f in files)}", highlight=False)


plan_view = config_command(_plan_view, PLAN_FLAGS)


def _parse_point(text: str) -> list[float]:
    try:
        xyz = [float(v) for v in text.split(",")]
    except ValueError:
        xyz = []
    if len(xyz) != 3:
        raise InputError(f"--centre {text!r}: expected x,y,z in metres")
    return xyz


def _import_bag(
    ctx: typer.Context,
    bag: Annotated[Path, typer.Argument(help="ROS1 .bag file or ROS2 bag folder.")],
    session: Annotated[Path, typer.Option(help="Session folder to fuse the captures into.")],
    config: ConfigOpt = None,
    set_: SetOpt = None,
    overrides: Overrides | None = None,
) -> None:
    """Turn a recorded ROS1/ROS2 bag (images, camera info, /tf) into a session: every left (or depth) image
    paired by timestamp with the others and the camera pose, then fused."""
    with user_errors(ctx):
        bag_cfg = BAG_FLAGS.load(config, set_, overrides or {})
        fuse_cfg = BAG_FUSE_FLAGS.load(config, set_, overrides or {})
        from sempnbv_cli.sessions.rosbag import import_bag

        res = import_bag(bag, session, bag_cfg, fuse_cfg)
        out_console.print(f"{res.fused} captures fused, {res.duplicates} already in the session; cloud: "
                          f"{session / 'fused.ply'}", highlight=False)


import_bag = config_command(_import_bag, BAG_FLAGS, BAG_FUSE_FLAGS)


def export_episode(
    ctx: typer.Context,
    run: Annotated[Path, typer.Argument(help="run-nbv folder.")],
    plant: Annotated[str, typer.Argument(help="Plant id of the episode (as in episodes.csv).")],
    out: Annotated[Path, typer.Option(help="Export folder: captures/NNNN/ and robot.yaml.")] = Path(
        "runs/export"),
    planner: Annotated[str | None, typer.Option(help="Planner label of the episode (when the run has several).")
                       ] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the episode (when the run has several).")] = None,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Write a simulated episode's captures (depth or stereo pairs, labels, masks, poses, intrinsics) in the
    files `fuse` reads, with a robot.yaml that makes fuse + plan-view replay it."""
    with user_errors(ctx):
        from sempnbv_cli.episodes.export import export_episode as run_export

        res = run_export(run, plant, out, planner, seed, cache_dir(cache, no_cache))
        out_console.print(f"{len(res.captures)} captures of {plant} / {res.planner} / seed {res.seed}: "
                          f"{res.out / 'captures'}; config: {res.config}", highlight=False)
