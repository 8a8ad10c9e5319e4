# CI scale: every stage finishes in seconds.
plants:
  library_seed: 0
  sheet_px: 96
scenes:
  n: 4
  split: train
  seed: 0
  rows: 2
  cols: 3
  spacing_m: 0.60
  organs_fraction: 0.5
dataset:
  seed: 0
  width_px: 160
  height_px: 90
  completion:
    views_per_plant: 8
    min_partial_points: 50
    partial_points: 256
    complete_points: 2048
  stereo:
    # two pairs per scene, half of them held out: `make reproduce-paper SCALE=ci` evaluates Table II on them
    pairs_per_scene: 2
    test_fraction: 0.5
completion_train:
  # seconds: one epoch of the tiny model on the CI dataset (2,048-point GT), validation on 8 pairs
  model: tiny
  epochs: 1
  batch_size: 4
  lr: 5.0e-4
  schedule: cosine
  warmup_epochs: 0.0
  val_every: 1
  val_max_pairs: 8
  threads: 1
  seed: 0
nbv:
  # seconds: 3-view episodes at 160 × 90 with sparse ground-truth samples, one seed
  planners: [even:11, whole, semp]
  views: 3
  seeds: 1
  width_px: 160
  height_px: 90
  gt_points_per_m2: 5.0e5
  threads: 1
stereo_generic:
  # seconds: a few small pairs
  pairs: 16
  test_fraction: 0.25
  seed: 0
  width_px: 160
  height_px: 90
  shard_pairs: 8
stereo_train:
  # seconds: two steps of the tiny model on 64 × 128 crops, two GRU iterations, validation on 2 pairs
  model: tiny
  steps: 2
  batch_size: 1
  lr: 2.0e-4
  crop_hw: [64, 128]
  train_iters: 2
  valid_iters: 2
  val_every: 2
  val_pairs: 2
  threads: 1
  seed: 0
