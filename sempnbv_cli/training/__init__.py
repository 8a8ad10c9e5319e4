"""Training and evaluation of the completion model.

`completion` (train-completion: loop, validation, resume), `schedules` (LR / BN-momentum schedules, AdamW
groups), `checkpoint` (the checkpoint format, weights_only loading, official AdaPoinTr layouts), `evaluate`
(eval-completion: the paper's Table I with a trivial baseline).
"""
