compare:
  runs:
  - runs/eval-planning-cpu/test
