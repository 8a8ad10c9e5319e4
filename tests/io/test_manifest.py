"""Run manifests: the commit and machine of the run, and the earlier invocations of a resumed stage."""

import json

from sempnbv_cli.io.manifest import MAX_EARLIER_RUNS, RunRecord, machine


def test_a_resumed_stage_keeps_the_earlier_invocations(tmp_path):
    first = RunRecord(tmp_path, "demo", {"x": 1}, seed=3)
    first.started = "2026-01-01T00:00:00+0000"
    first.finish(computed=5, skipped=0)
    second = RunRecord(tmp_path, "demo", {"x": 1}, seed=3)
    second.finish(computed=0, skipped=5)
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert m["computed"] == 0 and m["skipped"] == 5
    assert len(m["earlier_runs"]) == 1
    assert m["earlier_runs"][0]["started"] == "2026-01-01T00:00:00+0000"
    assert m["earlier_runs"][0]["computed"] == 5 and "commit" in m["earlier_runs"][0]
    for _ in range(MAX_EARLIER_RUNS + 3):
        RunRecord(tmp_path, "demo", {"x": 1}).finish()
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert len(m["earlier_runs"]) == MAX_EARLIER_RUNS
    assert "earlier_runs" not in m["earlier_runs"][-1]


def test_an_unreadable_old_manifest_is_replaced_and_named_manifests_are_separate(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    RunRecord(tmp_path, "demo", {"x": 1}).finish()
    assert "earlier_runs" not in json.loads((tmp_path / "manifest.json").read_text())
    RunRecord(tmp_path, "sheet", None, name="sheet.png").finish()
    named = json.loads((tmp_path / "sheet.png.manifest.json").read_text())
    assert "earlier_runs" not in named and named["machine"]["cpus"] == machine()["cpus"]
