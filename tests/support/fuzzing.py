"""Fuzz inputs for the link tests: malformed frames and valid frames with absurd values."""
from __future__ import annotations

import math

import numpy as np

from .fakes import m

ABSURD = (math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38)


def valid_but_absurd(rng, mav) -> bytes:
    """A well-formed frame the firmware must refuse (NaN, inf, absurd values)."""
    v = lambda: float(rng.choice(ABSURD))  # noqa: E731
    k = int(rng.integers(0, 6))
    if k == 0:
        msg = m.MAVLink_set_position_target_local_ned_message(0, 1, 1, m.MAV_FRAME_LOCAL_NED, 0b0000100111111000,
                                                              v(), v(), v(), 0, 0, 0, 0, 0, 0, v(), 0)
    elif k == 1:
        msg = m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [v(), v(), 0.0, 0.0], 0, 0, 0, v())
    elif k == 2:
        msg = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_PRUNEFC_DEFORM, 0, v(), v(), v(), 0, 0, 0, 0)
    elif k == 3:
        msg = m.MAVLink_param_set_message(1, 1, b"ADRC_Z_B0", v(), m.MAV_PARAM_TYPE_REAL32)
    elif k == 4:
        msg = m.MAVLink_prunefc_deform_setpoint_message(1, 1, int(rng.integers(0, 256)), [v()] * 4, [v()] * 4)
    else:
        msg = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, v(), 0, 0, v())
    return msg.pack(mav)


def malformed(rng, good: bytes) -> bytes:
    """``good`` damaged one way: random bytes, a bit flip, truncation, a wrong length or an unknown id."""
    k = int(rng.integers(0, 5))
    if k == 0:
        return rng.integers(0, 256, int(rng.integers(1, 280)), dtype=np.uint8).tobytes()
    data = bytearray(good)
    if k == 1:
        data[int(rng.integers(1, len(data)))] ^= 1 << int(rng.integers(0, 8))     # bit flip (header, payload or CRC)
    elif k == 2:
        data = data[: int(rng.integers(1, len(data)))]                              # truncated
    elif k == 3:
        data[1] = int(rng.integers(0, 256))                                          # wrong length byte
    else:
        data[7:10] = bytes([0x44, 0x44, 0x04])                                       # unknown message id
    return bytes(data)
