"""Telemetry streams: which messages the firmware sends to the GCS links, and how often.

Each stream is one message id with an interval on the firmware's clock (HIL
time in lockstep, so a lockstep run at 10x real time sends ten times as many
per wall second, and every run sends the same per simulated second).  The
``telemetry`` task of the scheduler (100 Hz) sends whatever is due; intervals
are therefore multiples of 10 ms, and ``SET_MESSAGE_INTERVAL`` changes them.
Message objects are built once and their fields overwritten before each pack
(pymavlink cannot pack into a caller's buffer; this is the allocation it
leaves).

The builders read only the firmware's published status
(:class:`firmware_py.status.FirmwareStatus`), plus the scheduler's own timing
report for the load and ``PRUNEFC_TIMING`` (windowed statistics, computed only
when such a message is built), and what the GCS handler knows (the mission in force for
``MISSION_CURRENT``, the user's intended mode for ``CURRENT_MODE``); this module sends,
and decides nothing.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from prunefc.airframe import Airframe
from prunefc.attitude import euler_from_floats, quaternion_from_euler
from prunefc.conventions import (
    FLAG_SATURATED,
    MODE_ATTITUDE,
    MODE_LAND,
    MODE_MISSION,
    MODE_NAMES,
    MODE_RTL,
    MODE_STANDARD,
    MODE_TAKEOFF,
    TABLE_COPTER,
    TABLE_PX4,
    available_modes,
    custom_mode_of,
)
from prunefc.dialect import mavlink
from prunefc.geodesy import geodetic
from prunefc.geometry import min_singular_value, wrench_map_for
from prunefc.wallclock import WallClock

from .scheduler import Scheduler, percent_to_sys_status_load
from .status import FirmwareStatus

_m = mavlink()

#: default intervals (microseconds of firmware time) of the periodic streams
DEFAULT_INTERVALS_US: dict[str, int] = {
    "HEARTBEAT": 1_000_000,
    "SYS_STATUS": 500_000,
    "EXTENDED_SYS_STATE": 500_000,
    "SYSTEM_TIME": 1_000_000,
    "ATTITUDE": 20_000,
    "ATTITUDE_QUATERNION": 20_000,
    "LOCAL_POSITION_NED": 20_000,
    "POSITION_TARGET_LOCAL_NED": 100_000,
    "PRUNEFC_DEFORM_STATUS": 50_000,
    "PRUNEFC_ESO_STATE": 50_000,
    "PRUNEFC_TIMING": 1_000_000,   # one message per task each interval
    "ESTIMATOR_STATUS": 100_000,
    "GLOBAL_POSITION_INT": 100_000,
    "GPS_RAW_INT": 200_000,
    "HOME_POSITION": 2_000_000,    # also sent at once on every change of home, and on request
    "GPS_GLOBAL_ORIGIN": 0,        # never changes: on request (0 = off until SET_MESSAGE_INTERVAL)
    "MISSION_CURRENT": 1_000_000,  # also sent at once on every change of mission or current item
    "CURRENT_MODE": 1_000_000,     # also sent at once on every mode change (the standard asks for both)
    "AVAILABLE_MODES_MONITOR": 3_000_000,   # the standard's nominal 0.3 Hz
}

#: sensors bits of SYS_STATUS we report (MAV_SYS_STATUS_SENSOR)
_SENSORS = (_m.MAV_SYS_STATUS_SENSOR_3D_GYRO | _m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | _m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | _m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | _m.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | _m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)

#: SYS_STATUS bits beyond the sensors: the geofence (always on: every setpoint and takeoff is checked against
#: it), the pre-arm check, and the GNSS receiver when the firmware flies on its sensors
_GEOFENCE = _m.MAV_SYS_STATUS_GEOFENCE
_PREARM = _m.MAV_SYS_STATUS_PREARM_CHECK
_GPS = _m.MAV_SYS_STATUS_SENSOR_GPS
#: a GNSS fix older than this (plant time) makes the receiver unhealthy
GPS_STALE_US = 1_000_000
_FIX_3D = 3

#: MAVLink versions this firmware speaks (PROTOCOL_VERSION, x100): MAVLink 2 only; it sends nothing else
MAVLINK_VERSION = 200

MAV_TYPE = _m.MAV_TYPE_QUADROTOR
MAV_AUTOPILOT = _m.MAV_AUTOPILOT_GENERIC


@dataclass
class Stream:
    """One periodic message."""

    name: str
    msg_id: int
    interval_us: int
    build: Callable[[int], list]
    next_us: int = 0


#: PRUNEFC_DEFORM_STATUS says MOVING while a measured arm is farther than this from its command (m, rad)
_MOVING_LENGTH = 1e-3
_MOVING_FOLD = math.radians(0.2)


def _ms(now_us: int) -> int:
    return (now_us // 1000) & 0xFFFFFFFF


class Telemetry:
    """Builds and sends the periodic and on-request messages from the firmware's published status.

    ``send`` puts one message on every GCS link; ``timing`` is the scheduler whose report
    gives ``PRUNEFC_TIMING`` and the load of its ``load_task``; ``wall`` stamps ``SYSTEM_TIME``.
    """

    def __init__(self, status: FirmwareStatus, send: Callable[[Any], None], airframe: Airframe,
                 timing: Scheduler, sysid: int, wall: WallClock, load_task: str = "control") -> None:
        self.status = status
        self._send = send
        self._airframe = airframe
        self._timing = timing
        self._load_task = load_task
        #: the processor in the loop (``core.kernel_backend`` of an ``mcu:TARGET`` core), or None
        self.mcu = None
        #: builds MISSION_CURRENT of the mission in force (the GCS handler builds it from the vehicle's store)
        self.mission_current: Callable[[], Any] | None = None
        #: the mode the user last commanded, as CURRENT_MODE.intended_custom_mode reports it (the GCS handler
        #: knows: commands arrive there); None: the mode the vehicle is in
        self.intended_mode: Callable[[], int] | None = None
        self._mcu_timing_window, self._mcu_load_window = _TickWindow(), _TickWindow()
        self._mcu_misses = 0
        self._sysid = int(sysid)
        self._wall = wall
        # frame totals at the last SYS_STATUS: its drop rate covers the window since then
        self._window_base = (0, 0)
        self.streams: dict[int, Stream] = {}
        for name, interval in DEFAULT_INTERVALS_US.items():
            msg_id = getattr(_m, f"MAVLINK_MSG_ID_{name}")
            self.streams[msg_id] = Stream(name, msg_id, interval, getattr(self, f"_build_{name.lower()}"))
        # preallocated message objects: fields are overwritten before each pack
        self._att = _m.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0)
        self._attq = _m.MAVLink_attitude_quaternion_message(0, 1, 0, 0, 0, 0, 0, 0)
        self._lpos = _m.MAVLink_local_position_ned_message(0, 0, 0, 0, 0, 0, 0)
        self._ptgt = _m.MAVLink_position_target_local_ned_message(0, _m.MAV_FRAME_LOCAL_NED, 0, 0, 0, 0, 0, 0, 0,
                                                                  0, 0, 0, 0, 0)
        self._hb = _m.MAVLink_heartbeat_message(MAV_TYPE, MAV_AUTOPILOT, 0, 0, 0, 3)
        self._deform = _m.MAVLink_prunefc_deform_status_message(0, [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4, 0.0, 0)
        self._eso = _m.MAVLink_prunefc_eso_state_message(0, [0.0] * 6, [0.0] * 6, [0.0] * 6, [0.0] * 6)
        self._timing_next = 0
        #: the mode the last CURRENT_MODE reported: another one in the status sends CURRENT_MODE at once
        self._mode_reported = status.mode
        self._current_mode_stream = self.streams[_MSG_CURRENT_MODE]

    # --- stream control ----------------------------------------------------------------------
    def set_interval(self, msg_id: int, interval_us: float, now_us: int) -> tuple[bool, str]:
        """SET_MESSAGE_INTERVAL: -1 disables, 0 restores the default, else the interval in us."""
        st = self.streams.get(int(msg_id))
        if st is None:
            return False, f"message {int(msg_id)} is not a stream of this firmware"
        if interval_us == -1:
            st.interval_us = 0
            self._active = None
            return True, ""
        if interval_us == 0:
            st.interval_us = DEFAULT_INTERVALS_US[st.name]
        elif interval_us < 10_000 or interval_us > 60_000_000 or not math.isfinite(interval_us):
            return False, f"interval {interval_us:g} us outside [10000, 60000000]"
        else:
            st.interval_us = int(interval_us)
        st.next_us = now_us
        self._active = None
        return True, ""

    def _mode_changed(self) -> bool:
        # a mode the last CURRENT_MODE did not report: due at once (unless the client stopped the stream)
        return self.status.mode != self._mode_reported and self._current_mode_stream.interval_us > 0

    #: the streams that send (interval > 0; HEARTBEAT has its own task), in registration order, and the
    #: earliest next_us among them; None: to be worked out again (set_interval changed a stream)
    _active: list | None = None
    _next_due_us: int | None = None

    def _active_streams(self) -> list:
        if self._active is None:
            self._active = [st for st in self.streams.values()
                            if st.interval_us > 0 and st.msg_id != _m.MAVLINK_MSG_ID_HEARTBEAT]
            self._next_due_us = min((st.next_us for st in self._active), default=1 << 62)
        return self._active

    def due(self, now_us: int) -> bool:
        """True if :meth:`run` at ``now_us`` would send at least one stream."""
        if self._mode_changed():
            return True
        self._active_streams()
        return self._next_due_us <= now_us

    def run(self, now_us: int) -> None:
        """The telemetry task: send every stream that is due (CURRENT_MODE also when the mode changed)."""
        if self._mode_changed():
            self._current_mode_stream.next_us = now_us     # its period counts from this one
        nxt = 1 << 62
        for st in self._active_streams():
            if st.next_us <= now_us:
                for msg in st.build(now_us):
                    self._send(msg)
                period = st.interval_us
                st.next_us = now_us + period if now_us - st.next_us >= period else st.next_us + period
            if st.next_us < nxt:
                nxt = st.next_us
        self._next_due_us = nxt     # the streams change only here and in set_interval: no scan per task

    def heartbeat(self, now_us: int) -> None:
        """The heartbeat task (1 Hz unless changed with SET_MESSAGE_INTERVAL)."""
        st = self.streams[_m.MAVLINK_MSG_ID_HEARTBEAT]
        if st.interval_us <= 0:
            return
        for msg in self._build_heartbeat(now_us):
            self._send(msg)

    def build(self, msg_id: int, now_us: int) -> list | None:
        """One message on request (REQUEST_MESSAGE), from the status as last published; None if there is none such.

        An empty list: the message exists here but has no content yet (no plant state, no home, no fix)."""
        if msg_id == _m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [self.autopilot_version()]
        if msg_id == _m.MAVLINK_MSG_ID_PROTOCOL_VERSION:
            return [self.protocol_version()]
        st = self.streams.get(msg_id)
        if st is None:
            return None
        return st.build(now_us)

    def for_table(self, msg, table: str):
        """``msg`` for a link of custom-mode convention ``table``: a HEARTBEAT of ours with its mode encoded.

        The heartbeat is built with the firmware's own mode number in ``custom_mode``; each link sends a copy
        carrying that mode as its clients read it (prunefc.conventions.custom_mode_of).  Other messages
        are the same on every link, but for CURRENT_MODE, whose custom modes are translated so too."""
        kind = msg.get_type()
        if kind == "CURRENT_MODE" and getattr(msg, "_fw_modes", False):
            # built with the firmware's own mode numbers, as the heartbeat is (the copy carries no mark: a
            # second translation cannot happen)
            return _m.MAVLink_current_mode_message(msg.standard_mode, custom_mode_of(msg.custom_mode, table),
                                                   custom_mode_of(msg.intended_custom_mode, table))
        if kind != "HEARTBEAT" or msg.autopilot != MAV_AUTOPILOT or msg.custom_mode not in MODE_NAMES:
            return msg
        base = msg.base_mode
        if msg.custom_mode in (MODE_TAKEOFF, MODE_LAND, MODE_RTL, MODE_MISSION):
            base |= _m.MAV_MODE_FLAG_AUTO_ENABLED
        return _m.MAVLink_heartbeat_message(msg.type, msg.autopilot, base, custom_mode_of(msg.custom_mode, table),
                                            msg.system_status, msg.mavlink_version)

    # --- builders ------------------------------------------------------------------------------
    def _build_heartbeat(self, now_us: int) -> list:
        st = self.status
        hb = self._hb
        base = _m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _m.MAV_MODE_FLAG_GUIDED_ENABLED | _m.MAV_MODE_FLAG_HIL_ENABLED \
            | _m.MAV_MODE_FLAG_STABILIZE_ENABLED
        if st.armed:
            base |= _m.MAV_MODE_FLAG_SAFETY_ARMED
        hb.base_mode = base
        hb.custom_mode = st.mode
        if not st.plant_alive:
            hb.system_status = _m.MAV_STATE_CRITICAL if st.armed else _m.MAV_STATE_UNINIT
        else:
            hb.system_status = _m.MAV_STATE_ACTIVE if st.armed else _m.MAV_STATE_STANDBY
        return [hb]

    def _comm_window(self) -> tuple[int, int]:
        """(good, dropped) frames on all links since the last SYS_STATUS; starts the next window."""
        st = self.status
        good0, bad0 = self._window_base
        self._window_base = (st.rx_frames, st.rx_dropped)
        return st.rx_frames - good0, st.rx_dropped - bad0

    def gps_healthy(self) -> bool:
        """A 3D fix (or better) received less than :data:`GPS_STALE_US` of plant time ago, from a live plant."""
        st = self.status
        f = st.gps_raw
        return (st.plant_alive and f is not None and f[11] >= _FIX_3D
                and 0 <= st.plant_time_us - f[0] < GPS_STALE_US)

    def sys_status_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health) as clients read them."""
        st = self.status
        present = _SENSORS | _GEOFENCE | _PREARM | (_GPS if st.gnss_used else 0)
        health = _SENSORS if st.plant_alive else 0
        if st.fence_ok:
            health |= _GEOFENCE
        if st.prearm_ok:
            health |= _PREARM
        if st.gnss_used and self.gps_healthy():
            health |= _GPS
        return present, present, health

    def _build_sys_status(self, now_us: int) -> list:
        st = self.status
        present, enabled, health = self.sys_status_bits()
        good, bad = self._comm_window()
        drop = int(round(10000.0 * bad / (good + bad))) if good + bad else 0
        errors = min(0xFFFF, st.rx_dropped)
        load = self._load()
        return [_m.MAVLink_sys_status_message(present, enabled, health, load, 0xFFFF, -1, -1, min(drop, 10000),
                                              errors, min(0xFFFF, st.deadline_misses),
                                              min(0xFFFF, st.overruns), min(0xFFFF, st.hil_disconnects),
                                              min(0xFFFF, st.signing_rejects))]

    def _build_extended_sys_state(self, now_us: int) -> list:
        return [_m.MAVLink_extended_sys_state_message(_m.MAV_VTOL_STATE_UNDEFINED, self.status.landed_state)]

    def _build_system_time(self, now_us: int) -> list:
        return [_m.MAVLink_system_time_message(self._wall.time_ns() // 1000, _ms(now_us))]

    def _build_attitude(self, now_us: int) -> list:
        st = self.status
        if not st.state_valid:
            return []
        a = self._att
        a.time_boot_ms = _ms(now_us)
        a.roll, a.pitch, a.yaw = euler_from_floats(*st.quat_list())
        a.rollspeed, a.pitchspeed, a.yawspeed = st.omega.tolist()
        return [a]

    def _build_attitude_quaternion(self, now_us: int) -> list:
        st = self.status
        if not st.state_valid:
            return []
        a = self._attq
        a.time_boot_ms = _ms(now_us)
        a.q1, a.q2, a.q3, a.q4 = st.quat_list()
        a.rollspeed, a.pitchspeed, a.yawspeed = st.omega.tolist()
        return [a]

    def _build_local_position_ned(self, now_us: int) -> list:
        st = self.status
        if not st.state_valid:
            return []
        p = self._lpos
        p.time_boot_ms = _ms(now_us)
        p.x, p.y, p.z = st.pos.tolist()
        p.vx, p.vy, p.vz = st.vel.tolist()
        return [p]

    def _build_position_target_local_ned(self, now_us: int) -> list:
        st = self.status
        if st.mode == MODE_ATTITUDE:
            # attitude mode: the GCS sees ATTITUDE_TARGET instead
            r, p, y, t = st.target_att
            q = quaternion_from_euler(r, p, y)
            thrust = t / st.max_thrust if st.max_thrust > 0 else 0.0
            return [_m.MAVLink_attitude_target_message(_ms(now_us), 0b00000111, q, 0.0, 0.0, 0.0, thrust)]
        m = self._ptgt
        m.time_boot_ms = _ms(now_us)
        # only position and yaw are controlled: velocity, acceleration and yaw rate are ignored
        m.type_mask = 0b0000101111111000
        m.x, m.y, m.z = st.target_pos
        m.yaw = st.target_yaw
        return [m]

    def _build_prunefc_deform_status(self, now_us: int) -> list:
        fw = self.status   # the firmware as published
        if not fw.state_valid:
            return []
        d = self._deform
        d.time_usec = now_us
        lc, fc = fw.length_cmd, fw.fold_cmd
        lm, fm = fw.arms.tolist(), fw.folds.tolist()
        d.length_cmd = list(lc)
        d.fold_cmd = list(fc)
        d.length_meas = lm
        d.fold_meas = fm
        d.min_singular = self._min_singular(fw.arms, fw.folds)
        flags = 0
        # plain floats: four-element numpy arithmetic cost more than the rest of the message
        if (any(abs(c - v) > _MOVING_LENGTH for c, v in zip(lc, lm))
                or any(abs(c - v) > _MOVING_FOLD for c, v in zip(fc, fm))):
            flags |= _m.PRUNEFC_DEFORM_FLAGS_MOVING
        if fw.deform_refused:
            flags |= _m.PRUNEFC_DEFORM_FLAGS_REFUSED
        if fw.flags & FLAG_SATURATED:
            flags |= _m.PRUNEFC_DEFORM_FLAGS_SATURATED
        d.flags = flags
        return [d]

    _singular_key: bytes | None = None
    _singular = math.nan

    def _min_singular(self, arms: np.ndarray, folds: np.ndarray) -> float:
        """The allocation's smallest singular value for these measured arms (an SVD: kept while they stay)."""
        key = arms.tobytes() + folds.tobytes()
        if key != self._singular_key:
            af = self._airframe
            try:
                value = min_singular_value(wrench_map_for(af, arms.astype(float), folds.astype(float)),
                                           af.arm_length_nominal)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                value = float("nan")
            self._singular_key, self._singular = key, value
        return self._singular

    def _build_prunefc_eso_state(self, now_us: int) -> list:
        st = self.status
        e = self._eso
        e.time_usec = now_us
        e.z1 = list(st.eso_z1)
        e.z2 = list(st.eso_z2)
        e.z3 = list(st.eso_z3)
        e.u = list(st.eso_u)
        return [e]

    def _build_estimator_status(self, now_us: int) -> list:
        st = self.status
        if not st.state_valid:
            return []
        vel, pos_h, pos_v, mag = st.est_ratios
        h_acc, v_acc = st.est_accuracy
        return [_m.MAVLink_estimator_status_message(now_us, st.est_flags & 0xFFFF, vel, pos_h, pos_v, mag, 0.0, 0.0,
                                                    h_acc, v_acc)]

    def _build_global_position_int(self, now_us: int) -> list:
        st = self.status
        if not st.state_valid:
            return []
        x, y, z = st.pos.tolist()
        vx, vy, vz = st.vel.tolist()
        if not math.isfinite(x + y + z + vx + vy + vz):
            return []
        lat, lon, alt = geodetic(x, y, z)
        yaw = euler_from_floats(*st.quat_list())[2]
        hdg = int(round(math.degrees(yaw) * 100.0)) % 36000 if math.isfinite(yaw) else 0xFFFF
        return [_m.MAVLink_global_position_int_message(
            _ms(now_us), _deg_e7(lat), _deg_e7(lon), _clip_i32(alt * 1000.0), _clip_i32((st.home[2] - z) * 1000.0),
            _clip_i16(vx * 100.0), _clip_i16(vy * 100.0), _clip_i16(vz * 100.0), hdg)]

    def _build_gps_raw_int(self, now_us: int) -> list:
        # the receiver's fix as the firmware got it (HIL_GPS wire fields): time, lat, lon, alt, eph, epv, vel,
        # vn, ve, vd, cog, fix_type, satellites, id, yaw
        f = self.status.gps_raw
        if f is None:
            return []
        # the sim's eph/epv are 1-sigma accuracies in cm: also given as h_acc/v_acc in mm
        return [_m.MAVLink_gps_raw_int_message(f[0], f[11], f[1], f[2], f[3], f[4], f[5], f[6], f[10], f[12],
                                               0, min(f[4] * 10, 0xFFFFFFFF), min(f[5] * 10, 0xFFFFFFFF), 0, 0,
                                               f[14])]

    def _build_home_position(self, now_us: int) -> list:
        st = self.status
        if not st.home_set:
            return []
        x, y, z = st.home
        lat, lon, alt = geodetic(x, y, z)
        return [_m.MAVLink_home_position_message(_deg_e7(lat), _deg_e7(lon), _clip_i32(alt * 1000.0), x, y, z,
                                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, now_us)]

    def _build_gps_global_origin(self, now_us: int) -> list:
        # the local frame's origin: the geodetic point both sides of the HIL link measure NED from
        lat, lon, alt = geodetic(0.0, 0.0, 0.0)
        return [_m.MAVLink_gps_global_origin_message(_deg_e7(lat), _deg_e7(lon), _clip_i32(alt * 1000.0), now_us)]

    def _build_mission_current(self, now_us: int) -> list:
        return [] if self.mission_current is None else [self.mission_current()]

    def _build_current_mode(self, now_us: int) -> list:
        # the firmware's mode numbers: each link's copy carries them in its convention (for_table)
        mode = self.status.mode
        intended = mode if self.intended_mode is None else self.intended_mode()
        if intended not in MODE_NAMES:
            intended = mode
        msg = _m.MAVLink_current_mode_message(MODE_STANDARD.get(mode, 0), mode, intended)
        msg._fw_modes = True
        self._mode_reported = mode
        return [msg]

    def _build_available_modes_monitor(self, now_us: int) -> list:
        return [_m.MAVLink_available_modes_monitor_message(MODES_SEQ)]

    def _build_prunefc_timing(self, now_us: int) -> list:
        out = []
        summaries = self._timing.summaries()
        for task_id, s in enumerate(summaries):
            out.append(_m.MAVLink_prunefc_timing_message(
                now_us, task_id, s.name.encode()[:16], s.period_us, s.exec_min_us, s.exec_p50_us, s.exec_p99_us,
                s.exec_max_us, s.runs & 0xFFFFFFFF, s.deadline_misses & 0xFFFFFFFF, s.overruns & 0xFFFFFFFF,
                s.load_percent, s.late_p50_us, s.late_p99_us, s.late_max_us))
        if self.mcu is not None:
            out.append(self._mcu_timing(now_us, len(summaries)))
        return out

    def _mcu_timing(self, now_us: int, task_id: int):
        """The processor in the loop as one more task, ``mcu``: the window's ticks in microseconds of the
        target's clock (cycles / clock), the ticks over the period since boot, the window's mean load."""
        backend = self.mcu
        c = self._mcu_timing_window.take(backend)
        us = 1e6 / backend.clock_hz
        period_us = int(round(backend.budget_cycles * us))
        self._mcu_misses += int(np.count_nonzero(c > backend.budget_cycles))
        if c.size:
            stats = (float(c.min()) * us, float(np.percentile(c, 50)) * us, float(np.percentile(c, 99)) * us,
                     float(c.max()) * us, 100.0 * float(c.mean()) / backend.budget_cycles)
        else:
            stats = (0.0, 0.0, 0.0, 0.0, 0.0)
        return _m.MAVLink_prunefc_timing_message(now_us, task_id, MCU_TASK_NAME, period_us, *stats[:4],
                                                 backend.ticks & 0xFFFFFFFF, self._mcu_misses & 0xFFFFFFFF, 0,
                                                 stats[4], 0.0, 0.0, 0.0)

    def _load(self) -> int:
        """SYS_STATUS.load: the MCU's cycles over its period when the processor is in the loop (the load the
        target would have), else the load task's host time over its period."""
        if self.mcu is not None:
            c = self._mcu_load_window.take(self.mcu)
            percent = 100.0 * float(c.mean()) / self.mcu.budget_cycles if c.size else 0.0
            return percent_to_sys_status_load(percent)
        timing = self._timing
        return percent_to_sys_status_load(timing.load_percent(timing.task(self._load_task)))

    # --- on request ----------------------------------------------------------------------------
    def autopilot_version(self):
        """AUTOPILOT_VERSION: what is implemented, the package version, a uid stable for this airframe and sysid.

        Declared: MAVLink 2; parameters as C-cast floats (an INT32 travels as the float of its value);
        offboard local-NED position and attitude targets; COMMAND_INT; MISSION_INT (the mission protocol with
        MISSION_ITEM_INT).  Not declared: MISSION_FLOAT (a legacy MISSION_REQUEST is answered with
        MISSION_ITEM_INT, as PX4 does), FTP (it is answered with a NAK), terrain, flight termination."""
        major, minor, patch = _version_numbers(PACKAGE_VERSION)
        sw = (major << 24) | (minor << 16) | (patch << 8) | 0xFF   # FIRMWARE_VERSION_TYPE_OFFICIAL
        return _m.MAVLink_autopilot_version_message(CAPABILITIES, sw, 0, 0, 0, list(b"prunefc\0"), [0] * 8, [0] * 8,
                                                    0, 0, vehicle_uid(self._airframe.name, self._sysid))

    @staticmethod
    def protocol_version():
        """PROTOCOL_VERSION: MAVLink 2 (the definitions' and library's hashes are not known here: zeros)."""
        return _m.MAVLink_protocol_version_message(MAVLINK_VERSION, MAVLINK_VERSION, MAVLINK_VERSION, [0] * 8, [0] * 8)


_MSG_CURRENT_MODE = _m.MAVLINK_MSG_ID_CURRENT_MODE

#: AVAILABLE_MODES_MONITOR.seq: the lists never change while the firmware runs, so neither does it; a byte of a
#: digest of both links' lists rather than a constant, so that a firmware with other modes (almost always) says
#: so to a ground station that kept the old list
MODES_SEQ = hashlib.sha256(repr((available_modes(TABLE_COPTER), available_modes(TABLE_PX4))).encode()).digest()[0]


def available_modes_messages(table: str, index: int = 0) -> list:
    """AVAILABLE_MODES of a link of custom-mode convention ``table``: mode ``index`` (1-based), or all for 0.

    An index beyond the list gives no message (the caller refuses the request)."""
    modes = available_modes(table)
    picked = range(1, len(modes) + 1) if index == 0 else [index] if 1 <= index <= len(modes) else []
    return [_m.MAVLink_available_modes_message(len(modes), i, modes[i - 1].standard_mode, modes[i - 1].custom_mode,
                                               modes[i - 1].properties, modes[i - 1].name.encode())
            for i in picked]


#: PRUNEFC_TIMING's task name for the processor in the loop's ticks (docs/pil.md)
MCU_TASK_NAME = b"mcu"


class _TickWindow:
    """The ticks of the processor in the loop not yet reported by one stream (each stream its own window)."""

    def __init__(self) -> None:
        self._seen = 0

    def take(self, backend) -> np.ndarray:
        c = backend.cycles_since(self._seen)
        self._seen += len(c)
        return c


#: AUTOPILOT_VERSION.capabilities: only what the firmware does (see Telemetry.autopilot_version)
CAPABILITIES = (_m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | _m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | _m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | _m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | _m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | _m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | _m.MAV_PROTOCOL_CAPABILITY_MISSION_INT)


def _package_version() -> str:
    """The installed package's version (its metadata: ``prunefc.__version__`` is shadowed by the test tree's
    ``tests/prunefc`` namespace when the tests run)."""
    try:
        from importlib.metadata import version
        return version("prunefc")
    except Exception:  # noqa: BLE001 - not installed: a source tree on sys.path
        return "0.0.0"


PACKAGE_VERSION = _package_version()


def _version_numbers(text: str) -> tuple[int, int, int]:
    """(major, minor, patch) of a version string; a non-numeric part reads 0."""
    parts = [int(p) if p.isdigit() else 0 for p in text.split(".")[:3]]
    return tuple(parts + [0] * (3 - len(parts)))[:3]


def vehicle_uid(airframe: str, sysid: int) -> int:
    """A 64-bit uid that is the same on every run of this airframe and system id (ground stations key on it)."""
    digest = hashlib.sha256(f"prunefc/{airframe}/{int(sysid)}".encode()).digest()
    return int.from_bytes(digest[:8], "little") or 1


def _deg_e7(deg: float) -> int:
    return _clip_i32(deg * 1e7)


def _clip_i32(v: float) -> int:
    return max(-0x7FFFFFFF, min(0x7FFFFFFF, int(round(v))))


def _clip_i16(v: float) -> int:
    return max(-0x7FFF, min(0x7FFF, int(round(v))))
