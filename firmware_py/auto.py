"""The MISSION mode: the stored mission's items flown one after the other, as pure logic (no I/O).

:class:`MissionFlight` is stepped by :class:`firmware_py.vehicle.Vehicle` every control
tick while the vehicle is in MISSION, and moves the vehicle's position target (and its
arms) through the vehicle's own primitives.  What each item does:

- ``NAV_TAKEOFF``: climb over the current point (or the given one) to the item's altitude;
  done at 90 % of the height, as the TAKEOFF mode.
- ``NAV_WAYPOINT``: the target moves along the straight leg from where the vehicle is at the
  mission speed (``DO_CHANGE_SPEED``, else ``MIS_SPEED``); done when the vehicle is within the
  acceptance radius (param2, else ``MIS_ACC_RAD``) and has held there param1 seconds.
- ``NAV_LOITER_TIME``: as a waypoint whose hold is param1 seconds.
- ``PRUNEFC_DEFORM``: the deform command; done when every arm is within 1 mm and 0.2 deg of its
  command (the test of ``PRUNEFC_DEFORM_FLAGS_MOVING``), or after ``MIS_DFM_TOUT`` with a notice.
  A refused deform is announced and skipped: the vehicle holds where it is and goes on.
- ``DO_CHANGE_SPEED``: the speed of the following legs (param2; -1 or NaN: unchanged).
- ``NAV_LAND`` (over the point, or here when x = y = 0) and ``NAV_RETURN_TO_LAUNCH``: reached,
  then the vehicle's LAND or RTL mode takes over (and disarms on the ground).

After the last item with no land or return the vehicle holds where it is (POSITION).
Every item done is queued in :attr:`MissionFlight.reached` (MISSION_ITEM_REACHED).
"""
from __future__ import annotations

import math
from typing import Callable

from . import mission as MS

#: a deform item is done when every arm is this close to its command (PRUNEFC_DEFORM_FLAGS_MOVING's test)
ARM_LENGTH_TOL_M = 1e-3
ARM_FOLD_TOL_RAD = math.radians(0.2)
#: what the flight does when it hands over or ends
HOLD, LAND, RTL = "hold", "land", "rtl"


class MissionFlight:
    """One run through a mission from item ``start``; ``to_local`` turns global points into local NED."""

    def __init__(self, items: tuple[MS.MissionItem, ...], start: int,
                 to_local: Callable[[float, float, float, bool], tuple[float, float, float]],
                 speed: float, accept_m: float, deform_timeout_s: float) -> None:
        self.items = items
        self.seq = start
        self._to_local = to_local
        self.speed = speed
        self.accept_m = accept_m
        self.deform_timeout_s = deform_timeout_s
        #: seqs done since the last drain (MISSION_ITEM_REACHED), and notices for STATUSTEXT
        self.reached: list[int] = []
        self.events: list[str] = []
        #: set when the mission hands over: HOLD, LAND or RTL
        self.finished: str | None = None
        self._started = False
        self._t0 = 0
        self._from = (0.0, 0.0, 0.0)
        self._to = (0.0, 0.0, 0.0)
        self._inside_since: int | None = None

    @property
    def item(self) -> MS.MissionItem | None:
        """The item being flown (None once finished)."""
        return self.items[self.seq] if 0 <= self.seq < len(self.items) and self.finished is None else None

    def _point(self, it: MS.MissionItem, veh) -> tuple[float, float, float]:
        x, y, z = MS.local_position(it, self._to_local)
        if it.x == 0 and it.y == 0 and it.frame != MS.FRAME_LOCAL_NED:
            x, y = veh.pos[0], veh.pos[1]       # 0, 0: here (PX4 and ArduPilot read it so)
        return (x, y, z)

    def _next(self, now_us: int) -> None:
        self.reached.append(self.seq)
        self.seq += 1
        self._started = False
        self._inside_since = None
        if self.seq >= len(self.items):
            self.finished = HOLD
            self.events.append("mission complete: holding position")

    def step(self, veh, now_us: int, arms, folds) -> None:
        """One control tick of the mission: start or advance the current item (``arms``/``folds`` measured)."""
        for _ in range(len(self.items) + 1):       # DO items complete at once: several may pass in one tick
            it = self.item
            if it is None:
                return
            if not self._started:
                self._started = True
                self._t0 = now_us
                if self._start(it, veh, now_us):
                    continue
            if not self._progress(it, veh, now_us, arms, folds):
                return
            self._next(now_us)
            if self.finished is not None:
                return

    def _start(self, it: MS.MissionItem, veh, now_us: int) -> bool:
        """Begin item ``it``; True when it is done at once (the loop goes on to the next)."""
        cmd = it.command
        if cmd == MS.DO_CHANGE_SPEED:
            if math.isfinite(it.param2) and it.param2 > 0.0:
                self.speed = it.param2
            self._next(now_us)
            return True
        if cmd == MS.PRUNEFC_DEFORM:
            out = veh.deform(it.param1, it.param2, it.param3)
            if not out.ok:
                self.events.append(f"mission item {it.seq}: {out.reason}; skipped")
                self._next(now_us)
                return True
            return False
        if cmd in (MS.NAV_TAKEOFF, MS.NAV_WAYPOINT, MS.NAV_LOITER_TIME, MS.NAV_LAND):
            x, y, z = self._point(it, veh)
            if cmd == MS.NAV_LAND:
                z = veh.pos[2]                      # fly over the point at the present height, then land
            fence = veh.fence_check(x, y, z)
            if fence:
                # the geofence binds a mission as any setpoint: stop here rather than fly out of it
                self.events.append(f"mission item {it.seq} refused: {fence}; holding position")
                self.finished = HOLD
                return True
            if cmd == MS.NAV_TAKEOFF:
                veh.mission_target((x, y, z))
            else:
                self._from, self._to = veh.target_pos, (x, y, z)
            return False
        if cmd == MS.NAV_RETURN_TO_LAUNCH:
            self.reached.append(self.seq)
            self.finished = RTL
            return True
        return False

    def _progress(self, it: MS.MissionItem, veh, now_us: int, arms, folds) -> bool:
        """True when item ``it`` is done."""
        cmd = it.command
        t = (now_us - self._t0) * 1e-6
        if cmd == MS.NAV_TAKEOFF:
            return veh.ground_z - veh.pos[2] >= 0.9 * (veh.ground_z - veh.target_pos[2])
        if cmd == MS.PRUNEFC_DEFORM:
            lc, fc = veh.core.deform_command()
            if all(abs(float(lc[i]) - float(arms[i])) <= ARM_LENGTH_TOL_M
                   and abs(float(fc[i]) - float(folds[i])) <= ARM_FOLD_TOL_RAD for i in range(4)):
                return True
            if t >= self.deform_timeout_s:
                self.events.append(f"mission item {it.seq}: arms not at their targets after "
                                   f"{self.deform_timeout_s:g} s; going on")
                return True
            return False
        # a leg: the target moves from where it was to the item's point at the mission speed
        length = math.dist(self._from, self._to)
        s = t * self.speed
        f = 1.0 if length <= s or length == 0.0 else s / length
        (x0, y0, z0), (x1, y1, z1) = self._from, self._to
        veh.mission_target((x0 + (x1 - x0) * f, y0 + (y1 - y0) * f, z0 + (z1 - z0) * f))
        radius = it.param2 if cmd == MS.NAV_WAYPOINT and math.isfinite(it.param2) and it.param2 > 0.0 \
            else self.accept_m
        if f < 1.0 or math.dist(veh.pos, self._to) > radius:
            self._inside_since = None
            return False
        if self._inside_since is None:
            self._inside_since = now_us
        hold = 0.0 if cmd == MS.NAV_LAND or math.isnan(it.param1) else it.param1
        if (now_us - self._inside_since) * 1e-6 < hold:
            return False
        if cmd == MS.NAV_LAND:
            self.finished = LAND
            self.reached.append(self.seq)
            return False           # handed over: the vehicle lands (not counted twice by _next)
        return True
