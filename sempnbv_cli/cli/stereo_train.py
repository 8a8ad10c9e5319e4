"""`sempnbv train-stereo` and `sempnbv eval-stereo` (the IGEV-family network on stereo.h5, paper Table II)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sempnbv_cli.cli.common import (
    ConfigOpt,
    SetOpt,
    user_errors,
)
from sempnbv_cli.cli.completion import (
    RUN_FLAGS,
    end_round,
    export_command,
    run_evaluation,
    training_command,
    validation_events,
)
from sempnbv_cli.cli.flags import ConfigFlags, Flag, Overrides, config_command
from sempnbv_cli.config import load_stage_config
from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.errors import InputError

SECTION = "stereo_train"
SGBM_SECTION = "sgbm"
TRAIN_FLAGS = ConfigFlags(StereoTrainConfig, SECTION, Flag("model"), Flag("steps"), *RUN_FLAGS)
EVAL_FLAGS = ConfigFlags(StereoTrainConfig, SECTION, Flag("threads"), Flag("device"))


def _train_hook(bar):
    """Rich progress for training events (see sempnbv_cli.training.stereo.Progress)."""
    tasks: dict[str, int] = {}

    def hook(event: str, **info) -> None:
        if validation_events(bar, tasks, event, info):
            return
        if event == "start":
            tasks["train"] = bar.add_task("training", total=info["steps"], completed=info["done"])
        elif event == "step":
            bar.update(tasks["train"], advance=1,
                       description=f"training loss {info['loss']:.3f} EPE {info['epe_px']:.2f} px")
        elif event == "val_end":
            m = info["metrics"]
            val = f", val EPE {m['val_epe_px']:.3f} px, Bad-2 {m['val_bad_2.0']:.1f} %" if "val_epe_px" in m else ""
            end_round(bar, tasks, f"step {m['step']}: loss {m['train_loss']:.3f}, train EPE "
                                  f"{m['train_epe_px']:.3f} px, lr {m['lr']:.2e}, {m['s_per_step']:.2f} s/step{val}",
                      keep="train")
    return hook


train_stereo = training_command(
    TRAIN_FLAGS, "sempnbv_cli.training.stereo.train_stereo", _train_hook,
    lambda res, cfg: f"step {res.steps}/{cfg.steps}",
    data_help="stereo.h5 from gen-dataset (plants or --kind stereo-generic).", out=Path("runs/stereo"), unit="steps",
    doc="""Train the stereo network (sequence loss, AdamW, OneCycle, crops and photometric jitter, validation EPE,
    best.pt and last.pt). Killed runs continue with --resume; fine-tune with --init-from. Under
    `torchrun --nproc_per_node N` the N processes share each step's batch (--batch-size stays the global
    batch); rank 0 writes the run folder.""")


def _labelled(values: list[str] | None) -> dict[str, Path]:
    """`LABEL=PATH` or `PATH` (labelled by its file name) → {label: path}."""
    out: dict[str, Path] = {}
    for v in values or []:
        label, sep, path = v.rpartition("=")
        label, path = (label.strip(), path) if sep else (Path(v).stem, v)
        if not label:
            raise InputError(f"--ckpt {v!r}: expected LABEL=PATH")
        if label in out:
            raise InputError(f"--ckpt: two checkpoints labelled {label!r}")
        out[label] = Path(path)
    return out


def _eval_stereo(
    ctx: typer.Context,
    data: Annotated[Path, typer.Option(help="The plant stereo.h5 (its test split is evaluated).")],
    ckpt: Annotated[list[str] | None, typer.Option(
        help="Network checkpoint as LABEL=PATH, repeatable, e.g. 'tiny · plants=runs/stereo/best.pt'.")] = None,
    sgbm: Annotated[bool, typer.Option(help="Include the OpenCV SGBM row (config section sgbm).")] = True,
    out: Annotated[Path, typer.Option(help="Output folder for table2.json / table2.md.")] = Path("runs/stereo_eval"),
    split: Annotated[str, typer.Option(help="Split to evaluate: test, val or train.")] = "test",
    max_pairs: Annotated[int | None, typer.Option(min=1, help="Evaluate only the first k pairs.")] = None,
    iters: Annotated[int | None, typer.Option(min=1, help="GRU iterations (config: valid_iters, else the "
                                                          "model's).")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    overrides: Overrides | None = None,
) -> None:
    """Evaluate stereo checkpoints and SGBM like the paper's Table II: Bad 0.5 / 2 / 4 / 5 (%) and EPE (px) per
    image, averaged, on all valid pixels and on plant pixels, beside the paper's values."""
    with user_errors(ctx):
        if split not in ("train", "val", "test"):
            raise InputError(f"--split {split!r}: expected train, val or test")
        cfg = EVAL_FLAGS.load(config, set_, overrides or {})
        from sempnbv_cli.config.sgbm import SGBMConfig

        sgbm_cfg = load_stage_config(SGBMConfig, SGBM_SECTION, config, set_)
        checkpoints = _labelled(ckpt)
        from sempnbv_cli.training.stereo_eval import run_eval_stereo

        run_evaluation(run_eval_stereo, cfg, sgbm_cfg, data, out, checkpoints, sgbm=sgbm, split=split,
                       max_pairs=max_pairs, iters=iters)


eval_stereo = config_command(_eval_stereo, EVAL_FLAGS)


export_stereo = export_command("stereo", """Write an inference-only copy of a stereo training checkpoint (no
    optimiser or scheduler state): the file to ship or to pass to `stereo predict --ckpt` and
    `run-nbv --depth net --stereo-ckpt`.""")
