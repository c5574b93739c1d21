"""Mission files in the ``QGC WPL 110`` text format that MAVProxy's ``wp load`` / ``wp save`` and QGC read.

The first line is ``QGC WPL 110``; every other line is one item, tab-separated:
seq, current, frame, command, param1..param4, x (latitude deg, or metres in LOCAL_NED),
y (longitude deg, or metres), z (altitude m), autocontinue.  Lines starting with ``#``
are comments and blank lines are skipped (as pymavlink's ``MAVWPLoader`` reads them).
Pure: text in, items out; :mod:`gcs.mission` sends them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .errors import GcsError
from .wire import m

HEADER = "QGC WPL 110"
#: MISSION_ITEM_INT carries global x, y in degE7 and LOCAL_NED x, y in metres * 1e4 (the message's definition)
_SCALE_GLOBAL = 1e7
_SCALE_LOCAL = 1e4
_LOCAL_FRAMES = (m.MAV_FRAME_LOCAL_NED,)


class WaypointFileError(GcsError):
    """A mission file that is not QGC WPL 110, or a line that is no item."""


@dataclass(frozen=True)
class Waypoint:
    """One item as the file holds it: x, y in degrees (global frames) or metres (LOCAL_NED)."""

    seq: int
    current: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    autocontinue: int = 1

    def int_xy(self) -> tuple[int, int]:
        """x, y as MISSION_ITEM_INT carries them."""
        scale = _SCALE_LOCAL if self.frame in _LOCAL_FRAMES else _SCALE_GLOBAL
        return int(round(self.x * scale)), int(round(self.y * scale))

    @classmethod
    def from_item_int(cls, msg) -> "Waypoint":
        """The waypoint of a received MISSION_ITEM_INT."""
        scale = _SCALE_LOCAL if msg.frame in _LOCAL_FRAMES else _SCALE_GLOBAL
        return cls(int(msg.seq), int(msg.current), int(msg.frame), int(msg.command), float(msg.param1),
                   float(msg.param2), float(msg.param3), float(msg.param4), msg.x / scale, msg.y / scale,
                   float(msg.z), int(msg.autocontinue))


def _num(v: float) -> str:
    # the shortest text that reads back as the same double; NaN as pymavlink and Python both read it
    return "nan" if math.isnan(v) else repr(float(v))


def format_waypoints(items: list[Waypoint]) -> str:
    """The file's text for ``items``."""
    lines = [HEADER]
    for w in items:
        lines.append("\t".join([str(w.seq), str(w.current), str(w.frame), str(w.command),
                                *(_num(v) for v in (w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z)),
                                str(w.autocontinue)]))
    return "\n".join(lines) + "\n"


def parse_waypoints(text: str, source: str = "mission file") -> list[Waypoint]:
    """The items of a QGC WPL 110 text; WaypointFileError names the line of any problem.

    Items must be numbered 0, 1, 2 ... in order (the protocol uploads them by seq)."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise WaypointFileError(f"{source}: first line must be '{HEADER}'")
    out: list[Waypoint] = []
    for n, line in enumerate(lines[1:], start=2):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        a = line.split()
        if len(a) != 12:
            raise WaypointFileError(f"{source}:{n}: {len(a)} fields, a waypoint line has 12")
        try:
            ints = [int(a[i]) for i in (0, 1, 2, 3, 11)]
            floats = [float(v) for v in a[4:11]]
        except ValueError as exc:
            raise WaypointFileError(f"{source}:{n}: {exc}") from None
        seq, current, frame, command, auto = ints
        if seq != len(out):
            raise WaypointFileError(f"{source}:{n}: item {seq} where item {len(out)} was expected")
        out.append(Waypoint(seq, current, frame, command, *floats, auto))
    return out


def read_waypoints(path: str | Path) -> list[Waypoint]:
    """The items of the mission file at ``path``."""
    return parse_waypoints(Path(path).read_text(), str(path))


def write_waypoints(path: str | Path, items: list[Waypoint]) -> None:
    """Write ``items`` to ``path`` as a QGC WPL 110 file."""
    Path(path).write_text(format_waypoints(items))
