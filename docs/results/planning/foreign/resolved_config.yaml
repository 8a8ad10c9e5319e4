compare:
  runs:
  - runs/eval-planning-cpu/foreign
