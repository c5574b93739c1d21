"""The ground-station library: one :class:`Vehicle` per MAVLink connection to a prunefc firmware.

Everything goes over MAVLink with standard messages (plus the prunefc dialect
for deformation), so anything done here can be done from MAVProxy or
QGroundControl with the same messages.  Every command waits for its
acknowledgement and raises :class:`GcsError` (with the reason the firmware gave
in its ``STATUSTEXT``) on refusal or timeout::

    from gcs import Vehicle
    with Vehicle("udpout:127.0.0.1:14580") as v:
        v.wait_heartbeat()
        v.arm()
        v.takeoff(2.0)
        v.goto(2, 4, -6)                 # NED: 6 m up is z = -6
        v.deform(1, fold_deg=30)         # arm 1 (users count arms 1..4)
        v.land()

A background thread reads every message (keeping the latest of each type),
answers nothing, and sends the GCS ``HEARTBEAT`` once a second of wall time
and every 0.5 s of vehicle time, so a lockstep run faster than real time never
looks like a lost ground station to the firmware.

Timeouts are wall-clock seconds; waits on the vehicle's motion (``goto``,
``land``, :meth:`Vehicle.sleep`) are in vehicle time where it matters, read
from ``time_boot_ms`` of the firmware's telemetry (the HIL time in lockstep).

:class:`Vehicle` is composed of one helper per job, each its own module:
:class:`~gcs.inbox.Inbox` (received messages and waits on them),
:class:`~gcs.link.Link` (connection, reader thread, heartbeat),
:class:`~gcs.commands.CommandProtocol`, :class:`~gcs.params.ParamProtocol`,
:class:`~gcs.telemetry.Telemetry` and :class:`~gcs.flight.FlightActions`.
The names below that come from those modules are re-exported here.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from prunefc.attitude import quaternion_from_euler
from prunefc.conventions import MODE_ATTITUDE
from prunefc.wallclock import SYSTEM, WallClock

from .commands import CommandProtocol
from .errors import GcsError
from .flight import (
    ATTITUDE_ONLY_MASK,
    POSITION_NO_YAW_MASK,
    POSITION_YAW_MASK,
    FlightActions,
)
from .inbox import Inbox
from .link import Link
from .params import ParamProtocol
from .statustext import StatusTextAssembler
from .telemetry import Telemetry, print_line
from .waiting import wait_on_condition
from .wire import GCS_COMPID, GCS_SYSID, command_name, f32, result_name
from .wire import m as _m  # noqa: F401 - the dialect module, read as gcs.client._m

__all__ = ["ATTITUDE_ONLY_MASK", "GCS_COMPID", "GCS_SYSID", "MODE_ATTITUDE", "POSITION_NO_YAW_MASK",
           "POSITION_YAW_MASK", "GcsError", "StatusTextAssembler", "Vehicle", "command_name", "connect", "f32",
           "quaternion_from_euler", "result_name", "wait_on_condition"]


def _shared(helper: str, name: str, doc: str) -> property:
    """A Vehicle attribute that lives on one of its helpers: reads and writes go through to it."""
    return property(lambda self: getattr(getattr(self, helper), name),
                    lambda self, value: setattr(getattr(self, helper), name, value), doc=doc)


class Vehicle:
    """A MAVLink connection to one prunefc firmware, with blocking, acknowledged commands.

    ``signing_key`` (32 bytes, see ``prunefc.signing.load_signing_key``) signs
    everything sent with MAVLink 2 signing and accepts only frames signed with
    the same key, as the firmware does with ``--signing-key``.
    """

    def __init__(self, url: str = "udpin:127.0.0.1:14540", timeout: float = 10.0, tlog: str | None = None,
                 sysid: int = GCS_SYSID, compid: int = GCS_COMPID, log: Callable[[str], None] | None = None,
                 signing_key: bytes | None = None, signing_link_id: int = 0, wall: WallClock = SYSTEM):
        self.wall = wall
        self.inbox = Inbox(timeout, log, wall)
        self.link = Link(url, self.inbox, sysid, compid, tlog, signing_key, signing_link_id, wall)
        self.command_protocol = CommandProtocol(self.link, self.inbox, wall)
        self.param_protocol = ParamProtocol(self.link, self.inbox, wall)
        self.telemetry = Telemetry(self.inbox, wall)
        self.flight = FlightActions(self.link, self.inbox, self.command_protocol, self.telemetry, wall)

    # -- state, kept by the helpers
    url = _shared("link", "url", "The connection's mavutil URL.")
    conn = _shared("link", "conn", "The mavutil connection.")
    signed = _shared("link", "signed", "Whether this connection signs and checks signatures.")
    timeout = _shared("inbox", "timeout", "Default wait, wall seconds.")
    log = _shared("inbox", "log", "Called with each vehicle text as it arrives.")
    target_system = _shared("inbox", "target_system", "The vehicle's system id (0 until its HEARTBEAT).")
    target_component = _shared("inbox", "target_component", "The vehicle's component id.")
    latest = _shared("inbox", "latest", "The latest message of each type received.")
    counts = _shared("inbox", "counts", "How many of each message type were received.")
    statustexts = _shared("inbox", "statustexts", "Recent (wall time, severity, text) from the vehicle, whole.")
    params = _shared("inbox", "params", "Parameters seen: name -> (value, MAV_PARAM_TYPE).")
    param_index = _shared("inbox", "param_index", "Parameters seen: index -> name.")
    param_count = _shared("inbox", "param_count", "The vehicle's parameter count (-1 until one is seen).")
    time_boot_ms = _shared("inbox", "time_boot_ms", "The vehicle's clock (HIL time in lockstep), ms.")
    _cond = _shared("inbox", "cond", "Guards the received state; notified on every message.")

    # -- plumbing
    def close(self) -> None:
        """Stop the reader thread, close the socket and the tlog."""
        self.link.close()

    def __enter__(self) -> "Vehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def send(self, msg: Any) -> None:
        """Send one message (thread-safe), recording it in the tlog."""
        self.link.send(msg)

    def add_listener(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(msg)`` for every message received (from the reader thread)."""
        self.link.add_listener(fn)

    def wait_until(self, predicate: Callable[[], Any], timeout: float | None = None, what: str = "condition") -> Any:
        """Block until ``predicate()`` is truthy (checked on every message); GcsError on timeout."""
        return self.inbox.wait_until(predicate, timeout, what)

    def wait_message(self, mtype: str, timeout: float | None = None, newer_than: Any = None) -> Any:
        """The next ``mtype`` message (a newer one than ``newer_than`` if given)."""
        return self.inbox.wait_message(mtype, timeout, newer_than)

    def statustexts_since(self, t_wall: float) -> list[str]:
        """Texts the vehicle sent since wall time ``t_wall`` (``self.wall.monotonic()``)."""
        return self.inbox.statustexts_since(t_wall)

    # -- connection
    def wait_heartbeat(self, timeout: float | None = None) -> tuple[int, int]:
        """Wait for the autopilot's HEARTBEAT; returns (system, component) and targets them from now on."""
        return self.link.wait_heartbeat(timeout)

    # -- missions (gcs.mission; files: gcs.waypoints)
    @property
    def mission(self):
        """The mission protocol on this connection (made on first use)."""
        if getattr(self, "_mission", None) is None:
            from .mission import MissionProtocol
            self._mission = MissionProtocol(self)
        return self._mission

    def mission_upload(self, items: list, timeout: float = 30.0) -> None:
        """Upload ``items`` (:class:`gcs.waypoints.Waypoint`) as the vehicle's mission."""
        self.mission.upload(items, timeout)

    def mission_download(self, timeout: float = 30.0) -> list:
        """The vehicle's mission as :class:`gcs.waypoints.Waypoint` items."""
        return self.mission.download(timeout)

    def mission_start(self, first: int = 0) -> None:
        """Fly the uploaded mission from item ``first`` (MAV_CMD_MISSION_START)."""
        self.mission.start(first)

    # -- commands
    def command(self, command: int, *params: float, timeout: float | None = None, check: bool = True,
                retries: int = 3) -> int:
        """Send ``COMMAND_LONG`` and wait for its ``COMMAND_ACK``; returns the ``MAV_RESULT`` (see
        :meth:`CommandProtocol.command`)."""
        return self.command_protocol.command(command, *params, timeout=timeout, check=check, retries=retries)

    # -- flight (see FlightActions)
    def arm(self) -> None:
        """Arm the motors."""
        self.flight.arm()

    def disarm(self, force: bool = False) -> None:
        """Disarm (``force`` also in the air: the robot falls)."""
        self.flight.disarm(force)

    def takeoff(self, altitude: float, wait: bool = True, timeout: float = 120.0) -> None:
        """Climb ``altitude`` metres above home; with ``wait`` until the firmware says the takeoff is complete."""
        self.flight.takeoff(altitude, wait, timeout)

    def land(self, wait: bool = True, timeout: float = 180.0) -> None:
        """Land where it is; with ``wait`` until on the ground and disarmed (the firmware disarms after landing)."""
        self.flight.land(wait, timeout)

    def goto(self, x: float, y: float, z: float, yaw: float | None = None, wait: bool = True,
             tolerance: float = 0.05, timeout: float = 120.0, settle_s: float = 0.5) -> None:
        """Fly to ``(x, y, z)`` NED (m), yaw in rad (None: keep); with ``wait`` until there (see FlightActions)."""
        self.flight.goto(x, y, z, yaw, wait, tolerance, timeout, settle_s)

    def wait_position(self, target: Sequence[float], tolerance: float = 0.05, timeout: float = 120.0,
                      settle_s: float = 0.5) -> float:
        """Wait until within ``tolerance`` of ``target`` for ``settle_s`` of vehicle time; returns the error."""
        return self.flight.wait_position(target, tolerance, timeout, settle_s)

    def attitude(self, roll: float, pitch: float, yaw: float, thrust: float | None = None,
                 timeout: float | None = None, duration: float | None = None) -> None:
        """Attitude mode: ZYX angles (rad), thrust in [0, 1] (None: hover); see :meth:`FlightActions.attitude`."""
        self.flight.attitude(roll, pitch, yaw, thrust, timeout, duration)

    def deform(self, arm: int, length: float | None = None, fold_deg: float | None = None, wait: bool = False,
               timeout: float = 60.0, tolerance: float = 1e-3) -> None:
        """Command arm ``arm`` (1-4, 0 = all) to ``length`` m and ``fold_deg`` deg (None: unchanged)."""
        self.flight.deform(arm, length, fold_deg, wait, timeout, tolerance)

    def wait_deformed(self, arm: int, length: float | None = None, fold: float | None = None,
                      timeout: float = 60.0, tolerance: float = 1e-3) -> Any:
        """Wait until ``PRUNEFC_DEFORM_STATUS`` shows arm ``arm`` (0 = all) at its command (``fold`` in rad)."""
        return self.flight.wait_deformed(arm, length, fold, timeout, tolerance)

    def sleep(self, seconds: float, timeout: float | None = None) -> None:
        """Let ``seconds`` of vehicle time pass (lockstep runs may be faster or slower than the wall clock)."""
        self.flight.sleep(seconds, timeout)

    # -- telemetry
    @property
    def armed(self) -> bool:
        """Whether the last HEARTBEAT says armed."""
        return self.telemetry.armed

    def position(self) -> np.ndarray | None:
        """Latest ``LOCAL_POSITION_NED`` position (m), or None."""
        return self.telemetry.position()

    def status_line(self) -> str:
        """One line of the latest telemetry: time, armed, position, attitude, arms, load."""
        return self.telemetry.status_line()

    def watch(self, duration: float | None = None, rate: float = 2.0,
              out: Callable[[str], None] = print_line) -> None:
        """Print :meth:`status_line` ``rate`` times a wall second, for ``duration`` s (None: until Ctrl-C)."""
        self.telemetry.watch(duration, rate, out)

    # -- parameters
    def param_get(self, name: str, timeout: float | None = None) -> float:
        """Read one parameter (``PARAM_REQUEST_READ`` -> ``PARAM_VALUE``)."""
        return self.param_protocol.param_get(name, timeout)

    def param_set(self, name: str, value: float, timeout: float | None = None) -> float:
        """Set one parameter; returns the value now in force; GcsError if the firmware kept another value."""
        return self.param_protocol.param_set(name, value, timeout)

    def param_list(self, timeout: float | None = None) -> dict[str, float]:
        """Every parameter (``PARAM_REQUEST_LIST``, then the missing indices one by one)."""
        return self.param_protocol.param_list(timeout)

    def param_types(self) -> dict[str, int]:
        """``MAV_PARAM_TYPE`` of every parameter seen so far."""
        return self.param_protocol.param_types()


def connect(url: str = "udpin:127.0.0.1:14540", timeout: float = 10.0, **kw: Any) -> Vehicle:
    """Open a :class:`Vehicle` on ``url`` and wait for its heartbeat (GcsError if none comes)."""
    v = Vehicle(url, timeout=timeout, **kw)
    try:
        v.wait_heartbeat()
    except GcsError:
        v.close()
        raise
    return v
