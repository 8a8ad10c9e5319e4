"""Joint-move time: the trapezoidal velocity profile that TOTG gives a straight joint path (docs/robot.md)."""

from __future__ import annotations

import math


def trapezoid_time_s(max_delta_rad: float, v_rad_s: float, a_rad_s2: float) -> float:
    """Duration (s) of a rest-to-rest move of `max_delta_rad` (the slowest joint's |Δq|) under a speed limit
    `v_rad_s` and acceleration limit `a_rad_s2`: D/v + v/a when the cruise speed is reached (D ≥ v²/a),
    else the triangular 2·√(D/a)."""
    d = abs(float(max_delta_rad))
    if v_rad_s <= 0.0 or a_rad_s2 <= 0.0:
        raise ValueError("trapezoid_time_s: speed and acceleration limits must be positive")
    if d >= v_rad_s * v_rad_s / a_rad_s2:
        return d / v_rad_s + v_rad_s / a_rad_s2
    return 2.0 * math.sqrt(d / a_rad_s2)
