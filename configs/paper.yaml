# Paper scale (§III.B): 96 seeded environments, 6 × 7 grids with 0.60 m spacing, half organ-labelled.
plants:
  library_seed: 0
  sheet_px: 384
scenes:
  n: 96
  split: train
  seed: 0
  rows: 6
  cols: 7
  spacing_m: 0.60
  max_offset_m: 0.03
  organs_fraction: 0.5
dataset:
  # §III.B: 15,349 pairs of one complete + eight partial clouds; the same number of stereo pairs.
  seed: 0
  camera: rpi-cam3-wide
  completion:
    views_per_plant: 20
    pairs_per_plant: 2
  stereo:
    pairs_per_scene: 160
completion_train:
  # upstream's PCN AdaPoinTr settings: 600 epochs, batch 16, AdamW lr 1e-4 with 0.9^(epoch/21) decay, weight decay
  # 5e-4, gradient clip 10; the best model chosen on validation every 5 epochs (paper §IV.A). The paper
  # fine-tuned from the PCN checkpoint: pass it with --init-from if you have it.
  model: paper
  epochs: 600
  batch_size: 16
  lr: 1.0e-4
  schedule: pointr
  warmup_epochs: 0.0
  weight_decay: 5.0e-4
  clip_grad_norm: 10.0
  val_every: 5
  threads: 1
  seed: 0
  chamfer_subsample: null
nbv:
  # §IV–V: 12 test plants × 8 images, top-down first; 3 seeds per plant (target yaw and neighbours re-rolled),
  # the camera at 640 × 360 (Raspberry Pi Camera 3 Wide), GT depth truncated at 1.5 m, 1 mm fusion.
  planners: [even:11, whole, semp]
  views: 8
  seeds: 3
  width_px: 640
  height_px: 360
  gt_points_per_m2: 2.0e6
  threads: 1
stereo_generic:
  # pre-training pairs at the paper-like camera (640 × 360); the authors started from a SceneFlow checkpoint
  # (≈ 35k pairs), which this set stands in for. ≈ 0.45 s per pair per core.
  pairs: 4000
  test_fraction: 0.10
  seed: 0
  camera: rpi-cam3-wide
  width_px: 640
  height_px: 360
stereo_train:
  # the paper's fine-tuning (§IV.B; docs/stereo.md, training): Selective-IGEV, 6K steps at batch 40, OneCycle
  # lr 3e-4, weight decay 1e-5, 22 / 32 iterations, upstream's y-jitter; crops of the 640 × 360 pairs (upstream
  # 320 × 736 does not fit). A multi-GPU job (--device cuda); start from a checkpoint with --init-from.
  model: paper
  steps: 6000
  batch_size: 40
  lr: 3.0e-4
  weight_decay: 1.0e-5
  crop_hw: [320, 640]
  y_jitter_px: 2
  freeze_bn: true           # upstream; the BatchNorm statistics come from the --init-from checkpoint
  val_every: 1000
  val_pairs: 200
  save_every: 100
  threads: 1
  seed: 0
