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
