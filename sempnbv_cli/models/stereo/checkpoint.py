"""Stereo checkpoints: the `stereo` kind of the shared training-checkpoint format
(`sempnbv_cli.models.checkpoint`).

`extract_state_dict` also accepts `{"model": state_dict}`, `{"state_dict": …}` and bare state dicts with a
DataParallel `module.` prefix (the upstream IGEV files); these only load into a network of the same layout, which
the official Selective-IGEV checkpoints are not (see `igev.py` and docs/stereo.md).
"""

from __future__ import annotations

from sempnbv_cli.models.checkpoint import CheckpointKind

#: Entries `export_weights` keeps: what inference needs, plus provenance.
INFERENCE_KEYS = ("model_name", "model_config", "model_state", "step", "train_config", "metrics", "best", "init_from")

KIND = CheckpointKind(
    kind="stereo", config_class="sempnbv_cli.models.stereo.config:IGEVConfig", state_keys=("model", "state_dict"),
    expected_state="a sempnbv stereo checkpoint or a state dict",
    foreign_hint="weights without a model config (another layout); use them with --init-from",
    mismatch_hint="is it a checkpoint of another --model?", inference_keys=INFERENCE_KEYS)

FORMAT = KIND.format
(model_config_from_plain, save_checkpoint, load_checkpoint, extract_state_dict, load_weights,
 export_weights) = KIND.api()
