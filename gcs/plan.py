"""QGroundControl ``.plan`` mission files, and the one reader and writer of every mission file format.

A ``.plan`` file is JSON (QGroundControl's Plan view writes it; the layout below
is what its MissionController and MissionItem save and load)::

    {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
     "mission": {"version": 2, "firmwareType": 0, "vehicleType": 2,
                 "cruiseSpeed": 1.0, "hoverSpeed": 1.0,
                 "plannedHomePosition": [lat, lon, alt_amsl],
                 "items": [{"type": "SimpleItem", "command": 22, "frame": 3,
                            "params": [p1, p2, p3, p4, lat_or_x, lon_or_y, alt_or_z],
                            "autoContinue": true, "doJumpId": 1}, ...]},
     "geoFence": {"version": 2, "circles": [], "polygons": []},
     "rallyPoints": {"version": 2, "points": []}}

A NaN parameter is written as ``null`` and ``null`` reads as NaN (JSON has no
NaN; QGroundControl does the same).  ``doJumpId`` is QGroundControl's own
numbering of the items, from 1 (its item 0 is the mission settings); the reader
checks it is an integer and otherwise ignores it, since this firmware has no
``DO_JUMP``.  ``ComplexItem`` entries (survey, corridor scan, structure scan,
fixed-wing landing pattern) are QGroundControl's own descriptions which only it
turns into mission items: they are refused with an error saying so.  The
planned home position is kept (:class:`Plan`) but not uploaded: for a generic
autopilot QGroundControl does not send it either, and the firmware takes home
where it arms.  Geofence and rally entries are not uploaded (the firmware stores
missions only); the reader names what it leaves out in :attr:`Plan.ignored`.

:func:`read_mission` and :func:`write_mission` choose between this format and
QGC WPL 110 (:mod:`gcs.waypoints`) by the file's extension, or for reading
another extension by its content (a ``{`` first is JSON).  Pure: text in, items out.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .waypoints import Waypoint, WaypointFileError, format_waypoints, parse_waypoints

SUFFIX = ".plan"
FILE_TYPE = "Plan"
#: the versions QGroundControl writes today: the plan file 1, its mission section 2
PLAN_VERSION = 1
MISSION_VERSION = 2
FENCE_VERSION = RALLY_VERSION = 2
#: what a written plan says the vehicle is: the firmware's HEARTBEAT (generic autopilot, quadrotor)
FIRMWARE_TYPE = 0          # MAV_AUTOPILOT_GENERIC
VEHICLE_TYPE = 2           # MAV_TYPE_QUADROTOR
#: the firmware's MIS_SPEED default (m/s): QGroundControl uses these only to estimate flight times
DEFAULT_SPEED = 1.0
#: the fixed home of the HIL world (prunefc.geodesy): where a plan without another home is planned
DEFAULT_HOME = (47.397742, 8.545594, 488.0)


class PlanFileError(WaypointFileError):
    """A ``.plan`` file that is not QGroundControl's Plan JSON, or holds something this firmware cannot fly."""


@dataclass
class Plan:
    """A plan's mission: its items, the planned home (lat deg, lon deg, alt m AMSL) and what was left out."""

    items: list[Waypoint]
    home: tuple[float, float, float] = DEFAULT_HOME
    cruise_speed: float = DEFAULT_SPEED
    hover_speed: float = DEFAULT_SPEED
    #: sentences naming what the reader did not take (geofence, rally points)
    ignored: list[str] = field(default_factory=list)


def _json_num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def format_plan(items: list[Waypoint], home: tuple[float, float, float] = DEFAULT_HOME,
                cruise_speed: float = DEFAULT_SPEED, hover_speed: float = DEFAULT_SPEED) -> str:
    """The ``.plan`` JSON text of ``items`` planned from ``home``."""
    for v in (*home, cruise_speed, hover_speed):
        if not math.isfinite(v):
            raise PlanFileError(f"plan: home and speeds must be finite, got {v!r}")
    out_items = []
    for w in items:
        params = [w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z]
        if any(math.isinf(p) for p in params):
            raise PlanFileError(f"plan: item {w.seq} has an infinite parameter (JSON cannot hold it)")
        out_items.append({"type": "SimpleItem", "command": int(w.command), "frame": int(w.frame),
                          "params": [_json_num(p) for p in params], "autoContinue": bool(w.autocontinue),
                          "doJumpId": w.seq + 1})
    doc = {"fileType": FILE_TYPE, "version": PLAN_VERSION, "groundStation": "prunefc",
           "mission": {"version": MISSION_VERSION, "firmwareType": FIRMWARE_TYPE, "vehicleType": VEHICLE_TYPE,
                       "cruiseSpeed": float(cruise_speed), "hoverSpeed": float(hover_speed),
                       "plannedHomePosition": [float(v) for v in home], "items": out_items},
           "geoFence": {"version": FENCE_VERSION, "circles": [], "polygons": []},
           "rallyPoints": {"version": RALLY_VERSION, "points": []}}
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


def _need(obj: dict, key: str, kinds, what: str, source: str) -> Any:
    if key not in obj:
        raise PlanFileError(f"{source}: {what} has no '{key}'")
    value = obj[key]
    if kinds == "number":
        ok = _is_num(value)
    else:
        ok = isinstance(value, kinds) and not (kinds is int and isinstance(value, bool))
    if not ok:
        raise PlanFileError(f"{source}: {what} '{key}' has the wrong type ({type(value).__name__})")
    return value


def _item(raw: Any, index: int, source: str) -> Waypoint:
    what = f"mission item {index}"
    if not isinstance(raw, dict):
        raise PlanFileError(f"{source}: {what} is not a JSON object")
    kind = raw.get("type")
    if kind == "ComplexItem":
        name = raw.get("complexItemType", "complex item")
        raise PlanFileError(f"{source}: {what} is a ComplexItem ({name}): only QGroundControl turns these into "
                            f"mission items; upload the plan from QGroundControl, or save it from there as "
                            f"simple waypoints")
    if kind != "SimpleItem":
        raise PlanFileError(f"{source}: {what} has type {kind!r}, expected 'SimpleItem'")
    command = _need(raw, "command", int, what, source)
    frame = _need(raw, "frame", int, what, source)
    auto = _need(raw, "autoContinue", bool, what, source)
    params = _need(raw, "params", list, what, source)
    if len(params) != 7:
        raise PlanFileError(f"{source}: {what} 'params' has {len(params)} values, a plan item has 7")
    values = []
    for i, p in enumerate(params):
        if p is None:
            values.append(math.nan)
        elif _is_num(p) and math.isfinite(p):
            values.append(float(p))
        else:
            raise PlanFileError(f"{source}: {what} param{i + 1} is {p!r}: a number or null")
    if "doJumpId" in raw and not (isinstance(raw["doJumpId"], int) and not isinstance(raw["doJumpId"], bool)):
        raise PlanFileError(f"{source}: {what} 'doJumpId' must be an integer, got {raw['doJumpId']!r}")
    if not 0 <= command <= 65535 or not 0 <= frame <= 255:
        raise PlanFileError(f"{source}: {what} command {command} / frame {frame} out of range")
    # QGroundControl starts a mission at its first item: that one is current
    return Waypoint(index, int(index == 0), frame, command, *values, int(auto))


def parse_plan(text: str, source: str = "plan file") -> Plan:
    """The mission of a ``.plan`` JSON text; :class:`PlanFileError` naming the key or item of any problem."""
    try:
        doc = json.loads(text)
    except ValueError as exc:        # JSONDecodeError, and a bad UTF-8 surrogate
        raise PlanFileError(f"{source}: not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise PlanFileError(f"{source}: a plan is a JSON object")
    if doc.get("fileType") != FILE_TYPE:
        raise PlanFileError(f"{source}: fileType is {doc.get('fileType')!r}, a QGroundControl plan says 'Plan'")
    version = _need(doc, "version", int, "the plan", source)
    if version != PLAN_VERSION:
        raise PlanFileError(f"{source}: plan version {version}, this reader knows version {PLAN_VERSION}")
    mission = _need(doc, "mission", dict, "the plan", source)
    mversion = _need(mission, "version", int, "the mission", source)
    if mversion != MISSION_VERSION:
        raise PlanFileError(f"{source}: mission version {mversion}, this reader knows version {MISSION_VERSION} "
                            f"(open and save the file in a current QGroundControl)")
    raw_items = _need(mission, "items", list, "the mission", source)
    home = _need(mission, "plannedHomePosition", list, "the mission", source)
    if len(home) != 3 or not all(_is_num(v) and math.isfinite(v) for v in home):
        raise PlanFileError(f"{source}: plannedHomePosition must be [lat, lon, alt], got {home!r}")
    speeds = []
    for key in ("cruiseSpeed", "hoverSpeed"):
        v = mission.get(key, DEFAULT_SPEED)
        if not (_is_num(v) and math.isfinite(v)):
            raise PlanFileError(f"{source}: mission '{key}' must be a number, got {v!r}")
        speeds.append(float(v))
    items = [_item(raw, i, source) for i, raw in enumerate(raw_items)]
    ignored = []
    fence = doc.get("geoFence") or {}
    rally = doc.get("rallyPoints") or {}
    if not isinstance(fence, dict) or not isinstance(rally, dict):
        raise PlanFileError(f"{source}: geoFence and rallyPoints must be JSON objects")
    lists = {key: obj.get(key) or [] for obj, key in ((fence, "circles"), (fence, "polygons"), (rally, "points"))}
    bad = [key for key, v in lists.items() if not isinstance(v, list)]
    if bad:
        raise PlanFileError(f"{source}: {', '.join(bad)} must be JSON arrays")
    shapes = len(lists["circles"]) + len(lists["polygons"])
    if shapes:
        ignored.append(f"{shapes} geofence shape(s) not uploaded: the firmware keeps its own fence "
                       f"(GF_RADIUS, GF_ALT_MAX)")
    if lists["points"]:
        ignored.append(f"{len(lists['points'])} rally point(s) not uploaded: the firmware stores missions only")
    return Plan(items, (float(home[0]), float(home[1]), float(home[2])), speeds[0], speeds[1], ignored)


def read_plan(path: str | Path) -> Plan:
    """The :class:`Plan` of the ``.plan`` file at ``path``."""
    return parse_plan(_read_text(path), str(path))


def write_plan(path: str | Path, items: list[Waypoint], home: tuple[float, float, float] = DEFAULT_HOME) -> None:
    """Write ``items`` to ``path`` as a QGroundControl ``.plan`` file planned from ``home``."""
    Path(path).write_text(format_plan(items, home))


def _read_text(path: str | Path) -> str:
    try:
        return Path(path).read_text()
    except FileNotFoundError:
        raise WaypointFileError(f"{path}: no such mission file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WaypointFileError(f"{path}: cannot read the mission file: {exc}") from None


def is_plan(path: str | Path, text: str | None = None) -> bool:
    """Whether the mission file at ``path`` is a ``.plan``: by its extension, else by a JSON object's ``{``."""
    if Path(path).suffix.lower() == SUFFIX:
        return True
    return text is not None and text.lstrip().startswith("{")


def parse_mission(text: str, source: str = "mission file") -> list[Waypoint]:
    """The items of a mission text in either format (a ``{`` first: ``.plan`` JSON, else QGC WPL 110)."""
    return parse_plan(text, source).items if is_plan(source, text) else parse_waypoints(text, source)


def read_mission(path: str | Path) -> list[Waypoint]:
    """The items of the mission file at ``path``, ``.plan`` or QGC WPL 110 (:func:`is_plan` decides)."""
    return parse_mission(_read_text(path), str(path))


def read_mission_notes(path: str | Path) -> tuple[list[Waypoint], list[str]]:
    """:func:`read_mission`, with the sentences naming what a ``.plan`` held that is not uploaded."""
    text = _read_text(path)
    if is_plan(path, text):
        plan = parse_plan(text, str(path))
        return plan.items, plan.ignored
    return parse_waypoints(text, str(path)), []


def write_mission(path: str | Path, items: list[Waypoint]) -> None:
    """Write ``items`` to ``path``: a ``.plan`` when its name ends so, else QGC WPL 110."""
    text = format_plan(items) if Path(path).suffix.lower() == SUFFIX else format_waypoints(items)
    Path(path).write_text(text)
