"""Scenario files: the paper's experiments as data (``prunefc/scenarios/*.toml``).

A scenario names the airframe and controller, the initial state, a schedule of
timed events (setpoints and deform commands, which a GCS would send), the world
(steady wind, Dryden intensity, pruning contact forces, which the plant applies),
the duration and which metrics to compute.  This module only reads and
validates them; running them is the runner's job, in process or through MAVLink.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

SCENARIO_DIR = Path(__file__).with_name("scenarios")

EVENT_TYPES = ("position", "attitude", "deform")
METRICS = ("pos_err_final_m", "pos_dev_max_m", "z_rmse_m", "att_dev_max_deg", "overshoot_pct",
           "settling_time_s", "eso_corr", "pitch_recovery_s")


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

    @property
    def target(self) -> tuple[float, float, float]:
        """The last position setpoint (where the vehicle should end up)."""
        positions = [e.position_ned for e in self.events if e.kind == "position"]
        return positions[-1] if positions else self.initial_position_ned


def _vec(table: dict, key: str, where: str, default=None) -> tuple[float, float, float]:
    value = table.get(key, default)
    if value is None:
        raise ScenarioError(f"{where}: missing '{key}'")
    if not isinstance(value, list) or len(value) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise ScenarioError(f"{where}: '{key}' must be a list of 3 finite numbers, got {value!r}")
    return tuple(float(v) for v in value)  # type: ignore[return-value]


def _num(table: dict, key: str, where: str, default=None, lo=-math.inf, hi=math.inf) -> float:
    value = table.get(key, default)
    if value is None:
        raise ScenarioError(f"{where}: missing '{key}'")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ScenarioError(f"{where}: '{key}' = {value} is outside [{lo}, {hi}]")
    return float(value)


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


def list_scenarios() -> list[str]:
    """Names of the bundled scenarios, in the paper's order (by their ``order`` key)."""
    entries = []
    for p in SCENARIO_DIR.glob("*.toml"):
        raw = tomllib.loads(p.read_text())
        entries.append((raw.get("order", 99), p.stem))
    return [name for _, name in sorted(entries)]


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario; raises :class:`ScenarioError` naming the file and key."""
    path = resolve(name_or_path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    where = str(path)
    duration = _num(raw, "duration_s", where, lo=0.001, hi=3600.0)
    initial = raw.get("initial", {})
    events = tuple(sorted((_event(e, f"{where}: events[{i}]", duration) for i, e in enumerate(raw.get("events", []))),
                          key=lambda e: e.t))
    contacts = []
    for i, c in enumerate(raw.get("contacts", [])):
        w = f"{where}: contacts[{i}]"
        t0 = _num(c, "t_start", w, lo=0.0, hi=duration)
        t1 = _num(c, "t_end", w, lo=t0, hi=duration)
        contacts.append(Contact(t0, t1, _vec(c, "force_body", w), _vec(c, "point_body", w)))
    wind = raw.get("wind", {})
    metrics = dict(raw.get("metrics", {}))
    unknown = [k for k in metrics.get("report", []) if k not in METRICS]
    if unknown:
        raise ScenarioError(f"{where}: [metrics] report names unknown metrics {unknown} (known: {METRICS})")
    controller = raw.get("controller", "adrc")
    if controller not in ("adrc", "pid", "lqr"):
        raise ScenarioError(f"{where}: 'controller' must be adrc, pid or lqr, got {controller!r}")
    return Scenario(
        name=str(raw.get("name", path.stem)), source=where, description=str(raw.get("description", "")),
        figure=str(raw.get("figure", "")), airframe=str(raw.get("airframe", "paper")), controller=controller,
        duration_s=duration,
        initial_position_ned=_vec(initial, "position_ned", f"{where}: [initial]", [0.0, 0.0, 0.0]),
        initial_hover=bool(initial.get("hover", False)), events=events, contacts=tuple(contacts),
        wind_steady_ned=_vec(wind, "steady_ned", f"{where}: [wind]", [0.0, 0.0, 0.0]),
        wind_w20=_num(wind, "w20", f"{where}: [wind]", 0.0, 0.0, 50.0),
        seed=int(raw.get("seed", 0)),
        quick_duration_s=_num(raw, "quick_duration_s", where, duration, 0.001, duration),
        metrics=metrics,
    )
