"""Library-wide properties of the 12 procedural species (paper §III.A, Fig. 2, Table III)."""

import numpy as np
import pytest

from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.plants.library import (
    SPECIES,
    TEST_VARIANT,
    generate_plant,
    get_species,
    library_models,
    split_of,
)

#: The paper's test-set order, largest point cloud first (Fig. 2, Table III).
PAPER_ORDER = ["B", "BH", "IC", "A", "CF", "C", "FW", "BF", "PP", "BM", "G", "T"]
FLOWERING = {"amaryllis", "bigleaf-hydrangea", "indian-cress", "gazania"}


@pytest.fixture(scope="module")
def test_models():
    return {sid: generate_plant(sid, TEST_VARIANT) for sid in SPECIES}


def _check_mesh(mesh):
    info = get_species(mesh.species)
    assert np.isfinite(mesh.vertices).all()
    assert mesh.faces.max() < len(mesh.vertices)
    assert (mesh.face_areas() > 0).all(), "degenerate (zero-area) faces"
    assert set(np.unique(mesh.face_labels)) <= {STEM, LEAF, FLOWER}
    assert (mesh.face_labels == LEAF).any() and (mesh.face_labels == STEM).any()
    assert (mesh.face_labels == FLOWER).any() == (info.id in FLOWERING)
    h, w = mesh.height_width_m()
    lo = mesh.bounds()[0]
    assert info.height_m[0] <= h <= info.height_m[1], f"{mesh.species}#{mesh.variant} height {h:.3f} m"
    assert info.width_m[0] <= w <= info.width_m[1], f"{mesh.species}#{mesh.variant} width {w:.3f} m"
    assert lo[2] > -0.6, "plant hangs far below the soil"
    assert 20_000 <= mesh.n_faces <= 250_000, f"{mesh.species}: {mesh.n_faces} triangles"
    # organ indices partition the plant: several leaves, and no organ mixes labels
    organs, first = np.unique(mesh.face_organ, return_index=True)
    assert len(organs) >= 3
    assert (mesh.face_labels == mesh.face_labels[first][np.searchsorted(organs, mesh.face_organ)]).all()


def test_split_mirrors_the_paper():
    test = library_models("test")
    train = library_models("train")
    assert len(test) == 12 and len(train) == 76
    assert {r.species for r in test} == set(SPECIES)
    per_species = {sid: sum(r.species == sid for r in train) for sid in SPECIES}
    assert set(per_species.values()) <= {6, 7}
    assert all(split_of(r.species, r.variant) == "train" for r in train)
    assert not {(r.species, r.variant) for r in test} & {(r.species, r.variant) for r in train}
    assert split_of("taro", 99) == "extra"


def test_species_ids_and_abbreviations():
    assert list(SPECIES) == ["boxwood", "bigleaf-hydrangea", "indian-cress", "amaryllis", "common-fern",
                             "coltsfoot", "funnel-weed", "boston-fern", "paddle-plant", "bog-marshcress",
                             "gazania", "taro"]
    assert [s.abbr for s in SPECIES.values()] == PAPER_ORDER
    assert {s.id for s in SPECIES.values() if s.flowering} == FLOWERING


@pytest.mark.parametrize("species", list(SPECIES))
def test_test_model_is_valid(test_models, species):
    mesh = test_models[species]
    assert mesh.split == "test" and mesh.variant == 0
    _check_mesh(mesh)


@pytest.mark.parametrize("species", list(SPECIES))
def test_generation_is_deterministic(test_models, species):
    again = generate_plant(species, TEST_VARIANT)
    ref = test_models[species]
    np.testing.assert_array_equal(again.vertices, ref.vertices)
    np.testing.assert_array_equal(again.faces, ref.faces)
    np.testing.assert_array_equal(again.face_labels, ref.face_labels)
    np.testing.assert_array_equal(again.face_organ, ref.face_organ)


@pytest.mark.parametrize("species", list(SPECIES))
def test_variants_differ_and_are_valid(test_models, species):
    v1 = generate_plant(species, 1)
    _check_mesh(v1)
    ref = test_models[species]
    assert v1.n_faces != ref.n_faces or not np.allclose(v1.bounds(), ref.bounds(), atol=5e-3)


@pytest.mark.slow
@pytest.mark.parametrize("species", list(SPECIES))
def test_every_train_variant_is_valid(species):
    for v in range(2, get_species(species).n_train + 1):
        _check_mesh(generate_plant(species, v))


def test_surface_area_ranking_follows_the_paper(test_models):
    """Sorted by area, the test models may differ from the paper's order by at most two adjacent swaps
    (Kendall distance ≤ 2)."""
    area = {SPECIES[sid].abbr: m.surface_area() for sid, m in test_models.items()}
    ours = sorted(PAPER_ORDER, key=lambda a: -area[a])
    pos = {a: i for i, a in enumerate(ours)}
    ranks = [pos[a] for a in PAPER_ORDER]
    inversions = sum(ranks[i] > ranks[j] for i in range(12) for j in range(i + 1, 12))
    assert inversions <= 2, f"area order {ours} vs paper {PAPER_ORDER}: {area}"
