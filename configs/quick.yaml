# CPU scale: a laptop finishes each stage in minutes.
plants:
  library_seed: 0
  sheet_px: 256
scenes:
  n: 24
  split: train
  seed: 0
  rows: 6
  cols: 7
  spacing_m: 0.60
  max_offset_m: 0.03
  organs_fraction: 0.5
dataset:
  # 24 scenes × 42 plants: ≥ 1,000 whole-plant pairs plus the organ pairs of the 12 organ-labelled scenes,
  # enough to train the CPU completion model in ≤ 30 min; builds in ≤ 20 min on 2 cores.
  # CPU scale renders at 480 × 270 (same camera, same field of view): partials are FPS-downsampled to
  # 2,000 points anyway, and this halves the build time.
  seed: 0
  camera: rpi-cam3-wide
  width_px: 480
  height_px: 270
  completion:
    views_per_plant: 10
  stereo:
    pairs_per_scene: 12
completion_train:
  # tiny AdaPoinTr (1.78 M parameters) from scratch in ≤ 30 min on 2 cores (reference/completion.md §8):
  # 1,368 train pairs / 8 = 171 steps × ≈ 1 s (two threads, loss Chamfer on 8,192 points) ≈ 3 min per epoch
  # including validation on 150 val pairs; 6 epochs took 19.4 min (2026-12-15, 2 cores, light load), ≈ 8.2k
  # sample-updates. Cosine with a higher lr than the paper's, as suits a short run.
  model: tiny
  epochs: 6
  batch_size: 8
  lr: 5.0e-4
  schedule: cosine
  warmup_epochs: 0.5
  min_lr_ratio: 0.02
  weight_decay: 5.0e-4
  clip_grad_norm: 10.0
  val_every: 1
  val_max_pairs: 150
  threads: 2
  seed: 0
  chamfer_subsample: 8192
nbv:
  # `make demo` (even:11, whole and semp on the 12 test plants, one seed) takes ≈ 7–11 CPU-minutes, ≈ 4–6 min
  # on 2 free cores (bench/results/nbv.json: per plant ≈ 4 s set-up + 1 s even-8 + 18 s WholeNBV-8 + 31 s
  # SemP-NBV-8): 480 × 270 like the quick dataset (same field of view), ground truth at 2 points/mm².
  # More seeds: --seeds N (each re-rolls the target's yaw and its neighbours) multiplies the time by N.
  planners: [even:11, whole, semp]
  views: 8
  seeds: 1
  width_px: 480
  height_px: 270
  gt_points_per_m2: 2.0e6
  threads: 1
