import h5py
import numpy as np
import pytest

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.hdf5 import COMPLETION, STEREO, H5Writer, open_dataset, split_length


def _rows(n, rng):
    return {
        "complete": rng.normal(size=(n, 64, 3)).astype(np.float32),
        "complete_semantic": np.full((n, 64), 2, np.uint8),
        "partial": rng.normal(size=(n, 8, 16, 3)).astype(np.float32),
        "partial_semantic": np.full((n, 8, 16), 2, np.uint8),
        "partial_count": np.full((n, 8), 16, np.int32),
        "class": np.array(["whole"] * n, dtype="S8"), "species": np.array(["taro"] * n, dtype="S40"),
        "model_id": np.array(["taro#1"] * n, dtype="S48"), "scene": np.array(["s"] * n, dtype="S40"),
        "instance": np.ones(n, np.uint16), "offset": np.zeros((n, 3), np.float32),
    }


@pytest.fixture
def good(tmp_path):
    rng = np.random.default_rng(0)
    p = tmp_path / "c.h5"
    with H5Writer(p, COMPLETION, "abc") as w:
        w.append("train", _rows(3, rng))
        w.append("train", _rows(2, rng))
        w.append("test", _rows(1, rng))
    return p


def test_writer_appends_and_reader_validates(good):
    with open_dataset(good, COMPLETION) as f:
        assert split_length(f, "train") == 5 and split_length(f, "val") == 0 and split_length(f, "test") == 1
        assert f.attrs["config_sha256"] == "abc"
        assert f["train"]["complete"].chunks[0] == 1  # one pair per chunk
        assert f["train"]["complete"].compression == "gzip"


def test_failed_write_leaves_no_file(tmp_path):
    p = tmp_path / "c.h5"
    with pytest.raises(ValueError), H5Writer(p, COMPLETION, "x") as w:
        w.append("train", {"complete": np.zeros((2, 4, 3)), "offset": np.zeros((3, 3))})
    assert list(tmp_path.iterdir()) == []


def test_corrupt_truncated_wrong_version_wrong_schema(good, tmp_path):
    bad = tmp_path / "corrupt.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(200))
    with pytest.raises(InputError, match="not a readable HDF5"):
        open_dataset(bad)
    trunc = tmp_path / "trunc.h5"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 3])
    with pytest.raises(InputError, match="corrupt or truncated|damaged"):
        with open_dataset(trunc) as f:
            f["train"]["complete"][:]
    with h5py.File(good, "a") as f:
        f.attrs["schema_version"] = 99
    with pytest.raises(InputError, match="schema_version 99"):
        open_dataset(good)
    with h5py.File(good, "a") as f:
        f.attrs["schema_version"] = 1
    with pytest.raises(InputError, match="expected sempnbv.stereo"):
        open_dataset(good, STEREO)
    with h5py.File(good, "a") as f:
        del f["train"]["partial_count"]
    with pytest.raises(InputError, match="lacks dataset"):
        open_dataset(good)
    with pytest.raises(InputError, match="not found"):
        open_dataset(tmp_path / "missing.h5")
