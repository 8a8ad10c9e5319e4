import json

import numpy as np
import pytest

from sempnbv_cli.config import ScenesConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import BACKGROUND, LEAF
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.plants.library import SPECIES, TEST_VARIANT, PlantCache, PlantRef
from sempnbv_cli.scenes.build import build_scene
from sempnbv_cli.scenes.generate import builtin_test_scene, generate_scene, grid_xy, write_scenes
from sempnbv_cli.scenes.spec import SceneSpec, read_scene


def test_layout_spacing_and_no_overlap():
    cfg = ScenesConfig(n=3, seed=5)
    for i in range(3):
        spec = generate_scene(cfg, i)
        assert (spec.rows, spec.cols, len(spec.pots)) == (6, 7, 42)
        for p in spec.pots:
            gx, gy = grid_xy(p.row, p.col, 6, 7, 0.60)
            assert np.hypot(p.x_m - gx, p.y_m - gy) <= cfg.max_offset_m + 1e-12
            assert 0 <= p.yaw_rad < 2 * np.pi
        xy = np.array([[p.x_m, p.y_m] for p in spec.pots])
        r = np.array([p.pot.top_radius_m for p in spec.pots])
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(42) * 10
        assert (d > r[:, None] + r[None, :]).all(), "pots overlap"
        # neighbours along a row are 0.60 m apart, up to the offsets
        row0 = sorted((p for p in spec.pots if p.row == 0), key=lambda p: p.col)
        gaps = np.diff([p.x_m for p in row0])
        assert np.allclose(gaps, 0.60, atol=2 * cfg.max_offset_m)


def test_determinism_labelling_and_split():
    cfg = ScenesConfig(n=8, seed=1)
    specs = [generate_scene(cfg, i) for i in range(8)]
    assert [s.to_json() for s in specs] == [generate_scene(cfg, i).to_json() for i in range(8)]
    assert [s.labelling for s in specs].count("organs") == 4
    assert all(p.plant.variant != TEST_VARIANT for s in specs for p in s.pots), "test model in a train scene"
    other = generate_scene(ScenesConfig(n=8, seed=2), 0)
    assert other.to_json() != specs[0].to_json()


def test_builtin_test_scene_holds_the_12_test_plants():
    spec = builtin_test_scene()
    assert [p.plant.species for p in spec.pots] == list(SPECIES)
    assert all(p.plant.variant == TEST_VARIANT for p in spec.pots)
    assert builtin_test_scene(1).pots[0].yaw_rad != spec.pots[0].yaw_rad


def _small_spec(labelling="organs"):
    spec = builtin_test_scene()
    d = spec.to_json()
    d["grid"]["cols"], d["grid"]["rows"] = 2, 1
    d["pots"] = d["pots"][-2:]  # gazania and taro: the two smallest plants
    d["labelling"] = labelling
    return SceneSpec.from_json(d)


def test_rebuild_gives_identical_geometry(tmp_path):
    spec = _small_spec()
    a = build_scene(spec)
    b = build_scene(SceneSpec.from_json(json.loads(json.dumps(spec.to_json()))), PlantCache(tmp_path))
    c = build_scene(spec, PlantCache(tmp_path))  # from the cache this time
    assert a.sha256() == b.sha256() == c.sha256()
    plant = a.plant(1)
    # the plant sits on its pot's soil surface at the pot position
    lo = plant.bounds()[0]
    p = spec.pots[0]
    assert lo[2] >= p.pot.height_m - p.pot.soil_drop_m - 0.6
    assert np.hypot(*(plant.vertices[:, :2].mean(axis=0) - [p.x_m, p.y_m])) < 0.15


def test_whole_labelling_marks_every_plant_face_as_plant():
    geom = build_scene(_small_spec("whole"))
    for part in geom.parts:
        labels = set(np.unique(part.mesh.face_labels))
        assert labels <= ({LEAF} if part.instance else {BACKGROUND})


def test_write_scenes_resumes_and_records(tmp_path):
    cfg = ScenesConfig(n=3, rows=2, cols=2, seed=3)
    paths = write_scenes(cfg, tmp_path)
    stamp = [p.stat().st_mtime_ns for p in paths]
    paths[1].unlink()  # as if the run had been killed before writing it
    again = write_scenes(cfg, tmp_path)
    assert [p.name for p in again] == ["train-0000.json", "train-0001.json", "train-0002.json"]
    assert again[0].stat().st_mtime_ns == stamp[0]  # untouched
    assert read_scene(again[1]).to_json() == generate_scene(cfg, 1).to_json()
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["seed"] == 3 and len(manifest["outputs"]) == 4
    assert (tmp_path / "resolved_config.yaml").is_file()
    (tmp_path / ".scenes.csv.k2j3.tmp").write_text("left by a killed run")
    with RunRecord(tmp_path, "scenes", lock=True), pytest.raises(InputError, match="another sempnbv run"):
        write_scenes(cfg, tmp_path)                  # a second run into the same folder at once is refused
    write_scenes(cfg, tmp_path)
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(schema="other"), "not a sempnbv scene"),
    (lambda d: d.update(schema_version=99), "schema_version 99"),
    (lambda d: d.update(labelling="rainbow"), "labelling 'rainbow'"),
    (lambda d: d["pots"][0]["pot"].update(height_m=3.0), r"pots\[0\].pot"),
    (lambda d: d.pop("grid"), "malformed"),
])
def test_bad_specs_are_refused(tmp_path, edit, message):
    d = builtin_test_scene().to_json()
    edit(d)
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match=message):
        read_scene(p)


def test_imported_plant_in_a_scene(tmp_path):
    from sempnbv_cli.io.ply import write_labeled_ply
    from sempnbv_cli.plants.imports import import_plant
    from sempnbv_cli.plants.library import generate_plant
    from sempnbv_cli.scenes.generate import imported_pool

    src = write_labeled_ply(tmp_path / "taro.ply", generate_plant("taro", 2))
    stored, _ = import_plant(src, "my-taro", tmp_path / "lib")
    pool = imported_pool([stored])
    spec = generate_scene(ScenesConfig(n=1, rows=1, cols=2), 0, pool)
    assert {p.plant.species for p in spec.pots} == {"user:my-taro"}
    geom = build_scene(spec)
    assert geom.plant(2).n_faces == generate_plant("taro", 2).n_faces
    stored.write_bytes(stored.read_bytes() + b"\0")
    with pytest.raises(InputError, match="sha256"):
        build_scene(spec)
    assert isinstance(pool[0], PlantRef)
