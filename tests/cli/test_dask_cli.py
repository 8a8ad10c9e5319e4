"""`--executor dask` on a real Dask cluster (two worker processes on loopback): the same files as the local
executor for the same seed, a unit that fails once on a worker is retried, and a unit that keeps failing is
named in the stage's error while the other units' files are kept."""

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.config import DatasetConfig, ScenesConfig, load_stage_config
from sempnbv_cli.datasets.build import _build_shard_files, shard_path
from sempnbv_cli.episodes.episode import TIMING_COLUMNS
from sempnbv_cli.executors import ExecutorSpec, Unit, run_units
from sempnbv_cli.plants.library import PlantRef
from sempnbv_cli.scenes.generate import generate_scene
from sempnbv_cli.scenes.spec import SceneSpec
from sempnbv_cli.workers import single_threaded_workers

distributed = pytest.importorskip("distributed")

runner = CliRunner()
CI = str(Path(__file__).resolve().parents[2] / "configs" / "ci.yaml")
#: gen-dataset at CI scale, two scenes of two plants.
DATASET_ARGS = ["gen-dataset", "--config", CI, "--n", "2", "--set", "scenes.rows=1", "--set", "scenes.cols=2"]
#: run-nbv on one plant (taro): the oracle runs first (it computes the visibility cache), the others after it.
NBV_ARGS = ["run-nbv", "--config", CI, "--planner", "oracle,even:27,random", "--species", "T"]
#: Columns measured with a clock, which differ between any two runs: the planning time and its breakdown, the
#: view's wall time, and the system time (modelled motion + measured planning); episodes.csv adds their median.
TIMING = frozenset(TIMING_COLUMNS)
EPISODE_TIMING = TIMING | {"plan_s_median"}


@pytest.fixture(scope="module")
def cluster():
    with single_threaded_workers(), distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                             host="127.0.0.1", dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def datasets(cluster, tmp_path_factory):
    """The CI dataset built on the cluster (first, so that its workers fill the plant cache) and locally."""
    root = tmp_path_factory.mktemp("ds")
    cache = root / "cache"
    for name, extra in (("dask", ["--executor", "dask", "--address", cluster.scheduler_address]),
                        ("local", ["--executor", "local", "--workers", "1"])):
        r = runner.invoke(app, [*DATASET_ARGS, "--out", str(root / name), "--cache", str(cache), *extra])
        assert r.exit_code == 0, r.output
    return root


def _h5_contents(path):
    """Every dataset (path → array) and every attribute (path → value) of an HDF5 file."""
    out = {}
    with h5py.File(path, "r") as f:
        out.update({f"@{k}": v for k, v in f.attrs.items()})

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
            out.update({f"{name}@{k}": v for k, v in obj.attrs.items()})
        f.visititems(visit)
    return out


def test_gen_dataset_on_dask_writes_the_same_files_as_local(datasets):
    for kind in ("completion", "stereo"):
        a, b = _h5_contents(datasets / "dask" / f"{kind}.h5"), _h5_contents(datasets / "local" / f"{kind}.h5")
        assert a.keys() == b.keys() and any(not k.startswith("@") for k in a), kind
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{kind}.h5 {k}")
    manifest = json.loads((datasets / "dask" / "manifest.json").read_text())
    assert manifest["executor"]["kind"] == "dask" and manifest["executor"]["address"].startswith("tcp://127.0.0.1:")
    assert json.loads((datasets / "local" / "manifest.json").read_text())["executor"]["kind"] == "local"


def _csv(path, drop=frozenset()):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def test_run_nbv_on_dask_writes_the_same_tables_and_clouds_as_local(cluster, tmp_path):
    cache = tmp_path / "cache"
    for name, extra in (("dask", ["--executor", "dask", "--address", cluster.scheduler_address]),
                        ("local", ["--executor", "local", "--workers", "1"])):
        r = runner.invoke(app, [*NBV_ARGS, "--out", str(tmp_path / name), "--cache", str(cache), *extra])
        assert r.exit_code == 0, r.output
        assert "3 episodes run" in r.output, r.output
    dask, local = tmp_path / "dask", tmp_path / "local"
    steps = _csv(dask / "steps.csv", TIMING)
    assert len(steps) == 3 * 3 and steps == _csv(local / "steps.csv", TIMING)
    assert _csv(dask / "episodes.csv", EPISODE_TIMING) == _csv(local / "episodes.csv", EPISODE_TIMING)
    assert _csv(dask / "bounds.csv") == _csv(local / "bounds.csv")
    clouds = sorted(p.name for p in (dask / "clouds").glob("*.ply"))
    assert len(clouds) == 3 and clouds == sorted(p.name for p in (local / "clouds").glob("*.ply"))
    for name in clouds:
        assert (dask / "clouds" / name).read_bytes() == (local / "clouds" / name).read_bytes(), name
    # the executor is not part of the run's config stamp: a local run resumes the cluster's run folder
    r = runner.invoke(app, [*NBV_ARGS, "--out", str(dask), "--cache", str(cache), "--workers", "1"])
    assert r.exit_code == 0 and "0 episodes run, 3 done before" in r.output, r.output


def test_a_unit_failing_once_on_a_dask_worker_is_retried_to_the_same_shard(cluster, datasets, tmp_path):
    dcfg = load_stage_config(DatasetConfig, "dataset", Path(CI), None, {})
    scfg = load_stage_config(ScenesConfig, "scenes", Path(CI), ["scenes.rows=1", "scenes.cols=2"], {"n": 2})
    spec = generate_scene(scfg, 1)
    marker = tmp_path / "failed-once"

    def fails_on_first_call(*args):
        # runs in a worker process: the marker file on shared storage says whether an attempt failed already
        if not marker.exists():
            marker.touch()
            raise RuntimeError("injected failure")
        return _build_shard_files(*args)

    out = tmp_path / "shards"
    lines = []
    unit = Unit(f"scene {spec.id}", fails_on_first_call,
                (spec.to_json(), dcfg.model_dump(mode="json"), str(out), str(datasets / "cache"), 1))
    report = run_units([unit], ExecutorSpec("dask", cluster.scheduler_address, retries=1), log=lines.append)
    assert marker.exists() and report.finished == 1
    assert report.retried == {f"scene {spec.id}": ("RuntimeError: injected failure",)}
    assert lines == [f"unit scene {spec.id}: attempt 1 of 2 failed: RuntimeError: injected failure; retrying"]
    for kind in dcfg.kinds:
        with np.load(shard_path(out, spec, kind)) as a, \
                np.load(shard_path(datasets / "local" / "shards", spec, kind)) as b:
            assert a.files == b.files
            for k in a.files:
                np.testing.assert_array_equal(a[k], b[k])


def test_a_scene_that_keeps_failing_is_named_and_the_others_are_kept(cluster, datasets, tmp_path):
    scfg = load_stage_config(ScenesConfig, "scenes", Path(CI), ["scenes.rows=1", "scenes.cols=2"], {"n": 2})
    good = generate_scene(scfg, 0)
    d = good.to_json()
    d["id"] = "train-0001"
    d["pots"][0]["plant"] = PlantRef("user:gone", 0, str(tmp_path / "gone.ply"), None).to_json()
    scenes = tmp_path / "scenes"
    good.save(scenes / f"{good.id}.json")
    SceneSpec.from_json(d).save(scenes / "train-0001.json")
    out = tmp_path / "out"
    r = runner.invoke(app, ["gen-dataset", "--config", CI, "--scenes", str(scenes), "--out", str(out),
                            "--cache", str(datasets / "cache"), "--executor", "dask",
                            "--address", cluster.scheduler_address])
    text = " ".join(r.output.split())
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert "1 of 2 units failed: scene train-0001" in text and "gone.ply: imported plant mesh not found" in text
    assert "1 attempt)" in text, text        # a missing file is bad input: retrying cannot help
    assert all(shard_path(out / "shards", good, k).is_file() for k in ("completion", "stereo"))
    assert not (out / "completion.h5").exists()
