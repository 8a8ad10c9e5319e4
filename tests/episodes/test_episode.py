"""One episode on a synthetic plant: capture/fuse/metrics bookkeeping, stay-put rules, visibility and bounds."""

import numpy as np
import pytest
from nbv_fixtures import ScriptedPlanner, quad, synthetic_plant, tiny_config

from sempnbv_cli.config.nbv import ArmConfig
from sempnbv_cli.episodes.capture import TargetCamera, episode_intrinsics
from sempnbv_cli.episodes.episode import run_episode
from sempnbv_cli.episodes.targets import TargetGeometry, TargetPlant
from sempnbv_cli.episodes.visibility import compute_visibility, ground_truth_samples
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.ground import ground_plane_mesh
from sempnbv_cli.geometry.types import LEAF
from sempnbv_cli.planners import parse_planner_spec
from sempnbv_cli.plants.transforms import make_T
from sempnbv_cli.robot.arm import ArmModel
from sempnbv_cli.robot.timing import SystemTimeModel
from sempnbv_cli.scenes.build import ScenePart
from sempnbv_cli.scenes.spec import SceneSpec
from sempnbv_cli.sensors.poses import look_at
from sempnbv_cli.sensors.samplers import top_down_pose

TARGET = TargetPlant("synthetic#0", "synthetic", SceneSpec("synthetic", 0, "test", "organs", 1, 1, 0.6, ()), 1)


def _setup(cfg, umbrella=False, k_max=3):
    plant = synthetic_plant(0).transformed(make_T(np.eye(3), np.array([0.3, -0.2, 0.15])))
    lo, hi = plant.bounds()
    centre = 0.5 * (lo + hi)
    parts = [ScenePart(ground_plane_mesh(2.0), 0, "ground"), ScenePart(plant, 1, "plant")]
    if umbrella:   # a wide leaf between the plant and the top-down camera
        parts.append(ScenePart(quad(centre + [0, 0, 0.25], [0.8, 0, 0], [0, 0.8, 0], LEAF, 0), 2, "umbrella"))
    geom = TargetGeometry(parts, plant, 1, centre)
    camera = TargetCamera(parts, 1, episode_intrinsics(cfg), cfg.depth_trunc_m, 1)
    gt = ground_truth_samples(plant, cfg, TARGET.plant_id, 0)
    reach = ArmModel(cfg.arm, centre).is_reachable if cfg.arm.check_reachability else (lambda T: True)
    vis = compute_visibility(camera, gt, centre, cfg, reach, k_max)
    return geom, camera, gt, vis


def _run(cfg, geom, camera, gt, vis, planner):
    return run_episode(cfg, TARGET, geom, parse_planner_spec("random"), 0, vis, camera, planner=planner, gt=gt)


def test_capturing_every_candidate_sees_every_visible_gt_voxel_and_matches_the_greedy_curve():
    cfg = tiny_config(arm=ArmConfig(check_reachability=False))
    geom, camera, gt, vis = _setup(cfg, k_max=81)
    planner = ScriptedPlanner(vis.poses[:80])
    res = _run(cfg, geom, camera, gt, vis, planner)
    rows = res.rows
    assert len(rows) == 81 and [r["step"] for r in rows] == list(range(81))
    assert rows[-1]["coverage_visible_2mm"] == 1.0            # visible GT = the union of the candidates' hits
    assert rows[-1]["coverage_visible_5mm"] > 0.95
    for s in ("2mm", "5mm"):
        obs = [r[f"observed_{s}"] for r in rows]
        assert obs == sorted(obs)                               # world-anchored union: never shrinks
        curve = vis.curves[s]
        # greedy over all candidates ends at the coverage of all of them (tracker vs bound code, independently)
        assert curve["greedy"][-1] == pytest.approx(rows[-1][f"coverage_{s}"], abs=1e-12)
        assert np.all(curve["bound"] >= curve["greedy"] - 1e-12)
        assert np.all(curve["online_bound"] >= curve["greedy"] - 1e-12)
        assert curve["greedy"][0] == pytest.approx(rows[0][f"coverage_{s}"], abs=1e-12)
    # what the planner saw: the fused cloud so far and the captured poses, nothing ground-truth
    for ctx, prev in zip(planner.contexts, rows):
        assert len(ctx.observed) == prev["fused_points"] and len(ctx.captured_T_world_cam) == ctx.step
        assert ctx.simulate_capture is None and ctx.completer is None and ctx.n_views == 81
    np.testing.assert_array_equal(res.poses[0], top_down_pose(geom.centre_world, cfg.radius_m))
    assert len(res.fused) == rows[-1]["fused_points"] == rows[-1]["new_points"] + rows[-2]["fused_points"]
    assert set(np.unique(res.fused.semantic)) <= {1, 2, 3}


def test_no_plan_and_unreachable_plans_leave_the_camera_in_place():
    cfg = tiny_config()
    geom, camera, gt, vis = _setup(cfg)
    below = look_at(geom.centre_world - [0, 0, 0.4], geom.centre_world + [0.01, 0, 0])   # under the plant
    side = vis.poses[12]
    res = _run(cfg, geom, camera, gt, vis, ScriptedPlanner([None, below, side]))
    r = res.rows
    assert [x["moved"] for x in r] == [True, False, False, True]
    assert [x["reachable"] for x in r] == [True, True, False, True]
    assert r[1]["cam_z"] == r[0]["cam_z"] and r[2]["cam_x"] == r[0]["cam_x"]
    assert r[1]["new_points"] == 0 and r[2]["observed_2mm"] == r[0]["observed_2mm"]
    assert r[1]["motion_s"] == r[2]["motion_s"] == 0.0 and r[3]["motion_s"] > 0.0
    assert r[3]["organ"] == "leaf"
    # with reachability off the arm "moves" there anyway, and the row says the pose is unreachable
    cfg_off = tiny_config(arm=ArmConfig(check_reachability=False))
    r_off = _run(cfg_off, geom, camera, gt, vis, ScriptedPlanner([below])).rows
    assert r_off[1]["moved"] and not r_off[1]["reachable"] and r_off[1]["cam_z"] < r_off[0]["cam_z"]


def test_the_planner_gets_the_stage_threads_for_its_ray_casting():
    cfg = tiny_config(threads=2)
    geom, camera, gt, vis = _setup(cfg)
    planner = ScriptedPlanner([vis.poses[7], vis.poses[33]])
    _run(cfg, geom, camera, gt, vis, planner)
    assert [ctx.threads for ctx in planner.contexts] == [2, 2]


def test_system_time_is_the_calibrated_model_of_the_plans_and_moves():
    cfg = tiny_config()
    geom, camera, gt, vis = _setup(cfg)
    rows = _run(cfg, geom, camera, gt, vis, ScriptedPlanner([vis.poses[7], vis.poses[33]])).rows
    model = SystemTimeModel.fit_to_paper(cfg.arm)
    for k, row in enumerate(rows):
        expect = model.per_plant_s + (k + 1) * model.per_view_s + sum(r["plan_s"] + r["motion_s"]
                                                                      for r in rows[1:k + 1])
        assert row["system_s"] == pytest.approx(expect, rel=1e-12)
        split = row["completion_s"] + row["candidates_s"] + row["hpr_s"] + row["other_s"]
        assert split == pytest.approx(row["plan_s"], abs=1e-9)


def test_a_plant_the_top_down_view_cannot_see_is_an_error_naming_it():
    cfg = tiny_config()
    geom, camera, gt, vis = _setup(cfg, umbrella=True)
    assert vis.counts[vis.top_index] == 0 and vis.counts.sum() > 0
    with pytest.raises(InputError, match="plant synthetic#0: the top-down view"):
        _run(cfg, geom, camera, gt, vis, ScriptedPlanner([vis.poses[3], vis.poses[4]]))


def test_sim_with_the_true_surface_is_deterministic_and_stops_by_its_rule():
    from sempnbv_cli.config.nbv import PlannerOptions
    from sempnbv_cli.episodes.episode import TIMING_COLUMNS
    from sempnbv_cli.planners import make_planner
    from sempnbv_cli.planners.completers import TruthCompleter, make_completer

    cfg = tiny_config(views=4, arm=ArmConfig(check_reachability=False))
    geom, camera, gt, vis = _setup(cfg)
    truth = make_completer("truth", None, "cpu", 1, gt)
    assert isinstance(truth, TruthCompleter)
    runs = [run_episode(cfg, TARGET, geom, parse_planner_spec("sim/truth"), 0, vis, camera, completer=truth,
                        planner=make_planner("sim/truth", cfg.options), gt=gt) for _ in range(2)]
    strip = [[{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in res.rows] for res in runs]
    assert strip[0] == strip[1] and len(runs[0].rows) == 4
    assert runs[0].rows[0]["planner"] == "sim/truth"
    assert runs[0].rows[-1]["coverage_2mm"] > runs[0].rows[0]["coverage_2mm"]
    assert all(0.0 <= r["precision_2mm"] <= 1.0 for r in runs[0].rows)
    last = runs[0].rows[-1]
    assert all(runs[0].summary[k] == last[k] for k in ("precision_2mm", "fscore_5mm", "coverage_leaf_2mm"))
    stop_cfg = cfg.model_copy(update={"stop_early": True, "options": PlannerOptions(sim_stop_gain=1.0)})
    res = run_episode(stop_cfg, TARGET, geom, parse_planner_spec("sim/truth"), 0, vis, camera, completer=truth,
                      planner=make_planner("sim/truth", stop_cfg.options), gt=gt)
    assert len(res.rows) == 2 and res.rows[-1]["stop"] is True
