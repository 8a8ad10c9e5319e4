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
