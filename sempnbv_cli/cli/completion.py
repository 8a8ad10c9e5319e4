"""`sempnbv train-completion` and `sempnbv eval-completion` (AdaPoinTr on completion.h5, paper Table I)."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Annotated

import typer

from sempnbv_cli.cli.common import (
    ConfigOpt,
    SetOpt,
    console,
    out_console,
    progress_bar,
    training_progress,
    user_errors,
)
from sempnbv_cli.cli.flags import ConfigFlags, Flag, Overrides, config_command
from sempnbv_cli.config import CompletionTrainConfig
from sempnbv_cli.errors import InputError

SECTION = "completion_train"
CLASSES = ("whole", "leaf", "stem", "flower")

# options both training commands share
OutHelp = "Run folder: best.pt, last.pt, history.json, resolved_config.yaml, manifest.json."
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue the run in --out from its last.pt.")]
#: the config flags of both training commands, after each one's model and length flags
RUN_FLAGS = (Flag("batch_size"), Flag("lr"), Flag("seed"), Flag("threads"), Flag("device"),
             Flag("init_from", metavar="PATH"))
TRAIN_FLAGS = ConfigFlags(CompletionTrainConfig, SECTION, Flag("model"), Flag("epochs"), *RUN_FLAGS,
                          Flag("classes", note="repeatable"))
EVAL_FLAGS = ConfigFlags(CompletionTrainConfig, SECTION, Flag("threads"), Flag("device"),
                         Flag("seed", note="in evaluation, of the input upsampling"))


def validation_events(bar, tasks: dict[str, int], event: str, info: dict) -> bool:
    """Show the validation progress events both training stages send (val_start, val_step); False for others."""
    if event == "val_start":
        tasks["val"] = bar.add_task("  validation", total=info["pairs"])
    elif event == "val_step":
        bar.advance(tasks["val"])
    else:
        return False
    return True


def end_round(bar, tasks: dict[str, int], line: str, keep: str | None = None) -> None:
    """Close the progress bars of a training round (an epoch, or the steps up to a validation) but `keep`'s;
    print the round's line."""
    for k in [k for k in ("train", "val") if k in tasks and k != keep]:
        bar.remove_task(tasks.pop(k))
    bar.console.print(line, highlight=False)


def run_training(train, cfg, data: Path, out: Path, resume: bool, stop_after: int | None, make_hook,
                 position) -> None:
    """Call the training stage `train` with a progress bar (in rank 0 only, under torchrun) and print where it
    left best.pt, last.pt (at `position(res)`), history and manifest."""
    with training_progress() as bar:
        res = train(cfg, data, out, resume=resume, stop_after=stop_after,
                    progress=None if bar is None else make_hook(bar))
    if bar is None:    # another rank under torchrun: rank 0 reports
        return
    if res.best is not None and res.best_value is not None:
        out_console.print(f"best: {res.best} ({res.best_metric} {res.best_value:.4f} at {res.unit} {res.best_at})")
    out_console.print(f"last: {res.last} ({position(res)})")
    out_console.print(f"history: {res.out_dir / 'history.json'}; manifest: {res.out_dir / 'manifest.json'}")


def training_command(flags: ConfigFlags, stage: str, make_hook, position, *, data_help: str, out: Path, unit: str,
                     doc: str):
    """A train-<network> command: the config from `flags`, then the training function `stage` (a dotted name,
    imported when the command runs) under `run_training`; `position(res, cfg)` says where last.pt stands."""

    def train(ctx: typer.Context, data: Path, out: Path = out, config: ConfigOpt = None, set_: SetOpt = None,
              overrides: Overrides | None = None, resume: ResumeOpt = False, stop_after: int | None = None) -> None:
        with user_errors(ctx):
            cfg = flags.load(config, set_, overrides or {})
            module, _, name = stage.rpartition(".")
            run_training(getattr(importlib.import_module(module), name), cfg, data, out, resume, stop_after,
                         make_hook, lambda res: position(res, cfg))

    train.__doc__ = doc
    train.__annotations__ |= {    # the per-network help (set here: the string annotations above read globals)
        "data": Annotated[Path, typer.Option(help=data_help)],
        "out": Annotated[Path, typer.Option(help=OutHelp)],
        "stop_after": Annotated[int | None, typer.Option(
            help=f"Stop after this many {unit} in this call (continue later with --resume).")]}
    return config_command(train, flags)


def run_evaluation(evaluate, *args, split: str, **kwargs) -> None:
    """Call the evaluation stage `evaluate` with a progress bar, print its Markdown table and where its outputs
    went."""
    with progress_bar() as bar:
        res = evaluate(*args, split=split, progress=pair_hook(bar, split), **kwargs)
    console.print(res.markdown.read_text(encoding="utf-8"), markup=False, highlight=False, soft_wrap=True)
    figure = f"; figure: {res.figure}" if res.figure is not None else ""
    out_console.print(f"table: {res.markdown}; json: {res.json}{figure}; manifest: {res.manifest}")


def _train_hook(bar):
    """Rich progress for training events (see sempnbv_cli.training.completion.Progress)."""
    tasks: dict[str, int] = {}
    state: dict = {}

    def hook(event: str, **info) -> None:
        if validation_events(bar, tasks, event, info):
            return
        if event == "epoch_start":
            state["label"] = f"epoch {info['epoch']}/{info['epochs']}"
            tasks["train"] = bar.add_task(state["label"], total=info["steps"])
        elif event == "step":
            bar.update(tasks["train"], advance=1, description=f"{state['label']} loss {info['loss']:.3f}")
        elif event == "epoch_end":
            m = info["metrics"]
            val = f", val CD-l1 {m['val_cd_l1']:.3f}" if "val_cd_l1" in m else ""
            end_round(bar, tasks, f"epoch {m['epoch']}: loss {m.get('train_total', float('nan')):.3f} (×1000), "
                                  f"lr {m['lr']:.2e}, {m['seconds']:.0f} s{val}")
    return hook


train_completion = training_command(
    TRAIN_FLAGS, "sempnbv_cli.training.completion.train_completion", _train_hook,
    lambda res, cfg: f"epoch {res.epochs_done}/{cfg.epochs}, {res.steps} steps",
    data_help="completion.h5 from gen-dataset.", out=Path("runs/completion"), unit="epochs",
    doc="""Train the AdaPoinTr completion model (PoinTr loss, AdamW, LR schedule, validation CD-l1, best.pt and
    last.pt). Killed runs continue with --resume. Under `torchrun --nproc_per_node N` the N processes share
    each step's batch (--batch-size stays the global batch); rank 0 writes the run folder.""")


def pair_hook(bar, split: str):
    """Rich progress for evaluation events: start(total), pair()."""
    task = bar.add_task(f"evaluating {split}", total=None)

    def hook(event: str, **info) -> None:
        if event == "start":
            bar.update(task, total=info["total"])
        elif event == "pair":
            bar.advance(task)
    return hook


def _individual(values: list[str] | None) -> dict[str, Path]:
    """`CLASS=PATH` or `PATH` (class taken from a single-class training config) → {class: path}."""
    out: dict[str, Path] = {}
    for v in values or []:
        head, sep, tail = v.partition("=")
        if sep and head in CLASSES:
            cls, path = head, Path(tail)
        else:
            from sempnbv_cli.models.completion.checkpoint import load_checkpoint

            path = Path(v)
            trained = (load_checkpoint(path).get("train_config") or {}).get("classes") or []
            if len(trained) != 1:
                raise InputError(f"--individual {v}: the checkpoint was trained on classes {trained}; "
                                 "say which class it is for with CLASS=PATH")
            cls = trained[0]
        if cls in out:
            raise InputError(f"--individual: two checkpoints for class {cls}")
        out[cls] = path
    return out


def _eval_completion(
    ctx: typer.Context,
    data: Annotated[Path, typer.Option(help="completion.h5 from gen-dataset.")],
    ckpt: Annotated[Path | None, typer.Option(help="Combined model checkpoint (best.pt), evaluated on every "
                                                   "class.")] = None,
    individual: Annotated[list[str] | None, typer.Option(
        help="Per-class model, repeatable: CLASS=PATH, or PATH of a run trained with one --classes.")] = None,
    out: Annotated[Path | None, typer.Option(help="Output folder for table1.json / table1.md "
                                                  "(default: eval/ beside the checkpoint).")] = None,
    split: Annotated[str, typer.Option(help="Split to evaluate: test, val or train.")] = "test",
    config: ConfigOpt = None,
    set_: SetOpt = None,
    overrides: Overrides | None = None,
    max_pairs: Annotated[int | None, typer.Option(help="Evaluate at most this many pairs per class.")] = None,
    baseline: Annotated[bool, typer.Option(help="Also evaluate the trivial baseline (input upsampled).")] = True,
    figure: Annotated[bool, typer.Option(help="Also draw predictions.png: input, prediction and ground truth of "
                                              "one whole-plant pair per species (combined model).")] = True,
) -> None:
    """Evaluate completion checkpoints like the paper's Table I: F-Score@1 cm, CD-l1 and CD-l2 (×1000) per
    class on the test split, beside a trivial baseline and the paper's values."""
    with user_errors(ctx):
        if split not in ("train", "val", "test"):
            raise InputError(f"--split {split!r}: expected train, val or test")
        cfg = EVAL_FLAGS.load(config, set_, overrides or {})
        per_class = _individual(individual)
        from sempnbv_cli.training.evaluate import run_eval_completion

        run_evaluation(run_eval_completion, cfg, data, out, ckpt, per_class, split=split, max_pairs=max_pairs,
                       baseline=baseline, figure=figure)


eval_completion = config_command(_eval_completion, EVAL_FLAGS)


SrcArg = Annotated[Path, typer.Argument(help="Training checkpoint (best.pt or last.pt).")]
DstArg = Annotated[Path, typer.Argument(help="Inference checkpoint to write, e.g. data/models/<network>_tiny.pt; "
                                             "its manifest is written beside it.")]


def export_command(kind: str, doc: str):
    """The export-<kind> command: an inference-only copy of a `kind` training checkpoint (`training.export`)."""

    def export(ctx: typer.Context, src: SrcArg, dst: DstArg) -> None:
        with user_errors(ctx):
            from sempnbv_cli.training.export import export_checkpoint

            path = export_checkpoint(kind, src, dst)
            out_console.print(f"exported: {path} ({path.stat().st_size / 1e6:.1f} MB)")

    export.__doc__ = doc
    return export


export_completion = export_command("completion", """Write an inference-only copy of a training checkpoint (no
    optimiser, scheduler or RNG state): the file to ship or to pass to `run-nbv --ckpt`.""")
