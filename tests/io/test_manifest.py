"""Run manifests: the commit and machine of the run, and the earlier invocations of a resumed stage."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.manifest import MAX_EARLIER_RUNS, RunRecord, machine

ROOT = Path(__file__).resolve().parents[2]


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


def test_nothing_is_written_before_the_run_is_accepted(tmp_path):
    (tmp_path / "resolved_config.yaml").write_text("x: old\n")
    with RunRecord(tmp_path, "demo", {"x": 2}, lock=True):
        assert (tmp_path / "resolved_config.yaml").read_text() == "x: old\n"   # refused here: nothing changed
    rec = RunRecord(tmp_path, "demo", {"x": 2})
    rec.accept()
    assert yaml.safe_load((tmp_path / "resolved_config.yaml").read_text()) == {"x": 2}
    new = tmp_path / "new"
    with pytest.raises(InputError), RunRecord(new, "demo", {"x": 1}, lock=True):
        raise InputError("refused")
    assert not new.exists()                                   # the folder the lock made is gone again


def test_a_second_run_into_a_locked_folder_refuses_naming_it(tmp_path):
    first = RunRecord(tmp_path / "run", "demo", {"x": 1}, lock=True)
    with pytest.raises(InputError, match=r"run: another sempnbv run is writing into this folder"):
        RunRecord(tmp_path / "run", "demo", {"x": 2}, lock=True)
    script = ("import sys; from sempnbv_cli.io.manifest import lock_folder; from sempnbv_cli.errors import InputError\n"
              "try:\n    lock_folder(sys.argv[1])\nexcept InputError as e:\n    print(e); sys.exit(2)")
    other = subprocess.run([sys.executable, "-c", script, str(tmp_path / "run")], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert other.returncode == 2 and "another sempnbv run" in other.stdout      # … and so does another process
    first.finish()                                            # finishing releases the lock
    with RunRecord(tmp_path / "run", "demo", {"x": 2}, lock=True) as again:
        again.finish()
    assert yaml.safe_load((tmp_path / "run" / "resolved_config.yaml").read_text()) == {"x": 2}
