import numpy as np
import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LEAF, STEM, LabeledPoints
from sempnbv_cli.planners.base import TIMING_KEYS, PlanContext
from sempnbv_cli.planners.semp import SempNBVPlanner, organ_ratio
from sempnbv_cli.planners.whole import WholeNBVPlanner
from sempnbv_cli.sensors.poses import camera_centre, optical_axis
from sempnbv_cli.sensors.samplers import top_down_pose

CENTRE = np.array([0.0, 0.0, 0.30])
SPACING = 0.005
#: The fake completion of every organ has this many points: its input, a cluster of new points, padding.
N_PRED = 4500


def _grid(nx, ny, origin, ex, ey):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return np.asarray(origin) + SPACING * (i.reshape(-1, 1) * ex + j.reshape(-1, 1) * ey)


X, Y, Z = np.eye(3)
# stem: 250 observed points (a vertical 5 × 12.5 cm strip), 300 new predicted points 5 cm beside it
STEM_OBS = _grid(10, 25, [0.10, 0.00, 0.25], Y, Z)
STEM_NEW = _grid(10, 30, [0.15, 0.00, 0.25], Y, Z)
# leaf: 2,000 observed points (a horizontal 20 × 25 cm sheet), 720 new predicted points 6 cm below it
LEAF_OBS = _grid(40, 50, [-0.15, -0.15, 0.30], X, Y)
LEAF_NEW = _grid(24, 30, [-0.10, -0.10, 0.24], X, Y)


class OrganCompleter:
    """Completes an organ input into input + that organ's new cluster + copies of the input (N_PRED points);
    the organ is recognised by the input's centroid."""

    def __init__(self):
        self.calls: list[str] = []
        #: the organ ids the planner said its inputs are
        self.organ_ids: list[int | None] = []

    def predict(self, pts, organ=None):
        self.organ_ids.append(organ)
        pts = np.asarray(pts, dtype=np.float64)
        organ = "stem" if np.linalg.norm(pts.mean(0) - STEM_OBS.mean(0)) < 0.05 else "leaf"
        self.calls.append(organ)
        new = STEM_NEW if organ == "stem" else LEAF_NEW
        pad = pts[np.arange(N_PRED - len(pts) - len(new)) % len(pts)]
        return np.vstack([pts, new, pad]).astype(np.float32)


def _observed(whole_labels=False):
    xyz = np.vstack([STEM_OBS, LEAF_OBS])
    sem = np.concatenate([np.full(len(STEM_OBS), STEM), np.full(len(LEAF_OBS), LEAF)])
    if whole_labels:
        sem[:] = LEAF
    return LabeledPoints(xyz, sem, np.ones(len(xyz)))


def _ctx(options, observed=None, reachable=lambda T: True):
    return PlanContext(step=1, n_views=8, centre_world=CENTRE, radius_m=0.4,
                       observed=observed if observed is not None else _observed(),
                       captured_T_world_cam=top_down_pose(CENTRE)[None], is_reachable=reachable,
                       rng=np.random.default_rng(0), options=options, completer=OrganCompleter())


def _opts(**kw):
    return PlannerOptions(log_grid_points=5, log_grid_refine=1, **kw)


def test_reconstructed_ratio_prefers_the_least_reconstructed_organ():
    opts = _opts()
    res = SempNBVPlanner(None, opts).plan(_ctx(opts))
    # |P_n| / |P_i|: stem 300 / 250 = 1.2, leaf 720 / 2000 = 0.36
    assert res.info["ratios"] == {"stem": pytest.approx(1.2), "leaf": pytest.approx(0.36)}
    assert res.info["organ"] == "stem" and res.info["organ_rank"] == 0
    assert res.info["segments"]["stem"]["n_new"] == 300 and res.info["segments"]["leaf"]["n_new"] == 720
    # the view looks at the stem's new points
    eye = camera_centre(res.T_world_cam)
    target = STEM_NEW.mean(0)
    np.testing.assert_allclose(optical_axis(res.T_world_cam), (target - eye) / np.linalg.norm(target - eye),
                               atol=1e-6)
    assert set(res.timings_s) == set(TIMING_KEYS)
    assert res.predicted_xyz.shape == (2 * N_PRED, 3)


def test_predicted_ratio_follows_the_paper():
    opts = _opts(ratio="predicted")
    res = SempNBVPlanner(None, opts).plan(_ctx(opts))
    # |P_n| / |P_p|: stem 300 / 4500, leaf 720 / 4500
    assert res.info["ratios"] == {"stem": pytest.approx(300 / N_PRED), "leaf": pytest.approx(720 / N_PRED)}
    assert res.info["organ"] == "leaf"


def test_forced_organ_and_fallback():
    opts = _opts()
    ctx = _ctx(opts)
    res = SempNBVPlanner("leaf", opts).plan(ctx)
    assert res.info["organ"] == "leaf" and res.info["forced_used"]
    assert ctx.completer.calls == ["leaf"]                             # only the forced organ is planned
    assert ctx.completer.organ_ids == [2]                              # and said to be the leaf's cloud
    ctx = _ctx(opts)
    res = SempNBVPlanner("flower", opts).plan(ctx)                    # no flower: SemP-NBV
    assert res.info["organ"] == "stem" and not res.info["forced_used"]
    assert sorted(ctx.completer.calls) == ["leaf", "stem"]
    with pytest.raises(ValueError):
        SempNBVPlanner("root", opts)


def test_min_segment_points_and_next_organ_when_unreachable():
    opts = _opts(min_segment_points=300)                              # the 250-point stem no longer counts
    res = SempNBVPlanner(None, opts).plan(_ctx(opts))
    assert res.info["organ"] == "leaf" and list(res.info["ratios"]) == ["leaf"]

    opts = _opts()
    stem_target = STEM_NEW.mean(0)

    def reach(T):           # the arm cannot reach any view aimed at the stem's new points
        d = stem_target - camera_centre(T)
        return not np.allclose(optical_axis(T), d / np.linalg.norm(d), atol=1e-6)

    res = SempNBVPlanner(None, opts).plan(_ctx(opts, reachable=reach))
    assert res.info["organ"] == "leaf" and res.info["organ_rank"] == 1 and res.T_world_cam is not None
    assert res.info["n_tried"] > 1


def test_whole_labelled_scene_reduces_to_wholenbv():
    opts = _opts()
    obs = _observed(whole_labels=True)
    semp = SempNBVPlanner(None, opts).plan(_ctx(opts, observed=obs))
    whole = WholeNBVPlanner(None, opts).plan(_ctx(opts, observed=obs))
    assert semp.info["organ"] == "leaf" and list(semp.info["ratios"]) == ["leaf"]
    np.testing.assert_allclose(semp.T_world_cam, whole.T_world_cam)
    assert semp.info["scores"] == whole.info["scores"]


def test_organ_ratio_definitions():
    class Seg:
        n_new, n_observed, pred_xyz = 30, 120, np.zeros((600, 3))

    assert organ_ratio(Seg, "reconstructed") == pytest.approx(0.25)
    assert organ_ratio(Seg, "predicted") == pytest.approx(0.05)
    with pytest.raises(ValueError):
        organ_ratio(Seg, "other")
