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
