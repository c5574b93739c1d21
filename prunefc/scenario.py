"""Scenario files: the paper's experiments as data (``prunefc/scenarios/*.toml``).

A scenario names the airframe and controller, the initial state, a schedule of
timed events (setpoints and deform commands, which a GCS would send), the world
(steady wind, Dryden intensity, pruning contact forces, which the plant applies),
the duration and which metrics to compute.  This module only reads and
validates them; running them is the runner's job, in process or through MAVLink.

The world part of a file (``[initial]``, ``[wind]``, ``[[contacts]]``, plus
``[[gusts]]``, ``hold_at`` and ``seed``) is what the plant applies.
:func:`load_world` reads only that part, from a scenario file or from a world
file that has nothing else, for the plant simulator (``prunefc sim --world``).
:func:`load_scenario` reads the same part with the same section readers, so a
file means the same thing, and fails the same way, wherever it is read::

    seed = 14
    hold_at = [10.0]                   # s: the plant holds here until released
    [initial]
    position_ned = [0.0, 0.0, -3.0]
    hover = true                       # start hovering (rotors at hover speed)
    [wind]
    steady_ned = [-3.0, 3.0, 0.0]      # m/s
    w20 = 5.0                          # Dryden intensity (m/s at 20 ft); 0 = none
    [[gusts]]                          # 1-cosine discrete gust added to the steady wind
    t = 12.0                           # s, start
    duration = 2.0                     # s
    peak_ned = [4.0, 0.0, 0.0]         # m/s at mid-gust
    [[contacts]]
    t_start = 3.0
    t_end = 3.6
    force_body = [-20.0, 0.0, -20.0]   # N, body FRD
    point_body = [1.0, 0.0, 0.0]       # m; the body origin when left out
    [sensors]                          # sensor-model overrides (docs/sensors.md)
    gnss = "standard"
    noise_scale = 2.0
    [sensors.imu]
    gyro_noise_density = 1.0e-4        # rad/s/sqrt(Hz)

``[sensors]`` is kept here as the raw table (``WorldSpec.sensors``,
``Scenario.sensors``): the sensor models live on the sim side, which validates it
with ``sim_bridge.sensor_models.SensorSpec.from_mapping`` (prunefc imports none of
ours); here it is only checked to be a table.

A scenario may fly a **mission** instead of a schedule of events::

    mission = "pruning.waypoints"      # prunefc/missions/, or a path relative to this file

The mission's items (QGC WPL 110 or a QGroundControl ``.plan``) are read by the
ground station that uploads them (prunefc reads no mission format: it imports
none of ours), so here the key is only resolved to a file that exists.  The
vehicle logic that flies a mission lives in the firmware process, so a mission
scenario runs only through MAVLink (the runner refuses it in process).  It has
no ``[[events]]`` (the firmware refuses setpoints while it flies the mission)
and starts at rest on the ground (its first item takes off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

SCENARIO_DIR = Path(__file__).with_name("scenarios")
#: the bundled missions a scenario's ``mission`` key may name without a path
MISSION_DIR = Path(__file__).with_name("missions")
#: the file formats a mission may be in (read by gcs.plan.read_mission)
MISSION_SUFFIXES = (".waypoints", ".txt", ".plan")

EVENT_TYPES = ("position", "attitude", "deform")
METRICS = ("pos_err_final_m", "pos_dev_max_m", "z_rmse_m", "att_dev_max_deg", "overshoot_pct",
           "settling_time_s", "eso_corr", "pitch_recovery_s", "est_pos_rmse_m", "est_vel_rmse_mps",
           "est_att_rmse_deg", "rotor_jitter_rad_s", "rotor_sat_frac")
#: the metrics of a mission scenario (lab.runner_mavlink.mission_metrics defines them)
MISSION_METRICS = ("mission_items", "mission_items_reached", "mission_time_s", "mission_wp_err_max_m",
                   "mission_land_err_m", "mission_landed", "mission_disarmed")


class ScenarioError(ValueError):
    """A scenario file that is missing something or says something impossible; names file and key."""


@dataclass(frozen=True)
class Event:
    """One scheduled command, applied before the control tick at time ``t``.

    ``kind`` is ``position`` (``position_ned``, ``yaw``), ``attitude`` (``roll``,
    ``pitch``, ``yaw`` in rad, ``thrust_n``; thrust 0 means hover thrust), or
    ``deform`` (``arms``: 1-based list; ``length`` m and/or ``fold`` rad, None = unchanged).
    """

    t: float
    kind: str
    position_ned: tuple[float, float, float] | None = None
    yaw: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    thrust_n: float = 0.0
    arms: tuple[int, ...] = ()
    length: float | None = None
    fold: float | None = None

    @property
    def t_usec(self) -> int:
        """Event time in integer microseconds (the tick it takes effect at)."""
        return int(round(self.t * 1e6))


@dataclass(frozen=True)
class Contact:
    """A pruning contact: ``force_body`` (N) at ``point_body`` (m) for ``t_start <= t < t_end``."""

    t_start: float
    t_end: float
    force_body: tuple[float, float, float]
    point_body: tuple[float, float, float]


@dataclass(frozen=True)
class Gust:
    """A 1-cosine gust added to the steady wind: from ``t`` for ``duration`` s, ``peak_ned`` (m/s) at mid-gust."""

    t: float
    duration: float
    peak_ned: tuple[float, float, float]


@dataclass(frozen=True)
class WorldSpec:
    """The world part of a scenario or world file: start state, wind, contacts, gusts, hold points, seed.

    ``event_times`` are the ``[[events]]`` times in file order (a runner may
    hold the plant at them); ``seed`` is None when the file names none;
    ``sensors`` is the raw ``[sensors]`` table (empty when absent), validated on the
    sim side by ``SensorSpec.from_mapping``.
    """

    initial_position_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_hover: bool = False
    wind_steady_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_w20: float = 0.0
    contacts: tuple[Contact, ...] = ()
    gusts: tuple[Gust, ...] = ()
    hold_at: tuple[float, ...] = ()
    event_times: tuple[float, ...] = ()
    seed: int | None = None
    sensors: dict[str, Any] = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    source: str
    description: str
    figure: str
    airframe: str
    controller: str
    duration_s: float
    initial_position_ned: tuple[float, float, float]
    initial_hover: bool
    events: tuple[Event, ...]
    contacts: tuple[Contact, ...]
    wind_steady_ned: tuple[float, float, float]
    wind_w20: float
    seed: int
    quick_duration_s: float
    metrics: dict[str, Any] = field(default_factory=dict)
    sensors: dict[str, Any] = field(default_factory=dict)    #: raw ``[sensors]`` table (docs/sensors.md)
    #: the mission file this scenario flies (absolute path), None for a schedule of events
    mission: str | None = None

    @property
    def is_mission(self) -> bool:
        """Whether this scenario flies a mission (MAVLink only) rather than a schedule of events."""
        return self.mission is not None

    @property
    def target(self) -> tuple[float, float, float]:
        """The last position setpoint (where the vehicle should end up)."""
        positions = [e.position_ned for e in self.events if e.kind == "position"]
        return positions[-1] if positions else self.initial_position_ned


def _vec(table: dict, key: str, where: str, default=None) -> tuple[float, float, float]:
    value = table.get(key, default)
    if value is None:
        raise ScenarioError(f"{where}: missing '{key}'")
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise ScenarioError(f"{where}: '{key}' must be a list of 3 finite numbers, got {value!r}")
    return tuple(float(v) for v in value)  # type: ignore[return-value]


def _number(value: Any, key: str, where: str, lo=-math.inf, hi=math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ScenarioError(f"{where}: '{key}' = {value} is outside [{lo}, {hi}]")
    return float(value)


def _num(table: dict, key: str, where: str, default=None, lo=-math.inf, hi=math.inf) -> float:
    value = table.get(key, default)
    if value is None:
        raise ScenarioError(f"{where}: missing '{key}'")
    return _number(value, key, where, lo, hi)


def _table(raw: dict, key: str, where: str) -> dict:
    """``[key]``, empty when absent."""
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{where}: '{key}' must be a table ([{key}]), got {value!r}")
    return value


def _tables(raw: dict, key: str, where: str) -> list[dict]:
    """``[[key]]``, empty when absent."""
    value = raw.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ScenarioError(f"{where}: '{key}' must be an array of tables ([[{key}]]), got {value!r}")
    return value


def _contact(raw: dict, where: str, duration: float) -> Contact:
    t0 = _num(raw, "t_start", where, lo=0.0, hi=duration)
    t1 = _num(raw, "t_end", where, lo=t0, hi=duration)
    return Contact(t0, t1, _vec(raw, "force_body", where), _vec(raw, "point_body", where, [0.0, 0.0, 0.0]))


def _gust(raw: dict, where: str, duration: float) -> Gust:
    return Gust(_num(raw, "t", where, lo=0.0, hi=duration), _num(raw, "duration", where, lo=1e-3),
                _vec(raw, "peak_ned", where))


def _times(raw: dict, key: str, where: str, duration: float) -> tuple[float, ...]:
    """A list of plant times (s), each in ``[0, duration]``."""
    value = raw.get(key, [])
    if not isinstance(value, list):
        raise ScenarioError(f"{where}: '{key}' must be a list of times (s), got {value!r}")
    return tuple(_number(t, f"{key}[{i}]", where, 0.0, duration) for i, t in enumerate(value))


def _seed(raw: dict, where: str) -> int | None:
    if "seed" not in raw:
        return None
    try:
        return int(raw["seed"])
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(f"{where}: 'seed' must be an integer, got {raw['seed']!r}") from None


def _event(raw: dict, where: str, duration: float) -> Event:
    kind = raw.get("type")
    if kind not in EVENT_TYPES:
        raise ScenarioError(f"{where}: 'type' must be one of {EVENT_TYPES}, got {kind!r}")
    t = _num(raw, "t", where, lo=0.0, hi=duration)
    if kind == "position":
        return Event(t, kind, position_ned=_vec(raw, "position_ned", where),
                     yaw=math.radians(_num(raw, "yaw_deg", where, 0.0, -180.0, 180.0)))
    if kind == "attitude":
        return Event(t, kind, roll=math.radians(_num(raw, "roll_deg", where, 0.0, -45.0, 45.0)),
                     pitch=math.radians(_num(raw, "pitch_deg", where, 0.0, -45.0, 45.0)),
                     yaw=math.radians(_num(raw, "yaw_deg", where, 0.0, -180.0, 180.0)),
                     thrust_n=_num(raw, "thrust_n", where, 0.0, 0.0, 1e4))
    arms = raw.get("arms")
    if not isinstance(arms, list) or not arms or not all(isinstance(a, int) and 1 <= a <= 4 for a in arms):
        raise ScenarioError(f"{where}: 'arms' must be a non-empty list of arm numbers 1-4, got {arms!r}")
    length = _num(raw, "length", where, lo=0.0, hi=10.0) if "length" in raw else None
    fold = math.radians(_num(raw, "fold_deg", where, lo=-90.0, hi=90.0)) if "fold_deg" in raw else None
    if length is None and fold is None:
        raise ScenarioError(f"{where}: a deform event needs 'length' and/or 'fold_deg'")
    return Event(t, kind, arms=tuple(arms), length=length, fold=fold)


def resolve(name_or_path: str | Path) -> Path:
    """The file of a scenario given by name (``position-step``) or path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    candidate = SCENARIO_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        raise ScenarioError(f"unknown scenario '{name_or_path}' (known: {', '.join(list_scenarios())})")
    return candidate


def list_scenarios(include_missions: bool = True) -> list[str]:
    """Names of the bundled scenarios, in the paper's order (by their ``order`` key).

    ``include_missions=False`` leaves out the scenarios that fly a mission: those
    run only through MAVLink (the in-process loop has no vehicle logic), so
    whatever runs every scenario in process lists them without.
    """
    entries = []
    for p in SCENARIO_DIR.glob("*.toml"):
        raw = read_table(p)
        if not include_missions and "mission" in raw:
            continue
        entries.append((raw.get("order", 99), p.stem))
    return [name for _, name in sorted(entries)]


def resolve_mission(value: Any, scenario_path: str | Path) -> Path:
    """The file a scenario's ``mission`` key names: a path relative to the scenario file (or absolute),
    else a bundled mission of ``prunefc/missions/``; :class:`ScenarioError` when it is neither."""
    where = str(scenario_path)
    if not isinstance(value, str) or not value.strip():
        raise ScenarioError(f"{where}: 'mission' must be a file name or path, got {value!r}")
    given = Path(value)
    if given.suffix.lower() not in MISSION_SUFFIXES:
        raise ScenarioError(f"{where}: 'mission' = {value!r}: a mission file ends in "
                            f"{', '.join(MISSION_SUFFIXES)}")
    candidates = [given] if given.is_absolute() else [Path(scenario_path).parent / given, MISSION_DIR / given]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    known = ", ".join(sorted(p.name for p in MISSION_DIR.iterdir() if p.suffix in MISSION_SUFFIXES))
    raise ScenarioError(f"{where}: 'mission' = {value!r}: no such file (looked in "
                        f"{', '.join(str(c.parent) for c in candidates)}; bundled missions: {known})")


def read_table(path: str | Path, what: str = "scenario file") -> dict[str, Any]:
    """The TOML table of the file at ``path``; :class:`ScenarioError` naming it when unreadable or not TOML."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {what}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read {what}: {exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None


def parse_world(raw: dict[str, Any], where: str, duration: float = math.inf) -> WorldSpec:
    """The world part of a parsed scenario or world file; ``where`` prefixes errors, times run to ``duration`` s."""
    initial = _table(raw, "initial", where)
    wind = _table(raw, "wind", where)
    return WorldSpec(
        initial_position_ned=_vec(initial, "position_ned", f"{where}: [initial]", [0.0, 0.0, 0.0]),
        initial_hover=bool(initial.get("hover", False)),
        wind_steady_ned=_vec(wind, "steady_ned", f"{where}: [wind]", [0.0, 0.0, 0.0]),
        wind_w20=_num(wind, "w20", f"{where}: [wind]", 0.0, 0.0, 50.0),
        contacts=tuple(_contact(c, f"{where}: contacts[{i}]", duration)
                       for i, c in enumerate(_tables(raw, "contacts", where))),
        gusts=tuple(_gust(g, f"{where}: gusts[{i}]", duration) for i, g in enumerate(_tables(raw, "gusts", where))),
        hold_at=_times(raw, "hold_at", where, duration),
        event_times=tuple(_num(e, "t", f"{where}: events[{i}]", lo=0.0, hi=duration)
                          for i, e in enumerate(_tables(raw, "events", where))),
        seed=_seed(raw, where),
        sensors=dict(_table(raw, "sensors", where)),
    )


def load_world(path: str | Path) -> WorldSpec:
    """Read the world part of a scenario or world file; raises :class:`ScenarioError` naming the file and key.

    Unlike :func:`load_scenario`, nothing is required (no ``duration_s``): the
    plant simulator runs as long as it is told to.
    """
    return parse_world(read_table(path, "world file"), str(path))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario; raises :class:`ScenarioError` naming the file and key."""
    path = resolve(name_or_path)
    raw = read_table(path)
    where = str(path)
    duration = _num(raw, "duration_s", where, lo=0.001, hi=3600.0)
    world = parse_world(raw, where, duration)
    events = tuple(sorted((_event(e, f"{where}: events[{i}]", duration)
                           for i, e in enumerate(_tables(raw, "events", where))), key=lambda e: e.t))
    metrics = dict(raw.get("metrics", {}))
    mission = None
    if "mission" in raw:
        mission = str(resolve_mission(raw["mission"], path))
        if events:
            # in MISSION the firmware refuses setpoints and flies the items' deforms itself
            raise ScenarioError(f"{where}: a mission scenario has no [[events]] (the mission's items are its "
                                f"commands)")
        if world.initial_hover:
            raise ScenarioError(f"{where}: a mission scenario starts on the ground ([initial] hover = false): "
                                f"the firmware arms on the ground and the mission takes off")
    known = METRICS + MISSION_METRICS if mission else METRICS
    unknown = [k for k in metrics.get("report", []) if k not in known]
    if unknown:
        raise ScenarioError(f"{where}: [metrics] report names unknown metrics {unknown} (known: {known})")
    controller = raw.get("controller", "adrc")
    if controller not in ("adrc", "pid", "lqr"):
        raise ScenarioError(f"{where}: 'controller' must be adrc, pid or lqr, got {controller!r}")
    return Scenario(
        name=str(raw.get("name", path.stem)), source=where, description=str(raw.get("description", "")),
        figure=str(raw.get("figure", "")), airframe=str(raw.get("airframe", "paper")), controller=controller,
        duration_s=duration,
        initial_position_ned=world.initial_position_ned, initial_hover=world.initial_hover, events=events,
        contacts=world.contacts, wind_steady_ned=world.wind_steady_ned, wind_w20=world.wind_w20,
        seed=world.seed if world.seed is not None else 0,
        quick_duration_s=_num(raw, "quick_duration_s", where, duration, 0.001, duration),
        metrics=metrics, sensors=world.sensors, mission=mission,
    )
