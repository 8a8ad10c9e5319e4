"""Test plants, seeded scene variants and the occlusion culling of the episode scene."""

from collections import Counter

import numpy as np
import pytest
from nbv_fixtures import synthetic_plant

from sempnbv_cli.episodes.targets import (
    build_target_geometry,
    imported_targets,
    resolve_targets,
    scene_targets,
    seeded_scene,
)
from sempnbv_cli.episodes.visibility import candidate_poses
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.ply import write_labeled_ply
from sempnbv_cli.plants.library import SPECIES, PlantCache
from sempnbv_cli.render.raycast import RaycastRenderer
from sempnbv_cli.scenes.build import build_scene
from sempnbv_cli.scenes.generate import builtin_test_scene
from sempnbv_cli.sensors.intrinsics import intrinsics_preset


def test_test_scene_targets_and_species_filter():
    targets = resolve_targets("test", [], [])
    assert [t.species for t in targets] == list(SPECIES)
    assert [t.instance for t in targets] == list(range(1, 13))
    assert targets[0].plant_id == "boxwood#0"
    sel = resolve_targets("test", [], ["T", "boxwood"])
    assert [t.species for t in sel] == ["boxwood", "taro"]
    with pytest.raises(InputError, match="cactus"):
        resolve_targets("test", [], ["cactus"])


def test_seed_zero_keeps_the_scene_other_seeds_reroll_yaw_and_neighbours():
    spec = builtin_test_scene(0)
    target = scene_targets(spec)[4]
    assert seeded_scene(target, 0) is spec
    a, b = seeded_scene(target, 3), seeded_scene(target, 3)
    assert a == b                                             # deterministic
    k = target.instance - 1
    assert (a.pots[k].x_m, a.pots[k].y_m, a.pots[k].plant) == (spec.pots[k].x_m, spec.pots[k].y_m,
                                                               spec.pots[k].plant)
    assert a.pots[k].yaw_rad != spec.pots[k].yaw_rad
    others = [i for i in range(len(spec.pots)) if i != k]
    # neighbours: the same plants, re-arranged over the same pots, with new yaws
    assert Counter(a.pots[i].plant for i in others) == Counter(spec.pots[i].plant for i in others)
    assert [a.pots[i].plant for i in others] != [spec.pots[i].plant for i in others]
    assert all((a.pots[i].x_m, a.pots[i].y_m) == (spec.pots[i].x_m, spec.pots[i].y_m) for i in others)
    assert seeded_scene(target, 4) != a
    assert seeded_scene(scene_targets(spec)[5], 3).pots[k] != a.pots[k]   # streams differ per target


def test_culling_never_changes_what_the_candidate_views_see(plant_cache_dir):
    """Dropping the parts outside the occlusion ball leaves every candidate's target mask unchanged."""
    cache = PlantCache(plant_cache_dir)
    target = resolve_targets("test", [], ["paddle-plant"])[0]
    geom = build_target_geometry(target, 2, cache, 0.40)
    full = build_scene(seeded_scene(target, 2), cache).parts
    assert 2 < len(geom.parts) < len(full)
    intr = intrinsics_preset("rpi-cam3-wide", 96, 54)
    culled = RaycastRenderer([p.mesh for p in geom.parts], [p.instance for p in geom.parts], nthreads=1)
    every = RaycastRenderer([p.mesh for p in full], [p.instance for p in full], nthreads=1)
    seen = 0
    for T in candidate_poses(geom.centre_world, 0.40):
        a = culled.render(T, intr, rgb=False)
        b = every.render(T, intr, rgb=False)
        mask = b.instance == target.instance
        np.testing.assert_array_equal(a.instance == target.instance, mask)
        np.testing.assert_array_equal(a.depth[mask], b.depth[mask])
        seen += int(mask.sum())
    assert seen > 0


def test_imported_plants_stand_alone_on_a_pot_or_on_the_ground(tmp_path):
    path = write_labeled_ply(tmp_path / "fern.ply", synthetic_plant(1))
    [on_pot] = imported_targets([path])
    [bare] = imported_targets([path], on_pot=False)
    assert on_pot.plant_id == "user:fern" and on_pot.species == "user:fern" and len(on_pot.scene.pots) == 1
    cache = PlantCache(None)
    g_pot = build_target_geometry(on_pot, 0, cache, 0.40)
    g_bare = build_target_geometry(bare, 0, cache, 0.40)
    assert [p.name for p in g_bare.parts] == ["ground", "user:fern"]
    assert any(p.name.startswith("pot") for p in g_pot.parts)
    z_pot, z_bare = g_pot.target.bounds()[0, 2], g_bare.target.bounds()[0, 2]
    assert z_bare == pytest.approx(0.0, abs=1e-6)
    pot = on_pot.scene.pots[0].pot
    assert z_pot == pytest.approx(pot.height_m - pot.soil_drop_m, abs=1e-6)
    # a seed re-rolls the yaw of a lone plant too, never its position
    g1 = build_target_geometry(bare, 1, cache, 0.40)
    assert not np.allclose(g1.target.vertices, g_bare.target.vertices)
    np.testing.assert_allclose(g1.target.bounds()[0, 2], 0.0, atol=1e-6)
    with pytest.raises(InputError, match="not found"):
        imported_targets([tmp_path / "missing.ply"])
