stereo_train:
  threads: 1
  workers: 0
  device: cpu
  model: tiny
  steps: 1200
  batch_size: 2
  lr: 0.0004
  weight_decay: 1.0e-05
  pct_start: 0.05
  schedule_extra_steps: 100
  clip_grad_norm: 1.0
  crop_hw:
  - 128
  - 256
  train_iters: null
  valid_iters: null
  loss_gamma: 0.9
  freeze_bn: false
  brightness: 0.4
  contrast: 0.4
  saturation:
  - 0.0
  - 1.4
  gamma:
  - 0.9
  - 1.1
  asymmetric_prob: 0.2
  y_jitter_px: 0
  val_every: 300
  val_pairs: 16
  save_every: 50
  seed: 0
  init_from: null
sgbm:
  block_size: 5
  min_depth_m: 0.15
  num_disparities: 64
  min_disparity: 0
  p1_per_channel_px2: 8
  p2_per_channel_px2: 32
  uniqueness_ratio_pct: 10
  speckle_window_size_px: 100
  speckle_range_px: 2
  disp12_max_diff_px: 1
  pre_filter_cap: 63
  mode: hh
  pad_left: true
