"""What crosses the HIL link, as pure functions shared by the links and the in-process loop.

The in-process closed loop (``lab.loop``) passes the plant state and the
actuator commands through these same functions, so that it sees exactly the
float32 rounding the MAVLink path sees and the two give the same trajectory.
"""
from __future__ import annotations

import numpy as np

F32 = np.float32


def measurement_from_plant(position_ned, velocity_ned, quaternion, omega_body, arm_lengths, fold_angles):
    """Round the plant's state to what the firmware receives (float32 on the wire).

    Returns a tuple of float32 arrays: position (3), velocity (3), quaternion
    ``[w, x, y, z]`` (4), body rates (3), arm lengths (4), fold angles (4).
    """
    return (np.asarray(position_ned, dtype=F32), np.asarray(velocity_ned, dtype=F32),
            np.asarray(quaternion, dtype=F32), np.asarray(omega_body, dtype=F32),
            np.asarray(arm_lengths, dtype=F32), np.asarray(fold_angles, dtype=F32))


def encode_rotor_controls(rotor_speed_cmd, speed_max: float) -> np.ndarray:
    """Rotor speed commands (rad/s) -> the 16 float32 ``HIL_ACTUATOR_CONTROLS.controls`` in [0, 1]."""
    controls = np.zeros(16, dtype=F32)
    controls[:4] = np.clip(np.asarray(rotor_speed_cmd, dtype=np.float64) / speed_max, 0.0, 1.0).astype(F32)
    return controls


def decode_rotor_controls(controls, speed_max: float) -> np.ndarray:
    """``HIL_ACTUATOR_CONTROLS.controls`` -> rotor speed commands (rad/s, float64) for the plant.

    Non-finite entries (a corrupt frame) are treated as zero thrust.
    """
    c = np.asarray(controls[:4], dtype=F32).astype(np.float64)
    c = np.where(np.isfinite(c), np.clip(c, 0.0, 1.0), 0.0)
    return c * speed_max


def arm_commands(lengths, folds):
    """Arm servo commands as the plant receives them (float32 on the wire) -> float64 values.

    float32 arrays (the core's outputs) come back as lists of plain floats, which
    are exactly their float64 values, without two numpy casts per tick; anything
    else as float64 arrays.
    """
    if type(lengths) is np.ndarray and type(folds) is np.ndarray and lengths.dtype == F32 and folds.dtype == F32:
        return lengths.tolist(), folds.tolist()
    return (np.asarray(lengths, dtype=F32).astype(np.float64), np.asarray(folds, dtype=F32).astype(np.float64))


try:
    # the per-tick pair in C: encode_rotor_controls and decode_rotor_controls' values, in plain floats
    # (tests/prunefc/test_hilcodec.py compares them bit for bit); four numpy calls on a 4-vector cost
    # several times the control law they encode
    from ._hilcodec import rotor_commands, rotor_controls
except ImportError:  # pragma: no cover - not built: the numpy definitions themselves
    def rotor_controls(rotor_speed_cmd, speed_max: float) -> list[float]:
        """The 16 controls of :func:`encode_rotor_controls` as plain floats."""
        return encode_rotor_controls(rotor_speed_cmd, speed_max).tolist()

    def rotor_commands(controls, speed_max: float) -> list[float]:
        """The rotor commands of :func:`decode_rotor_controls` as plain floats."""
        return decode_rotor_controls(controls, speed_max).tolist()
