"""The sim's UDP control port: how runners see and steer the plant behind the HIL link.

MAVLink (the prunefc dialect) over UDP.  Every address that sends a datagram
becomes a peer (the last 8 are kept) and gets, from then on:

- ``HEARTBEAT`` once a second and on every hold or release; ``system_status``
  is ``MAV_STATE_STANDBY`` while held, ``MAV_STATE_CRITICAL`` while the
  firmware is silent, else ``MAV_STATE_ACTIVE``; ``custom_mode`` counts the holds;
- the plant report (``PRUNEFC_HIL_STATE`` + ``PRUNEFC_HIL_TRUTH``) every
  ``telemetry_period_s`` of plant time, and with each heartbeat of a hold or release;
- the server's messages as ``STATUSTEXT``.

Commands (``COMMAND_LONG``, each answered with a ``COMMAND_ACK``):
``MAV_CMD_DO_PAUSE_CONTINUE`` param1 = 0 holds at param2 seconds of plant time
(NaN or negative: the next tick; a time already passed is refused), param1 = 1
releases; ``MAV_CMD_REQUEST_MESSAGE`` sends a heartbeat and the plant report now.
Anything else is ``MAV_RESULT_UNSUPPORTED``.
"""
from __future__ import annotations

import math
import socket
from typing import Any, Protocol

from .encoders import SIM_COMPID, SIM_SYSID, ReportEncoder
from .world import usec

MAX_PEERS = 8


class HoldServer(Protocol):
    """What the control port needs of the server it fronts (:class:`sim_bridge.hil.HilServer`)."""

    plant: Any
    held: bool

    @property
    def silent(self) -> bool:
        """True while the firmware is silent (or has not connected yet)."""

    @property
    def hold_count(self) -> int:
        """Holds entered so far."""

    def release(self) -> bool:
        """Leave the held state; False if not held."""

    def hold_at(self, t_usec: int) -> None:
        """Add a hold point (plant time, us)."""

    def log(self, text: str, to_peers: bool = True, severity: int = 6) -> None:
        """Report ``text`` on stderr and, if asked, to the peers."""


class ControlPort:
    """The control port's socket, its peers, what they are sent and the commands they send.

    Built unbound (no socket: every send is a no-op) so a server without a
    control port needs no special case; :meth:`bind` opens it.
    """

    def __init__(self, server: HoldServer, mav_module, telemetry_period_s: float) -> None:
        self.server = server
        self.m = mav_module
        self.mav = mav_module.MAVLink(None, srcSystem=SIM_SYSID, srcComponent=SIM_COMPID)
        self.mav.robust_parsing = True
        self.report = ReportEncoder(mav_module, self.mav)
        self.telemetry_period_s = telemetry_period_s
        self.sock: socket.socket | None = None
        self.peers: list[tuple[str, int]] = []
        self._last_hb = 0.0
        self._next_telemetry_usec = 0

    # -- socket
    def bind(self, host: str, port: int) -> tuple[str, int]:
        """Open the UDP socket on ``(host, port)`` (0 = any free port); returns its address."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)      # polled between ticks: an empty port costs one failed recvfrom
        self.sock.bind((host, port))
        return self.sock.getsockname()

    def close(self) -> None:
        """Close the socket (the port stays usable as an unbound one)."""
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
        self.sock = None

    # -- sending
    def send(self, msg, peer: tuple[str, int] | None = None) -> None:
        """Pack ``msg`` in the link's sequence and send it to ``peer``, or to every peer."""
        if self.sock is None:
            return
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF   # pack() alone leaves it (pymavlink counts in send())
        for addr in ([peer] if peer else self.peers):
            try:
                self.sock.sendto(buf, addr)
            except OSError:
                pass

    def say(self, text: str, severity: int = 6) -> None:
        """``text`` (cut to STATUSTEXT's 50 characters) to every peer."""
        if self.peers:
            self.send(self.m.MAVLink_statustext_message(severity, text[:50].encode()))

    def heartbeat_msg(self):
        """The sim's heartbeat: hold/silence state in ``system_status``, the hold count in ``custom_mode``."""
        m, s = self.m, self.server
        status = m.MAV_STATE_STANDBY if s.held else m.MAV_STATE_CRITICAL if s.silent else m.MAV_STATE_ACTIVE
        return m.MAVLink_heartbeat_message(m.MAV_TYPE_GENERIC, m.MAV_AUTOPILOT_INVALID, 0, s.hold_count, status, 3)

    def heartbeat_if_due(self, now: float) -> None:
        """The 1 Hz heartbeat to the peers, ``now`` being the wall clock (s)."""
        if now - self._last_hb >= 1.0:
            self._last_hb = now
            if self.peers:
                self.send(self.heartbeat_msg())

    def announce(self) -> None:
        """Tell the peers the hold state and the plant time now."""
        if not self.peers:
            return
        for msg in [self.heartbeat_msg()] + self.report.messages(self.server.plant):
            self.send(msg)

    def telemetry(self) -> None:
        """The periodic plant report, when ``telemetry_period_s`` of plant time has passed since the last."""
        plant = self.server.plant
        if self.peers and plant.time_usec >= self._next_telemetry_usec:
            self._next_telemetry_usec = plant.time_usec + usec(self.telemetry_period_s)
            data = self.report.datagram(plant)
            for addr in self.peers:
                try:
                    self.sock.sendto(data, addr)
                except OSError:
                    pass

    # -- receiving
    def read(self) -> bool:
        """Serve one datagram; False when there was none (or it did not parse)."""
        try:
            data, addr = self.sock.recvfrom(65536)
        except OSError:
            return False
        if addr not in self.peers:
            if len(self.peers) >= MAX_PEERS:
                self.peers.pop(0)
            self.peers.append(addr)
            self.send(self.heartbeat_msg(), addr)
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            return False
        for msg in msgs:
            if msg.get_type() == "COMMAND_LONG":
                self._on_command(msg, addr)
        return True

    def drain(self) -> None:
        """Serve every datagram waiting, without blocking."""
        if self.sock is not None:
            while self.read():
                pass

    def _ack(self, msg, result: int, addr) -> None:
        self.send(self.m.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                     msg.get_srcSystem(), msg.get_srcComponent()), addr)

    def _on_command(self, msg, addr) -> None:
        m, s = self.m, self.server
        if msg.command == m.MAV_CMD_DO_PAUSE_CONTINUE:
            if msg.param1 == 1:                           # continue
                self._ack(msg, m.MAV_RESULT_ACCEPTED if s.release() else m.MAV_RESULT_DENIED, addr)
            elif msg.param1 == 0:                         # pause, at param2 seconds (NaN/<0: next tick)
                t = msg.param2
                if math.isfinite(t) and t >= 0 and usec(t) < s.plant.time_usec:
                    self._ack(msg, m.MAV_RESULT_DENIED, addr)
                    s.log(f"hold at {t:.3f} s refused: plant is already at {s.plant.time_s:.3f} s")
                    return
                s.hold_at(usec(t) if math.isfinite(t) and t >= 0 else -1)
                self._ack(msg, m.MAV_RESULT_ACCEPTED, addr)
            else:
                self._ack(msg, m.MAV_RESULT_DENIED, addr)
        elif msg.command == m.MAV_CMD_REQUEST_MESSAGE:
            self._ack(msg, m.MAV_RESULT_ACCEPTED, addr)
            self.send(self.heartbeat_msg(), addr)
            for r in self.report.messages(s.plant):
                self.send(r, addr)
        else:
            self._ack(msg, m.MAV_RESULT_UNSUPPORTED, addr)
