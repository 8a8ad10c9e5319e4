"""Shared helpers of the robot tests: an FK chain written independently of the package (URDF form)."""

import math

import numpy as np
import pytest

# The URDF joint origins of xarm6_default_kinematics.yaml (docs/robot.md, kinematics): x, y, z, roll, pitch, yaw.
URDF_ORIGINS = [
    (0.0, 0.0, 0.267, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, -math.pi / 2, 0.0, 0.0),
    (0.0535, -0.2845, 0.0, 0.0, 0.0, 0.0),
    (0.0775, 0.3425, 0.0, -math.pi / 2, 0.0, 0.0),
    (0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0),
    (0.076, 0.097, 0.0, -math.pi / 2, 0.0, 0.0),
]


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def urdf_fk(q):
    """Independent FK: Trans(xyz)·Rz(yaw)·Ry(pitch)·Rx(roll)·Rz(q_i) per URDF joint."""
    T = np.eye(4)
    for (x, y, z, roll, pitch, yaw), qi in zip(URDF_ORIGINS, q, strict=True):
        J = np.eye(4)
        J[:3, :3] = _rot("z", yaw) @ _rot("y", pitch) @ _rot("x", roll) @ _rot("z", qi)
        J[:3, 3] = (x, y, z)
        T = T @ J
    return T


@pytest.fixture(name="urdf_fk")
def urdf_fk_fixture():
    return urdf_fk
