"""`sempnbv stereo predict`: disparity, depth and a point cloud for your own rectified image pair."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sempnbv_cli.cli.common import ConfigOpt, SetOpt, out_console, user_errors
from sempnbv_cli.config import load_stage_config
from sempnbv_cli.config.sgbm import SGBMConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.models.stereo.predict_io import (
    DEFAULT_STEREO_CKPT,
    METHODS,
    predict_disparity,
    read_stereo_pair,
    write_prediction,
)

app = typer.Typer(help="Stereo matching on your own image pairs.", no_args_is_help=True)

SECTION = "sgbm"


@app.command()
def predict(
    ctx: typer.Context,
    left: Annotated[Path, typer.Argument(help="Left image of a rectified pair (PNG or JPEG).")],
    right: Annotated[Path, typer.Argument(help="Right image, the same size.")],
    method: Annotated[str, typer.Option(help="sgbm (OpenCV, no training) or net (a trained checkpoint).")] = "sgbm",
    ckpt: Annotated[Path | None, typer.Option(
        help="Stereo network checkpoint for --method net (default: the repository's data/models/stereo_tiny.pt)."
    )] = None,
    fx: Annotated[float | None, typer.Option(
        "--fx", min=1e-6, help="Focal length in px; with --baseline also writes depth.npy and points.ply.")] = None,
    baseline: Annotated[float | None, typer.Option(min=1e-9, help="Stereo baseline in metres.")] = None,
    iters: Annotated[int | None, typer.Option(min=1, help="Refinement iterations of the network.")] = None,
    device: Annotated[str, typer.Option(help="Torch device for --method net: cpu or cuda.")] = "cpu",
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("runs/stereo_predict"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Left-view disparity of a rectified pair: disparity.npy (px, NaN where unknown) and disparity.png; with
    --fx and --baseline also depth.npy (m) and points.ply (left camera frame, principal point at the centre)."""
    with user_errors(ctx):
        if method not in METHODS:
            raise InputError(f"--method {method!r}: expected one of {', '.join(METHODS)}")
        if (fx is None) != (baseline is None):
            raise InputError("give both --fx and --baseline (depth needs the focal length and the baseline)")
        sgbm = load_stage_config(SGBMConfig, SECTION, config, set_)
        left_rgb, right_rgb = read_stereo_pair(left, right)
        disparity = predict_disparity(left_rgb, right_rgb, method, sgbm, ckpt, device, iters, fx, baseline)
        record = RunRecord(out, "stereo_predict", {SECTION: sgbm} if method == "sgbm" else None)
        for p in (left, right, *([ckpt or DEFAULT_STEREO_CKPT] if method == "net" else [])):
            record.add_input(p)
        paths = write_prediction(out, disparity, fx, baseline)
        for p in paths.values():
            record.add_output(p)
        record.finish(method=method, fx_px=fx, baseline_m=baseline, iters=iters)
        for name, p in paths.items():
            out_console.print(f"{name}: {p}")
