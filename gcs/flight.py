"""Flight actions: arm, take off, fly to a point, hold an attitude, deform an arm, land, and waits on vehicle time.

Setpoints have no ACK in MAVLink: :meth:`FlightActions.goto` and
:meth:`FlightActions.attitude` ask for the message that shows the setpoint in
force right behind it, and raise on a refusal ``STATUSTEXT``.  Waits on the
vehicle's motion are in vehicle time (``time_boot_ms`` of the telemetry, the
HIL time in lockstep); their timeouts are wall seconds.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

from prunefc.attitude import quaternion_from_euler
from prunefc.conventions import MODE_ATTITUDE, mode_of_custom_mode
from prunefc.wallclock import SYSTEM, WallClock

from .commands import CommandProtocol
from .errors import GcsError
from .inbox import Inbox
from .link import Link
from .telemetry import Telemetry
from .wire import f32
from .wire import m as _m

#: type_mask for SET_POSITION_TARGET_LOCAL_NED: position + yaw, ignore velocity, acceleration, yaw rate
POSITION_YAW_MASK = 0b0000100111111000
POSITION_NO_YAW_MASK = POSITION_YAW_MASK | 1024
#: ATTITUDE_TARGET_TYPEMASK: ignore body rates (bits 0-2)
ATTITUDE_ONLY_MASK = 0b00000111


class FlightActions:
    """Blocking flight actions on one vehicle: commands through ``commands``, setpoints on ``link``."""

    def __init__(self, link: Link, inbox: Inbox, commands: CommandProtocol, telemetry: Telemetry,
                 wall: WallClock = SYSTEM) -> None:
        self.link = link
        self.inbox = inbox
        self.commands = commands
        self.telemetry = telemetry
        self.wall = wall

    def arm(self) -> None:
        """Arm the motors."""
        self.commands.command(_m.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self, force: bool = False) -> None:
        """Disarm (``force`` also in the air: the robot falls)."""
        self.commands.command(_m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def takeoff(self, altitude: float, wait: bool = True, timeout: float = 120.0) -> None:
        """Climb ``altitude`` metres above home; with ``wait`` until the firmware says the takeoff is complete."""
        self.commands.command(_m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, altitude)
        if wait:
            self.inbox.wait_until(lambda: self.telemetry.landed_state() == _m.MAV_LANDED_STATE_IN_AIR, timeout,
                                  "the takeoff to complete (EXTENDED_SYS_STATE in air)")

    def land(self, wait: bool = True, timeout: float = 180.0) -> None:
        """Land where it is; with ``wait`` until on the ground and disarmed (the firmware disarms after landing)."""
        self.commands.command(_m.MAV_CMD_NAV_LAND)
        if wait:
            self.inbox.wait_until(lambda: self.telemetry.landed_state() == _m.MAV_LANDED_STATE_ON_GROUND
                                  and not self.telemetry.armed, timeout, "the landing (on ground, disarmed)")

    def goto(self, x: float, y: float, z: float, yaw: float | None = None, wait: bool = True,
             tolerance: float = 0.05, timeout: float = 120.0, settle_s: float = 0.5) -> None:
        """Fly to ``(x, y, z)`` NED (m), yaw in rad (None: keep).

        Sends ``SET_POSITION_TARGET_LOCAL_NED`` until the firmware echoes the
        target in ``POSITION_TARGET_LOCAL_NED``; a refusal (``STATUSTEXT``)
        raises.  With ``wait``, returns once the position stays within
        ``tolerance`` for ``settle_s`` of vehicle time.
        """
        inbox = self.inbox
        mask = POSITION_NO_YAW_MASK if yaw is None else POSITION_YAW_MASK
        target = (f32(x), f32(y), f32(z))
        t0 = self.wall.monotonic()
        words = ("setpoint", "rejected", "refused")
        deadline = t0 + inbox.timeout
        while True:
            with inbox.cond:
                n_pt = inbox.counts.get("POSITION_TARGET_LOCAL_NED", 0)
                n_hb = inbox.counts.get("HEARTBEAT", 0)

            def echoed():
                # an echo received after this send (requested just behind the setpoint, answered in order),
                # with our target, and a heartbeat that no longer says attitude mode
                pt = inbox.latest.get("POSITION_TARGET_LOCAL_NED")
                hb = inbox.latest.get("HEARTBEAT")
                return (inbox.counts.get("POSITION_TARGET_LOCAL_NED", 0) > n_pt and pt is not None
                        and (f32(pt.x), f32(pt.y), f32(pt.z)) == target
                        and inbox.counts.get("HEARTBEAT", 0) > n_hb
                        and mode_of_custom_mode(hb.custom_mode) != MODE_ATTITUDE)

            self.link.send(_m.MAVLink_set_position_target_local_ned_message(
                inbox.time_boot_ms, inbox.target_system, inbox.target_component, _m.MAV_FRAME_LOCAL_NED, mask,
                x, y, z, 0, 0, 0, 0, 0, 0, 0.0 if yaw is None else yaw, 0))
            # ask for the echo now: the periodic streams run on vehicle time, which stands still while a
            # lockstep plant holds at an event
            for mid in (_m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, _m.MAVLINK_MSG_ID_HEARTBEAT):
                self.link.send(_m.MAVLink_command_long_message(
                    inbox.target_system, inbox.target_component, _m.MAV_CMD_REQUEST_MESSAGE, 0, mid, 0, 0, 0, 0, 0, 0))
            try:
                inbox.wait_until(lambda: echoed() or inbox.refusal_since(t0, words), 1.0, "the setpoint echo")
            except GcsError:
                pass
            if echoed():
                break
            refusal = inbox.refusal_since(t0, words)
            if refusal:
                raise GcsError(f"goto {x:g} {y:g} {z:g} refused: {refusal}")
            if self.wall.monotonic() > deadline:
                raise GcsError(f"goto {x:g} {y:g} {z:g}: the firmware never echoed the target "
                               f"(POSITION_TARGET_LOCAL_NED) within {inbox.timeout:g} s")
        if wait:
            self.wait_position(target, tolerance, timeout, settle_s)

    def wait_position(self, target: Sequence[float], tolerance: float = 0.05, timeout: float = 120.0,
                      settle_s: float = 0.5) -> float:
        """Wait until within ``tolerance`` of ``target`` for ``settle_s`` of vehicle time; returns the error."""
        inside_since: list[int | None] = [None]

        def settled():
            lp = self.inbox.latest.get("LOCAL_POSITION_NED")
            if lp is None:
                return False
            err = math.dist((lp.x, lp.y, lp.z), target)
            if err > tolerance:
                inside_since[0] = None
                return False
            if inside_since[0] is None:
                inside_since[0] = lp.time_boot_ms
            return lp.time_boot_ms - inside_since[0] >= settle_s * 1000 and (err or 1e-12)
        return float(self.inbox.wait_until(settled, timeout, f"position within {tolerance:g} m of {tuple(target)}"))

    def attitude(self, roll: float, pitch: float, yaw: float, thrust: float | None = None,
                 timeout: float | None = None, duration: float | None = None) -> None:
        """Attitude mode: ``SET_ATTITUDE_TARGET`` with ZYX angles (rad) and thrust in [0, 1] (None: hover).

        Setpoints have no ACK in MAVLink; this asks for a ``HEARTBEAT`` after
        each send and returns once its ``custom_mode`` says attitude mode
        (``prunefc.conventions.MODE_ATTITUDE``, in either link's convention), or raises on a refusal
        ``STATUSTEXT`` or a timeout.  Attitude targets are a stream: the
        firmware holds position when they stop for ``FS_SP_TIMEOUT`` (0.5 s);
        with ``duration`` the target is re-sent every 0.1 s of vehicle time
        for that many seconds of vehicle time before returning.
        """
        inbox = self.inbox
        t0 = self.wall.monotonic()
        mask = ATTITUDE_ONLY_MASK | (64 if thrust is None else 0)
        deadline = t0 + (inbox.timeout if timeout is None else timeout)

        def in_mode():
            hb = inbox.latest.get("HEARTBEAT")
            return hb is not None and hb is not start_hb and mode_of_custom_mode(hb.custom_mode) == MODE_ATTITUDE

        start_hb = inbox.latest.get("HEARTBEAT")
        while True:
            self.link.send(_m.MAVLink_set_attitude_target_message(
                inbox.time_boot_ms, inbox.target_system, inbox.target_component, mask,
                quaternion_from_euler(roll, pitch, yaw), 0, 0, 0, 0.0 if thrust is None else thrust))
            self.link.send(_m.MAVLink_command_long_message(inbox.target_system, inbox.target_component,
                                                           _m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                           _m.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))
            words = ("attitude", "rejected", "refused")
            try:
                inbox.wait_until(lambda: in_mode() or inbox.refusal_since(t0, words), 0.5, "attitude mode")
            except GcsError:
                pass
            refusal = inbox.refusal_since(t0, words)
            if refusal:
                raise GcsError(f"attitude refused: {refusal}")
            if in_mode():
                break
            if self.wall.monotonic() > deadline:
                raise GcsError(f"attitude: the firmware never reported attitude mode "
                               f"(HEARTBEAT custom_mode of MODE_ATTITUDE)")
        if duration:
            end_ms = inbox.time_boot_ms + duration * 1000
            msg = _m.MAVLink_set_attitude_target_message(
                0, inbox.target_system, inbox.target_component, mask,
                quaternion_from_euler(roll, pitch, yaw), 0, 0, 0, 0.0 if thrust is None else thrust)
            while inbox.time_boot_ms < end_ms:
                next_ms = inbox.time_boot_ms + 100
                inbox.wait_until(lambda: inbox.time_boot_ms >= next_ms, max(10.0, duration * 20), "vehicle time")
                msg.time_boot_ms = inbox.time_boot_ms
                self.link.send(msg)

    def deform(self, arm: int, length: float | None = None, fold_deg: float | None = None, wait: bool = False,
               timeout: float = 60.0, tolerance: float = 1e-3) -> None:
        """Command arm ``arm`` (1-4, 0 = all) to ``length`` m and ``fold_deg`` deg (None: unchanged).

        ``MAV_CMD_PRUNEFC_DEFORM``, acknowledged; with ``wait``, until
        ``PRUNEFC_DEFORM_STATUS`` shows the measured arm(s) at the command.
        """
        self.commands.command(_m.MAV_CMD_PRUNEFC_DEFORM, arm, math.nan if length is None else length,
                              math.nan if fold_deg is None else fold_deg)
        if wait:
            self.wait_deformed(arm, length, None if fold_deg is None else math.radians(fold_deg), timeout, tolerance)

    def wait_deformed(self, arm: int, length: float | None = None, fold: float | None = None,
                      timeout: float = 60.0, tolerance: float = 1e-3) -> Any:
        """Wait until ``PRUNEFC_DEFORM_STATUS`` shows arm ``arm`` (0 = all) commanded to ``length`` m /
        ``fold`` rad (None: whatever is commanded) and measured at its command, within ``tolerance``."""
        idx = range(4) if arm == 0 else [arm - 1]

        def done():
            st = self.inbox.latest.get("PRUNEFC_DEFORM_STATUS")
            if st is None:
                return None
            for i in idx:
                if length is not None and abs(st.length_cmd[i] - length) > tolerance:
                    return None
                if fold is not None and abs(st.fold_cmd[i] - fold) > tolerance:
                    return None
                if abs(st.length_meas[i] - st.length_cmd[i]) > tolerance or \
                        abs(st.fold_meas[i] - st.fold_cmd[i]) > tolerance:
                    return None
            return st
        return self.inbox.wait_until(done, timeout,
                                     f"arm {arm or 'all'} to reach its command (PRUNEFC_DEFORM_STATUS)")

    def sleep(self, seconds: float, timeout: float | None = None) -> None:
        """Let ``seconds`` of vehicle time pass (lockstep runs may be faster or slower than the wall clock)."""
        inbox = self.inbox
        start = inbox.time_boot_ms
        inbox.wait_until(lambda: inbox.time_boot_ms - start >= seconds * 1000,
                         timeout if timeout is not None else max(30.0, seconds * 20), f"{seconds:g} s of vehicle time")
