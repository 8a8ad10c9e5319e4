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
