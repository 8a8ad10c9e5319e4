"""Training and evaluation of the completion model.

`completion` (train-completion: loop, validation, resume), `schedules` (LR / BN-momentum schedules, AdamW
groups), `evaluate` (eval-completion: the paper's Table I with a trivial baseline), `figures`. The
checkpoint format lives with the model, in `sempnbv_cli.models.completion.checkpoint`.
"""
