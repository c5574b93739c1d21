"""The mission protocol from the ground station's side: upload, download, start.

The vehicle drives an upload (it requests each item); this side answers every
``MISSION_REQUEST_INT`` (or legacy ``MISSION_REQUEST``) with the item asked for,
until the ``MISSION_ACK``.  A download asks for each item in turn, re-asking after
a timeout, and ends with a ``MISSION_ACK``.  Messages are taken from a queue fed
by the link's reader thread, so none arriving between a send and a wait is lost.
"""
from __future__ import annotations

import queue
from typing import Any

from .errors import GcsError
from .waypoints import Waypoint
from .wire import m

#: the protocol's item timeout and retries (mavlink.io mission service)
ITEM_TIMEOUT_S = 1.5
RETRIES = 5
_KINDS = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT")


def mission_result_name(result: int) -> str:
    """``MAV_MISSION_RESULT`` value -> its name without the prefix (``INVALID_PARAM2``)."""
    entry = m.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name.replace("MAV_MISSION_", "") if entry else str(result)


class MissionProtocol:
    """Mission transfers over one vehicle connection (``vehicle``: a :class:`gcs.client.Vehicle`)."""

    def __init__(self, vehicle: Any) -> None:
        self._veh = vehicle
        self._q: queue.Queue = queue.Queue()
        vehicle.add_listener(self._on_message)

    def _on_message(self, msg: Any) -> None:
        if msg.get_type() in _KINDS:
            self._q.put(msg)

    def _target(self) -> tuple[int, int]:
        return self._veh.target_system, self._veh.target_component

    def _drain(self) -> None:
        while True:
            try:
                self._q.get_nowait()
            except queue.Empty:
                return

    def _next(self, kinds: tuple[str, ...], timeout: float) -> Any | None:
        wall = self._veh.wall
        end = wall.monotonic() + timeout
        while True:
            left = end - wall.monotonic()
            if left <= 0:
                return None
            try:
                msg = self._q.get(timeout=left)
            except queue.Empty:
                return None
            if msg.get_type() in kinds and getattr(msg, "mission_type", 0) == m.MAV_MISSION_TYPE_MISSION:
                return msg

    def upload(self, items: list[Waypoint], timeout: float = 30.0) -> None:
        """Send ``items`` as the vehicle's mission; GcsError with the vehicle's reason if it refuses one."""
        ts, tc = self._target()
        self._drain()
        t0 = self._veh.wall.monotonic()
        self._veh.send(m.MAVLink_mission_count_message(ts, tc, len(items), m.MAV_MISSION_TYPE_MISSION))
        end = t0 + timeout
        while self._veh.wall.monotonic() < end:
            msg = self._next(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), ITEM_TIMEOUT_S * RETRIES)
            if msg is None:
                break
            if msg.get_type() == "MISSION_ACK":
                if msg.type == m.MAV_MISSION_ACCEPTED:
                    return
                why = self._veh.statustexts_since(t0)
                raise GcsError(f"mission upload refused: {mission_result_name(msg.type)}"
                               + (f" ({why[-1]})" if why else ""), msg.type)
            seq = int(msg.seq)
            if not 0 <= seq < len(items):
                continue
            w = items[seq]
            x, y = w.int_xy()
            self._veh.send(m.MAVLink_mission_item_int_message(
                ts, tc, seq, w.frame, w.command, w.current, w.autocontinue, w.param1, w.param2, w.param3,
                w.param4, x, y, w.z, m.MAV_MISSION_TYPE_MISSION))
        raise GcsError(f"mission upload: no answer from the vehicle within {timeout:g} s")

    def download(self, timeout: float = 30.0) -> list[Waypoint]:
        """The vehicle's mission."""
        ts, tc = self._target()
        self._drain()
        count = None
        for _ in range(RETRIES):
            self._veh.send(m.MAVLink_mission_request_list_message(ts, tc, m.MAV_MISSION_TYPE_MISSION))
            msg = self._next(("MISSION_COUNT",), ITEM_TIMEOUT_S)
            if msg is not None:
                count = int(msg.count)
                break
        if count is None:
            raise GcsError("mission download: no MISSION_COUNT")
        out: list[Waypoint] = []
        while len(out) < count:
            for _ in range(RETRIES):
                self._veh.send(m.MAVLink_mission_request_int_message(ts, tc, len(out), m.MAV_MISSION_TYPE_MISSION))
                msg = self._next(("MISSION_ITEM_INT", "MISSION_ACK"), ITEM_TIMEOUT_S)
                if msg is not None and msg.get_type() == "MISSION_ACK":
                    raise GcsError(f"mission download refused: {mission_result_name(msg.type)}", msg.type)
                if msg is not None and msg.seq == len(out):
                    out.append(Waypoint.from_item_int(msg))
                    break
            else:
                raise GcsError(f"mission download: item {len(out)} never came")
        self._veh.send(m.MAVLink_mission_ack_message(ts, tc, m.MAV_MISSION_ACCEPTED, m.MAV_MISSION_TYPE_MISSION))
        return out

    def start(self, first: int = 0) -> None:
        """MAV_CMD_MISSION_START from item ``first`` (the vehicle enters MISSION)."""
        self._veh.command(m.MAV_CMD_MISSION_START, float(first), 0.0)
