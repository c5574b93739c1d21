"""MAVLink I/O of the firmware: the GCS links (UDP, PX4-style) and the HIL link (TCP client).

Links move bytes and count them; they make no control decision.  Every frame
that fails to parse (bad CRC, unknown id, truncated, junk bytes between frames)
is counted in :class:`LinkCounters` and dropped, never raised: a malformed
frame must not stop the firmware.  What the messages mean is decided
in :mod:`firmware_py.app` and :mod:`firmware_py.commands`.
"""
from __future__ import annotations

import errno
import select
import socket
from dataclasses import dataclass
from typing import Any

import numpy as np

from prunefc.conventions import TABLE_PX4
from prunefc.dialect import mavlink
from prunefc.mavwire import Scanner, frame_v2, payload_of
from prunefc.signing import (  # noqa: F401 (re-exported)
    harden_signature_check,
    load_signing_key,
    signing_timestamp_now,
)
from prunefc.wallclock import SYSTEM, WallClock

from .atomicfile import atomic_write

_mod = mavlink()


@dataclass
class LinkCounters:
    """Frames in and out of one link, and what was dropped."""

    rx_frames: int = 0
    rx_dropped: int = 0
    tx_frames: int = 0
    tx_errors: int = 0
    rx_bytes: int = 0


def new_mavlink(sysid: int, compid: int) -> Any:
    """A dialect ``MAVLink`` object used both to pack our frames and to parse a peer's."""
    m = _mod.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.robust_parsing = True
    return m


def _reset_parser(parser: Any) -> int:
    """Drop whatever partial frame the parser holds; returns how many bytes were dropped."""
    left = len(parser.buf) - parser.buf_index
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = _mod.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    return left


def parse_into(parser: Any, data: bytes, counters: LinkCounters, out: list) -> None:
    """Parse ``data`` and append good messages to ``out``; count the rest as dropped."""
    counters.rx_bytes += len(data)
    try:
        msgs = parser.parse_buffer(data)
    except Exception:  # noqa: BLE001 - pymavlink raises several types on hostile input
        counters.rx_dropped += 1
        _reset_parser(parser)
        return
    if not msgs:
        return
    for m in msgs:
        t = m.get_type()
        if t == "BAD_DATA" or t.startswith("UNKNOWN_"):
            counters.rx_dropped += 1
        else:
            counters.rx_frames += 1
            out.append(m)


#: how far ahead of the timestamps in use a reservation on disk reaches (10 us units: one minute)
SIGNING_RESERVE = 60 * 100_000


class SigningTimestampStore:
    """Keeps the MAVLink 2 signing timestamp monotonic across restarts, kill -9 included.

    Peers refuse a stream whose timestamp does not increase.  The timestamp
    follows the wall clock, which may step back (NTP, a VM restored) or fall
    behind what a previous run used; so the store *reserves* timestamps on
    disk: the file holds a value ahead of every timestamp sent so far, written
    atomically (temporary file, fsync, rename) before any timestamp beyond the
    previous reservation goes out.  A restart begins at
    ``max(wall clock, stored value)``; a clean exit stores the exact next value,
    so only a crash skips ahead (by at most :data:`SIGNING_RESERVE`).  An
    unreadable file counts as nothing stored (the wall clock still applies).
    """

    def __init__(self, path: str | None, reserve: int = SIGNING_RESERVE, wall: WallClock = SYSTEM) -> None:
        self.path = path
        self.wall = wall
        self.reserve = int(reserve)
        self.limit = 0          # no timestamp at or beyond this may be sent before a new reservation
        self.writes = 0
        self.error = ""

    def load(self) -> int:
        """The stored value (0 when there is no file or it is unreadable)."""
        if not self.path:
            return 0
        try:
            with open(self.path, "rb") as fh:
                text = fh.read(64).decode("ascii").strip()
            value = int(text)
            return value if 0 <= value < 1 << 48 else 0
        except (OSError, ValueError, UnicodeDecodeError):
            return 0

    def start(self) -> int:
        """The first timestamp of this run (and a reservation ahead of it)."""
        ts = max(signing_timestamp_now(self.wall), self.load())
        self.ensure(ts)
        return ts

    def ensure(self, ts: int) -> None:
        """Reserve beyond ``ts`` if it reached the current reservation (call before sending ``ts``)."""
        if ts >= self.limit:
            self._write(ts + self.reserve)

    def close(self, next_ts: int) -> None:
        """Clean exit: store the exact next timestamp (no gap on the next start)."""
        self._write(max(next_ts, 0), keep_limit=True)

    def _write(self, value: int, keep_limit: bool = False) -> None:
        if not keep_limit:
            self.limit = value
        if not self.path:
            return
        try:
            atomic_write(self.path, f"{value}\n".encode())
            self.writes += 1
        except OSError as exc:
            self.error = f"signing timestamp not saved: {exc.strerror or exc}"


def _parse_hostport(text: str, default_port: int) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host:
        return text or "127.0.0.1", default_port
    return host, int(port)


#: the largest datagram :meth:`GcsLink.release` builds: under a 1,500-byte Ethernet MTU with IP and UDP
#: headers, so a batch of frames is never fragmented on the way to a ground station on another machine
MAX_DATAGRAM = 1400


class GcsLink:
    """One PX4-style UDP link: bound to a local port, sends to a default remote and to whoever talks to it.

    ``remote`` is where telemetry goes before anyone has spoken (QGroundControl
    listens on 14550, API clients on 14540).  The last address that sent us a
    valid frame is remembered and also served, so a client on any port gets
    answers.
    """

    def __init__(self, name: str, bind_port: int, remote: tuple[str, int] | None, sysid: int, compid: int = 1,
                 bind_host: str = "127.0.0.1", tlog=None, wall: WallClock = SYSTEM) -> None:
        self.name = name
        self.wall = wall
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:  # room for bursts (a parameter upload, a fuzzer) while a control tick runs
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        self.sock.bind((bind_host, bind_port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.remote = remote
        self.peer: tuple[str, int] | None = None
        self.mav = new_mavlink(sysid, compid)
        self.parser = new_mavlink(sysid, compid)
        self.counters = LinkCounters()
        self.tlog = tlog
        self.peer_seen_wall = 0.0
        self.signed = False
        self.timestamps = SigningTimestampStore(None)
        #: the HEARTBEAT.custom_mode convention spoken here (prunefc.conventions.TABLE_*), and how DO_SET_MODE
        #: requests are read: PX4's for API clients (MAVSDK), ArduCopter's numbers for MAVProxy's link
        self.mode_table = TABLE_PX4

    def fileno(self) -> int:
        """The socket's descriptor (for select)."""
        return self.sock.fileno()

    def enable_signing(self, key: bytes, link_id: int, timestamps: SigningTimestampStore | None = None,
                       start: int | None = None) -> None:
        """MAVLink 2 signing (pymavlink's): sign every frame sent; accept only correctly signed frames.

        Unsigned frames, wrong signatures and replays (a stream's timestamp not
        increasing, or a new stream more than a minute behind our clock) are
        refused by the parser and counted in :attr:`signing_rejects`.
        ``timestamps`` (shared by the links of one firmware) keeps the outgoing
        timestamp monotonic across restarts; ``start`` is this run's first one.
        """
        self.timestamps = timestamps or SigningTimestampStore(None)
        wall = signing_timestamp_now(self.wall)
        for m in (self.mav, self.parser):
            m.signing.secret_key = key
            m.signing.link_id = link_id
        # what we send starts at this run's reserved start; what we accept from a *new* stream is judged
        # against the wall clock (a start pushed ahead by a reservation must not refuse a GCS on time)
        self.mav.signing.timestamp = wall if start is None else int(start)
        self.parser.signing.timestamp = wall
        self.mav.signing.sign_outgoing = True
        self.parser.signing.allow_unsigned_callback = lambda _mav, _msgid: False
        harden_signature_check(self.parser)
        self.signed = True

    def next_signing_timestamp(self) -> int:
        """The timestamp the next signed frame will carry (0 when unsigned)."""
        return int(self.mav.signing.timestamp) if self.signed else 0

    @property
    def signing_rejects(self) -> int:
        """Frames refused for a missing, wrong or replayed signature."""
        s = self.parser.signing
        return s.reject_count if s.secret_key is not None else 0

    def targets(self) -> list[tuple[str, int]]:
        """Where frames go: the default remote and the last peer, once each."""
        out = []
        if self.remote is not None:
            out.append(self.remote)
        if self.peer is not None and self.peer != self.remote:
            out.append(self.peer)
        return out

    def send_bytes(self, frame: bytes) -> None:
        """Send one packed frame to every target (or keep it for :meth:`release`); errors are counted, never raised."""
        if self.tlog is not None:
            self.tlog.write(frame)
        held = self._held
        if held is not None:
            held.append(frame)
            return
        self._send_datagram(frame, 1)

    def _send_datagram(self, data: bytes, frames: int) -> None:
        for addr in self.targets():
            try:
                self.sock.sendto(data, addr)
                self.counters.tx_frames += frames
            except OSError:
                self.counters.tx_errors += frames

    _held: list | None = None

    def hold(self) -> None:
        """Keep the frames sent from now on until :meth:`release`, which sends them as few datagrams.

        A telemetry pass sends a dozen small frames; one ``sendto`` per frame per target was
        half its cost. Every client we know parses a datagram as a byte stream (pymavlink,
        MAVSDK, QGroundControl), so several whole frames in one datagram read as sent one by one.
        """
        if self._held is None:
            self._held = []

    def release(self) -> None:
        """Send what :meth:`hold` kept, whole frames in datagrams of at most :data:`MAX_DATAGRAM` bytes."""
        held, self._held = self._held, None
        if not held:
            return
        batch: list[bytes] = []
        size = 0
        for frame in held:
            if batch and size + len(frame) > MAX_DATAGRAM:
                self._send_datagram(b"".join(batch), len(batch))
                batch, size = [], 0
            batch.append(frame)
            size += len(frame)
        self._send_datagram(b"".join(batch), len(batch))

    def send(self, msg: Any, payload: bytes | None = None) -> None:
        """Pack ``msg`` with this link's sequence number (and signature) and send it; the sequence advances.
        ``payload``: ``payload_of(msg)`` when the caller has it already (used on an unsigned link only)."""
        mav = self.mav
        if self.signed:
            # pymavlink adds 1 per frame; follow the wall clock too, or after a long run a peer that
            # starts later (its clock = its wall clock) takes our stream for one a minute in the past
            sg = mav.signing
            now = signing_timestamp_now(self.wall)
            if now > sg.timestamp:
                sg.timestamp = now
            self.timestamps.ensure(sg.timestamp)    # reserved on disk before it is used
            frame = msg.pack(mav)
        else:
            # pymavlink's field packing, our framing (its Python framing was most of the telemetry's cost)
            cls = type(msg)       # (a field may be called "id": RAW_IMU, HIL_SENSOR)
            frame = frame_v2(mav.seq, mav.srcSystem, mav.srcComponent, cls.id, bytes((cls.crc_extra,)),
                             payload_of(msg) if payload is None else payload)
        # what pymavlink's send() does after pack(): ground stations count lost frames from the gaps
        mav.seq = (mav.seq + 1) & 0xFF
        self.send_bytes(frame)

    def poll(self, out: list, max_datagrams: int = 256) -> int:
        """Read every waiting datagram (non-blocking); good messages go to ``out``. Returns datagrams read."""
        n = 0
        while n < max_datagrams:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP errors surface here on some systems
                if exc.errno in (errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH):
                    continue
                break
            n += 1
            before = len(out)
            if self.signed:
                # our notion of "now" for the one-minute window of new streams follows the wall clock
                sg = self.parser.signing
                sg.timestamp = max(sg.timestamp, signing_timestamp_now(self.wall))
            parse_into(self.parser, data, self.counters, out)
            # a datagram carries whole frames: a leftover partial frame is a dropped one
            if _reset_parser(self.parser):
                self.counters.rx_dropped += 1
            if len(out) > before:
                self.peer = addr
                self.peer_seen_wall = self.wall.monotonic()
                if self.tlog is not None:
                    for m in out[before:]:
                        self.tlog.write(m.get_msgbuf())
        return n

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


#: wall seconds a new HIL connection may stay without a single byte before the firmware says so
MUTE_PLANT_S = 3.0


#: One conservative scanner for both ends of the HIL link (prunefc.mavwire.Scanner).
HilScanner = Scanner


def _actuator_packer(sysid: int, compid: int):
    """The C packer of the two actuator frames (``prunefc._mavscan.ActuatorFrames``), or None (not built,
    or a dialect whose layout it does not know): the Framer's encoders are the definition of the bytes."""
    try:
        from prunefc._mavscan import ActuatorFrames
        return ActuatorFrames(_mod.MAVLink_prunefc_hil_arm_controls_message,
                              _mod.MAVLink_hil_actuator_controls_message, sysid, compid)
    except (ImportError, ValueError):
        return None


class HilLink:
    """TCP client to the plant's HIL server (PX4-style: the simulator listens, the firmware connects).

    Frames are packed with :mod:`prunefc.mavwire` and scanned with
    :class:`HilScanner` (one ``struct`` call and one CRC per frame) rather than pymavlink's message objects: at
    1 kHz with six frames per tick that is the difference between the link and
    the controller dominating the tick.  :meth:`poll` yields
    ``(msgid, fields)`` with ``fields`` the wire-order values.

    Reconnects by itself: :meth:`ensure_connected` retries at most every
    ``retry_s`` seconds of wall time; a closed or broken connection is reported
    by :attr:`connected` turning False and :attr:`disconnects` counting it.
    """

    def __init__(self, host: str, port: int, sysid: int, compid: int = 1, retry_s: float = 0.2, tlog=None,
                 wall: WallClock = SYSTEM, truth: bool = True) -> None:
        from prunefc.mavwire import Framer

        self.wall = wall
        self.host = host
        self.port = port
        self.sock: socket.socket | None = None
        self._scanner_cls = HilScanner
        # every message the plant sends is known, so that only real damage counts as dropped
        self._classes = (_mod.MAVLink_hil_state_quaternion_message, _mod.MAVLink_prunefc_hil_state_message,
                         _mod.MAVLink_prunefc_hil_truth_message, _mod.MAVLink_hil_sensor_message,
                         _mod.MAVLink_heartbeat_message, _mod.MAVLink_statustext_message,
                         _mod.MAVLink_hil_gps_message, _mod.MAVLink_system_time_message,
                         _mod.MAVLink_prunefc_hil_encoders_message)
        # decoded: what the sensors read, and the truth only when it is flown on (``truth``); on the
        # sensors the truth frames are CRC-checked (and logged) but not unpacked, two frames a tick saved
        self._wanted = {_mod.MAVLINK_MSG_ID_HIL_SENSOR, _mod.MAVLINK_MSG_ID_HIL_GPS,
                        _mod.MAVLINK_MSG_ID_PRUNEFC_HIL_ENCODERS}
        if truth:
            self._wanted |= {_mod.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, _mod.MAVLINK_MSG_ID_PRUNEFC_HIL_STATE}
        self.scanner = HilScanner(self._classes, self._wanted)
        self.framer = Framer(sysid, compid)
        self.encode_arm_controls = self.framer.encoder(_mod.MAVLink_prunefc_hil_arm_controls_message)
        self.encode_actuator_controls = self.framer.encoder(_mod.MAVLink_hil_actuator_controls_message)
        self._actuators = _actuator_packer(sysid, compid)
        self.counters = LinkCounters()
        self.retry_s = retry_s
        self._next_try = 0.0
        self.connects = 0
        self.disconnects = 0
        self.tlog = tlog
        self.last_rx_wall = 0.0
        self._bad_seen = 0
        self._conn_bytes = 0          # bytes received on the current connection
        self._rx = bytearray(65536)
        self._rx_view = memoryview(self._rx)
        self._connected_at = 0.0
        self.mute_reports = 0         # connections on which the plant sent nothing for MUTE_PLANT_S
        self._mute_reported = False

    @property
    def connected(self) -> bool:
        """True while a TCP connection to the plant is open."""
        return self.sock is not None

    def fileno(self) -> int:
        """The socket's descriptor (for select); -1 when not connected."""
        return self.sock.fileno() if self.sock is not None else -1

    def ensure_connected(self) -> bool:
        """Try to connect if not connected and the retry interval has passed; True when connected."""
        if self.sock is not None:
            return True
        now = self.wall.monotonic()
        if now < self._next_try:
            return False
        self._next_try = now + self.retry_s
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.settimeout(self.retry_s)
        try:
            s.connect((self.host, self.port))
        except OSError:
            s.close()
            return False
        s.setblocking(False)
        self.sock = s
        self._new_scanner()
        self.connects += 1
        self.last_rx_wall = now
        self._conn_bytes = 0
        self._connected_at = now
        self._mute_reported = False
        return True

    def newly_mute(self, timeout_s: float = MUTE_PLANT_S, now: float | None = None) -> bool:
        """True once per connection when the plant has sent nothing at all ``timeout_s`` after connecting.

        A TCP connect completes in the kernel as soon as the server's listen
        queue has room, even if the server never accepts it (busy, wedged), so
        "connected" alone does not mean a plant is there.  A plant normally sends
        its first state right after accepting; one held at t = 0 (a hold point
        at the start) legitimately sends nothing until released, so the
        connection is only *reported*, not dropped: dropping it would disturb a
        scripted run waiting at its first hold.
        """
        if self.sock is None or self._conn_bytes or self._mute_reported:
            return False
        now = self.wall.monotonic() if now is None else now
        if now - self._connected_at < timeout_s:
            return False
        self._mute_reported = True
        self.mute_reports += 1
        return True

    def _new_scanner(self) -> None:
        # a fresh scanner per connection: no half frame of the old stream survives a reconnect
        self.counters.rx_dropped += self.scanner.bad - self._bad_seen
        self.scanner = self._scanner_cls(self._classes, self._wanted)
        self._bad_seen = 0

    def _drop(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None
            self.disconnects += 1

    def actuator_frames(self, time_usec: int, lengths: np.ndarray, folds: np.ndarray, controls, mode: int,
                        flags: int) -> bytes:
        """A tick's ``PRUNEFC_HIL_ARM_CONTROLS`` + ``HIL_ACTUATOR_CONTROLS`` (float32 arrays of 4 arm
        lengths and folds; ``controls`` 16 float32 values, an array or a list), in the framer's sequence."""
        fr = self.framer
        c = self._actuators
        if c is not None and type(controls) is np.ndarray:
            data = c.pack(fr.seq, time_usec, lengths, folds, controls, flags, mode)
            fr.seq = (fr.seq + 2) & 0xFF
            return data
        if type(controls) is np.ndarray:
            controls = controls.tolist()
        return (self.encode_arm_controls(time_usec, lengths.tolist(), folds.tolist())
                + self.encode_actuator_controls(time_usec, controls, mode, flags))

    def actuator_packer(self, lengths: np.ndarray, folds: np.ndarray, controls: np.ndarray):
        """``pack(time_usec, flags, mode) -> bytes``: :meth:`actuator_frames` of these three float32 arrays as
        they are at each call (arrays that stay the same objects tick after tick, bound once in C), in the
        framer's sequence; None without the C packer."""
        c = self._actuators
        if c is None:
            return None
        c.bind(lengths, folds, controls, self.framer)
        return c.pack_next

    def send_bytes(self, data: bytes) -> bool:
        """Write whole frames to the plant; False (and disconnected) if the connection broke."""
        if self.sock is None:
            return False
        view = memoryview(data)
        deadline = self.wall.monotonic() + 1.0
        while view:
            try:
                n = self.sock.send(view)
                view = view[n:]
            except (BlockingIOError, InterruptedError):
                # the plant is not reading: wait for it briefly rather than tear a frame in half
                left = deadline - self.wall.monotonic()
                if left <= 0 or not select.select([], [self.sock], [], left)[1]:
                    self.counters.tx_errors += 1
                    self._drop()
                    return False
            except OSError:
                self.counters.tx_errors += 1
                self._drop()
                return False
        self.counters.tx_frames += 1
        if self.tlog is not None:
            self.tlog.write_many(data)
        return True

    def poll(self, out: list) -> int:
        """Read what the plant sent (non-blocking); ``(msgid, fields)`` go to ``out``. Returns bytes read."""
        if self.sock is None:
            return 0
        total = 0
        sc = self.scanner
        rx, view = self._rx, self._rx_view      # one receive buffer: no 64 KiB bytes object per tick
        while True:
            try:
                n = self.sock.recv_into(rx)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop()
                break
            if not n:
                self._drop()
                break
            total += n
            self._conn_bytes += n
            self._feed(view[:n], out)
            if n < len(rx):
                break
        if sc.bad != self._bad_seen:
            self.counters.rx_dropped += sc.bad - self._bad_seen
            self._bad_seen = sc.bad
        self.counters.rx_bytes += total
        if total:
            self.last_rx_wall = self.wall.monotonic()
        return total

    def _feed(self, data: bytes, out: list) -> None:
        sc = self.scanner
        for msgid, _sys, _comp, fields in sc.feed(data):
            out.append((msgid, fields))
        self.counters.rx_frames += len(sc.raw)
        if self.tlog is not None:
            for frame in sc.raw:
                self.tlog.write(frame)

    def close(self) -> None:
        """Close the connection (no reconnect until :meth:`ensure_connected`)."""
        self._drop()
