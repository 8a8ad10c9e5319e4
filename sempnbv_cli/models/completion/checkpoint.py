"""Completion checkpoints: the `completion` kind of the shared training-checkpoint format
(`sempnbv_cli.models.checkpoint`), and the official AdaPoinTr layout.

The official AdaPoinTr files (`ckpt-best.pth`, `AdaPoinTr_PCN.pth`; docs/completion.md) hold
{"base_model": state_dict, "optimizer", "epoch", "metrics", "best_metrics"}, possibly with `module.` key
prefixes (DataParallel); `extract_state_dict` accepts them, `{"model": ...}` and bare state dicts, and
`load_weights` squeezes their Conv1d kernels where our model has a Linear.
"""

from __future__ import annotations

from sempnbv_cli.models.checkpoint import CheckpointKind

#: Entries `export_weights` keeps: what inference needs, plus provenance.
INFERENCE_KEYS = ("model_name", "model_config", "model_state", "epoch", "step", "train_config", "metrics", "best")

KIND = CheckpointKind(
    kind="completion", config_class="sempnbv_cli.models.completion:AdaPoinTrConfig", state_keys=("base_model", "model"),
    expected_state="{'base_model': state_dict} as in official AdaPoinTr checkpoints, or a sempnbv checkpoint",
    foreign_hint="an official AdaPoinTr checkpoint (weights only, no model config); use it with --init-from, "
                 "or Completer.from_checkpoint(path, model='paper')",
    mismatch_hint="official AdaPoinTr weights fit only the 'paper' config",
    inference_keys=INFERENCE_KEYS, squeeze_singleton=True)

FORMAT = KIND.format
(model_config_from_plain, save_checkpoint, load_checkpoint, extract_state_dict, load_weights,
 export_weights) = KIND.api()
