completion_train:
  model: tiny
  epochs: 6
  batch_size: 8
  lr: 0.0005
  schedule: cosine
  warmup_epochs: 0.5
  min_lr_ratio: 0.02
  weight_decay: 0.0005
  clip_grad_norm: 10.0
  val_every: 1
  val_max_pairs: 100
  threads: 1
  workers: 0
  seed: 0
  chamfer_subsample: null
  mirror: true
  classes:
  - whole
  - stem
  - leaf
  - flower
