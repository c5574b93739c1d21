"""The plant behind a PX4-style HIL link: a TCP server the firmware connects to.

One plant step (``dt`` = 1 ms) per exchange, in this order (docs/architecture.md):

1. the world is applied at ``t_k`` (:class:`sim_bridge.world.WorldClock`: gusts);
2. if ``t_k`` is a hold point, the server stops here until released (below);
3. the state at ``t_k`` goes to the firmware in one TCP write: the truth
   (``HIL_STATE_QUATERNION``, ``PRUNEFC_HIL_STATE``, ``PRUNEFC_HIL_TRUTH``, for logs,
   metrics and the ``truth`` state source), then what the sensors read (``HIL_GPS``
   when a fix is due, ``HIL_SENSOR``, ``PRUNEFC_HIL_ENCODERS``: the tick's trigger);
4. the firmware ticks and answers ``PRUNEFC_HIL_ARM_CONTROLS`` then ``HIL_ACTUATOR_CONTROLS``
   (the actuator message closes the tick);
5. the plant steps with those commands to ``t_k+1``.

**Lockstep** (default): step 5 happens once per ``HIL_ACTUATOR_CONTROLS``; time is the
plant's ``time_usec`` and runs as fast as the two processes allow.  **Real time**: the
plant steps on the wall clock (``speed`` x real time) with the latest commands held.

**Watchdog**: when no actuator message arrives for ``watchdog_s`` of wall time the
server says so on stderr and to the control peers (``STATUSTEXT``), then follows
``on_silence``: ``hold`` (lockstep: the plant waits, reporting every few seconds),
``freerun`` (the plant runs on in real time with the motors stopped, as an ESC
timeout would, and falls as physics says, until the firmware talks again) or ``exit``.
In real time the motors always stop after ``watchdog_s`` of silence.

**Hold-at-event**: a hold point is a plant time (from the world file, ``--hold-at``,
or a ``MAV_CMD_DO_PAUSE_CONTINUE`` on the control port) at which the server stops
before sending the state of that tick.  The firmware is then waiting for that
state, so a GCS command it acknowledges now takes effect exactly at that tick.
The runner sees the hold (``HEARTBEAT.system_status = MAV_STATE_STANDBY`` and a
``PRUNEFC_HIL_STATE`` stamped with the hold time on the control port), sends its
command to the firmware, waits for the ``COMMAND_ACK``, then releases the plant
with ``MAV_CMD_DO_PAUSE_CONTINUE`` param1 = 1.  See docs/gcs.md.

This module is the server (sockets, stepping, holds, watchdog); the state
frames come from :mod:`sim_bridge.encoders` (with the sensor readings of
:mod:`sim_bridge.sensors`) and the control port is :mod:`sim_bridge.control_port`.
"""
from __future__ import annotations

import math
import select
import socket
import struct
import sys
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from prunefc import hilcodec, rtgc
from prunefc.dialect import mavlink
from prunefc.mavwire import Scanner
from prunefc.tlog import LOCKSTEP_EPOCH_USEC, TlogWriter
from prunefc.wallclock import SYSTEM, WallClock

from .control_port import ControlPort
from .encoders import SIM_COMPID, SIM_SYSID, SensorEncoder, StateEncoder
from .sensors import (
    EARTH_RADIUS_M,
    HOME_ALT_M,
    HOME_LAT_DEG,
    HOME_LON_DEG,
    MAG_NED_GAUSS,
    pressure_hpa,
)
from .world import World, WorldClock, usec

# public names, including those now defined in .sensors and .encoders (still imported from here)
__all__ = ["EARTH_RADIUS_M", "EXIT_SILENCE", "HOME_ALT_M", "HOME_LAT_DEG", "HOME_LON_DEG", "MAG_NED_GAUSS",
           "ON_SILENCE", "SIM_COMPID", "SIM_SYSID", "HilConfig", "HilServer", "HilStats", "StateEncoder",
           "make_plant", "pressure_hpa"]

ON_SILENCE = ("hold", "freerun", "exit")
EXIT_SILENCE = 4         # exit status when on_silence == "exit" fires


@dataclass
class HilConfig:
    """How the server runs (the CLI maps its options onto this)."""

    host: str = "127.0.0.1"
    port: int = 4560
    lockstep: bool = True
    speed: float = 1.0
    #: lockstep at most this many times real time (0: as fast as the firmware answers); the trajectory is the
    #: same either way, pacing only spends less CPU on a session a person or a slow client drives
    pace: float = 0.0
    watchdog_s: float = 2.0
    on_silence: str = "hold"
    control_port: int | None = 4561   # UDP; None = no control port; 0 = any free port
    duration_s: float | None = None   # stop after this much plant time
    tlog: str | None = None
    tlog_every: int = 1               # log the HIL link every Nth tick (1 = everything)
    telemetry_period_s: float = 0.02  # plant time between state reports to control peers
    quiet: bool = False
    arrivals: str | None = None       # write the wall arrival times (ns) of actuator messages here (.npy)


@dataclass
class HilStats:
    """Counters a run reports at the end (and the benchmark reads)."""

    ticks: int = 0
    frames_in: int = 0
    bad_frames: int = 0
    stale_actuators: int = 0
    not_lockstep_actuators: int = 0
    silences: int = 0
    connections: int = 0
    holds: int = 0
    wall_s: float = 0.0


class HilServer:
    """The plant's side of the HIL link; see the module docstring for the protocol."""

    def __init__(self, plant, world: World | None = None, config: HilConfig | None = None,
                 log: Callable[[str], None] | None = None, wall: WallClock = SYSTEM, sensors=None) -> None:
        self.plant = plant
        # the sensor models (sim_bridge.sensor_models.SensorSuite); None sends only the truth frames
        self.sensors = sensors
        self.wall = wall          # pacing, the silence watchdog and arrival stamps (tests inject a ManualClock)
        self.world = world or World()
        self.cfg = config or HilConfig()
        if self.cfg.on_silence not in ON_SILENCE:
            raise ValueError(f"on_silence must be one of {ON_SILENCE}, got {self.cfg.on_silence!r}")
        if not (self.cfg.speed > 0 and math.isfinite(self.cfg.speed)):
            raise ValueError(f"speed must be a positive number, got {self.cfg.speed}")
        self._log_fn = log
        self.m = mavlink()
        self.control = ControlPort(self, self.m, self.cfg.telemetry_period_s)
        self.encoder = StateEncoder(self.m)
        self.sensor_encoder = SensorEncoder(self.m)
        self._sensor_frames: tuple[int, bytes] = (-1, b"")
        self.scanner = Scanner([self.m.MAVLink_hil_actuator_controls_message,
                                self.m.MAVLink_prunefc_hil_arm_controls_message])
        self._id_act = self.m.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
        self._id_arm = self.m.MAVLINK_MSG_ID_PRUNEFC_HIL_ARM_CONTROLS
        self.clock = WorldClock(self.world)
        self.stats = HilStats()
        self.speed_max = float(plant.airframe.speed_max)
        self.rotor_cmd = np.zeros(4)
        self.length_cmd = np.asarray(plant.arm_lengths, dtype=np.float64)
        self.fold_cmd = np.asarray(plant.fold_angles, dtype=np.float64)
        self.listener: socket.socket | None = None
        self.conn: socket.socket | None = None
        self.holds: deque[int] = deque()
        self.held = False
        self.sent_time_usec = -1
        self._stop = False
        self._exit_code = 0
        self._tlog: TlogWriter | None = None
        self._last_rx = self.wall.monotonic()
        self._silent = False
        self._silence_reported_at = 0.0
        self._freerun = False
        self._rt_anchor: tuple[float, int] | None = None
        self._started = False
        self._arrivals: list[int] = []
        self._rx = bytearray(65536)
        self._rx_view = memoryview(self._rx)

    # -- setup
    def bind(self) -> tuple[tuple[str, int], tuple[str, int] | None]:
        """Open the HIL listener and the control port; returns their (host, port) addresses."""
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((self.cfg.host, self.cfg.port))
        self.listener.listen(1)
        ctrl_addr = None
        if self.cfg.control_port is not None:
            ctrl_addr = self.control.bind(self.cfg.host, self.cfg.control_port)
        return self.listener.getsockname(), ctrl_addr

    def start(self) -> None:
        """Put the plant at the world's start state (t = 0) and arm the hold points."""
        self.world.start(self.plant)
        if self.sensors is not None:
            self.sensors.reset(self.plant)
            self._sensor_frames = (-1, b"")
        self.length_cmd = np.asarray(self.plant.arm_lengths, dtype=np.float64)
        self.fold_cmd = np.asarray(self.plant.fold_angles, dtype=np.float64)
        if self.cfg.tlog:
            self._tlog = TlogWriter(self.cfg.tlog, wall=self.wall)
        self.holds = deque(self.world.hold_ticks())
        self.clock.apply(self.plant)
        self._check_hold()
        self._started = True

    def request_stop(self) -> None:
        """Ask :meth:`run` to return at its next wake-up (signal handlers call this)."""
        self._stop = True

    # -- what the control port reports
    @property
    def silent(self) -> bool:
        """True while the watchdog holds the firmware silent (or nothing has connected yet)."""
        return self._silent

    @property
    def hold_count(self) -> int:
        """Holds entered so far."""
        return self.stats.holds

    # -- logging
    def log(self, text: str, to_peers: bool = True, severity: int = 6) -> None:
        """Say something on stderr (prefixed ``sim:``) and, if asked, as STATUSTEXT to control peers."""
        if self._log_fn is not None:
            self._log_fn(text)
        elif not self.cfg.quiet:
            print(f"sim: {text}", file=sys.stderr, flush=True)
        if to_peers:
            self.control.say("sim: " + text, severity)

    def _tlog_write(self, frames: bytes) -> None:
        if self._tlog is None or self.stats.ticks % self.cfg.tlog_every:
            return
        stamp = LOCKSTEP_EPOCH_USEC + self.plant.time_usec if self.cfg.lockstep else None
        self._tlog.write_many(frames, stamp)

    # -- the firmware side
    def _accept(self) -> None:
        conn, addr = self.listener.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        self.conn = conn
        self.stats.connections += 1
        self.log(f"firmware connected from {addr[0]}:{addr[1]} at t={self.plant.time_s:.3f} s")
        self._last_rx = self.wall.monotonic()
        if not self.held:
            self._send_state()

    def _disconnect(self, why: str) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
        self.conn = None
        host, port = self.listener.getsockname()
        self.log(f"firmware {why} at t={self.plant.time_s:.3f} s; waiting for it on tcp:{host}:{port}")

    def _sensor_bytes(self) -> bytes:
        """The sensor frames of the current tick: sampled once per plant time (a resend repeats them)."""
        t = self.plant.time_usec
        if self._sensor_frames[0] != t:
            self._sensor_frames = (t, self.sensor_encoder.frames(self.sensors.sample(self.plant)))
        return self._sensor_frames[1]

    def _send_state(self) -> None:
        frames = self.encoder.frames(self.plant)
        if self.sensors is not None:
            frames += self._sensor_bytes()
        self.sent_time_usec = self.plant.time_usec
        if self.conn is not None:
            try:
                self.conn.sendall(frames)
            except BlockingIOError:
                # the firmware is not reading: send blocking so no frame is torn
                self.conn.setblocking(True)
                try:
                    self.conn.sendall(frames)
                finally:
                    self.conn.setblocking(False)
            except OSError as exc:
                self._disconnect(f"link error ({exc.strerror or exc})")
                return
        self._tlog_write(frames)

    def _read_firmware(self) -> None:
        try:
            data = self.conn.recv(65536)
        except BlockingIOError:
            return
        except OSError as exc:
            self._disconnect(f"link error ({exc.strerror or exc})")
            return
        if not data:
            self._disconnect("disconnected")
            return
        self._on_firmware_data(data)

    def _on_firmware_data(self, data: bytes) -> None:
        found = self.scanner.feed(data)
        if self._tlog is not None and self.stats.ticks % self.cfg.tlog_every == 0:
            stamp = LOCKSTEP_EPOCH_USEC + self.plant.time_usec if self.cfg.lockstep else None
            for frame in self.scanner.raw:
                self._tlog.write(frame, stamp)
        for msgid, _sys, _comp, fields in found:
            self.stats.frames_in += 1
            if msgid == self._id_arm:
                self._on_arm_controls(fields)
            elif msgid == self._id_act:
                self._on_actuators(fields)
        self.stats.bad_frames = self.scanner.bad

    def _on_arm_controls(self, fields: tuple) -> None:
        """``PRUNEFC_HIL_ARM_CONTROLS`` (wire order: time_usec, length[4], fold[4]): latch for the next step."""
        # the values came out of float32 fields, so they already are hilcodec.arm_commands' float64 values;
        # one finite sum stands for eight isfinite checks (8 float32 magnitudes cannot overflow a double)
        if math.isfinite(sum(fields[1:9])):
            self.length_cmd = fields[1:5]
            self.fold_cmd = fields[5:9]

    def _on_actuators(self, fields: tuple) -> None:
        """``HIL_ACTUATOR_CONTROLS`` (wire order: time_usec, flags, controls[16], mode): in lockstep, step."""
        time_usec, flags = fields[0], fields[1]
        if self.cfg.arrivals is not None and len(self._arrivals) < 10_000_000:
            self._arrivals.append(self.wall.monotonic_ns())
        self.rotor_cmd = hilcodec.rotor_commands(fields[2:6], self.speed_max)
        self._last_rx = self.wall.monotonic()
        if self._silent:
            self._silent = False
            if self.stats.silences:
                self.log(f"firmware talking again at t={self.plant.time_s:.3f} s")
            if self._freerun:
                self._freerun = False
        if not self.cfg.lockstep or self._freerun:
            return
        if self.held:
            return  # a command for a tick we have not sent yet: latch only
        if time_usec < self.sent_time_usec:
            self.stats.stale_actuators += 1   # an answer to an older state (e.g. across a reconnect)
            return
        if not flags & 1:
            if self.stats.not_lockstep_actuators == 0:
                self.log("firmware is not in lockstep mode (flags bit 0 clear); stepping per message anyway")
            self.stats.not_lockstep_actuators += 1
        self._step()

    # -- stepping and holds
    def _step(self) -> None:
        self.plant.step(self.rotor_cmd, self.length_cmd, self.fold_cmd)
        self.stats.ticks += 1
        self.clock.apply(self.plant)
        if self._done():
            return
        if self._check_hold():
            return
        self._send_state()
        self.control.telemetry()

    def _done(self) -> bool:
        if self.cfg.duration_s is not None and self.plant.time_usec >= usec(self.cfg.duration_s):
            self._stop = True
            return True
        return False

    def _check_hold(self) -> bool:
        """Enter the held state if a hold point is due at the current plant time."""
        t = self.plant.time_usec
        due = False
        while self.holds and self.holds[0] <= t:
            self.holds.popleft()
            due = True
        if due:
            self.held = True
            self.stats.holds += 1
            self.log(f"held at t={t * 1e-6:.6f} s", to_peers=False)
            self.control.announce()
        return due

    def hold_at(self, t_usec: int) -> None:
        """Add a hold point (plant time, us); a time already passed means the next tick not yet sent."""
        unsent = self.plant.time_usec if self.sent_time_usec < self.plant.time_usec \
            else self.plant.time_usec + usec(self.plant.dt)
        t_usec = max(int(t_usec), unsent)
        self.holds = deque(sorted(set(self.holds) | {t_usec}))
        if not self.held and self.sent_time_usec < self.plant.time_usec:
            self._check_hold()

    def release(self) -> bool:
        """Leave the held state (send the held tick's state); False if not held."""
        if not self.held:
            return False
        self.held = False
        self._rt_anchor = None
        self.log(f"released at t={self.plant.time_s:.6f} s", to_peers=False)
        self.control.announce()
        if self._check_hold():
            return True
        self._send_state()
        return True

    # -- real time
    def _realtime_due(self, now: float) -> int:
        """How many plant steps are due at wall time ``now`` (real time or free run)."""
        if self.held or self.stats.connections == 0:
            return 0          # the plant's clock starts when the firmware first connects
        if self._rt_anchor is None:
            self._rt_anchor = (now, self.plant.time_usec)
            return 0
        wall0, t0 = self._rt_anchor
        target = t0 + int((now - wall0) * self.cfg.speed * 1e6)
        steps = (target - self.plant.time_usec) // 1000
        if steps > 100:   # more than 0.1 s behind: the machine is overloaded; re-anchor, do not sprint
            self._rt_anchor = (now, self.plant.time_usec)
            steps = 1
        return max(0, steps)

    def _next_wake(self, now: float) -> float:
        if self._rt_anchor is None or self.held or (self.cfg.lockstep and not self._freerun):
            return 0.05
        wall0, t0 = self._rt_anchor
        next_wall = wall0 + (self.plant.time_usec + 1000 - t0) / (self.cfg.speed * 1e6)
        return max(0.0, min(0.05, next_wall - now))

    def _realtime_steps(self, now: float) -> None:
        if not (self._freerun or not self.cfg.lockstep):
            return
        for _ in range(self._realtime_due(now)):
            if self._silent:
                self.rotor_cmd = np.zeros(4)   # ESC timeout: motors stop
            self._step()
            if self._stop or self.held:
                return

    # -- watchdog
    def _watchdog(self, now: float) -> None:
        if self.held or not self._started:
            self._last_rx = now      # a held plant expects no answer: silence counts from the release
            return
        quiet = now - self._last_rx
        if quiet < self.cfg.watchdog_s:
            return
        where = "connected but silent" if self.conn is not None else "not connected"
        if self.stats.connections == 0:
            if not self._silent:   # nothing has connected yet: say where we wait, once, and keep waiting
                self._silent = True
                host, port = self.listener.getsockname()
                self.log(f"waiting for the firmware to connect on tcp:{host}:{port}")
            return
        if not self._silent:
            self._silent = True
            self.stats.silences += 1
            self._silence_reported_at = now
            action = {"hold": "plant held" if self.cfg.lockstep else "motors stopped",
                      "freerun": "motors stopped, plant running free in real time",
                      "exit": "exiting"}[self.cfg.on_silence]
            self.log(f"firmware {where}: no actuator message for {quiet:.1f} s at "
                     f"t={self.plant.time_s:.3f} s; {action}", severity=4)
            if self.cfg.on_silence == "exit":
                self._exit_code = EXIT_SILENCE
                self._stop = True
            elif self.cfg.on_silence == "freerun" and self.cfg.lockstep:
                self._freerun = True
                self._rt_anchor = None
            if not self.cfg.lockstep:
                self.rotor_cmd = np.zeros(4)
        elif now - self._silence_reported_at >= 5.0:
            self._silence_reported_at = now
            self.log(f"still no firmware ({where}) after {quiet:.0f} s, plant at t={self.plant.time_s:.3f} s",
                     severity=4)

    # -- main loop
    def run(self) -> int:
        """Serve until the duration is reached or :meth:`request_stop`; returns the exit status."""
        if self.listener is None:
            self.bind()
        if not self._started:
            self.start()
        rtgc.settle()      # no full collection of the start-up heap in the middle of a run (prunefc.rtgc)
        wall0 = self.wall.monotonic()
        self._last_rx = wall0
        try:
            while not self._stop:
                if self.cfg.lockstep and self.conn is not None and not (self.held or self._freerun or self._silent):
                    self._lockstep_burst()
                    if self._stop:
                        break
                now = self.wall.monotonic()
                rlist = [self.conn if self.conn is not None else self.listener]
                if self.control.sock is not None:
                    rlist.append(self.control.sock)
                ready, _, _ = select.select(rlist, [], [], self._next_wake(now))
                for sock in ready:
                    if sock is self.listener:
                        self._accept()
                    elif sock is self.conn:
                        self._read_firmware()
                    elif sock is self.control.sock:
                        self.control.read()
                now = self.wall.monotonic()
                self._realtime_steps(now)
                self._watchdog(now)
                self.control.heartbeat_if_due(now)
        finally:
            self.stats.wall_s = self.wall.monotonic() - wall0
            self.close()
        return self._exit_code

    def _lockstep_burst(self) -> None:
        """The lockstep fast path: one blocking ``recv`` per tick instead of ``select`` + ``recv``.

        A kernel receive timeout (``SO_RCVTIMEO``, 50 ms) hands control back to the
        general loop (watchdog, accept, control port) whenever the firmware pauses;
        the control port is polled every 32 ticks meanwhile, so a hold requested
        "at the next tick" lands within 32 ticks.  Returns on a hold, a silence,
        a disconnect or a stop.
        """
        conn = self.conn
        conn.setblocking(True)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", 0, 50_000))
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, struct.pack("ll", 5, 0))
        n = 0
        rx, view = self._rx, self._rx_view       # one receive buffer for the whole run: no 64 KiB bytes per tick
        recv_into, feed = conn.recv_into, self._on_firmware_data
        try:
            while not self._stop and self.conn is conn and not self.held:
                try:
                    size = recv_into(rx)
                except (BlockingIOError, socket.timeout):
                    return                      # quiet for 50 ms: let the general loop look around
                except OSError as exc:
                    self._disconnect(f"link error ({exc.strerror or exc})")
                    return
                if not size:
                    self._disconnect("disconnected")
                    return
                feed(view[:size])
                n += 1
                if not n & 31:
                    self._poll_control()
                    if self.cfg.pace > 0:
                        self._pace()
        finally:
            if self.conn is conn:
                conn.setblocking(False)

    _pace_anchor: tuple[float, int] | None = None

    def _pace(self) -> None:
        """Sleep so that plant time runs at most ``pace`` times the wall clock; a plant that fell behind (a hold,
        a slow firmware) is not made up for in a burst: the anchor moves to now."""
        now = self.wall.monotonic()
        t_us = self.plant.time_usec
        if self._pace_anchor is None:
            self._pace_anchor = (now, t_us)
            return
        wall0, t0 = self._pace_anchor
        due = wall0 + (t_us - t0) * 1e-6 / self.cfg.pace
        if due > now:
            self.wall.sleep(min(due - now, 0.05))
        elif now - due > 0.1:
            self._pace_anchor = (now, t_us)

    def _poll_control(self) -> None:
        """Serve the control port without blocking, and the 1 Hz peer heartbeat."""
        self.control.drain()
        self.control.heartbeat_if_due(self.wall.monotonic())

    def close(self) -> None:
        """Close sockets and the tlog."""
        for s in (self.conn, self.listener):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self.conn = self.listener = None
        self.control.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        if self.cfg.arrivals is not None:
            np.save(self.cfg.arrivals, np.asarray(self._arrivals, dtype=np.int64))


def make_plant(airframe: str = "paper", backend: str = "c", seed: int = 0):
    """Build the plant for the server, falling back to the Python backend if the C one is not built."""
    from prunefc.airframe import load_airframe

    from .plant import Plant

    af = load_airframe(airframe)
    try:
        return Plant(af, dt=0.001, seed=seed, backend=backend)
    except (ImportError, ModuleNotFoundError, RuntimeError) as exc:
        if backend == "python":
            raise
        print(f"sim: backend '{backend}' unavailable ({exc}); using the Python reference", file=sys.stderr)
        return Plant(af, dt=0.001, seed=seed, backend="python")



def make_sensors(airframe, mapping: dict | None = None, seed: int = 0, noise_scale: float | None = None,
                 gnss: str | None = None):
    """The sensor suite for a run: the airframe's ``[sensors]`` table, then ``mapping`` (a scenario's), then the options.

    The suite is seeded with the run's seed (the turbulence seed); its random streams are its own.
    """
    from .sensor_models import SensorSpec, SensorSuite

    spec = SensorSpec.from_mapping(getattr(airframe, "sensors", None) or None)
    if mapping:
        spec = SensorSpec.from_mapping(mapping, base=spec)
    extra: dict = {}
    if noise_scale is not None:
        if not (noise_scale >= 0 and math.isfinite(noise_scale)):
            raise ValueError(f"sensor noise scale must be a finite number >= 0, got {noise_scale}")
        extra["noise_scale"] = float(noise_scale)
    if gnss is not None:
        extra["gnss"] = gnss
    if extra:
        spec = SensorSpec.from_mapping(extra, base=spec)
    return SensorSuite(spec, seed=int(seed), dt=0.001)
