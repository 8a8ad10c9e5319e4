"""The training stages of both networks and their evaluations.

`run` (the training-run scaffold: folder and resume checks, init-from, best/last, history, run record),
`completion` (train-completion), `stereo` (train-stereo), `evaluate` (eval-completion: the paper's Table I),
`stereo_eval` (eval-stereo: Table II), `export` (export-completion / export-stereo), `distributed` (torchrun),
`schedules`, `figures`, `common`. Each stage's entry writes its own run record; the checkpoint format lives in
`sempnbv_cli.models.checkpoint`. See docs/completion.md and docs/stereo.md.
"""
