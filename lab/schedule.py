"""A scenario's events as the in-process loop's schedule: what both scenario transports fly.

:func:`loop_schedule` is the one translation of a :class:`~prunefc.scenario.Scenario`
into :mod:`lab.loop` schedule entries ``(t, kind, args)``; the in-process
transport (:mod:`lab.runner`) runs it as is and the MAVLink transport
(:mod:`lab.runner_mavlink`) issues the same entries over the wire.
"""
from __future__ import annotations

import math

from prunefc.airframe import Airframe
from prunefc.scenario import Scenario


def hover_thrust(af: Airframe, roll: float, pitch: float) -> float:
    """Collective thrust (N) that holds altitude at a tilt: m g / (cos roll cos pitch)."""
    return af.total_mass * af.g / (math.cos(roll) * math.cos(pitch))


def loop_schedule(scn: Scenario, af: Airframe) -> list[tuple]:
    """The scenario's events as :mod:`lab.loop` schedule entries ``(t, kind, args)``.

    Attitude events with ``thrust_n = 0`` get the tilt-compensated hover thrust.
    Deform events name 1-based arms and may leave length or fold unchanged
    (None): the runner tracks the commanded arm state through the schedule to
    fill the unchanged value in, and sends one command per arm (all four at
    once as ``None``, the FlightCore's "every arm" form, so the guard checks
    the symmetric path and not a lopsided intermediate).
    """
    lengths = [af.arm_length_nominal] * 4
    folds = [0.0] * 4
    out: list[tuple] = []
    for e in scn.events:
        if e.kind == "position":
            out.append((e.t, "position", (*e.position_ned, e.yaw)))
        elif e.kind == "attitude":
            thrust = e.thrust_n if e.thrust_n > 0.0 else hover_thrust(af, e.roll, e.pitch)
            out.append((e.t, "attitude", (e.roll, e.pitch, e.yaw, thrust)))
        else:
            idx = [a - 1 for a in e.arms]
            for i in idx:
                if e.length is not None:
                    lengths[i] = e.length
                if e.fold is not None:
                    folds[i] = e.fold
            if sorted(idx) == [0, 1, 2, 3] and len(set(lengths)) == 1 and len(set(folds)) == 1:
                out.append((e.t, "deform", (None, lengths[0], folds[0])))
            else:
                out.extend((e.t, "deform", (i, lengths[i], folds[i])) for i in idx)
    return out
