"""Checkpoint files are byte-reproducible: the same weights give the same SHA-256 wherever they are written (NBV
episodes record the completion checkpoint's hash, and a resumed run compares it)."""

import pytest
import torch

from sempnbv_cli.io.manifest import sha256_file
from sempnbv_cli.models.completion import checkpoint as completion_ckpt
from sempnbv_cli.models.stereo import checkpoint as stereo_ckpt


@pytest.mark.parametrize("module", [completion_ckpt, stereo_ckpt], ids=["completion", "stereo"])
def test_same_payload_gives_the_same_bytes_under_any_file_name(module, tmp_path):
    gen = torch.Generator().manual_seed(0)
    payload = {"model_state": {"w": torch.randn(4, 3, generator=gen), "b": torch.zeros(3)}, "step": 7}
    a = module.save_checkpoint(tmp_path / "a.pt", payload)
    b = module.save_checkpoint(tmp_path / "sub" / "other_name.pt", payload)
    assert sha256_file(a) == sha256_file(b)
    back = torch.load(b, map_location="cpu", weights_only=False)
    assert torch.equal(back["model_state"]["w"], payload["model_state"]["w"]) and back["step"] == 7
    changed = module.save_checkpoint(tmp_path / "c.pt", payload | {"step": 8})
    assert sha256_file(changed) != sha256_file(a)


@pytest.mark.parametrize("module", [completion_ckpt, stereo_ckpt], ids=["completion", "stereo"])
def test_random_bytes_are_not_a_pytorch_checkpoint(module, tmp_path):
    import numpy as np

    from sempnbv_cli.errors import InputError

    noise = np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8)
    noise[0] = 0x37                                    # neither a zip archive ("PK") nor a pickle (0x80)
    path = tmp_path / "noise.pt"
    path.write_bytes(noise.tobytes())
    with pytest.raises(InputError, match=r"noise\.pt: not a PyTorch checkpoint") as err:
        module.load_checkpoint(path)
    assert "Python objects" not in str(err.value)
