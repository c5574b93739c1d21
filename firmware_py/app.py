"""The firmware process: FlightCore inside a fixed-rate scheduler, wired to its MAVLink links.

Tasks (docs/mavlink.md, "Scheduler"):

========== ============ ==========================================================
task       period       job
========== ============ ==========================================================
control    1 ms         latest plant state -> ``FlightCore.tick`` -> actuator frames
telemetry  10 ms        send due telemetry streams (ATTITUDE 50 Hz, ...)
heartbeat  1 s          ``HEARTBEAT``
hil_rx     on arrival   read and scan the HIL link (accounted, not periodic)
hil_tx     per tick     write the tick's actuator frames (accounted apart from control)
gcs        on arrival   GCS messages: commands, parameters, setpoints (accounted)
========== ============ ==========================================================

**State source**: by default (``estimated``) the firmware flies on its sensors:
``HIL_SENSOR`` (IMU every tick, magnetometer and barometer when they sampled),
``HIL_GPS`` and ``PRUNEFC_HIL_ENCODERS`` go through the drivers
(:mod:`firmware_py.sensing`) into the onboard estimator, and the controller
runs on its estimate.  ``truth`` (the documented comparison mode) flies on the
plant's state from ``HIL_STATE_QUATERNION`` + ``PRUNEFC_HIL_STATE`` instead.

**Lockstep** (default): the clock is the plant's ``time_usec``; each complete
tick of plant frames (the encoders frame that ends the sensor readings of one
time; with the truth source, ``HIL_STATE_QUATERNION`` + ``PRUNEFC_HIL_STATE``
of one time) releases exactly one control tick, whose actuator frames let the plant step;
then the periodic tasks due at that time run.  GCS messages are served
whenever they arrive, also while the plant holds, so a command acknowledged
while the plant waits takes effect at the next tick.  **Real time**: the
clock is the monotonic wall clock and every task, control included, is
released by it; control uses the latest plant state.

Whenever the plant is silent (not connected, or no state for 1 s of wall
time) the firmware keeps a wall-clock heartbeat and ``SYS_STATUS`` going so a
GCS sees it, with ``system_status`` saying the state is missing.

Telemetry is built only from the status the firmware publishes
(:mod:`firmware_py.status`: the flight fields every control tick, all of it
before telemetry goes out); the GCS handler acts through
:class:`firmware_py.commands.FirmwarePort`.
"""
from __future__ import annotations

import math
import select
import sys
import threading
from dataclasses import dataclass, field

from prunefc import hilcodec, rtgc
from prunefc.airframe import Airframe, load_airframe
from prunefc.conventions import TABLE_COPTER, TABLE_PX4
from prunefc.dialect import mavlink
from prunefc.mavwire import payload_of
from prunefc.tlog import LOCKSTEP_EPOCH_USEC, TlogWriter
from prunefc.wallclock import SYSTEM, WallClock

from . import vehicle as V
from .clock import HilClock, MonotonicClock
from .commands import SEV_ERROR, SEV_INFO, SEV_WARNING, GcsHandler
from .links import MUTE_PLANT_S, GcsLink, HilLink, SigningTimestampStore
from .notices import RepeatLimiter
from .paramstore import ParamStore
from .scheduler import Scheduler
from .sensing import make_sensor_input
from .status import MEASURED_LAYOUT, FirmwareStatus, measured_views, new_measured
from .telemetry import Telemetry

_m = mavlink()
_HIL_DISARMED = _m.MAV_MODE_FLAG_HIL_ENABLED
_HIL_ARMED = _m.MAV_MODE_FLAG_HIL_ENABLED | _m.MAV_MODE_FLAG_SAFETY_ARMED

MSG_HIL_STATE_QUATERNION = _m.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
MSG_PRUNEFC_HIL_STATE = _m.MAVLINK_MSG_ID_PRUNEFC_HIL_STATE
MSG_PRUNEFC_HIL_ENCODERS = _m.MAVLINK_MSG_ID_PRUNEFC_HIL_ENCODERS
MSG_HIL_GPS = _m.MAVLINK_MSG_ID_HIL_GPS

#: what the controller flies on: the onboard estimate from the sensors, or the plant's true state
STATE_SOURCES = ("estimated", "truth")

#: wall seconds without a plant state after which the plant counts as silent
PLANT_SILENT_S = 1.0
#: PARAM_VALUE frames sent per main-loop pass while a list is being streamed
PARAM_BURST = 16
#: GCS datagrams served per main-loop pass (the rest wait in the socket buffer), so that a flood
#: cannot hold the control task back: in real time each pass must fit well inside one period
GCS_BURST_LOCKSTEP = 64
GCS_BURST_REALTIME = 8


@dataclass
class FirmwareConfig:
    """Everything the command line sets (firmware_py.cli maps options onto this)."""

    hil_host: str = "127.0.0.1"
    hil_port: int = 4560
    lockstep: bool = True
    gcs_port: int = 18570
    gcs_remote: tuple[str, int] | None = ("127.0.0.1", 14550)
    api_port: int = 14580
    api_remote: tuple[str, int] | None = ("127.0.0.1", 14540)
    bind_host: str = "127.0.0.1"
    param_file: str | None = None
    airframe: str = "paper"
    controller: str | None = None     # None: FC_CONTROLLER from the store (default adrc)
    kernels: str | None = None        # None: FC_KERNELS from the store (default float32)
    tlog: str | None = None
    tlog_hil: bool = True
    sysid: int = 1
    compid: int = 1
    spin_us: int = 200                # real time: busy-wait this close to a release
    quiet: bool = False
    state_source: str = "estimated"
    # MAVLink 2 signing on the GCS links (the loopback HIL link stays unsigned); never in a repr or a log
    signing_key: bytes | None = field(default=None, repr=False)
    # where the signing timestamp is reserved across restarts (None: next to the param store, FILE.sigts)
    signing_ts_file: str | None = None


# the estimator's output struct starts with pos, vel, quat, omega; the measured vector must too
assert [MEASURED_LAYOUT[k] for k in ("pos", "vel", "quat", "omega")] == [(0, 3), (3, 6), (6, 10), (10, 13)]


class MeasuredState:
    """The latest plant state as received: one float32 vector (reused), its parts as views."""

    def __init__(self) -> None:
        # one vector, so that publishing the status copies the whole state in one step
        self.vector = new_measured()
        views = measured_views(self.vector)
        self.pos, self.vel, self.quat = views["pos"], views["vel"], views["quat"]
        self.omega, self.arms, self.folds = views["omega"], views["arms"], views["folds"]
        self.navigation = self.vector[0:13]      # pos, vel, quat, omega: the estimator output's order
        self.t_quat = -1
        self.t_state = -1
        self.sensors = make_sensor_input()
        self.time_usec = -1        # time of the last complete state
        self.ticked_usec = -1      # time of the last state a control tick used
        self.valid = False
        self.wall = 0.0            # monotonic time the last complete state arrived


class _TlogStamper:
    """Stamps tlog records with the firmware clock in lockstep (epoch + HIL time), wall time otherwise."""

    def __init__(self, writer, fw: "Firmware") -> None:
        self.writer = writer
        self.fw = fw

    def _stamp(self):
        if self.fw.config.lockstep:
            return LOCKSTEP_EPOCH_USEC + self.fw.now_us()
        return None

    def write(self, frame: bytes) -> None:
        self.writer.write(frame, self._stamp())

    def write_many(self, frames: bytes) -> None:
        self.writer.write_many(frames, self._stamp())


class Firmware:
    """One firmware instance: core, vehicle logic, parameters, scheduler, links."""

    def __init__(self, config: FirmwareConfig, core=None, airframe: Airframe | None = None,
                 wall: WallClock = SYSTEM) -> None:
        if config.state_source not in STATE_SOURCES:
            raise ValueError(f"state source must be one of {STATE_SOURCES}, got {config.state_source!r}")
        self.config = config
        self._on_sensors = config.state_source == "estimated"
        #: every wall-time reading of the firmware and its links (tests inject a ManualClock)
        self.wall = wall
        self.sysid = int(config.sysid)
        self.compid = int(config.compid)
        self.airframe = airframe or load_airframe(config.airframe)
        self.notices: list[tuple[int, str]] = []      # boot messages, re-sent to each new GCS peer
        if core is None:
            from .core import FlightCore
            core = FlightCore(self.airframe, controller=config.controller or "adrc",
                              kernels=config.kernels or "float32")
        self.core = core
        self.vehicle = V.Vehicle(core, self.airframe, wall)
        self.params = self._build_params(config.param_file)
        self._apply_cli_overrides()
        self.state = MeasuredState()
        if self._on_sensors:      # the drivers write into the estimator's own input struct: no copy a tick
            self.state.sensors.bind(core.estimator.sens)
            # and the control task's body runs in C where the kernels allow (FlightCore.bind_flight_tick)
            core.bind_flight_tick(self.state.vector, self.state.sensors.enc_lengths, self.state.sensors.enc_folds)
        self.clock = HilClock() if config.lockstep else MonotonicClock(wall)
        self.scheduler = Scheduler(wall)
        #: what the firmware reports, overwritten in place by the publishers below; telemetry reads only this
        self.status = FirmwareStatus(max_thrust=self.vehicle.max_thrust())
        # byte views for the per-tick copy of the plant state: a tenth of the cost of numpy's slice assignment
        self._measured_from = memoryview(self.state.vector).cast("B")
        self._measured_to = memoryview(self.status.measured).cast("B")
        self.telemetry = Telemetry(self.status, self.broadcast, self.airframe, self.scheduler, self.sysid, wall)
        # the processor in the loop, if the core flies one: its cycles are the load SYS_STATUS reports
        self.telemetry.mcu = getattr(self.core, "kernel_backend", None)
        self.handler = GcsHandler(self, wall)
        self.telemetry.mission_current = self.handler.mission_current_message
        # CURRENT_MODE is streamed by telemetry; the mode the user asked for is known to the command handler
        self.telemetry.intended_mode = self.handler.intended_mode
        #: identical warnings at most once per interval per link (and on stderr), repeats counted
        self.repeats = RepeatLimiter(wall)
        self._tlog_writer = None
        tlog = None
        if config.tlog:
            self._tlog_writer = TlogWriter(config.tlog, wall=wall)
            tlog = _TlogStamper(self._tlog_writer, self)
        self.gcs_links: list[GcsLink] = [
            GcsLink("gcs", config.gcs_port, config.gcs_remote, self.sysid, self.compid, config.bind_host, tlog, wall),
            GcsLink("api", config.api_port, config.api_remote, self.sysid, self.compid, config.bind_host, tlog, wall),
        ]
        # no one HEARTBEAT names the mode in both MAVProxy and MAVSDK (docs/ground-stations.md): the GCS link,
        # where MAVProxy and QGroundControl listen, speaks ArduCopter's mode numbers; the API link PX4's
        self.gcs_links[0].mode_table = TABLE_COPTER
        self.gcs_links[1].mode_table = TABLE_PX4
        self.signing_timestamps: SigningTimestampStore | None = None
        if config.signing_key is not None:
            ts_path = config.signing_ts_file or (config.param_file + ".sigts" if config.param_file else None)
            self.signing_timestamps = SigningTimestampStore(ts_path, wall=wall)
            start = self.signing_timestamps.start()
            for link_id, lk in enumerate(self.gcs_links):
                lk.enable_signing(config.signing_key, link_id, self.signing_timestamps, start)
            if self.signing_timestamps.error:
                self.notices.append((SEV_ERROR, self.signing_timestamps.error))
        self.hil = HilLink(config.hil_host, config.hil_port, self.sysid, self.compid,
                           tlog=tlog if config.tlog_hil else None, wall=wall, truth=not self._on_sensors)
        self._peers: dict[str, tuple[str, int] | None] = {lk.name: None for lk in self.gcs_links}
        self._param_queue: list[tuple[GcsLink, int]] = []
        self._rx: list = []
        self._hil_rx: list = []
        self._controls_flags = 1 if config.lockstep else 0
        self._speed_max = float(self.airframe.speed_max)
        self._last_out = None
        self._pending_tx: bytes | None = None
        self._nonfinite_reported = False
        self._plant_was_alive = False
        self._wall_hb_next = 0.0
        self._stop = threading.Event()
        self.internal_errors = 0
        # tasks
        self.t_control = self.scheduler.add("control", 1000, self._control_task, priority=0)
        self.t_telemetry = self.scheduler.add("telemetry", 10_000, self._telemetry_task, priority=5)
        self.t_heartbeat = self.scheduler.add("heartbeat", 1_000_000, self.telemetry.heartbeat, priority=4)
        self.t_hil_rx = self.scheduler.add("hil_rx", 1000, self._noop, priority=90)
        self.t_gcs = self.scheduler.add("gcs", 10_000, self._noop, priority=91)
        self.t_hil_tx = self.scheduler.add("hil_tx", 1000, self._noop, priority=92)
        self.t_hil_tx.enabled = False
        self.t_hil_rx.enabled = False   # event-driven: accounted through run_event
        self.t_gcs.enabled = False
        self._publish(0)

    # --- parameters ----------------------------------------------------------------------------------
    def _build_params(self, path) -> ParamStore:
        from . import params as P
        store = ParamStore(path)
        core = self.core
        for name, row in P.PARAMS.items():
            store.add(row, (lambda n=name: core.get_param(n)), (lambda v, n=name: bool(core.set_param(n, v))))
        veh = self.vehicle
        for name, row in V.FIRMWARE_PARAMS.items():
            store.add(row, (lambda n=name: veh.get_param(n)), (lambda v, n=name: veh.set_param(n, v)))
        try:
            msgs = store.load()
        except Exception as exc:  # noqa: BLE001 - a store must never stop the firmware
            msgs = [f"param store unreadable, defaults loaded: {exc}"]
        for text in msgs:
            self.notices.append((SEV_ERROR if "corrupt" in text or "unreadable" in text else SEV_WARNING, text))
        return store

    def _apply_cli_overrides(self) -> None:
        from .core import CONTROLLERS, KERNELS
        if self.config.controller is not None:
            ok, reason = self.params.set("FC_CONTROLLER", CONTROLLERS.index(self.config.controller), persist=False)
            if not ok:
                self.notices.append((SEV_ERROR, reason))
        if self.config.kernels is not None:
            ok, reason = self.params.set("FC_KERNELS", KERNELS.index(self.config.kernels), persist=False)
            if not ok:
                self.notices.append((SEV_ERROR, reason))

    def set_param(self, name: str, value: float) -> tuple[bool, str]:
        """PARAM_SET: validated, refused in flight for the controller choice, persisted."""
        if name in ("FC_CONTROLLER", "FC_KERNELS") and self.vehicle.armed and not self.vehicle.on_ground():
            return False, f"{name}: the controller can change only on the ground"
        old = self.params.get(name)
        try:
            return self.params.set(name, value)
        except Exception as exc:  # noqa: BLE001 - e.g. a kernel build that is not compiled
            try:
                self.params.set(name, old, persist=False)
            except Exception:  # noqa: BLE001
                pass
            return False, f"{name}: {exc}"

    def set_controller(self, controller: float, kernels: float) -> V.Outcome:
        """MAV_CMD_PRUNEFC_SET_CONTROLLER: law 0/1/2, kernels 0/1 or -1 unchanged."""
        if not math.isfinite(controller) or controller not in (0.0, 1.0, 2.0):
            return V.Outcome(V.DENIED, f"set controller: {controller:g} is not 0 (ADRC), 1 (PID) or 2 (LQR)")
        if not math.isfinite(kernels) or kernels not in (-1.0, 0.0, 1.0):
            return V.Outcome(V.DENIED, f"set controller: kernels {kernels:g} is not -1, 0 or 1")
        if self.vehicle.armed and not self.vehicle.on_ground():
            return V.Outcome(V.TEMPORARILY_REJECTED, "set controller: only on the ground")
        changes = [("FC_CONTROLLER", controller)] + ([("FC_KERNELS", kernels)] if kernels >= 0 else [])
        before = {n: self.params.get(n) for n, _ in changes}
        for name, value in changes:
            ok, reason = self.set_param(name, value)
            if not ok:
                for n, v in before.items():
                    try:
                        self.params.set(n, v)
                    except Exception:  # noqa: BLE001
                        pass
                return V.Outcome(V.FAILED, f"set controller failed: {reason}")
        for name, _ in changes:
            self.broadcast(self.handler.param_value(name))
        return V.Outcome(V.ACCEPTED)

    def queue_param_list(self, link: GcsLink) -> None:
        """PARAM_REQUEST_LIST: stream every PARAM_VALUE to ``link`` in bursts."""
        self._param_queue = [(lk, i) for lk, i in self._param_queue if lk is not link]
        self._param_queue.extend((link, i) for i in range(len(self.params)))

    def _param_burst(self) -> None:
        n = min(PARAM_BURST, len(self._param_queue))
        for link, i in self._param_queue[:n]:
            link.send(self.handler.param_value(self.params.name_at(i)))
        del self._param_queue[:n]

    # --- outputs -------------------------------------------------------------------------------------
    def broadcast(self, msg) -> None:
        """Send ``msg`` on every GCS link (as each link speaks it: :meth:`for_link`)."""
        payload = None
        for link in self.gcs_links:
            m = self.for_link(link, msg)
            if m is msg and not link.signed:
                # the same fields on every unsigned link: packed once, framed with each link's sequence
                if payload is None:
                    payload = payload_of(msg)
                link.send(msg, payload)
            else:
                link.send(m)

    def for_link(self, link: GcsLink, msg):
        """``msg`` as ``link`` speaks it: a HEARTBEAT's mode in the link's custom-mode convention."""
        return self.telemetry.for_table(msg, link.mode_table)

    def broadcast_message(self, msg_id: int) -> None:
        """Build message ``msg_id`` now and send it on every GCS link (nothing if it has no content yet)."""
        for msg in self.request(msg_id) or []:
            self.broadcast(msg)

    def statustext(self, text: str, severity: int = SEV_INFO, link=None) -> None:
        """STATUSTEXT to every GCS (chunked at 50 characters, MAVLink 2 ``id``/``chunk_seq``), and to stderr.

        A warning (or worse) that a channel carried less than ``notices.REPEAT_INTERVAL_S`` ago is
        left out there and counted; the next one that goes out says how many were left out."""
        if severity > SEV_WARNING:
            self._log(text)
            for msg in self._statustext_msgs(text, severity):
                self.broadcast(msg)
            return
        shown = self.repeats.admit("stderr", text)
        if shown is not None:
            self._log(shown)
        for lk in self.gcs_links:
            shown = self.repeats.admit(lk.name, text)
            if shown is not None:
                for msg in self._statustext_msgs(shown, severity):
                    lk.send(msg)

    def _statustext_msgs(self, text: str, severity: int) -> list:
        """The STATUSTEXT message(s) of ``text``: one, or chunks of 50 bytes sharing a non-zero ``id``."""
        # ASCII: pymavlink (and so MAVProxy) decodes the char field as ASCII, and a 50-byte cut can then
        # never split a character
        data = text.encode("ascii", "replace")
        chunks = [data[i:i + 50] for i in range(0, max(1, len(data)), 50)]
        msg_id = 0
        if len(chunks) > 1:
            self._st_id = (getattr(self, "_st_id", 0) % 0xFFFF) + 1
            msg_id = self._st_id
            if len(chunks[-1]) == 50:
                chunks.append(b"")
        return [_m.MAVLink_statustext_message(severity, chunk, msg_id, seq) for seq, chunk in enumerate(chunks)]

    def _log(self, text: str) -> None:
        if not self.config.quiet:
            print(f"[firmware {self.now_us() / 1e6:9.3f}] {text}", file=sys.stderr, flush=True)

    # --- what the GCS handler may ask (firmware_py.commands.FirmwarePort) ------------------------------
    def now_us(self) -> int:
        """The firmware clock (HIL time in lockstep)."""
        return self.clock.now_us()

    def set_interval(self, msg_id: int, interval_us: float) -> tuple[bool, str]:
        """SET_MESSAGE_INTERVAL of one telemetry stream, from now."""
        return self.telemetry.set_interval(msg_id, interval_us, self.now_us())

    def request(self, msg_id: int) -> list | None:
        """Message ``msg_id`` built now, from a freshly published status (None if the firmware has none such)."""
        now = self.now_us()
        self._publish(now)
        return self.telemetry.build(msg_id, now)

    def signing_rejects(self) -> int:
        """GCS frames refused for a missing, wrong or replayed signature, counted now."""
        return sum(lk.signing_rejects for lk in self.gcs_links)

    # --- the status snapshot (firmware_py.status) ----------------------------------------------------
    def _plant_alive(self, wall_s: float) -> bool:
        """True while the HIL link delivers states (the last one less than 1 s of wall time before ``wall_s``)."""
        return self.hil.connected and self.state.valid and wall_s - self.state.wall < PLANT_SILENT_S

    def _publish_tick(self, now_us: int, wall_s: float) -> None:
        """Refresh the status's flight fields as of ``now_us`` (``wall_s`` on the wall clock); no allocation."""
        st, veh = self.status, self.vehicle
        st.time_us = now_us
        st.plant_alive = self._plant_alive(wall_s)
        st.state_valid = self.state.valid
        st.armed = veh.armed
        st.mode = veh.mode
        st.landed_state = veh.landed_state
        st.target_pos = veh.target_pos
        st.target_yaw = veh.target_yaw
        st.target_att = veh.target_att
        st.deform_refused = veh.deform_refused
        out = self._last_out
        st.flags = int(out.flags) if out is not None else 0
        self._measured_to[:] = self._measured_from

    def _publish(self, now_us: int) -> None:
        """Refresh every field of the status (before telemetry is built from it)."""
        self._publish_tick(now_us, self.wall.monotonic())
        st, core = self.status, self.core
        lc, fc = core.deform_command()
        st.length_cmd, st.fold_cmd = tuple(lc.tolist()), tuple(fc.tolist())
        z1, z2, z3, u = core.eso_state()
        st.eso_z1, st.eso_z2, st.eso_z3, st.eso_u = tuple(z1.tolist()), tuple(z2.tolist()), tuple(z3.tolist()), \
            tuple(u.tolist())
        frames = dropped = 0
        for lk in (*self.gcs_links, self.hil):
            frames += lk.counters.rx_frames
            dropped += lk.counters.rx_dropped
        st.rx_frames, st.rx_dropped = frames, dropped
        stats = self.t_control.stats
        st.deadline_misses = stats.deadline_misses
        st.overruns = stats.overruns
        st.signing_rejects = self.signing_rejects()
        st.hil_disconnects = self.hil.disconnects
        if self._on_sensors:
            st.est_flags, st.est_ratios, st.est_accuracy = core.estimator.report()
        veh = self.vehicle
        st.plant_time_us = self.state.time_usec
        st.home, st.home_set = veh.home, veh.home_set
        st.gps_raw = self.state.sensors.gps_raw
        st.gnss_used = self._on_sensors
        st.fence_ok = veh.fence_healthy()
        st.prearm_ok = veh.arm_ready() and st.plant_alive and not self._est_failed

    # --- tasks ---------------------------------------------------------------------------------------
    @staticmethod
    def _noop(now_us: int) -> None:
        return None

    def _control_task(self, now_us: int) -> None:
        """One control tick, then the status's flight fields are published (also when the tick had no state)."""
        self._control_step(now_us)
        # a lockstep tick runs as its state arrives, so that arrival is its wall time (clock reads are not free)
        self._publish_tick(now_us, self.state.wall if self.config.lockstep else self.wall.monotonic())

    def _control_step(self, now_us: int) -> None:
        """Control on the latest complete plant state; queues the actuator frames."""
        s = self.state
        if not s.valid:
            return
        if self.config.lockstep:
            if s.ticked_usec == s.time_usec:
                return
        elif self.wall.monotonic() - s.wall > 0.1:
            return   # real time: a state this old is no basis for a command (the plant stops the motors)
        t = s.time_usec
        s.ticked_usec = t
        if self._on_sensors and self.core.flight_tick is not None:
            self._control_step_c(now_us, t)
            return
        if self._on_sensors:
            sens = s.sensors
            est = self.core.estimate(t, sens)
            # what the firmware believes is what it reports (telemetry reads the measured vector); the
            # vector's pos, vel, quat, omega are laid out as the estimator's output: one copy
            s.navigation[:] = est.navigation
            s.arms[:] = sens.enc_lengths
            s.folds[:] = sens.enc_folds
            self._check_estimator(est)
        pos, vel, quat, omega, arms, folds = hilcodec.measurement_from_plant(s.pos, s.vel, s.quat, s.omega,
                                                                             s.arms, s.folds)
        veh = self.vehicle
        # the vehicle logic runs on firmware time (the core's filters on the plant's own time stamps)
        veh.observe(now_us, pos, vel, quat, arms, folds)
        if not veh.state_finite:
            self._nonfinite_tick()
            return
        self._nonfinite_reported = False
        out = self.core.tick(t, pos, vel, quat, omega, arms, folds)
        self._last_out = out
        self._queue_actuators(t, out, hilcodec.rotor_controls(out.rotor_speed_cmd, self._speed_max))

    def _control_step_c(self, now_us: int, t: int) -> None:
        """:meth:`_control_step` on the sensors through the core's C body (``FlightCore.flight_tick``): the
        same estimate, vehicle logic, control tick and frames, without the Python between the kernels."""
        core, veh, s = self.core, self.vehicle, self.state
        ft = core.flight_tick
        vals = core.fast_estimate(t, s.sensors)      # the estimate is in the measured vector now
        if not ft.healthy or self._est_failed:
            self._check_estimator(core.estimator)
        veh.observe_flat(now_us, vals, s.arms, s.folds)
        if not veh.state_finite:
            self._nonfinite_tick()
            return
        self._nonfinite_reported = False
        out = self._last_out = core.fast_tick()
        if ft is not self._packer_for:
            self._packer_for = ft
            self._pack_actuators = self.hil.actuator_packer(out.arm_length_cmd, out.fold_cmd, ft.controls)
        pack = self._pack_actuators
        if pack is not None:
            self._pending_tx = pack(t, self._controls_flags, self._hil_mode())
        else:
            self._pending_tx = self.hil.actuator_frames(t, out.arm_length_cmd, out.fold_cmd, ft.controls,
                                                        self._hil_mode(), self._controls_flags)
        if veh.events or veh.mission_reached or veh.mission_current_changed or veh.home_changes != self._home_reported:
            self._vehicle_news()

    _packer_for = None        # the FlightTick whose output arrays the actuator packer is bound to
    _pack_actuators = None

    def _hil_mode(self) -> int:
        """HIL_ACTUATOR_CONTROLS.mode: HIL enabled, and armed when the vehicle is."""
        return _HIL_ARMED if self.vehicle.armed else _HIL_DISARMED

    def _nonfinite_tick(self) -> None:
        """A tick whose state is not finite: said once; the last command is sent again (rotors stopped if
        the failsafe disarmed), unless there is none yet."""
        if not self._nonfinite_reported:
            self._nonfinite_reported = True
            what = "state estimate" if self._on_sensors else "plant state"
            self.statustext(f"{what} not finite: not fed to the controller", SEV_ERROR)
        out = self._last_out
        if out is None:
            return
        if not self.vehicle.armed:
            # disarmed by the failsafe: rotors stop, arms keep their commands
            out.rotor_speed_cmd[:] = 0.0
        self._queue_actuators(self.state.time_usec, out, hilcodec.rotor_controls(out.rotor_speed_cmd,
                                                                                 self._speed_max))

    def _queue_actuators(self, t: int, out, controls) -> None:
        """The tick's two actuator frames for the HIL link, and the vehicle's news for the ground stations."""
        # sent by _flush_hil_tx right after this task: the socket write (and the plant it wakes up)
        # is the link's time, not the control law's
        self._pending_tx = self.hil.actuator_frames(t, out.arm_length_cmd, out.fold_cmd, controls, self._hil_mode(),
                                                    self._controls_flags)
        self._vehicle_news()

    def _vehicle_news(self) -> None:
        """What the vehicle logic said this tick, to the ground stations: notices, mission progress, a new home."""
        veh = self.vehicle
        if veh.events:
            for text in veh.events:
                self.statustext(text, SEV_INFO)
            veh.events.clear()
        if veh.mission_reached:
            for seq in veh.mission_reached:
                self.broadcast(_m.MAVLink_mission_item_reached_message(seq))
            veh.mission_reached.clear()
        if veh.mission_current_changed:
            veh.mission_current_changed = False
            self.broadcast(self.handler.mission_current_message())
        if veh.home_changes != self._home_reported:
            # a new home (the first state, an arm): every GCS hears it at once, as from a DO_SET_HOME
            self._home_reported = veh.home_changes
            self.broadcast_message(_m.MAVLINK_MSG_ID_HOME_POSITION)

    def _check_estimator(self, est) -> None:
        """A diverged estimate triggers the vehicle's failsafe, said once; a recovery is said too."""
        veh = self.vehicle
        if not est.healthy:
            if not self._est_failed:
                self._est_failed = True
                self.statustext("estimator diverged: its estimate is no basis for control", SEV_ERROR)
            veh.estimator_failed("diverged", self.clock.now_us())
        elif self._est_failed:
            self._est_failed = False
            veh.estimator_recovered()
            self.statustext("estimator healthy again", SEV_INFO)

    _est_failed = False
    _home_reported = 0

    def _telemetry_task(self, now_us: int) -> None:
        """Publish the whole status, then send the telemetry streams that are due (if any is), one datagram
        per link and target where they fit (GcsLink.hold)."""
        if self.telemetry.due(now_us):
            self._publish(now_us)
            links = self.gcs_links
            for lk in links:
                lk.hold()
            try:
                self.telemetry.run(now_us)
            finally:
                for lk in links:
                    lk.release()

    def _flush_hil_tx(self, now_us: int) -> None:
        """Send the actuator frames of the tick that just ran (accounted as the ``hil_tx`` event task)."""
        if self._pending_tx is not None:
            self.scheduler.run_event(self.t_hil_tx, now_us, self._send_pending)

    def _send_pending(self, _now: int) -> None:
        frames, self._pending_tx = self._pending_tx, None
        self.hil.send_bytes(frames)

    def _on_hil_messages(self) -> None:
        """Apply what the HIL link delivered; in lockstep each complete state runs one tick."""
        s = self.state
        lockstep = self.config.lockstep
        on_sensors = self._on_sensors
        sens = s.sensors
        for msgid, f in self._hil_rx:
            if on_sensors:
                if msgid != MSG_PRUNEFC_HIL_ENCODERS:
                    sens.feed(msgid, f)
                    continue
                sens.on_encoders(f)
                t_new = sens.complete_time
            elif msgid == MSG_HIL_STATE_QUATERNION:
                s.t_quat = f[0]
                s.quat[:] = f[1:5]
                s.omega[:] = f[5:8]
                t_new = s.t_quat if s.t_quat == s.t_state else -1
            elif msgid == MSG_HIL_GPS:
                s.sensors.gps_raw = f     # flown on the truth, the receiver's fix is still reported (GPS_RAW_INT)
                continue
            elif msgid == MSG_PRUNEFC_HIL_STATE:
                s.t_state = f[0]
                s.pos[:] = f[1:4]
                s.vel[:] = f[4:7]
                if math.isfinite(sum(f[7:15])):      # a NaN arm reading is refused, as the encoder driver does
                    s.arms[:] = f[7:11]
                    s.folds[:] = f[11:15]
                t_new = s.t_quat if s.t_quat == s.t_state else -1
            else:
                continue
            if t_new >= 0 and t_new != s.time_usec:
                if on_sensors and t_new < s.time_usec:
                    # a restarted plant: what the estimator knew is of another flight; re-align on this tick
                    self.core.estimator.reset()
                    self.statustext("estimator reset: the plant restarted", SEV_WARNING)
                s.time_usec = t_new
                s.valid = True
                s.wall = self.wall.monotonic()
                if not self._plant_was_alive:
                    self._plant_was_alive = True
                    self.statustext(f"plant connected, time {s.time_usec / 1e6:.3f} s", SEV_INFO)
                if lockstep:
                    if not self.clock.set(s.time_usec):
                        self.statustext("plant time went backwards: plant restarted", SEV_WARNING)
                    now = self.clock.now_us()
                    self.scheduler.run_task(self.t_control, now)
                    self._flush_hil_tx(now)
                    self.scheduler.run_due(now, skip=self.t_control)
        self._hil_rx.clear()

    def _service_gcs(self, link: GcsLink) -> None:
        rx = self._rx
        link.poll(rx, GCS_BURST_LOCKSTEP if self.config.lockstep else GCS_BURST_REALTIME)
        if link.peer != self._peers[link.name]:
            self._peers[link.name] = link.peer
            for level, text in self.notices:   # a new GCS hears the boot messages too (chunked as one text)
                for msg in self._statustext_msgs(text, level):
                    link.send(msg)
        for msg in rx:
            try:
                self.handler.handle(link, msg)
            except Exception as exc:  # noqa: BLE001 - a message must never stop the firmware
                link.counters.rx_dropped += 1
                self.statustext(f"{msg.get_type()} dropped: internal error {type(exc).__name__}", SEV_ERROR)
        rx.clear()
        # a lost item request of a mission upload is re-sent on the wall clock, as a GCS would time out
        self.handler.poll_missions()

    def _wall_fallback(self) -> None:
        """While the plant is silent, heartbeat and SYS_STATUS go out on the wall clock (1 Hz)."""
        if self.hil.newly_mute():
            self.statustext(f"plant link mute: connected, nothing received for {MUTE_PLANT_S:g} s "
                            f"(plant held at start, or not accepting)", SEV_WARNING)
        now = self.wall.monotonic()
        alive = self._plant_alive(now)
        if self._plant_was_alive and not alive:
            self._plant_was_alive = False
            self.statustext("plant link silent: no state for 1 s", SEV_WARNING)
        if alive:
            return
        if now >= self._wall_hb_next:
            self._wall_hb_next = now + 1.0
            self._publish(self.now_us())
            self.telemetry.heartbeat(self.now_us())
            for msg in self.telemetry.build(_m.MAVLINK_MSG_ID_SYS_STATUS, self.now_us()) or []:
                self.broadcast(msg)

    # --- main loops ----------------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask :meth:`run` to return (thread-safe)."""
        self._stop.set()

    def run(self, duration_s: float | None = None) -> int:
        """Run until :meth:`stop`, KeyboardInterrupt, or ``duration_s`` of wall time; returns an exit status."""
        for level, text in self.notices:
            self.statustext(text, level)
        end = None if duration_s is None else self.wall.monotonic() + duration_s
        rtgc.settle()      # no 10-25 ms full collection of the start-up heap in the middle of a flight
        try:
            if self.config.lockstep:
                self._run_lockstep(end)
            else:
                self._run_realtime(end)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()
        return 0

    def _fds(self) -> list:
        fds = [lk.sock for lk in self.gcs_links]
        if self.hil.connected:
            fds.append(self.hil.sock)
        return fds

    def _service(self, readable) -> None:
        for sock in readable:
            if self.hil.sock is not None and sock is self.hil.sock:
                self.scheduler.run_event(self.t_hil_rx, self.now_us(), self._poll_hil)
            else:
                for lk in self.gcs_links:
                    if sock is lk.sock:
                        self.scheduler.run_event(self.t_gcs, self.now_us(), lambda _t, lk=lk: self._service_gcs(lk))

    def _poll_hil(self, _now: int) -> None:
        self.hil.poll(self._hil_rx)

    _poller = None
    _polled: dict = {}
    _polled_hil = None

    def _wait_readable(self, timeout: float) -> list:
        """The link sockets with input, waiting at most ``timeout`` s ([] if the wait itself failed).

        A ``poll`` object keeps the sockets registered between passes (rebuilt when the plant's
        connection changes): half the cost of a ``select`` that rebuilds its sets every tick.
        """
        if not hasattr(select, "poll"):    # pragma: no cover - not Linux
            try:
                return select.select(self._fds(), [], [], timeout)[0]
            except (OSError, ValueError):
                return []
        hil = self.hil.sock if self.hil.connected else None
        if self._poller is None or hil is not self._polled_hil:
            poller = select.poll()
            socks = self._fds()
            for sock in socks:
                poller.register(sock, select.POLLIN)
            self._poller, self._polled, self._polled_hil = poller, {sk.fileno(): sk for sk in socks}, hil
        try:
            events = self._poller.poll(timeout * 1000.0)
        except (OSError, ValueError):
            self._poller = None
            return []
        readable = []
        for fd, ev in events:
            if ev & select.POLLNVAL:
                self._poller = None          # a socket closed under us: register afresh next pass
            elif fd in self._polled:
                readable.append(self._polled[fd])
        return readable

    def _handle_input(self, readable: list) -> None:
        """Serve the readable links, act on the plant's messages, then send a queued parameter burst."""
        if readable:
            self._service(readable)
            if self._hil_rx:
                self._on_hil_messages()
        if self._param_queue:
            self._param_burst()

    def _run_lockstep(self, end: float | None) -> None:
        sched_stop = self._stop
        while not sched_stop.is_set():
            if end is not None and self.wall.monotonic() >= end:
                break
            if not self.hil.connected:
                self.hil.ensure_connected()
            timeout = 0.0 if self._param_queue else 0.05
            readable = self._wait_readable(timeout)
            try:
                self._handle_input(readable)
                self._wall_fallback()
            except Exception as exc:  # noqa: BLE001 - the firmware never dies of one bad pass
                self._internal_error(exc)

    def _internal_error(self, exc: BaseException) -> None:
        """Count and report an unexpected exception of one main-loop pass; the loop goes on."""
        self.internal_errors += 1
        self._hil_rx.clear()
        self._rx.clear()
        if self.internal_errors <= 10 or self.internal_errors % 1000 == 0:
            try:
                self.statustext(f"internal error #{self.internal_errors}: {type(exc).__name__}: {exc}"[:150],
                                SEV_ERROR)
            except Exception:  # noqa: BLE001
                pass

    def _run_realtime(self, end: float | None) -> None:
        clock = self.clock
        spin_us = self.config.spin_us
        while not self._stop.is_set():
            if end is not None and self.wall.monotonic() >= end:
                break
            if not self.hil.connected:
                self.hil.ensure_connected()
            now = clock.now_us()
            wait_us = self.scheduler.next_release_us() - now
            timeout = 0.0 if (self._param_queue or wait_us <= spin_us) else (wait_us - spin_us) / 1e6
            readable = self._wait_readable(min(timeout, 0.05))
            try:
                self._handle_input(readable)
                target = self.scheduler.next_release_us()
                now = clock.now_us()
                if 0 < target - now <= spin_us:
                    while clock.now_us() < target:
                        pass
                    now = clock.now_us()
                if now >= target:
                    if self.t_control.next_release_us <= now:
                        self.scheduler.run_task(self.t_control, now)
                        self._flush_hil_tx(now)
                    self.scheduler.run_due(now, skip=self.t_control)
                self._wall_fallback()
            except Exception as exc:  # noqa: BLE001 - the firmware never dies of one bad pass
                self._internal_error(exc)

    def close(self) -> None:
        """Close links and the tlog; store the next signing timestamp (a restart continues after it)."""
        if self.signing_timestamps is not None:
            self.signing_timestamps.close(max(lk.next_signing_timestamp() for lk in self.gcs_links))
        for lk in self.gcs_links:
            try:
                lk.close()
            except OSError:
                pass
        self.hil.close()
        if self._tlog_writer is not None:
            self._tlog_writer.close()
