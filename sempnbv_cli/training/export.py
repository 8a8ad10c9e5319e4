"""The export-completion / export-stereo stages: an inference-only copy of a training checkpoint (no optimiser,
scheduler, RNG state or history), with its run record `<file name>.manifest.json` beside it."""

from __future__ import annotations

from pathlib import Path


def export_checkpoint(kind: str, src: str | Path, dst: str | Path) -> Path:
    """Write the inference subset of the `kind` ("completion" or "stereo") training checkpoint `src` to `dst`
    (the file to ship); the manifest names `src` with its hash. Returns `dst`."""
    from sempnbv_cli.io.manifest import RunRecord
    from sempnbv_cli.models.completion.checkpoint import KIND as COMPLETION
    from sempnbv_cli.models.stereo.checkpoint import KIND as STEREO

    checkpoint = {"completion": COMPLETION, "stereo": STEREO}[kind]
    dst = Path(dst)
    record = RunRecord(dst.parent, f"{kind}_export", None, None, name=dst.name)
    record.add_input(src)
    path = checkpoint.export_weights(src, dst)
    record.add_output(path)
    record.finish()
    return path
