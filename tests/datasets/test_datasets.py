"""The data factory: pair recipe invariants (paper §III.B), splits, resume and determinism."""

import json

import h5py
import numpy as np
import pytest
from scipy.spatial import cKDTree

from sempnbv_cli.config import DatasetConfig
from sempnbv_cli.datasets.build import build_dataset, scene_shards
from sempnbv_cli.datasets.completion import CLASS_LABELS
from sempnbv_cli.datasets.splits import model_splits, split_for
from sempnbv_cli.errors import InputError
from sempnbv_cli.plants.library import PlantCache, PlantRef, library_models
from sempnbv_cli.scenes.generate import builtin_test_scene
from sempnbv_cli.scenes.spec import SceneSpec


def _scene(species_variants, labelling="organs", scene_id="train-0000"):
    """A 1 × n scene of the given train models."""
    d = builtin_test_scene().to_json()
    d["id"], d["split"], d["labelling"] = scene_id, "train", labelling
    d["grid"]["rows"], d["grid"]["cols"] = 1, len(species_variants)
    pots = []
    for k, (sp, v) in enumerate(species_variants):
        p = dict(d["pots"][0])
        p.update(row=0, col=k, x_m=0.6 * k, y_m=0.0, plant={"species": sp, "variant": v})
        pots.append(p)
    d["pots"] = pots
    return SceneSpec.from_json(d)


SMALL = DatasetConfig(width_px=320, height_px=180, stereo={"pairs_per_scene": 2},
                      completion={"views_per_plant": 10})


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    spec = _scene([("gazania", 1), ("bog-marshcress", 2)])
    return spec, scene_shards(spec, SMALL, str(cache))


def test_pair_recipe_invariants(shards):
    spec, out = shards
    c = out["completion"]
    m = len(c["class"])
    assert m >= 4 and set(c["class"].astype(str)) >= {"whole", "leaf", "stem"}
    assert c["complete"].shape == (m, 16384, 3) and c["complete"].dtype == np.float32
    assert c["partial"].shape == (m, 8, 2000, 3)
    assert ((c["partial_count"] >= 200) & (c["partial_count"] <= 2000)).all()
    for i in range(m):
        off = c["offset"][i]
        assert (np.abs(off) <= 0.05 + 1e-7).all()
        comp = c["complete"][i]
        np.testing.assert_allclose(0.5 * (comp.min(axis=0) + comp.max(axis=0)), off, atol=1e-5)
        # the partials are views of the complete cloud: shared frame and offset
        tree = cKDTree(comp)
        for k in range(8):
            n = c["partial_count"][i, k]
            part = c["partial"][i, k, :n]
            assert (c["partial"][i, k, n:] == 0).all()
            d, _ = tree.query(part)
            assert np.quantile(d, 0.95) < 0.01
        labels = CLASS_LABELS[c["class"][i].decode()]
        assert np.isin(c["complete_semantic"][i], labels).all()
    s = out["stereo"]
    assert s["left"].shape == (2, 180, 320, 3) and s["disparity"].dtype == np.float32
    valid = s["valid"]
    assert ((s["disparity"] > 0) == valid).all() and valid.mean() > 0.3
    sem = s["semantic"]
    assert sem.shape == (2, 180, 320) and sem.dtype == np.uint8 and set(np.unique(sem)) <= {0, 1, 2, 3}
    assert (sem > 0).any() and ((sem > 0) <= valid).all()          # plant pixels always have depth


def test_whole_scenes_give_whole_pairs_only(tmp_path):
    out = scene_shards(_scene([("gazania", 1)], labelling="whole"), SMALL, str(tmp_path))
    c = out["completion"]
    assert set(c["class"].astype(str)) == {"whole"}


def test_two_pairs_per_plant_use_disjoint_views(tmp_path):
    cfg = DatasetConfig(width_px=160, height_px=90, kinds=("completion",),
                        completion={"views_per_plant": 16, "pairs_per_plant": 2, "min_partial_points": 50,
                                    "complete_points": 2048, "partial_points": 256, "classes": ("whole",)})
    c = scene_shards(_scene([("coltsfoot", 1)], "whole"), cfg, str(tmp_path))["completion"]
    assert len(c["class"]) == 2
    a, b = c["partial"][0] - c["offset"][0], c["partial"][1] - c["offset"][1]
    assert not np.allclose(a, b)
    with pytest.raises(ValueError, match="at least 8"):
        DatasetConfig(completion={"views_per_plant": 12, "pairs_per_plant": 2})


def test_model_splits_are_disjoint_and_stratified():
    table = model_splits()
    train_models = {r.label for r in library_models("train")}
    assert set(table) == train_models
    counts = {s: list(table.values()).count(s) for s in ("train", "val", "test")}
    assert counts["train"] == 52 and counts["val"] == 12 and counts["test"] == 12
    for sid in {r.species for r in library_models("train")}:
        assert {table[k] for k in table if k.startswith(sid + "#")} == {"train", "val", "test"}
    with pytest.raises(InputError, match="test model"):
        split_for(PlantRef("taro", 0), table)


def _read_all(path):
    with h5py.File(path, "r") as f:
        return {f"{s}/{k}": f[s][k][:] for s in ("train", "val", "test") for k in f[s]}


def test_resume_after_a_killed_run_equals_an_uninterrupted_run(tmp_path):
    cache = tmp_path / "cache"
    cfg = DatasetConfig(width_px=160, height_px=90, stereo={"pairs_per_scene": 1},
                        completion={"views_per_plant": 8, "min_partial_points": 50, "complete_points": 2048,
                                    "partial_points": 256, "classes": ("whole",)})
    scenes = [_scene([("funnel-weed", k + 1)], "whole", f"train-{k:04d}") for k in range(3)]
    full = build_dataset(cfg, scenes, tmp_path / "full", 1, cache)

    class Killed(Exception):
        pass

    def die_after_first(_sid, seen=[]):  # noqa: B006 - counts calls across the run
        seen.append(_sid)
        if len(seen) == 1:
            raise Killed

    with pytest.raises(Killed):
        build_dataset(cfg, scenes, tmp_path / "resumed", 1, cache, die_after_first)
    assert not (tmp_path / "resumed" / "completion.h5").exists()
    assert len(list((tmp_path / "resumed" / "shards").glob("*.npz"))) == 2  # one scene, both kinds
    resumed = build_dataset(cfg, scenes, tmp_path / "resumed", 1, cache)
    a, b = _read_all(full["completion"]), _read_all(resumed["completion"])
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    sa, sb = _read_all(full["stereo"]), _read_all(resumed["stereo"])
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k])
    # shards made with another config are refused rather than mixed in
    other = cfg.model_copy(update={"seed": 9})
    with pytest.raises(InputError, match="different config"):
        build_dataset(other, scenes, tmp_path / "resumed", 1, cache)


def test_parallel_build_equals_serial(tmp_path):
    cfg = DatasetConfig(width_px=160, height_px=90, kinds=("completion",),
                        completion={"views_per_plant": 8, "min_partial_points": 50, "complete_points": 2048,
                                    "partial_points": 256, "classes": ("whole",)})
    scenes = [_scene([("taro", k + 1)], "whole", f"train-{k:04d}") for k in range(2)]
    serial = build_dataset(cfg, scenes, tmp_path / "a", 1, None)
    parallel = build_dataset(cfg, scenes, tmp_path / "b", 2, None)
    a, b = _read_all(serial["completion"]), _read_all(parallel["completion"])
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    index = json.loads((tmp_path / "b" / "dataset_index.json").read_text())
    assert index["scenes"] == ["train-0000", "train-0001"]


def test_plant_cache_is_used_transparently(tmp_path):
    spec = _scene([("taro", 1)], "whole")
    cfg = DatasetConfig(width_px=160, height_px=90, kinds=("completion",),
                        completion={"views_per_plant": 8, "min_partial_points": 50, "complete_points": 2048,
                                    "partial_points": 256, "classes": ("whole",)})
    a = scene_shards(spec, cfg, None)["completion"]
    PlantCache(tmp_path).load(PlantRef("taro", 1))
    b = scene_shards(spec, cfg, str(tmp_path))["completion"]
    np.testing.assert_array_equal(a["complete"], b["complete"])


TINY = DatasetConfig(width_px=160, height_px=90, kinds=("completion",),
                     completion={"views_per_plant": 8, "min_partial_points": 50, "complete_points": 2048,
                                 "partial_points": 256, "classes": ("whole",)})


def test_a_damaged_shard_is_named_and_rebuilt_and_stale_temporaries_go(tmp_path):
    scenes = [_scene([("taro", k + 1)], "whole", f"train-{k:04d}") for k in range(2)]
    out = tmp_path / "ds"
    first = _read_all(build_dataset(TINY, scenes, out, 1, tmp_path / "cache")["completion"])
    manifest = json.loads((out / "manifest.json").read_text())          # the stage writes its own run record
    assert manifest["stage"] == "dataset" and manifest["computed"] == 2
    assert "dataset:" in (out / "resolved_config.yaml").read_text()
    shard = out / "shards" / "train-0001.completion.npz"
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])   # cut short, as by a full disk
    stale = out / ".completion.h5.k2j3.tmp"                             # left by a kill during the merge
    stale.write_bytes(b"\x89HDF half")
    lines = []
    again = build_dataset(TINY, scenes, out, 1, tmp_path / "cache", log=lines.append)
    assert len(lines) == 1 and "train-0001.completion.npz: damaged shard" in lines[0]
    assert not stale.exists() and not list(out.glob(".*.tmp"))
    b = _read_all(again["completion"])
    for k in first:
        np.testing.assert_array_equal(first[k], b[k])
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["computed"] == 1 and manifest["rebuilt_shards"] == ["train-0001.completion.npz"]


def test_a_refused_build_changes_nothing(tmp_path):
    scenes = [_scene([("taro", 1)], "whole", "train-0000")]
    out = tmp_path / "ds"
    build_dataset(TINY, scenes, out, 1, tmp_path / "cache")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(InputError, match="different config"):
        build_dataset(TINY.model_copy(update={"seed": 9}), scenes, out, 1, tmp_path / "cache")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
