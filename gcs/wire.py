"""The ground station's MAVLink vocabulary: the dialect, its own ids, values and names as they cross the wire."""
from __future__ import annotations

import numpy as np

from prunefc.dialect import use_with_mavutil

# before any mavutil connection: it must parse the prunefc dialect
m = use_with_mavutil()

GCS_SYSID = 255
GCS_COMPID = m.MAV_COMP_ID_MISSIONPLANNER   # 190, what QGC/MAVProxy use


def result_name(result: int) -> str:
    """``MAV_RESULT`` value -> its name without the prefix (``DENIED``)."""
    entry = m.enums["MAV_RESULT"].get(result)
    return entry.name.replace("MAV_RESULT_", "") if entry else str(result)


def command_name(command: int) -> str:
    """``MAV_CMD`` value -> its name (``MAV_CMD_NAV_TAKEOFF``)."""
    entry = m.enums["MAV_CMD"].get(command)
    return entry.name if entry else f"command {command}"


def f32(x: float) -> float:
    """Round to float32, as the value crosses the wire."""
    return float(np.float32(x))


def text(raw: bytes | str) -> str:
    """A fixed-size char field (``STATUSTEXT.text``, ``param_id``) as a string, up to its first NUL."""
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]
