import math

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners.base import PlanContext
from sempnbv_cli.planners.even import grid_angles, paper_grid_poses
from sempnbv_cli.planners.volumetric import OccupancyMap, VolumetricPlanner, information_gain, rear_side_voxels

CENTRE = np.array([0.05, -0.1, 0.15])
V = 0.005


def _labeled(xyz):
    return LabeledPoints(np.asarray(xyz, np.float32), np.full(len(xyz), 2, np.uint8), np.zeros(len(xyz), np.uint16))


def test_occupancy_rays_blocked_only_by_occupied_voxels():
    omap = OccupancyMap(np.array([[0.0025, 0.0025, 0.0025]]), V)    # one occupied voxel [0, 5 mm)³
    eye = np.array([[0.0025, 0.0025, 1.0]])
    targets = np.array([[0.0025, 0.0025, -0.0025],                  # straight behind the voxel: hidden
                        [0.0075, 0.0025, -0.0025],                  # the diagonal neighbour below: visible
                        [0.0025, 0.0025, 0.0075]])                  # in front: visible
    np.testing.assert_array_equal(omap.reaches(eye, targets), [[False, True, True]])


def _brute_force_reaches(occupied_ijk, voxel_m, eyes, targets, tol_m):
    """Slab test of every ray segment against every occupied cube: is none hit before `tol_m` short of its end?"""
    lo, hi = occupied_ijk * voxel_m, (occupied_ijk + 1) * voxel_m
    out = []
    for e, t in zip(eyes, targets):
        d = t - e
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - e) / d, (hi - e) / d
        near = np.nanmax(np.minimum(t0, t1), axis=1)
        far = np.nanmin(np.maximum(t0, t1), axis=1)
        hit = (near <= far) & (far > 0) & (near < 1 - tol_m / np.linalg.norm(d))
        out.append(not hit.any())
    return np.array(out)


def test_ray_casting_on_boundary_faces_matches_a_slab_test_on_every_cube():
    # a solid 6 × 6 × 6 block (its inner faces are not in the scene) and a scattered layer beside it
    rng = np.random.default_rng(3)
    block = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    scatter = rng.integers(-8, 14, (60, 3)) * [1, 1, 0] + [0, 0, 9]
    ijk = np.unique(np.vstack([block, scatter]), axis=0)
    omap = OccupancyMap((ijk + 0.5) * V, V)
    eyes = rng.normal(size=(400, 3))
    eyes = 0.015 + 0.2 * eyes / np.linalg.norm(eyes, axis=1, keepdims=True)
    targets = omap.centres_m(omap.shell_ijk())[rng.integers(0, len(omap.shell_ijk()), 400)]
    expected = _brute_force_reaches(ijk, V, eyes, targets, 0.05 * V)
    np.testing.assert_array_equal(omap.reaches_pairs(eyes, targets), expected)
    assert 0.1 < expected.mean() < 0.9
    # several Embree threads answer the same
    np.testing.assert_array_equal(OccupancyMap((ijk + 0.5) * V, V, threads=2).reaches_pairs(eyes, targets), expected)


def test_rear_side_of_an_observed_wall():
    # a 10 × 10 wall of voxels in the plane i = 0, seen from far along +x: the rear side is the i = −1 layer
    j, k = np.meshgrid(np.arange(10), np.arange(10), indexing="ij")
    wall = (np.stack([np.zeros(100), j.ravel(), k.ravel()], 1) + 0.5) * V
    omap = OccupancyMap(wall, V)
    cam = np.array([[1.0, 0.025, 0.025]])
    rear = rear_side_voxels(omap, cam)
    assert len(omap.shell_ijk()) == 100 + 100 + 4 * 10
    assert {tuple(r) for r in rear.tolist()} == {(-1, a, b) for a in range(10) for b in range(10)}
    gain, stats = information_gain(wall, cam, np.array([[-1.0, 0.025, 0.025], [1.0, 0.025, 0.025]]), V)
    assert gain.tolist() == [100, 0] and stats["n_rear_side"] == 100


def _half_observed_sphere(n=8000, radius_m=0.06):
    u = np.random.default_rng(0).normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return CENTRE + radius_m * u[u[:, 0] > 0]                 # only the +x half has been seen


def test_volumetric_prefers_the_unseen_side():
    observed = _half_observed_sphere()
    captured = paper_grid_poses(CENTRE, 0.4)[[2]]             # grid index 2: (45°, 0°), on the +x side
    ctx = PlanContext(step=1, n_views=8, centre_world=CENTRE, radius_m=0.4, observed=_labeled(observed),
                      captured_T_world_cam=captured, is_reachable=lambda T: True, rng=np.random.default_rng(0))
    r = VolumetricPlanner(None, PlannerOptions()).plan(ctx)
    assert r.T_world_cam[0, 3] < CENTRE[0]                    # the chosen camera looks at the unseen −x side
    ig = np.array(r.info["ig"])
    _, theta = grid_angles(np.arange(80), "paper")
    back = np.abs(np.degrees(theta) - 180.0) <= 45.0
    front = (np.degrees(theta) <= 45.0) | (np.degrees(theta) >= 315.0)
    assert ig[back].mean() > 3 * ig[front].mean()
    assert r.info["n_rear_side"] > 0 and set(r.timings_s) == {"candidates", "other"}


def test_volumetric_takes_best_reachable():
    observed = _half_observed_sphere()
    captured = paper_grid_poses(CENTRE, 0.4)[[2]]

    def low_polar(T):                                          # reach only the 9° and 27° rows
        d = T[:3, 3] - CENTRE
        return math.degrees(math.acos(d[2] / np.linalg.norm(d))) < 30

    ctx = PlanContext(step=1, n_views=8, centre_world=CENTRE, radius_m=0.4, observed=_labeled(observed),
                      captured_T_world_cam=captured, is_reachable=low_polar, rng=np.random.default_rng(0))
    r = VolumetricPlanner(None, PlannerOptions()).plan(ctx)
    ig = np.array(r.info["ig"])
    reachable = np.array([low_polar(T) for T in paper_grid_poses(CENTRE, 0.4)])
    assert reachable[r.info["grid_index"]] and r.info["best_ig"] == ig[reachable].max()
    ctx.is_reachable = lambda T: False
    assert VolumetricPlanner(None, PlannerOptions()).plan(ctx).T_world_cam is None


def test_volumetric_with_nothing_observed_uses_grid_order():
    ctx = PlanContext(step=1, n_views=8, centre_world=CENTRE, radius_m=0.4, observed=_labeled(np.zeros((0, 3))),
                      captured_T_world_cam=np.eye(4)[None], is_reachable=lambda T: True,
                      rng=np.random.default_rng(0))
    r = VolumetricPlanner(None, PlannerOptions()).plan(ctx)
    assert r.info["grid_index"] == 0 and set(r.info["ig"]) == {0}
