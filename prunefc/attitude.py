"""The attitude conventions, one definition each: ZYX Euler angles <-> the unit quaternion.

Used by the plant, the firmware (vehicle logic, baselines, telemetry), the float64
reference of the kernels and the ground station, so the attitude one part reports
is the one another commands (docs/architecture.md: ZYX Euler, unit quaternion
``[w, x, y, z]`` rotating body to NED).
"""
from __future__ import annotations

import math


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> list[float]:
    """ZYX Euler angles (rad) -> ``[w, x, y, z]`` body->NED."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def euler_from_quaternion(q) -> tuple[float, float, float]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` (rad) of a unit quaternion ``[w, x, y, z]`` body->NED.

    The pitch argument is clamped to [-1, 1] so a quaternion a rounding away from unit
    length at +-90 deg gives +-pi/2, not a domain error.
    """
    w, x, y, z = (float(v) for v in q)
    return euler_from_floats(w, x, y, z)


def euler_from_floats(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`euler_from_quaternion` of a quaternion given as four Python floats (no conversion: the
    telemetry's 50 Hz path)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
