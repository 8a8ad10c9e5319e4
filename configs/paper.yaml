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
    views_per_plant: 16
  stereo:
    pairs_per_scene: 160
