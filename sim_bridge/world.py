"""The world around the plant: wind, gusts, pruning contacts, start state and hold points.

A world is data (a TOML file, or CLI options) that the HIL server applies to
the plant at fixed plant times, so a run is reproducible tick for tick.  The
file format is a subset of the scenario files in ``prunefc/scenarios``, so a
scenario file can be given to ``prunefc sim --world`` as it is::

    seed = 14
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
    point_body = [1.0, 0.0, 0.0]       # m
    hold_at = [10.0]                   # s: the plant holds here until released

``[[events]]`` (setpoints a GCS sends) are not the world's business; with
``hold_at_events`` their times become hold points instead, so a runner can
issue each command while the plant waits (see docs/gcs.md, hold-at-event).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import tomllib


def usec(t_s: float) -> int:
    """Seconds -> the integer microsecond tick an event lands on."""
    return int(round(float(t_s) * 1e6))


@dataclass(frozen=True)
class Gust:
    """A 1-cosine gust: ``peak_ned * (1 - cos(2 pi (t - t0) / duration)) / 2`` for ``t0 <= t < t0 + duration``."""

    t: float
    duration: float
    peak_ned: tuple[float, float, float]

    def value(self, t_usec: int) -> np.ndarray | None:
        """The gust's wind at ``t_usec`` (NED, m/s), or None outside its window."""
        t0 = usec(self.t)
        t1 = t0 + usec(self.duration)
        if not t0 <= t_usec < t1:
            return None
        phase = (t_usec - t0) / (t1 - t0)
        return np.asarray(self.peak_ned) * (0.5 * (1.0 - math.cos(2.0 * math.pi * phase)))


@dataclass(frozen=True)
class ContactEvent:
    """A pruning contact force, handed to ``Plant.add_contact`` at the start of the run."""

    t_start: float
    t_end: float
    force_body: tuple[float, float, float]
    point_body: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class World:
    """Everything the plant is told besides the firmware's actuator commands."""

    position_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hover: bool = False
    steady_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    w20: float = 0.0
    gusts: list[Gust] = field(default_factory=list)
    contacts: list[ContactEvent] = field(default_factory=list)
    hold_at: list[float] = field(default_factory=list)
    seed: int | None = None

    # -- loading
    @classmethod
    def from_file(cls, path: str | Path, hold_at_events: bool = False) -> "World":
        """Read a world (or scenario) TOML file; raises ValueError naming the file and key on bad input."""
        path = Path(path)
        try:
            raw = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"{path}: cannot read world file: {exc}") from exc
        return cls.from_dict(raw, where=str(path), hold_at_events=hold_at_events)

    @classmethod
    def from_dict(cls, raw: dict[str, Any], where: str = "world", hold_at_events: bool = False) -> "World":
        """Build from the parsed TOML table (see the module docstring for the keys)."""
        w = cls()
        initial = raw.get("initial", {})
        if "position_ned" in initial:
            w.position_ned = _vec(initial["position_ned"], 3, f"{where}: initial.position_ned")
        w.hover = bool(initial.get("hover", False))
        wind = raw.get("wind", {})
        if "steady_ned" in wind:
            w.steady_ned = _vec(wind["steady_ned"], 3, f"{where}: wind.steady_ned")
        w.w20 = _finite(wind.get("w20", 0.0), f"{where}: wind.w20", lo=0.0)
        for i, g in enumerate(raw.get("gusts", [])):
            at = f"{where}: gusts[{i}]"
            w.gusts.append(Gust(_finite(g.get("t"), f"{at}.t", lo=0.0),
                                _finite(g.get("duration"), f"{at}.duration", lo=1e-3),
                                _vec(g.get("peak_ned"), 3, f"{at}.peak_ned")))
        for i, c in enumerate(raw.get("contacts", [])):
            at = f"{where}: contacts[{i}]"
            w.contacts.append(ContactEvent(_finite(c.get("t_start"), f"{at}.t_start", lo=0.0),
                                           _finite(c.get("t_end"), f"{at}.t_end", lo=0.0),
                                           _vec(c.get("force_body"), 3, f"{at}.force_body"),
                                           _vec(c.get("point_body", [0.0, 0.0, 0.0]), 3, f"{at}.point_body")))
        for i, t in enumerate(raw.get("hold_at", [])):
            w.hold_at.append(_finite(t, f"{where}: hold_at[{i}]", lo=0.0))
        if hold_at_events:
            w.hold_at += [_finite(e.get("t"), f"{where}: events.t", lo=0.0) for e in raw.get("events", [])]
        if "seed" in raw:
            w.seed = int(raw["seed"])
        return w

    # -- applying
    def start(self, plant) -> None:
        """Reset the plant to the world's start state and give it the wind and contacts."""
        plant.reset(position_ned=self.position_ned, on_ground=not self.hover)
        plant.set_wind(self.steady_ned, self.w20)
        for c in self.contacts:
            plant.add_contact(c.t_start, c.t_end, c.force_body, c.point_body)

    def hold_ticks(self) -> list[int]:
        """Sorted, de-duplicated hold times in microseconds."""
        return sorted({usec(t) for t in self.hold_at})


class WorldClock:
    """Applies the time-varying part of a world (gusts) before each control tick.

    Call :meth:`apply` with the plant at ``t_k``, before its state is measured;
    the HIL server and the in-process loop do the same, so both see identical
    wind.  Between gusts the steady wind is set back once.
    """

    def __init__(self, world: World):
        self.world = world
        self._gusting = False

    def apply(self, plant) -> None:
        """Set the plant's wind for time ``plant.time_usec``."""
        if not self.world.gusts:
            return
        t = plant.time_usec
        extra = np.zeros(3)
        active = False
        for g in self.world.gusts:
            v = g.value(t)
            if v is not None:
                extra += v
                active = True
        if active or self._gusting:
            plant.set_wind(tuple(np.asarray(self.world.steady_ned) + extra), self.world.w20)
        self._gusting = active


def _finite(value: Any, where: str, lo: float = -math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < lo:
        raise ValueError(f"{where} must be a finite number >= {lo}, got {value!r}")
    return float(value)


def _vec(value: Any, n: int, where: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ValueError(f"{where} must be a list of {n} numbers, got {value!r}")
    return tuple(_finite(v, where) for v in value)


def parse_floats(text: str, n_min: int, n_max: int, what: str) -> list[float]:
    """``"1,2,3"`` -> ``[1.0, 2.0, 3.0]`` for CLI options; ValueError naming ``what`` otherwise."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{what}: expected comma-separated numbers, got {text!r}") from None
    if not n_min <= len(values) <= n_max or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what}: expected {n_min}..{n_max} finite numbers, got {text!r}")
    return values


def seq3(values: Sequence[float]) -> tuple[float, float, float]:
    """First three values as a tuple."""
    return (float(values[0]), float(values[1]), float(values[2]))
