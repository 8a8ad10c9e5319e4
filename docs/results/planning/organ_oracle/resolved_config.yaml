compare:
  runs:
  - runs/organ-oracle/test
