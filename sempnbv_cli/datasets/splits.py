"""Dataset splits by plant model: no model's data leaks across train/val/test (test-split plant models of
the library are never used at all)."""

from __future__ import annotations

import zlib

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.plants.library import SPECIES, PlantRef, library_models, split_of


def model_splits(shares: tuple[float, float, float] = (0.70, 0.15, 0.15), seed: int = 0) -> dict[str, str]:
    """model id ('species#variant') → 'train' / 'val' / 'test' for the library's train models.

    Stratified per species so that every species is in every split: of n models, round(n·val) go to val
    (at least one when n ≥ 3), as many to test, the rest to train; which ones is a seeded permutation."""
    out: dict[str, str] = {}
    models = library_models("train")
    for sid in SPECIES:
        refs = [r for r in models if r.species == sid]
        n = len(refs)
        n_val = max(1, round(n * shares[1])) if n >= 3 and shares[1] > 0 else round(n * shares[1])
        n_test = max(1, round(n * shares[2])) if n >= 3 and shares[2] > 0 else round(n * shares[2])
        order = np.random.default_rng([seed, zlib.crc32(sid.encode())]).permutation(n)
        for rank, i in enumerate(order):
            split = "val" if rank < n_val else "test" if rank < n_val + n_test else "train"
            out[refs[i].label] = split
    return out


def split_for(ref: PlantRef, table: dict[str, str]) -> str:
    """The dataset split of a plant; refuses library test models and extra variants."""
    if ref.imported:
        return "train"
    lib_split = split_of(ref.species, ref.variant)
    if lib_split != "train":
        raise InputError(f"plant {ref.label} is a library {lib_split} model; datasets use train models only")
    return table[ref.label]
