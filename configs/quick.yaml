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
  # tiny AdaPoinTr (1.79 M parameters, 256 queries × 4 points + the input) from scratch in ≤ 30 min
  # (docs/completion.md, training): 1,368 train pairs / 8 = 171 steps × ≈ 1.4 s (one thread, Chamfer on all
  # 16,384 points) ≈ 4 min per epoch with validation on 100 val pairs. One thread: on 2 shared cores a 2-thread
  # run collapsed to < 1/3 of its speed when another job held a core. Cosine with a higher lr than the paper's.
  # Pilots (val CD-l1 on 60 pairs after 6 epochs): Chamfer on 8,192 random points 4.71, on all points 4.60;
  # 8 epochs instead of 6 (8,192 points) 4.77 at epoch 7.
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
  val_max_pairs: 100
  threads: 1
  seed: 0
  chamfer_subsample: null
nbv:
  # The camera's real 1280 × 720 mode (same field of view as the quick dataset's 480 × 270, fx = 0.42636·W): at
  # 480 px a 2 mm voxel is about one pixel at 0.40 m, so coverage at 2 mm measured pixel sampling. 480 × 270:
  # --set nbv.width_px=480 --set nbv.height_px=270; the paper's camera: --set nbv.camera=authors-ue5
  # --set nbv.width_px=640 --set nbv.height_px=480. Ground truth at 2 points/mm². Rendering dominates the time
  # (≈ 0.2–0.4 s per 1280 × 720 view on one core, 81 of them per plant for the visibility pass).
  # More seeds: --seeds N (each re-rolls the target's yaw and its neighbours) multiplies the time by N.
  planners: [even:11, volumetric, sim]
  views: 8
  seeds: 1
  width_px: 1280
  height_px: 720
  gt_points_per_m2: 2.0e6
  threads: 1
stereo_generic:
  # the generic procedural stereo set (random textured shapes, exact GT; our SceneFlow stand-in) at the plant
  # set's camera and resolution: 500 pairs built in 125 s on 1 core (2026-12-15, shared 2-core machine).
  pairs: 500
  test_fraction: 0.10
  seed: 0
  camera: rpi-cam3-wide
  width_px: 480
  height_px: 270
stereo_train:
  # tiny IGEV (2.08 M parameters) from scratch on the quick plant pairs (480 × 270) in ≤ 30 min: 1,200 steps of
  # 2 crops of 128 × 256 at ≈ 1.3 s/step on one thread, plus 4 validations on 16 held-out pairs (≈ 20 s each)
  # (2026-12-15, shared 2-core machine). One thread: with the other core busy, two threads run ≈ 20× slower.
  # Fine-tune from a generic-set run with --init-from (e.g. lr 2e-4).
  model: tiny
  steps: 1200
  batch_size: 2
  lr: 4.0e-4
  pct_start: 0.05
  crop_hw: [128, 256]
  val_every: 300
  val_pairs: 16
  save_every: 50
  threads: 1
  seed: 0
