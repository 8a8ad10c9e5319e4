"""Foreign plants (kinds outside the library): organs, sizes, determinism, PLY round trip, an NBV episode."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.errors import InputError
from sempnbv_cli.plants.foreign import FOREIGN_PLANTS, export_foreign, foreign_plant
from sempnbv_cli.plants.imports import load_imported
from sempnbv_cli.plants.library import SPECIES
from sempnbv_cli.plants.stems import MIN_STEM_RADIUS_M

runner = CliRunner()
CI = str(Path(__file__).resolve().parents[2] / "configs" / "ci.yaml")
FLOWERING = {"sunflower": True, "sedge-tuft": True, "echeveria": True, "twining-vine": False}


def test_there_are_four_foreign_kinds_none_of_them_a_library_species():
    assert set(FOREIGN_PLANTS) == set(FLOWERING)
    assert not set(FOREIGN_PLANTS) & set(SPECIES)


@pytest.mark.parametrize("name", sorted(FOREIGN_PLANTS))
def test_each_plant_has_its_organs_a_plausible_size_and_stands_on_the_soil(name):
    for seed in (0, 1):
        m = foreign_plant(name, seed)
        counts = m.label_face_counts()
        assert counts["background"] == 0 and counts["stem"] > 100 and counts["leaf"] > 1000, counts
        assert (counts["flower"] > 0) == FLOWERING[name], counts
        h, w = m.height_width_m()
        assert 0.08 <= h <= 0.6 and 0.08 <= w <= 0.6, (h, w)
        lo, _ = m.bounds()
        assert lo[2] >= -1e-9
        # the plant's base is near the soil centre
        base = m.vertices[m.vertices[:, 2] < 0.01]
        assert len(base) and np.abs(base[:, :2].mean(axis=0)).max() < 0.03
        assert m.split == "foreign" and m.species == f"foreign:{name}"


def test_the_same_seed_gives_the_same_plant_and_another_seed_another():
    for name in FOREIGN_PLANTS:
        a, b, c = foreign_plant(name, 0), foreign_plant(name, 0), foreign_plant(name, 1)
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.face_labels, b.face_labels)
        assert a.vertices.shape != c.vertices.shape or not np.allclose(a.vertices, c.vertices)
    with pytest.raises(InputError, match="unknown foreign plant 'cactus'"):
        foreign_plant("cactus")


def test_stems_are_at_least_one_millimetre_thick():
    # a swept tube's vertices lie on circles: the thinnest stem organ's width across is ≥ 2 mm
    m = foreign_plant("twining-vine", 0)
    stem_organs = np.unique(m.face_organ[m.face_labels == 1])
    for o in stem_organs[:20]:
        v = m.vertices[np.unique(m.faces[m.face_organ == o])]
        assert np.ptp(v, axis=0).max() >= 2 * MIN_STEM_RADIUS_M * 0.99


def test_export_round_trips_through_the_ply_import_path(tmp_path):
    paths = export_foreign(tmp_path / "foreign")
    assert [p.name for p in paths] == [f"{n}.ply" for n in FOREIGN_PLANTS]
    for name, p in zip(FOREIGN_PLANTS, paths):
        built, loaded = foreign_plant(name), load_imported(p)
        np.testing.assert_allclose(loaded.vertices, built.vertices.astype(np.float32), atol=0)
        np.testing.assert_array_equal(loaded.faces, built.faces)
        np.testing.assert_array_equal(loaded.face_labels, built.face_labels)
        np.testing.assert_array_equal(loaded.face_organ, built.face_organ)
    assert not list((tmp_path / "foreign").glob("*.tmp*"))


def test_cli_writes_the_plants_with_a_manifest_and_run_nbv_runs_on_one(tmp_path):
    out = tmp_path / "foreign"
    r = runner.invoke(app, ["plants", "foreign", "--out", str(out), "--config", CI])
    assert r.exit_code == 0, r.output
    for name in FOREIGN_PLANTS:
        assert (out / f"{name}.ply").is_file() and name in r.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["plants"] == list(FOREIGN_PLANTS) and len(manifest["outputs"]) == 4
    assert (out / "resolved_config.yaml").is_file()

    run = tmp_path / "run"
    r = runner.invoke(app, ["run-nbv", "--config", CI, "--workers", "1", "--cache", str(tmp_path / "cache"),
                            "--planner", "even:27",
                            "--plants", str(out / "echeveria.ply"), "--out", str(run)])
    assert r.exit_code == 0, r.output
    with open(run / "episodes.csv") as f:
        [episode] = list(csv.DictReader(f))
    assert episode["plant"] == "user:echeveria" and episode["views"] == "3"
    coverage = [float(v) for k, v in episode.items() if k.startswith("coverage_") and v not in ("", None)]
    assert coverage and all(0.0 <= c <= 1.0 for c in coverage) and max(coverage) > 0.0, episode
