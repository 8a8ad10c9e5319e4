"""NBV episodes: the capture → fuse → plan → move loop per plant, planner and seed (`sempnbv run-nbv`).

Modules: targets (test plants, seeded scenes), capture (GT-depth sensor), fusion (1 mm world-frame cloud),
visibility (ground truth, candidate visibility, greedy bound), episode (one episode), runner (process pool,
resume, tables), results (file layout, CSV / JSON / PLY writers).
"""
