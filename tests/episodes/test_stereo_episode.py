"""Stereo (SGBM) episodes with every trustworthy-depth filter on (multi-view consistency included): deterministic,
resumable, and the filters only touch stereo depth."""

import pytest
from nbv_fixtures import TIMING, tiny_config

from sempnbv_cli.episodes.results import read_csv
from sempnbv_cli.episodes.runner import run_nbv


def _cfg(**kw):
    base = {"width_px": 320, "height_px": 180, "species": ["T"], "planners": ["even:27"], "seeds": 2,
            "depth_source": "sgbm", "stereo_filters": {"min_views": 2}}
    return tiny_config(**(base | kw))


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module")
def sgbm_run(tmp_path_factory, plant_cache_dir):
    out = tmp_path_factory.mktemp("sgbm-ref")
    run_nbv(_cfg(), out, cache_dir=plant_cache_dir)
    return out


def test_a_stereo_run_is_deterministic_and_resumes_with_the_same_rows(sgbm_run, tmp_path, plant_cache_dir):
    """A second run, killed after its first episode and resumed, gives the reference run's rows: the episode it
    computed afresh, the one it skipped and the one the resume computed."""

    def kill_after_first(event, value):
        if event == "done":
            raise KeyboardInterrupt

    killed = tmp_path / "killed"
    with pytest.raises(KeyboardInterrupt):
        run_nbv(_cfg(), killed, cache_dir=plant_cache_dir, progress=kill_after_first)
    events = []
    run_nbv(_cfg(), killed, cache_dir=plant_cache_dir, progress=lambda e, v: events.append(e))
    assert events.count("skipped") == 1 and events.count("done") == 1
    assert _strip(read_csv(killed / "steps.csv")) == _strip(read_csv(sgbm_run / "steps.csv"))
    assert {float(r["precision_2mm"]) for r in read_csv(sgbm_run / "steps.csv")} != {1.0}   # stereo, not GT
    clouds = sorted((sgbm_run / "clouds").glob("*.ply"))
    assert clouds and all((killed / "clouds" / c.name).read_bytes() == c.read_bytes() for c in clouds)


def test_with_two_views_to_agree_the_metrics_count_only_agreed_voxels(sgbm_run):
    steps = read_csv(sgbm_run / "steps.csv")
    first = [r for r in steps if r["step"] == "0"]
    assert first and all(int(r["fused_points"]) == 0 and float(r["observed_2mm"]) == 0 for r in first)
    assert all(int(r["n_points"]) > 0 for r in first)            # the view itself did see the plant
    later = [r for r in steps if r["step"] == "2"]
    assert all(int(r["fused_points"]) > 0 and 0 < float(r["coverage_5mm"]) <= 1 for r in later)


def test_the_filters_drop_stereo_points_and_leave_gt_depth_alone(sgbm_run, tmp_path, plant_cache_dir):
    off = {"stereo_filters": {"enabled": False}}
    run_nbv(_cfg(**off), tmp_path / "off", cache_dir=plant_cache_dir)
    on_rows, off_rows = read_csv(sgbm_run / "episodes.csv"), read_csv(tmp_path / "off" / "episodes.csv")
    for on, raw in zip(on_rows, off_rows):
        assert 0 < int(on["fused_points"]) < int(raw["fused_points"])
        assert float(on["precision_5mm"]) >= float(raw["precision_5mm"])
    run_nbv(_cfg(depth_source="gt", seeds=1), tmp_path / "gt", cache_dir=plant_cache_dir)
    run_nbv(_cfg(depth_source="gt", seeds=1, **off), tmp_path / "gt-off", cache_dir=plant_cache_dir)
    assert _strip(read_csv(tmp_path / "gt" / "steps.csv")) == _strip(read_csv(tmp_path / "gt-off" / "steps.csv"))
