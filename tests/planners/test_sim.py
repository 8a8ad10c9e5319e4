"""SimNBV (planners/sim.py), the rich candidates with clearance, and the completion stand-ins."""

import numpy as np
import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import pack_voxel_indices
from sempnbv_cli.planners.base import PlanContext
from sempnbv_cli.planners.candidates import (
    RichCandidates,
    clearance_ok,
    rich_candidates,
    view_directions,
    weighted_centroids,
)
from sempnbv_cli.planners.completers import ObservedCompleter, TruthCompleter, make_completer
from sempnbv_cli.planners.sim import SimNBVPlanner, organ_weights, voxel_labels
from sempnbv_cli.sensors.intrinsics import rpi_cam3_wide
from sempnbv_cli.sensors.samplers import top_down_pose
from tests.planners.synth_planning import CENTRE, FakeCompleter, fibonacci_sphere


def test_rich_candidates_sit_at_their_radius_and_look_at_their_aim():
    aims = np.array([CENTRE, CENTRE + [0.02, 0.0, -0.03]])
    c = rich_candidates(aims, [0.40, 0.25])
    assert len(c) == 2 * 2 * 81 and len(view_directions()) == 81
    dist = np.linalg.norm(c.eyes_xyz - aims[c.aim_of], axis=1)
    np.testing.assert_allclose(dist, c.radius_m, atol=1e-12)
    to_aim = (aims[c.aim_of] - c.eyes_xyz) / dist[:, None]
    np.testing.assert_allclose(np.einsum("kj,kj->k", c.T_world_cam[:, :3, 2], to_aim), 1.0, atol=1e-9)
    assert set(np.round(c.radius_m, 2)) == {0.40, 0.25}


def test_extra_aims_take_their_own_radii_and_the_plant_point_keeps_all():
    """`aim_radii_m` sets the radii around every aim but the first (the plant point), and the poses around each
    aim at one radius are the same whichever radii the other aims have."""
    aims = np.array([CENTRE, CENTRE + [0.02, 0.0, -0.03], CENTRE + [-0.01, 0.02, -0.05]])
    full = rich_candidates(aims, [0.40, 0.30, 0.25])
    close = rich_candidates(aims, [0.40, 0.30, 0.25], [0.30, 0.25])
    assert len(close) == (3 + 2 + 2) * 81 and len(full) == 9 * 81
    for a, radii in ((0, {0.40, 0.30, 0.25}), (1, {0.30, 0.25}), (2, {0.30, 0.25})):
        assert set(np.round(close.radius_m[close.aim_of == a], 2)) == radii
    def poses(c: RichCandidates) -> set:
        return {(int(a), round(float(r), 2), int(d)) for a, r, d in zip(c.aim_of, c.radius_m, c.direction_of)}

    assert poses(close) < poses(full)
    same = np.flatnonzero(np.isin(np.round(full.radius_m, 2), [0.30, 0.25]) | (full.aim_of == 0))
    np.testing.assert_array_equal(close.T_world_cam, full.T_world_cam[same])
    np.testing.assert_array_equal(rich_candidates(aims, [0.40, 0.30], []).T_world_cam,
                                  rich_candidates(aims, [0.40, 0.30]).T_world_cam)


def test_clearance_against_brute_force():
    rng = np.random.default_rng(0)
    eyes, obstacles = rng.uniform(-0.2, 0.2, (300, 3)), rng.uniform(-0.2, 0.2, (200, 3))
    brute = np.linalg.norm(eyes[:, None] - obstacles[None], axis=2).min(axis=1) >= 0.03
    np.testing.assert_array_equal(clearance_ok(eyes, obstacles, 0.03), brute)
    assert clearance_ok(eyes, np.zeros((0, 3)), 0.03).all()


def _context(observed_xyz, obstacles_xyz, reachable=lambda T: True, completer=None):
    n = len(observed_xyz)
    return PlanContext(step=1, n_views=8, centre_world=CENTRE.copy(), radius_m=0.40,
                       observed=LabeledPoints(observed_xyz, np.full(n, 2, np.uint8), np.ones(n, np.uint16)),
                       captured_T_world_cam=top_down_pose(CENTRE, 0.40)[None], is_reachable=reachable,
                       rng=np.random.default_rng(0), options=PlannerOptions(), completer=completer,
                       intrinsics=rpi_cam3_wide(320, 180), obstacles_xyz=obstacles_xyz)


def test_sim_never_chooses_a_pose_that_violates_the_clearance():
    top_half = fibonacci_sphere(3000, 0.08)
    observed = top_half[top_half[:, 2] > CENTRE[2]]                 # the top-down view saw the upper half
    rng = np.random.default_rng(1)
    # a neighbour's leaves fill the space around the plant on the +x side, where the best views would be
    obstacles = rng.uniform([0.05, -0.45, 0.0], [0.6, 0.45, 0.8], (20000, 3))
    planner = SimNBVPlanner(None, PlannerOptions())
    res = planner.plan(_context(observed, obstacles, completer=FakeCompleter(fibonacci_sphere(2000, 0.08))))
    assert res.T_world_cam is not None
    eye = res.T_world_cam[:3, 3]
    everything = np.vstack([observed, obstacles])
    assert np.linalg.norm(everything - eye, axis=1).min() >= PlannerOptions().clearance_m
    assert res.info["n_blocked"] > 0 and res.info["predicted_gain"] > 0
    assert eye[2] > observed[:, 2].min()                            # above the pot
    # the view looks at the unseen lower half: its camera is below the observed cap's centre
    assert res.T_world_cam[2, 2] > -0.99


def test_weighted_centroids_find_the_heavy_clusters():
    rng = np.random.default_rng(4)
    a, b = rng.normal([0.1, 0, 0.2], 0.005, (300, 3)), rng.normal([-0.1, 0.05, 0.3], 0.005, (100, 3))
    light = rng.normal([0, -0.1, 0.1], 0.005, (100, 3))
    xyz = np.vstack([a, b, light])
    w = np.concatenate([np.ones(400), np.full(100, 1e-6)])
    # the light cluster pulls its own centre but the heavy ones keep theirs
    centres = weighted_centroids(xyz, w, 3)
    for blob in (a, b):
        assert np.linalg.norm(centres - blob.mean(axis=0), axis=1).min() < 1e-3
    assert len(weighted_centroids(xyz, np.zeros(500), 2)) == 0 and len(weighted_centroids(xyz, w, 0)) == 0


def test_missing_aims_add_candidates_aimed_at_what_is_missing_and_keep_the_clearance():
    top_half = fibonacci_sphere(3000, 0.08)
    observed = top_half[top_half[:, 2] > CENTRE[2]]
    obstacles = np.random.default_rng(1).uniform([0.05, -0.45, 0.0], [0.6, 0.45, 0.8], (20000, 3))
    planner = SimNBVPlanner(None, PlannerOptions(sim_missing_aims=2))
    res = planner.plan(_context(observed, obstacles, completer=FakeCompleter(fibonacci_sphere(2000, 0.08))))
    assert res.info["n_candidates"] == 3 * 3 * len(view_directions())
    eye = res.T_world_cam[:3, 3]
    assert np.linalg.norm(np.vstack([observed, obstacles]) - eye, axis=1).min() >= PlannerOptions().clearance_m


def test_sim_returns_none_when_every_candidate_is_blocked_or_unreachable():
    observed = fibonacci_sphere(800, 0.08)
    planner = SimNBVPlanner(None, PlannerOptions())
    res = planner.plan(_context(observed, np.zeros((0, 3)), reachable=lambda T: False))
    assert res.T_world_cam is None and res.info["n_tried"] == res.info["n_admissible"]


def test_organ_weights_favour_rare_organs_and_whole_weighs_all_alike():
    sem = np.array([1] * 10 + [2] * 90)
    w = organ_weights(sem, 1.0)
    assert w[1] > 1.0 > w[2] and w[1] == pytest.approx(min(4.0, 1 / (2 * 0.1)))
    assert organ_weights(sem, 0.0) == {1: 1.0, 2: 1.0}
    assert SimNBVPlanner("whole").name == "sim:whole"
    with pytest.raises(ValueError):
        SimNBVPlanner("stem")


def test_voxel_labels_are_the_majority_of_their_points_ties_to_the_smaller_id():
    keys = np.array([7, 3, 7, 7, 3, 9, 9])
    sem = np.array([2, 1, 1, 2, 2, 3, 1])
    occupied, labels = voxel_labels(keys, sem)
    assert occupied.tolist() == [3, 7, 9] and labels.tolist() == [1, 2, 1]


def test_truth_completer_hands_over_the_true_surface_and_for_an_organ_only_that_organ():
    from sempnbv_cli.geometry.voxels import unique_voxel_keys

    rng = np.random.default_rng(2)
    xyz = rng.uniform(0, 0.02, (50000, 3))                          # about 50 samples per 2 mm voxel
    sem = np.where(xyz[:, 0] < 0.004, 1, 2).astype(np.uint8)
    surface = LabeledPoints(xyz, sem, np.ones(len(xyz), np.uint16))
    truth = TruthCompleter(surface)
    rows = {tuple(p) for p in xyz.astype(np.float32).tolist()}
    # a whole plant's input gets the whole surface, one true sample per 2 mm voxel, stems included, even when
    # it holds no stem point yet
    whole = truth.predict(xyz[sem == 2][::50])
    assert all(tuple(p) in rows for p in whole.tolist())
    np.testing.assert_array_equal(np.sort(unique_voxel_keys(whole, 0.002)), unique_voxel_keys(xyz, 0.002))
    assert len(whole) == len(unique_voxel_keys(xyz, 0.002))
    # an organ's segment gets that organ's surface and nothing else, whatever its points are near
    stem_only = truth.predict(xyz[::50], organ=1)
    assert np.all(stem_only[:, 0] < 0.004) and all(tuple(p) in rows for p in stem_only.tolist())
    np.testing.assert_array_equal(unique_voxel_keys(stem_only, 0.002), unique_voxel_keys(xyz[sem == 1], 0.002))
    assert len(truth.predict(xyz[:10], organ=3)) == 0
    assert isinstance(make_completer("truth", None, "cpu", 1, surface), TruthCompleter)
    obs = ObservedCompleter().predict(xyz[:10])
    np.testing.assert_array_equal(obs, xyz[:10].astype(np.float32))
    with pytest.raises(ValueError, match="surface"):
        make_completer("truth", None, "cpu", 1, None)


def test_rich_oracle_scores_only_poses_clear_of_the_true_plant():
    from sempnbv_cli.planners.oracle import OraclePlanner

    sphere = fibonacci_sphere(4000, 0.08)
    observed = sphere[sphere[:, 2] > CENTRE[2] + 0.04]
    # a true neighbour leaf 1 cm from one candidate camera: the oracle must keep 3 cm from it
    wall = rich_candidates(CENTRE[None], [0.40, 0.30, 0.25]).eyes_xyz[100] + [0.01, 0.0, 0.0]

    def clearance(eyes):
        return np.minimum(np.linalg.norm(eyes - CENTRE, axis=1) - 0.08, np.linalg.norm(eyes - wall, axis=1))

    def capture(T):        # the true surface points facing the camera
        eye = T[:3, 3]
        facing = sphere[np.einsum("nj,nj->n", sphere - CENTRE, eye - sphere) > 0]
        return LabeledPoints(facing, np.full(len(facing), 2), np.ones(len(facing)))

    ctx = _context(observed, np.zeros((0, 3)))
    ctx.simulate_capture, ctx.true_clearance_m = capture, clearance
    oracle = OraclePlanner("rich", PlannerOptions())
    res = oracle.plan(ctx)
    assert oracle.name == "oracle:rich" and len(oracle.poses) == 3 * 81
    blocked = clearance(oracle.poses[:, :3, 3]) < 0.03
    assert blocked.any() and not oracle.reachable[blocked].any()
    assert clearance(res.T_world_cam[:3, 3][None])[0] >= 0.03


def _brute_force_seen_free(omap, T_world_cams, intr, xyz):
    """Free when some camera has the point inside its image (projected through the inverse pose, one camera and
    one point at a time) and its ray reaches the point; and which points project within 0.01 px of an image
    border (float32 and float64 projections may disagree there)."""
    free, border = np.zeros(len(xyz), bool), np.zeros(len(xyz), bool)
    for T in T_world_cams:
        for i, x in enumerate(xyz):
            c = T[:3, :3].T @ (x - T[:3, 3])
            u, v = intr.fx * c[0] / c[2] + intr.cx, intr.fy * c[1] / c[2] + intr.cy
            inside = 0.05 < c[2] < 1.5 and 0 <= u < intr.width_px and 0 <= v < intr.height_px
            free[i] |= inside and bool(omap.reaches(T[:3, 3], x)[0, 0])
            border[i] |= min(abs(u), abs(u - intr.width_px), abs(v), abs(v - intr.height_px)) < 0.01
    return free, border


def test_incremental_free_space_is_what_some_image_saw_past():
    from sempnbv_cli.planners.sim import FreeSpace
    from sempnbv_cli.planners.volumetric import OccupancyMap
    from sempnbv_cli.sensors.intrinsics import CameraIntrinsics
    from sempnbv_cli.sensors.poses import look_at

    sphere = fibonacci_sphere(3000, 0.08)
    omap = OccupancyMap(sphere[sphere[:, 2] > CENTRE[2] - 0.03], 0.004)
    # a narrow camera (about 20° wide) close by sees only part of the sphere
    intr = CameraIntrinsics(64, 48, 180.0, 180.0, 32.0, 24.0)
    eyes = [CENTRE + [0, 0.001, 0.25], CENTRE + [0.25, 0, 0.05], CENTRE + [0, -0.25, 0.0]]
    cams = np.stack([look_at(e, CENTRE) for e in eyes])
    shell = omap.shell_ijk()
    centres = omap.centres_m(shell)
    memo = FreeSpace()
    n_unknown = []
    for n_cams in (1, 3):                            # the second call: the old shell only against the new cameras
        unknown = np.isin(pack_voxel_indices(shell), pack_voxel_indices(memo.frontier(omap, cams[:n_cams], intr)))
        free, border = _brute_force_seen_free(omap, cams[:n_cams], intr, centres)
        np.testing.assert_array_equal(unknown[~border], ~free[~border])
        assert free.any() and (~free).any() and border.sum() < 10
        n_unknown.append(unknown.sum())
    assert n_unknown[1] < n_unknown[0]
    # a shell voxel with a clear line to a camera but outside every image was never seen: still unknown
    clear = omap.reaches(cams[:, :3, 3], centres).any(axis=0)
    assert (clear & unknown).sum() > 50


def test_predicted_surface_is_dropped_only_where_an_image_saw_past_it():
    from sempnbv_cli.planners.sim import predicted_missing
    from sempnbv_cli.planners.volumetric import OccupancyMap
    from sempnbv_cli.sensors.intrinsics import CameraIntrinsics
    from sempnbv_cli.sensors.poses import look_at

    observed = CENTRE + np.array([[0.0, 0.0, -0.05]])
    omap = OccupancyMap(observed, 0.004)
    intr = CameraIntrinsics(64, 48, 180.0, 180.0, 32.0, 24.0)     # about 20° wide
    cam = look_at(CENTRE + [0, 0.001, 0.25], CENTRE)[None]
    in_view, off_view = CENTRE + [0.01, 0.0, 0.0], CENTRE + [0.15, 0.0, 0.0]
    kept = predicted_missing(np.array([in_view, off_view]), observed, omap, cam, intr, 0.002)
    # the point in the image with a clear ray was measured as empty; the one outside the image was never seen
    assert len(kept) == 1 and np.linalg.norm(kept[0] - off_view) < 0.002


def test_rich_candidates_at_the_grid_radius_are_the_grid_poses_bit_for_bit():
    from sempnbv_cli.planners.even import paper_grid_poses

    c = rich_candidates(CENTRE[None], [0.30, 0.40])
    at40 = c.T_world_cam[c.radius_m == 0.40]
    np.testing.assert_array_equal(at40[:80], paper_grid_poses(CENTRE, 0.40))
    np.testing.assert_array_equal(at40[80], top_down_pose(CENTRE, 0.40))


#: A sphere whose top-down view saw the cap facing it; the rest is only predicted (FakeCompleter).
SPHERE = fibonacci_sphere(60000, 0.08)


def _side_view() -> RichCandidates:
    """The rich candidate of the lowest ring (0.30 m, 5 cm above the centre): it looks at the unseen side."""
    cands = rich_candidates(CENTRE[None], [0.30])
    return cands.subset(np.arange(len(cands)) == int(np.argmin(np.abs(cands.eyes_xyz[:, 2] - CENTRE[2] - 0.05))))


def _top_down_seen() -> np.ndarray:
    """The points of SPHERE (N,3) that the top-down view at 0.40 m sees: those facing its camera."""
    top = top_down_pose(CENTRE, 0.40)[:3, 3]
    return SPHERE[np.einsum("pj,pj->p", SPHERE - CENTRE, top - SPHERE) > 0]


def _predicted_seen(side: RichCandidates, neighbours_xyz=None, blockers: str = "targets"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The predicted-missing targets (P,3) of SPHERE after the top-down view, and which of them (P,) bool the
    side view's simulated capture sees."""
    from sempnbv_cli.planners.sim import find_targets, simulated_visibility

    observed = _top_down_seen()
    ctx = _context(observed, neighbours_xyz, completer=FakeCompleter(SPHERE))
    ctx.options = PlannerOptions(sim_predicted_blockers=blockers)
    targets = find_targets(ctx, SimNBVPlanner().predict(observed, ctx.completer), ctx.options, 0.0)
    pred = np.arange(targets.n_frontier, len(targets.xyz))
    return targets.xyz[pred], simulated_visibility(side, targets, ctx.intrinsics, pred)[0][0]


@pytest.mark.parametrize("blockers", ["targets", "prediction", "surfels"])
def test_simulated_capture_sees_the_predicted_surface_that_faces_the_camera(blockers):
    """The predicted voxels are blockers too, so each must not hide itself: from a side view, the predicted
    (unobserved) lower half of a sphere is seen where it faces the camera, and nowhere else (on a convex
    surface, facing the eye is exactly being visible; the targets are 2 mm voxel centres, up to 1.7 mm off the
    8 cm sphere, so within 0.03 of the silhouette the sign of `facing` does not decide it)."""
    side = _side_view()
    t_xyz, seen = _predicted_seen(side, blockers=blockers)
    assert len(t_xyz) > 1000
    eye = side.eyes_xyz[0]
    outward = (t_xyz - CENTRE) / np.linalg.norm(t_xyz - CENTRE, axis=1, keepdims=True)
    to_eye = (eye - t_xyz) / np.linalg.norm(eye - t_xyz, axis=1, keepdims=True)
    facing = np.einsum("pj,pj->p", outward, to_eye)
    assert seen[facing > 0.7].mean() > 0.9                      # squarely facing: seen
    assert not seen[facing < -0.03].any()                       # the far side: hidden by the near side


@pytest.mark.parametrize("grazing_deg", [5, 8, 12])
def test_surfels_let_a_grazing_view_see_the_predicted_surface_that_voxel_cubes_hide(grazing_deg):
    """A vertical wall whose top strip the top-down view observed, the rest predicted (P_p = the wall): a camera
    level with it, a few degrees off its plane, sees every predicted point in its image (nothing else is
    there). Voxel cubes of the wall stand in the way of such rays; squares in the wall's plane do not."""
    from sempnbv_cli.geometry.backproject import pixel_indices_batch
    from sempnbv_cli.planners.sim import find_targets, simulated_visibility
    from sempnbv_cli.sensors.poses import look_at

    y, z = np.meshgrid(np.arange(-0.05, 0.05, 0.001), np.arange(0.25, 0.35, 0.001))
    wall = np.stack([np.full(y.size, 0.001), y.ravel(), z.ravel()], axis=1)
    observed = wall[wall[:, 2] > 0.33]
    a = np.radians(grazing_deg)
    eye = CENTRE + 0.30 * np.array([np.sin(a), np.cos(a), 0.0])
    T = look_at(eye, CENTRE)
    view = RichCandidates(T[None], eye[None], CENTRE[None], np.zeros(1, int), np.array([0.30]), np.zeros(1, int))
    seen_share = {}
    for blockers in ("prediction", "surfels"):
        ctx = _context(observed, None, completer=FakeCompleter(wall))
        ctx.options = PlannerOptions(sim_predicted_blockers=blockers)
        targets = find_targets(ctx, SimNBVPlanner().predict(observed, ctx.completer), ctx.options, 0.0)
        pred = np.arange(targets.n_frontier, len(targets.xyz))
        assert len(pred) > 1000
        in_image = pixel_indices_batch(targets.xyz[pred], ctx.intrinsics.K, T[None], ctx.intrinsics.width_px,
                                       ctx.intrinsics.height_px, 0.05, 1.5)[0][0] >= 0
        assert in_image.all()
        seen_share[blockers] = simulated_visibility(view, targets, ctx.intrinsics, pred)[0][0].mean()
    assert seen_share["surfels"] > 0.9
    assert seen_share["prediction"] < 0.2


def test_a_neighbours_measured_leaves_hide_what_lies_behind_them():
    from sempnbv_cli.geometry.voxels import OBSTACLE_VOXEL_M, first_per_voxel

    side = _side_view()
    # a neighbour's leaf halfway between that camera and the plant, one point per voxel as fusion hands it over
    eye = side.eyes_xyz[0]
    u, v = np.meshgrid(np.linspace(-0.1, 0.1, 201), np.linspace(-0.1, 0.1, 201))
    normal = (eye - CENTRE) / np.linalg.norm(eye - CENTRE)
    a = np.cross(normal, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    leaf = 0.5 * (eye + CENTRE) + u.reshape(-1, 1) * a + v.reshape(-1, 1) * np.cross(normal, a)
    leaf = leaf[first_per_voxel(leaf, OBSTACLE_VOXEL_M)]
    assert _predicted_seen(side)[1].sum() > 500
    assert not _predicted_seen(side, leaf)[1].any()


def test_targets_carry_the_organ_of_the_nearest_observation_and_split_by_it():
    """Each target takes the organ of its nearest occupied voxel (checked against the nearest observed point,
    away from the border between the two organs), and `Targets.subset` keeps one organ's targets, frontier
    first."""
    from scipy.spatial import cKDTree

    from sempnbv_cli.planners.sim import find_targets

    observed = _top_down_seen()
    labels = np.where(observed[:, 0] > CENTRE[0], 1, 2).astype(np.uint8)       # +x half stem, −x half leaf
    ctx = _context(observed, None, completer=FakeCompleter(SPHERE))
    ctx.observed = LabeledPoints(observed, labels, np.ones(len(observed), np.uint16))
    targets = find_targets(ctx, SimNBVPlanner().predict(observed, ctx.completer), ctx.options, 1.0)
    assert targets.n_frontier > 50 and targets.n_predicted > 50
    nearest = labels[cKDTree(observed).query(targets.xyz)[1]]
    clear = np.abs(targets.xyz[:, 0] - CENTRE[0]) > 0.01
    np.testing.assert_array_equal(targets.organ[clear], nearest[clear])
    stems = targets.subset(targets.organ == 1)
    assert (stems.organ == 1).all() and 0 < len(stems.xyz) < len(targets.xyz)
    assert stems.n_frontier == int((targets.organ[:targets.n_frontier] == 1).sum())
    assert stems.n_frontier + stems.n_predicted == len(stems.xyz)
    np.testing.assert_array_equal(stems.xyz, targets.xyz[targets.organ == 1])
    np.testing.assert_array_equal(stems.tolerance_m, targets.tolerance_m[targets.organ == 1])


def test_stem_aims_look_at_the_stem_labelled_targets():
    """With one stem aim the candidates also look at the weighted mean of the stem-labelled targets (one k-means
    cluster is that mean, computed here with np.average), in both variants (`sim:whole` weighs the targets
    alike, so its mean differs); without stems there is no extra aim."""
    from sempnbv_cli.planners.sim import find_targets

    observed = _top_down_seen()
    labels = np.where(observed[:, 0] > CENTRE[0] + 0.04, 1, 2).astype(np.uint8)   # a stem strip on the +x side
    ctx = _context(observed, None, completer=FakeCompleter(SPHERE))
    n_dir, n_radii = len(view_directions()), len(PlannerOptions().candidate_radii_m)
    for arg in (None, "whole"):
        planner = SimNBVPlanner(arg, PlannerOptions(sim_stem_aims=1))
        for stem_labels, n_aims in ((labels, 2), (np.full_like(labels, 2), 1)):
            ctx.observed = LabeledPoints(observed, stem_labels, np.ones(len(observed), np.uint16))
            targets = find_targets(ctx, planner.predict(observed, ctx.completer), planner.options,
                                   planner.organ_exponent)
            stem = targets.organ == 1
            cands, info = planner.candidates(ctx, targets)
            assert info["n_candidates"] == n_aims * n_radii * n_dir and len(cands.aims_xyz) == n_aims
            np.testing.assert_allclose(cands.aims_xyz[0], CENTRE)
            if n_aims == 2:
                assert 0 < stem.sum() < len(stem)
                np.testing.assert_allclose(cands.aims_xyz[1], np.average(targets.xyz[stem], axis=0,
                                                                         weights=targets.weight[stem]), atol=1e-9)
                assert cands.aims_xyz[1][0] > CENTRE[0] + 0.02 and (cands.aim_of == 1).any()
    close = SimNBVPlanner(None, PlannerOptions(sim_stem_aims=1, aim_radii_m=[0.25]))
    ctx.observed = LabeledPoints(observed, labels, np.ones(len(observed), np.uint16))
    targets = find_targets(ctx, close.predict(observed, ctx.completer), close.options, close.organ_exponent)
    cands, info = close.candidates(ctx, targets)
    assert info["n_candidates"] == (n_radii + 1) * n_dir
    np.testing.assert_allclose(cands.radius_m[cands.aim_of == 1], 0.25)


def test_predicted_blockers_are_the_prediction_voxels_outside_the_observed_map_voxels():
    """P_p hides as its own 2 mm voxels, except where an observed 4 mm map voxel holds them already (checked one
    point at a time with floor division)."""
    from sempnbv_cli.planners.sim import predicted_blocker_keys

    rng = np.random.default_rng(3)
    complete = rng.uniform(-0.02, 0.02, (3000, 3))
    observed = complete[complete[:, 0] > 0.005]
    occupied = np.unique(pack_voxel_indices(np.floor(observed / 0.004).astype(np.int64)))
    keys = predicted_blocker_keys(complete, occupied, 0.002, 0.004)
    fine = np.floor(complete / 0.002).astype(np.int64)
    coarse_key = pack_voxel_indices(np.floor((fine + 0.5) * 0.002 / 0.004).astype(np.int64))
    expected = np.unique(pack_voxel_indices(fine)[~np.isin(coarse_key, occupied)])
    np.testing.assert_array_equal(keys, expected)
    assert 0 < len(keys) < len(np.unique(pack_voxel_indices(fine)))


def test_a_completer_that_knows_the_organs_labels_the_predicted_targets():
    """With `sim_organ_source: completer`, a predicted target takes the organ of the nearest true sample of the
    truth completer (an independent k-d tree here), and an organ that nothing observed yet gets the largest
    weight; by default it takes the organ of its nearest observed voxel (all leaf here)."""
    from scipy.spatial import cKDTree

    from sempnbv_cli.planners.sim import find_targets

    truth_labels = np.where(SPHERE[:, 2] < CENTRE[2] - 0.04, 1, 2).astype(np.uint8)    # the bottom cap is stem
    truth = TruthCompleter(LabeledPoints(SPHERE, truth_labels, np.ones(len(SPHERE), np.uint16)))
    # the truth completer keeps one sample per 2 mm voxel, so compare away from the border between the organs
    clear = np.abs(SPHERE[:, 2] - (CENTRE[2] - 0.04)) > 0.004
    np.testing.assert_array_equal(truth.organs(SPHERE[clear]), truth_labels[clear])
    observed = _top_down_seen()
    ctx = _context(observed, None, completer=truth)
    prediction = SimNBVPlanner().predict(observed, truth)
    ctx.options = PlannerOptions()
    default = find_targets(ctx, prediction, ctx.options, 1.0)
    assert (default.organ == 2).all()
    ctx.options = PlannerOptions(sim_organ_source="completer")
    targets = find_targets(ctx, prediction, ctx.options, 1.0)
    pred = slice(targets.n_frontier, None)
    expected = truth_labels[cKDTree(SPHERE).query(targets.xyz[pred])[1]]
    away = np.abs(targets.xyz[pred][:, 2] - (CENTRE[2] - 0.04)) > 0.004
    np.testing.assert_array_equal(targets.organ[pred][away], expected[away])
    assert (expected == 1).sum() > 50 and (expected == 2).sum() > 50
    assert (targets.organ[:targets.n_frontier] == 2).all()
    w_max = PlannerOptions().sim_organ_weight_max
    organ = targets.organ[pred]
    np.testing.assert_allclose(targets.weight[pred][organ == 1], w_max)
    np.testing.assert_allclose(targets.weight[pred][organ == 2], 1.0)
    np.testing.assert_array_equal(targets.xyz, default.xyz)
