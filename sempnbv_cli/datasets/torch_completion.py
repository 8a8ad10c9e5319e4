"""A torch Dataset over completion.h5 with the paper's input pipeline (docs/completion.md).

Per pair: one of the 8 partials (random in training, rendering 0 for evaluation as upstream `test()`), its
valid points upsampled to 2048 the PCNv2 `UpSamplePoints` way (`pcn_upsample_indices`), metres, no
rescaling; in training, random mirroring of partial and GT together (`MIRRORS`). The HDF5 file is opened
lazily, once per process (`H5SplitDataset`), so the Dataset can be handed to DataLoader workers.

Randomness is a pure function of (seed, epoch, row): `sample_rng`. The same sample is drawn whatever the
worker count, the order of requests or an interruption and resume.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from sempnbv_cli.datasets.torch_h5 import H5SplitDataset
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.pointsets import even_indices
from sempnbv_cli.io.hdf5 import COMPLETION, decode, open_dataset, split_length

#: Points fed to AdaPoinTr.
N_INPUT = 2048
#: Upstream PoinTr takes the first rendering at test time.
EVAL_PARTIAL = 0

#: Mirror sign vectors and their probabilities, upstream `RandomMirrorPoints` with z up instead of y up:
#: PCN objects are y-up and upstream mirrors the two horizontal axes x and z; our data are z-up (docs/architecture.md),
#: so we mirror x and y. rnd ≤ 0.25: x and y; ≤ 0.5: x; ≤ 0.75: y; else nothing.
MIRRORS = np.array([[-1, -1, 1], [-1, 1, 1], [1, -1, 1], [1, 1, 1]], dtype=np.float32)


#: `sample_rng` epochs of the streams outside training: evaluation inputs, and the trivial baseline.
EVAL_STREAM, BASELINE_STREAM = -1, -2


def sample_rng(seed: int, epoch: int, row: int) -> np.random.Generator:
    """The random stream of one sample in training epoch `epoch` ≥ 0, or EVAL_STREAM / BASELINE_STREAM."""
    if epoch < BASELINE_STREAM:
        raise ValueError(f"sample_rng: epoch {epoch} < {BASELINE_STREAM}")
    return np.random.default_rng([int(seed), int(epoch) - BASELINE_STREAM, int(row)])


def pcn_upsample_indices(n_in: int, n_out: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (n_out,) int64 into a cloud of n_in points, PCNv2 `UpSamplePoints` (PoinTr data_transforms.py).

    While the current count c ≤ the points still needed, the cloud is tiled (doubled): for n_out = 2048 that
    is while n_in ≤ 1024. Then `need` more points are appended: the first `need` points of the tiled array,
    in a random order (a fixed prefix, not a random subset). n_in = n_out returns arange(n_in).

    With n_in > n_out upstream returns the first n_out points shuffled (PoinTr issue #156); here a uniform
    random subset of n_out points, in random order, is taken instead. Inputs of ≤ 2000 points never hit it."""
    if n_in <= 0:
        raise ValueError("pcn_upsample_indices: empty point cloud")
    if n_in > n_out:
        return rng.permutation(n_in)[:n_out].astype(np.int64)
    idx = np.arange(n_in, dtype=np.int64)
    curr, need = n_in, n_out - n_in
    while curr <= need:
        idx = np.tile(idx, 2)
        need -= curr
        curr *= 2
    return np.concatenate([idx, idx[rng.permutation(need)]])


def pcn_upsample(xyz: np.ndarray, n_out: int, rng: np.random.Generator) -> np.ndarray:
    """xyz (N,3) → (n_out,3) float32 by `pcn_upsample_indices` (duplicates only, no new positions)."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    return xyz[pcn_upsample_indices(len(xyz), n_out, rng)]


def mirror_choice(rng: np.random.Generator) -> np.ndarray:
    """One draw of the mirror augmentation: the sign vector (3,) float32 (one of `MIRRORS`, each p = 0.25)."""
    r = rng.random()
    return MIRRORS[0 if r <= 0.25 else 1 if r <= 0.5 else 2 if r <= 0.75 else 3]


def mirror(xyz: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """Mirror xyz (N,3) through the origin's planes: multiply by signs (3,); apply the same to partial and GT."""
    return (np.asarray(xyz, dtype=np.float32) * signs).astype(np.float32)


class CompletionH5Dataset(H5SplitDataset):
    """Pairs of one split of completion.h5: {"partial" (2048,3) float32 m, "complete" (M,3) float32 m,
    "row" int (row in the split), "class" str}.

    `train=True`: a random partial of the 8 and random mirroring (`mirror=True`), drawn from
    sample_rng(seed, epoch, row); call `set_epoch(e)` before each epoch. `train=False`: partial
    `EVAL_PARTIAL`, no mirroring, upsampling from sample_rng(seed, EVAL_STREAM, row). `classes` filters
    rows by pair class; `max_pairs` keeps k of them, evenly spread over the file (all classes and scenes).
    `centre=True` translates both clouds so that the chosen partial's bounding-box centre is the origin (what
    `Completer.preprocess` does at inference; Chamfer distances are unchanged by the shift).
    The schema is validated here (InputError)."""

    def __init__(self, path: str | Path, split: str, classes: Sequence[str] | None = None, train: bool = True,
                 seed: int = 0, mirror: bool = True, n_input: int = N_INPUT, max_pairs: int | None = None,
                 centre: bool = True):
        super().__init__(path, split)
        self.train, self.seed, self.mirror, self.n_input, self.centre = train, int(seed), mirror, n_input, centre
        with open_dataset(self.path, COMPLETION) as f:
            n = split_length(f, split)
            cls = decode(f[split]["class"][:]) if n else []
            g = f[split]
            if n:
                shape_c, shape_p = g["complete"].shape, g["partial"].shape
                if len(shape_c) != 3 or shape_c[2] != 3 or len(shape_p) != 4 or shape_p[3] != 3 \
                        or g["partial_count"].shape != shape_p[:2]:
                    raise InputError(f"{self.path}: split '{split}' has complete {shape_c}, partial {shape_p}, "
                                     f"partial_count {g['partial_count'].shape}; expected (M,N,3), (M,V,P,3), (M,V)")
        self.all_classes = cls
        keep = set(classes) if classes is not None else None
        self.rows = [i for i, c in enumerate(cls) if keep is None or c in keep]
        if max_pairs is not None and len(self.rows) > max_pairs:
            self.rows = [self.rows[k] for k in even_indices(len(self.rows), max_pairs)]
        self.classes = [cls[i] for i in self.rows]

    def read(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw arrays of item i: complete (M,3), partials (V,P,3) zero-padded, partial_count (V,)."""
        raw = self.read_row(i, ("complete", "partial", "partial_count"))
        return raw["complete"], raw["partial"], raw["partial_count"]

    def __getitem__(self, i: int) -> dict:
        complete, partials, counts = self.read(i)
        row = self.rows[i]
        rng = sample_rng(self.seed, self.epoch if self.train else EVAL_STREAM, row)
        if self.train:
            valid = np.flatnonzero(counts > 0)
            if len(valid) == 0:
                raise InputError(f"{self.path}: {self.split} row {row} has no non-empty partial")
            k = int(valid[rng.integers(len(valid))])
        else:
            k = EVAL_PARTIAL
        n = int(counts[k])
        if n <= 0:
            raise InputError(f"{self.path}: {self.split} row {row}: partial {k} is empty")
        partial = pcn_upsample(partials[k, :n], self.n_input, rng)
        complete = np.asarray(complete, dtype=np.float32)
        if self.centre:
            # the partial's bounding-box centre goes to the origin (both clouds, same shift), exactly as
            # Completer.preprocess does with world-frame clouds: training and inference see the same inputs
            c = (0.5 * (partials[k, :n].min(axis=0) + partials[k, :n].max(axis=0))).astype(np.float32)
            partial, complete = partial - c, complete - c
        if self.train and self.mirror:
            signs = mirror_choice(rng)
            partial, complete = mirror(partial, signs), mirror(complete, signs)
        return {"partial": torch.from_numpy(np.ascontiguousarray(partial)),
                "complete": torch.from_numpy(np.ascontiguousarray(complete)),
                "row": row, "class": self.classes[i]}

    def raw_partial(self, i: int, k: int = EVAL_PARTIAL) -> np.ndarray:
        """The valid points (n,3) float32 of partial k of item i, without upsampling."""
        _, partials, counts = self.read(i)
        return np.asarray(partials[k, : int(counts[k])], dtype=np.float32)
