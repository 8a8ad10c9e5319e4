"""Fusion, shared by the simulated episodes and real sessions: a view's sensed depth → labelled world points
(`points.py`), the stereo matchers with their trust filters (`matchers.py`, `depth_filters.py`) and the fused
cloud on the world-anchored 1 mm grid (`cloud.py`)."""
