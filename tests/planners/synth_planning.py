"""Shared fixtures of the predictive-planner tests: a Fibonacci sphere 'plant' and a fake completion model."""

import numpy as np

#: The fake plant's centre (world, m).
CENTRE = np.array([0.0, 0.0, 0.30])


def fibonacci_sphere(n: int, radius: float = 0.1) -> np.ndarray:
    """n points (n,3) float64 evenly spread on a sphere of `radius` m around CENTRE."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    a = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return CENTRE + radius * np.column_stack([r * np.cos(a), r * np.sin(a), z])


class FakeCompleter:
    """Returns `pred_xyz` whatever the input; records the inputs it was given."""

    def __init__(self, pred_xyz: np.ndarray) -> None:
        self.pred_xyz = pred_xyz
        self.inputs: list[np.ndarray] = []

    def predict(self, points_xyz: np.ndarray, organ: int | None = None) -> np.ndarray:
        self.inputs.append(np.asarray(points_xyz))
        return self.pred_xyz.astype(np.float32)
