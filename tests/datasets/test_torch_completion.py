"""The torch Dataset over completion.h5: PCNv2 upsampling, mirroring, reads, determinism, schema errors."""

import pickle

import h5py
import numpy as np
import pytest
import torch

from sempnbv_cli.datasets.torch_completion import (
    MIRRORS,
    CompletionH5Dataset,
    mirror,
    mirror_choice,
    pcn_upsample,
    pcn_upsample_indices,
    sample_rng,
)
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.hdf5 import COMPLETION, STEREO, H5Writer

torch.set_num_threads(1)


def _rows(classes, rng, n_complete=16384, n_partial=2000):
    m = len(classes)
    complete = rng.uniform(-0.05, 0.05, (m, n_complete, 3)).astype(np.float32)
    partial = np.zeros((m, 8, n_partial, 3), np.float32)
    count = rng.integers(200, n_partial + 1, (m, 8)).astype(np.int32)
    count[0, :3] = (300, 1024, 1025)            # tiling (≤ 1024) and prefix-only (> 1024) cases
    for i in range(m):
        for k in range(8):
            partial[i, k, : count[i, k]] = complete[i, : count[i, k]]
    return {
        "complete": complete, "complete_semantic": np.full((m, n_complete), 2, np.uint8), "partial": partial,
        "partial_semantic": np.full((m, 8, n_partial), 2, np.uint8), "partial_count": count,
        "class": np.array(classes, dtype="S8"), "species": np.array(["taro"] * m, dtype="S40"),
        "model_id": np.array(["taro#1"] * m, dtype="S48"), "scene": np.array(["s"] * m, dtype="S40"),
        "instance": np.ones(m, np.uint16), "offset": np.zeros((m, 3), np.float32),
    }


@pytest.fixture(scope="module")
def h5(tmp_path_factory):
    p = tmp_path_factory.mktemp("tc") / "completion.h5"
    rng = np.random.default_rng(0)
    with H5Writer(p, COMPLETION, "x") as w:
        w.append("train", _rows(["whole", "leaf", "stem"], rng))
        w.append("test", _rows(["flower"], rng))
    return p


def test_pcn_upsample_tiles_while_at_most_half_then_appends_a_shuffled_prefix():
    rng = np.random.default_rng(0)
    # 300 points: tiled 300 → 600 → 1200 (300 ≤ 1748, 600 ≤ 1448, 1200 > 848), then the first 848 shuffled
    idx = pcn_upsample_indices(300, 2048, rng)
    assert idx.shape == (2048,)
    np.testing.assert_array_equal(idx[:1200], np.tile(np.arange(300), 4))
    tail = idx[1200:]
    assert sorted(tail.tolist()) == sorted(np.tile(np.arange(300), 4)[:848].tolist())
    assert not np.array_equal(tail, np.tile(np.arange(300), 4)[:848])   # random order
    # 1024 = exactly half: tiled once, nothing appended
    np.testing.assert_array_equal(pcn_upsample_indices(1024, 2048, rng), np.tile(np.arange(1024), 2))
    # 1025 > half: no tiling, the first 1023 points appended in random order
    idx = pcn_upsample_indices(1025, 2048, rng)
    np.testing.assert_array_equal(idx[:1025], np.arange(1025))
    assert sorted(idx[1025:].tolist()) == list(range(1023))
    # 2000: 48 of the first 48 points; 2048: unchanged; > 2048: a random subset without repeats
    idx = pcn_upsample_indices(2000, 2048, rng)
    assert sorted(idx[2000:].tolist()) == list(range(48))
    np.testing.assert_array_equal(pcn_upsample_indices(2048, 2048, rng), np.arange(2048))
    idx = pcn_upsample_indices(5000, 2048, rng)
    assert len(np.unique(idx)) == 2048 and idx.max() < 5000
    # one point: repeated
    np.testing.assert_array_equal(pcn_upsample_indices(1, 2048, rng), np.zeros(2048))
    with pytest.raises(ValueError):
        pcn_upsample_indices(0, 2048, rng)
    xyz = np.random.default_rng(1).normal(size=(700, 3))
    up = pcn_upsample(xyz, 2048, np.random.default_rng(2))
    assert up.dtype == np.float32 and up.shape == (2048, 3)
    assert {tuple(p) for p in up} == {tuple(p) for p in xyz.astype(np.float32)}


def test_mirror_choices_have_equal_probability_and_flip_x_and_y_only():
    rng = np.random.default_rng(0)
    draws = np.array([mirror_choice(rng) for _ in range(8000)])
    counts = [int((draws == m).all(axis=1).sum()) for m in MIRRORS]
    assert sum(counts) == 8000 and all(abs(c - 2000) < 150 for c in counts)
    assert (draws[:, 2] == 1).all()                                  # z is up: never mirrored
    xyz = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(mirror(xyz, MIRRORS[0]), [[-1, -2, 3]])
    np.testing.assert_array_equal(mirror(xyz, MIRRORS[3]), xyz)


def test_training_items_mirror_partial_and_gt_together(h5):
    ds = CompletionH5Dataset(h5, "train", train=True, seed=3, centre=False)
    complete, partials, counts = ds.read(0)
    seen = set()
    for epoch in range(12):
        ds.set_epoch(epoch)
        item = ds[0]
        p, c = item["partial"].numpy(), item["complete"].numpy()
        assert p.shape == (2048, 3) and c.shape == (16384, 3) and p.dtype == np.float32
        signs = c[0] / complete[0]                     # the GT mirror
        assert np.isin(np.round(signs), (-1, 1)).all()
        np.testing.assert_allclose(c, complete * signs, rtol=1e-6)
        unmirrored = p / signs                          # the same mirror brings the partial back to one view
        hits = [k for k in range(8) if np.isin(unmirrored.view("V12"), partials[k, : counts[k]].view("V12")).all()]
        assert hits
        seen.add(tuple(np.round(signs).astype(int)))
    assert len(seen) >= 3


def test_items_are_centred_on_the_partial_bounding_box_like_the_completer(h5):
    """centre=True shifts partial and GT by the same vector: the partial's bbox centre (what Completer.preprocess
    subtracts from a world-frame cloud), so every pairwise offset between partial and GT is kept."""
    raw = CompletionH5Dataset(h5, "train", train=False, seed=3, centre=False)
    cen = CompletionH5Dataset(h5, "train", train=False, seed=3)
    assert len(cen) > 0
    for i in range(len(cen)):
        a, b = raw[i], cen[i]
        p = b["partial"].numpy()
        np.testing.assert_allclose(0.5 * (p.min(axis=0) + p.max(axis=0)), 0.0, atol=1e-6)
        shift = a["partial"].numpy() - p
        np.testing.assert_allclose(shift, shift[:1].repeat(len(shift), 0), atol=1e-6)
        np.testing.assert_allclose(a["complete"].numpy() - b["complete"].numpy(),
                                   shift[:1].repeat(len(b["complete"]), 0), atol=1e-6)
        np.testing.assert_allclose(shift[0], 0.5 * (a["partial"].numpy().min(0) + a["partial"].numpy().max(0)),
                                   atol=1e-6)


def test_items_are_a_function_of_seed_epoch_row_only(h5):
    a = CompletionH5Dataset(h5, "train", seed=5)
    b = CompletionH5Dataset(h5, "train", seed=5)
    a.set_epoch(2)
    b.set_epoch(2)
    x1 = [a[i]["partial"] for i in (2, 0, 1)]
    x2 = [b[i]["partial"] for i in (2, 0, 1)]          # same order or not, same samples
    assert all(torch.equal(u, v) for u, v in zip(x1, x2))
    b.set_epoch(3)
    assert not torch.equal(a[0]["partial"], b[0]["partial"])
    c = pickle.loads(pickle.dumps(a))                   # what a DataLoader worker receives: no open handle
    assert c._f is None and torch.equal(c[1]["partial"], a[1]["partial"])
    loader = torch.utils.data.DataLoader(a, batch_size=2, num_workers=1)
    batch = next(iter(loader))
    assert batch["partial"].shape == (2, 2048, 3) and batch["class"] == ["whole", "leaf"]
    assert torch.equal(batch["partial"][0], a[0]["partial"])
    assert sample_rng(1, 2, 3).random() == sample_rng(1, 2, 3).random()


def test_eval_items_use_partial_zero_without_mirroring_and_filter_classes(h5):
    ds = CompletionH5Dataset(h5, "train", classes=("leaf", "stem"), train=False, centre=False)
    assert len(ds) == 2 and ds.classes == ["leaf", "stem"] and ds.rows == [1, 2]
    complete, partials, counts = ds.read(0)
    item = ds[0]
    np.testing.assert_array_equal(item["complete"].numpy(), complete)
    np.testing.assert_array_equal(np.unique(item["partial"].numpy(), axis=0),
                                  np.unique(partials[0, : counts[0]], axis=0))
    np.testing.assert_array_equal(ds.raw_partial(0), partials[0, : counts[0]])
    assert torch.equal(ds[0]["partial"], ds[0]["partial"])
    assert len(CompletionH5Dataset(h5, "val")) == 0
    assert len(CompletionH5Dataset(h5, "test", classes=("whole",))) == 0
    assert len(CompletionH5Dataset(h5, "train", max_pairs=1)) == 1


def test_schema_errors_name_the_problem(h5, tmp_path):
    with pytest.raises(InputError, match="not found"):
        CompletionH5Dataset(tmp_path / "missing.h5", "train")
    with pytest.raises(InputError, match="split 'bogus'"):
        CompletionH5Dataset(h5, "bogus")
    st = tmp_path / "stereo.h5"
    with H5Writer(st, STEREO, "x") as w:
        w.append("train", {"left": np.zeros((1, 4, 4, 3), np.uint8)})
    with pytest.raises(InputError, match="schema 'sempnbv.stereo', expected sempnbv.completion"):
        CompletionH5Dataset(st, "train")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(h5.read_bytes())
    with h5py.File(bad, "a") as f:
        del f["train"]["partial_count"]
    with pytest.raises(InputError, match="lacks dataset"):
        CompletionH5Dataset(bad, "train")
    flat = tmp_path / "flat.h5"
    rows = _rows(["whole"], np.random.default_rng(0), n_complete=2048)
    rows["partial"] = rows["partial"].reshape(1, 8, 6000)
    with H5Writer(flat, COMPLETION, "x") as w:
        w.append("train", rows)
    with pytest.raises(InputError, match="expected"):
        CompletionH5Dataset(flat, "train")
