"""The planners' inference API: Completer shapes, centring, FPS, batching, threads, checkpoint layouts."""

import numpy as np
import pytest
import torch

from sempnbv_cli.errors import InputError
from sempnbv_cli.models.completion.checkpoint import export_weights, load_checkpoint, save_checkpoint
from sempnbv_cli.models.completion.inference import MAX_INPUT_POINTS, Completer
from sempnbv_cli.models.weights import plain
from sempnbv_cli.training.completion import build_model

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    from sempnbv_cli.models.completion import COMPLETION_CONFIGS

    mcfg = COMPLETION_CONFIGS["tiny"]
    net = build_model(mcfg, 3)
    d = tmp_path_factory.mktemp("inf")
    ours = save_checkpoint(d / "best.pt", {"model_name": "tiny", "model_config": plain(mcfg),
                                           "model_state": net.state_dict(), "epoch": 4})
    official = d / "official.pth"
    torch.save({"base_model": {f"module.{k}": v for k, v in net.state_dict().items()}, "epoch": 1}, official)
    return ours, official


def _plant(n, rng, centre):
    """A leafy blob (N,3) m around `centre`, metres."""
    u = rng.normal(size=(n, 3))
    return (u / np.linalg.norm(u, axis=1, keepdims=True) * [0.05, 0.04, 0.08] + centre).astype(np.float32)


class _Spy(torch.nn.Module):
    """Wraps a model and records its inputs."""

    def __init__(self, inner):
        super().__init__()
        self.inner, self.seen = inner, []

    def forward(self, x):
        self.seen.append(x.detach().clone())
        return self.inner(x)


def test_predict_shapes_and_world_frame_centring(ckpt):
    comp = Completer.from_checkpoint(ckpt[0])
    assert comp.name == "tiny" and comp.metadata["epoch"] == 4 and not comp.model.training
    rng = np.random.default_rng(0)
    x = _plant(1500, rng, [0.0, 0.0, 0.0])
    y0 = comp.predict(x)
    assert y0.shape == (16384, 3) and y0.dtype == np.float32
    shift = np.array([1.2, -0.6, 0.35])                          # a pot somewhere on the grid, world frame
    y1 = comp.predict(x + shift)
    np.testing.assert_allclose(y1 - shift, y0, atol=2e-6)        # the model sees the same, centred cloud
    spy = _Spy(comp.model)
    comp.model = spy
    comp.predict(x + shift)
    seen = spy.seen[0][0].numpy()
    assert seen.shape == (2048, 3)
    lo, hi = (x + shift).min(axis=0), (x + shift).max(axis=0)
    np.testing.assert_allclose(0.5 * (seen.min(axis=0) + seen.max(axis=0)), 0.0, atol=1e-6)
    np.testing.assert_allclose(seen.max(axis=0) - seen.min(axis=0), hi - lo, atol=1e-6)   # metres, no rescaling


def test_large_inputs_are_fps_reduced_and_batches_match_single_calls(ckpt):
    comp = Completer.from_checkpoint(ckpt[0])
    spy = _Spy(comp.model)
    comp.model = spy
    rng = np.random.default_rng(1)
    clouds = [_plant(5000, rng, [0.3, 0.1, 0.2]), _plant(700, rng, [0.0, 2.0, 0.1]), _plant(2000, rng, [0, 0, 0])]
    batch = comp.predict_batch(clouds, batch_size=2)
    assert len(batch) == 3 and [b.shape for b in batch] == [(16384, 3)] * 3
    assert [s.shape[0] for s in spy.seen] == [2, 1]
    assert len(np.unique(spy.seen[0][0].numpy(), axis=0)) == MAX_INPUT_POINTS
    assert len(np.unique(spy.seen[0][1].numpy(), axis=0)) == 700
    for c, b in zip(clouds, batch):
        np.testing.assert_allclose(comp.predict(c), b, atol=2e-5)
    np.testing.assert_array_equal(comp.predict(clouds[1]), comp.predict(clouds[1]))   # deterministic


def test_threads_restored_official_layout_and_errors(ckpt, tmp_path):
    torch.set_num_threads(1)
    comp = Completer.from_checkpoint(ckpt[0], threads=2)
    comp.predict(_plant(300, np.random.default_rng(2), [0, 0, 0]))
    assert torch.get_num_threads() == 1
    off = Completer.from_checkpoint(ckpt[1], model="tiny")
    x = _plant(900, np.random.default_rng(3), [0.5, 0.5, 0.0])
    np.testing.assert_array_equal(off.predict(x), Completer.from_checkpoint(ckpt[0]).predict(x))
    slim = export_weights(ckpt[0], tmp_path / "shipped.pt")
    assert "optimizer" not in load_checkpoint(slim) and load_checkpoint(slim)["epoch"] == 4
    np.testing.assert_array_equal(Completer.from_checkpoint(slim).predict(x), off.predict(x))
    with pytest.raises(InputError, match="do not fit"):
        Completer.from_checkpoint(ckpt[1])                         # official files default to the paper config
    with pytest.raises(InputError, match="not found"):
        Completer.from_checkpoint(tmp_path / "none.pt")
    with pytest.raises(InputError, match="empty"):
        off.predict(np.zeros((0, 3)))
    with pytest.raises(InputError, match=r"\(N,3\)"):
        off.predict(np.zeros((10, 2)))
    with pytest.raises(InputError, match="non-finite"):
        off.predict(np.full((10, 3), np.nan))
