"""Scenes: versioned JSON pot-grid specs (`spec`), random scenes from a plant split and the built-in test
scene (`generate`), and spec → world-frame geometry with instance ids (`build`)."""
