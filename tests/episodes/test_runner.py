"""`run_nbv` on the built-in test scene (taro and its neighbours): tables, files, determinism, resume."""

import json

import numpy as np
import pytest
from nbv_fixtures import TIMING, tiny_config

from sempnbv_cli.episodes.results import read_csv
from sempnbv_cli.episodes.runner import DEFAULT_CKPT, PlannerInfo, resolve_checkpoint, run_nbv
from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.geometry.types import LABEL_COLORS
from sempnbv_cli.io.manifest import RunRecord, sha256_file
from sempnbv_cli.io.ply import read_ply
from sempnbv_cli.planners import parse_planner_spec

REQUIRED_STEP_COLUMNS = ("plant species planner seed step cam_x cam_y cam_z reachable observed_2mm observed_5mm "
                         "coverage_2mm coverage_5mm new_points plan_s motion_s coverage_visible_2mm "
                         "coverage_visible_5mm completion_s candidates_s hpr_s other_s organ radius_m "
                         "system_s").split()
EPISODE_TIMING = TIMING | {"plan_s_median"}


def _cfg(**kw):
    return tiny_config(species=["T"], seeds=2, **kw)


def _strip(rows, timing=TIMING):
    return [{k: v for k, v in r.items() if k not in timing} for r in rows]


@pytest.fixture(scope="module")
def reference(tmp_path_factory, plant_cache_dir):
    out = tmp_path_factory.mktemp("nbv-ref")
    events = []
    run = run_nbv(_cfg(), out, cache_dir=plant_cache_dir, progress=lambda e, v: events.append((e, v)))
    return out, run, events


def test_tables_have_the_issue_columns_one_row_per_step_and_episode(reference):
    out, run, events = reference
    steps, episodes = read_csv(out / "steps.csv"), read_csv(out / "episodes.csv")
    assert events[0] == ("start", 6) and [e for e, _ in events[1:]] == ["done"] * 6
    for col in REQUIRED_STEP_COLUMNS:
        assert col in steps[0], col
    assert len(steps) == 1 * 3 * 2 * 3 and len(episodes) == 6
    order = [(r["planner"], r["seed"], r["step"]) for r in steps]
    assert order == [(p, s, k) for p in ("even:27", "random", "oracle") for s in ("0", "1") for k in "012"]
    assert {r["plant"] for r in steps} == {"taro#0"} and {r["species"] for r in steps} == {"taro"}
    for e in episodes:
        assert e["system_time"] == "modelled" and int(e["views"]) == 3
        mine = [r for r in steps if (r["planner"], r["seed"]) == (e["planner"], e["seed"])]
        assert e["coverage_2mm"] == mine[-1]["coverage_2mm"] and e["observed_5mm"] == mine[-1]["observed_5mm"]
        assert float(e["motion_s"]) == pytest.approx(sum(float(r["motion_s"]) for r in mine))
        cov = [float(r["coverage_2mm"]) for r in mine]
        assert cov == sorted(cov) and 0 < cov[0] and cov[-1] <= 1
    for name in ("resolved_config.yaml", "manifest.json", "bounds.csv"):
        assert (out / name).is_file()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stage"] == "nbv" and manifest["computed"] == 6 and manifest["system_time"] == "modelled"


def test_fused_clouds_are_labelled_and_coloured_by_organ(reference):
    out, run, _ = reference
    for e in read_csv(out / "episodes.csv"):
        elements, comments = read_ply(out / e["cloud_ply"])
        v = elements["vertex"]
        assert len(v["x"]) == int(e["fused_points"]) and comments["planner"] == e["planner"]
        rgb = np.stack([v["red"], v["green"], v["blue"]], axis=1)
        np.testing.assert_array_equal(rgb, LABEL_COLORS[v["label"]])
        assert set(np.unique(v["label"])) <= {1, 2, 3} and (v["instance"] == 12).all()


def test_oracle_stays_within_the_bounds_and_seeds_change_the_scene(reference):
    out, _, _ = reference
    bounds = read_csv(out / "bounds.csv")
    steps = read_csv(out / "steps.csv")
    for seed in ("0", "1"):
        b = {int(r["k"]): r for r in bounds if r["seed"] == seed}
        for r in (r for r in steps if r["seed"] == seed and r["planner"] == "oracle"):
            k = int(r["step"]) + 1
            assert float(r["coverage_2mm"]) <= float(b[k]["online_bound_coverage_2mm"]) + 1e-12
            assert float(b[k]["greedy_coverage_2mm"]) <= float(b[k]["bound_coverage_2mm"]) + 1e-12
    top = [r for r in steps if r["step"] == "0"]
    by_seed = {s: {r["observed_2mm"] for r in top if r["seed"] == s} for s in ("0", "1")}
    assert len(by_seed["0"]) == len(by_seed["1"]) == 1          # the top view is the same for every planner
    assert by_seed["0"] != by_seed["1"]                          # … and re-rolled by the seed


def test_same_seed_gives_identical_rows(reference, tmp_path, plant_cache_dir):
    out, _, _ = reference
    run_nbv(_cfg(), tmp_path, cache_dir=plant_cache_dir)
    assert _strip(read_csv(tmp_path / "steps.csv")) == _strip(read_csv(out / "steps.csv"))
    assert _strip(read_csv(tmp_path / "episodes.csv"), EPISODE_TIMING) == _strip(read_csv(out / "episodes.csv"),
                                                                                 EPISODE_TIMING)
    assert read_csv(tmp_path / "bounds.csv") == read_csv(out / "bounds.csv")


def test_without_the_visibility_pass_the_episodes_are_the_same(reference, tmp_path, plant_cache_dir):
    out, _, _ = reference
    run_nbv(_cfg(visibility=False), tmp_path, cache_dir=plant_cache_dir)
    visible = ("coverage_visible_2mm", "coverage_visible_5mm")
    assert all(r.get(k, "") == "" for r in read_csv(tmp_path / "steps.csv") for k in visible)
    assert _strip(read_csv(tmp_path / "steps.csv"), TIMING | set(visible)) == _strip(
        read_csv(out / "steps.csv"), TIMING | set(visible))
    assert read_csv(tmp_path / "bounds.csv") == [] and not any((tmp_path / "visibility").glob("*"))


def test_killed_run_resumes_with_only_the_missing_episodes(reference, tmp_path, plant_cache_dir):
    out, _, _ = reference

    def kill_after_first(event, value):
        if event == "done":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_nbv(_cfg(), tmp_path, cache_dir=plant_cache_dir, progress=kill_after_first)
    first = sorted(p.name for p in (tmp_path / "episodes").glob("*.json"))
    assert first == ["taro-0__even-27__s0.json"]     # killed right after the first episode's files were written
    events = []
    run = run_nbv(_cfg(), tmp_path, cache_dir=plant_cache_dir, progress=lambda e, v: events.append((e, v)))
    assert [e for e, _ in events].count("skipped") == 1 and len(run.computed) == 5
    assert ("skipped", "taro#0 / even:27 / seed 0") in events
    assert _strip(read_csv(tmp_path / "steps.csv")) == _strip(read_csv(out / "steps.csv"))
    again = []
    run_nbv(_cfg(), tmp_path, cache_dir=plant_cache_dir, progress=lambda e, v: again.append(e))
    assert again.count("skipped") == 6 and "done" not in again
    with pytest.raises(InputError, match="different nbv config"):
        run_nbv(_cfg(width_px=192, height_px=108), tmp_path, cache_dir=plant_cache_dir)


@pytest.mark.slow
def test_parallel_workers_give_the_same_tables(reference, tmp_path, plant_cache_dir):
    out, _, _ = reference
    run_nbv(_cfg(), tmp_path, workers=2, cache_dir=plant_cache_dir)
    assert _strip(read_csv(tmp_path / "steps.csv")) == _strip(read_csv(out / "steps.csv"))


def test_missing_checkpoint_and_stereo_depth_are_clear_errors(tmp_path):
    whole = PlannerInfo(parse_planner_spec("whole"), "whole", 8, True, False, "model")
    even = PlannerInfo(parse_planner_spec("even"), "even:11", 8, False, False)
    assert resolve_checkpoint(tiny_config(), [even]) is None
    with pytest.raises(InputError, match=r"nope\.pt not found \(needed by planner whole\)"):
        resolve_checkpoint(tiny_config(ckpt=str(tmp_path / "nope.pt")), [even, whole])
    if not DEFAULT_CKPT.is_file():
        with pytest.raises(InputError, match="completion_tiny.pt not found"):
            resolve_checkpoint(tiny_config(), [whole])
    with pytest.raises(ConfigError, match=r"no stereo checkpoint at .*nope_stereo\.pt"):
        run_nbv(tiny_config(depth_source="net", stereo_ckpt=str(tmp_path / "nope_stereo.pt")), tmp_path)
    assert not (tmp_path / "steps.csv").exists()


def _random_tiny_checkpoint(path, seed):
    import torch

    from sempnbv_cli.models.completion import COMPLETION_CONFIGS, build_completion_model
    from sempnbv_cli.models.completion.checkpoint import save_checkpoint
    from sempnbv_cli.models.weights import plain

    torch.manual_seed(seed)
    cfg = COMPLETION_CONFIGS["tiny"]
    return save_checkpoint(path, {"model_name": "tiny", "model_config": plain(cfg),
                                  "model_state": build_completion_model(cfg).state_dict()})


def test_completion_planners_get_the_model_and_record_its_checkpoint(tmp_path, plant_cache_dir):
    ckpt = _random_tiny_checkpoint(tmp_path / "a.pt", 0)
    cfg = tiny_config(species=["T"], planners=["even:27", "pred:r1000"], ckpt=str(ckpt))
    run_nbv(cfg, tmp_path / "run", cache_dir=plant_cache_dir)
    steps = [r for r in read_csv(tmp_path / "run" / "steps.csv") if r["planner"] == "pred:r1000"]
    assert len(steps) == 3 and all(float(r["completion_s"]) > 0 for r in steps[1:])
    assert steps[1]["organ"] == "whole" and float(steps[1]["radius_m"]) == 1000.0
    rec = json.loads((tmp_path / "run" / "episodes" / "taro-0__pred-r1000__s0.json").read_text())
    assert rec["ckpt_sha256"] == sha256_file(ckpt)
    other = _random_tiny_checkpoint(tmp_path / "b.pt", 1)
    with pytest.raises(InputError, match="another completion checkpoint"):
        run_nbv(cfg.model_copy(update={"ckpt": str(other)}), tmp_path / "run", cache_dir=plant_cache_dir)


def test_stereo_depth_episodes_are_labelled_by_depth_and_compared_with_gt(tmp_path, plant_cache_dir):
    """--depth sgbm: the same episodes with depth from SGBM on the rendered pair, labelled planner@sgbm; the
    comparison report puts them beside the GT-depth episodes."""
    from sempnbv_cli.reports.nbv import write_report

    size = {"width_px": 320, "height_px": 180, "species": ["T"], "planners": ["even:27"]}
    gt_run = run_nbv(tiny_config(**size), tmp_path / "gt", cache_dir=plant_cache_dir)
    st_run = run_nbv(tiny_config(depth_source="sgbm", **size), tmp_path / "sgbm", cache_dir=plant_cache_dir)
    assert [e["planner"] for e in st_run.summaries] == ["even:27@sgbm"]
    (g,), (s,) = gt_run.summaries, st_run.summaries
    assert 0 < float(s["coverage_2mm"]) < 1 and float(s["observed_2mm"]) > 0
    gt_cams = [(r["cam_x"], r["cam_y"]) for r in read_csv(tmp_path / "gt" / "steps.csv")]
    assert gt_cams == [(r["cam_x"], r["cam_y"]) for r in read_csv(tmp_path / "sgbm" / "steps.csv")]  # same views
    assert float(g["coverage_2mm"]) > 0
    assert [r["planner"] for r in read_csv(tmp_path / "sgbm" / "steps.csv")] == ["even:27@sgbm"] * 3
    report = write_report([tmp_path / "gt", tmp_path / "sgbm"], tmp_path / "report")
    text = report.markdown.read_text()
    assert "## Ground-truth vs stereo depth" in text
    row = next(line for line in text.splitlines() if line.startswith("| even:27 | sgbm |"))
    assert row.split("|")[3].strip() == "1"                  # one common episode (taro, seed 0)


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_stereo_settings_stamp_only_stereo_depth_runs():
    from sempnbv_cli.episodes.runner import config_stamp

    fast = {"sgbm": {"mode": "3way"}, "stereo_filters": {"lr_max_diff_px": 0.0}}
    assert config_stamp(tiny_config()) == config_stamp(tiny_config(**fast))
    assert config_stamp(tiny_config(depth_source="sgbm")) != config_stamp(tiny_config(depth_source="sgbm", **fast))
    assert config_stamp(tiny_config()) != config_stamp(tiny_config(width_px=192, height_px=108))


def test_a_refused_run_changes_nothing_and_a_locked_folder_refuses(tmp_path, plant_cache_dir):
    out = tmp_path / "run"
    cfg = tiny_config(species=["T"], planners=["even:27"])
    run_nbv(cfg, out, cache_dir=plant_cache_dir)
    before = _snapshot(out)
    with pytest.raises(InputError, match="different nbv config"):
        run_nbv(cfg.model_copy(update={"width_px": 192, "height_px": 108}), out, cache_dir=plant_cache_dir)
    assert _snapshot(out) == before                          # resolved_config.yaml, manifest, stamp: all as they were
    with RunRecord(out, "nbv", lock=True):                    # another run holds the folder
        with pytest.raises(InputError, match=r"run: another sempnbv run is writing into this folder"):
            run_nbv(cfg.model_copy(update={"planners": ["random"]}), out, cache_dir=plant_cache_dir)
    assert _snapshot(out) == before


def test_tables_hold_every_episode_of_the_folder_and_stale_temporaries_go(tmp_path, plant_cache_dir):
    out = tmp_path / "run"
    run_nbv(tiny_config(species=["T"], planners=["even:27"]), out, cache_dir=plant_cache_dir)
    stale = [out / ".steps.csv.k2j3.tmp", out / "episodes" / ".taro-0__random__s0.json.x9.tmp"]
    for p in stale:
        p.write_text("half-written by a killed run")
    run = run_nbv(tiny_config(species=["T"], planners=["random"]), out, cache_dir=plant_cache_dir)
    assert run.computed == ["taro#0 / random / seed 0"] and not any(p.exists() for p in stale)
    assert [(e["planner"], e["views"]) for e in read_csv(out / "episodes.csv")] == [("random", "3"), ("even:27", "3")]
    assert [r["planner"] for r in read_csv(out / "steps.csv")] == ["random"] * 3 + ["even:27"] * 3
    assert {r["seed"] for r in read_csv(out / "bounds.csv")} == {"0"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["planners"] == ["random"] and manifest["episodes_in_folder"] == 2
