"""An in-process firmware for the reliability tests: no threads, no plant process, every reply captured.

:class:`Bench` builds a real :class:`firmware_py.app.Firmware` (its UDP links bind
free ports but nobody talks to them), feeds it plant states directly into its
HIL receive path (so each state runs exactly one control tick, as in
lockstep), hands GCS messages straight to its message handler, and records
every message the firmware sends on its GCS links.  Deterministic and fast:
a catalogue of hundreds of cases runs in seconds.  The firmware's wall clock
is a :class:`prunefc.wallclock.ManualClock` that moves only when a test says
(``bench.wall.advance``): plant time is what the states say, wall time is what
the test says, and neither depends on how fast this machine runs.
"""
from __future__ import annotations

import math

import numpy as np

from firmware_py import vehicle as V
from firmware_py.app import (
    MSG_HIL_STATE_QUATERNION,
    MSG_PRUNEFC_HIL_STATE,
    Firmware,
    FirmwareConfig,
)
from prunefc.wallclock import ManualClock, WallClock

from .fakes import core_controller, free_port, m


def capture_into(sent: list):
    """A stand-in for ``GcsLink.send`` (same signature) that keeps the messages instead of sending them."""
    def send(msg, payload=None) -> None:
        sent.append(msg)
    return send


class Bench:
    """Firmware + direct state feed + captured replies."""

    def __init__(self, tmp_path, name: str = "fw", capture: bool = True, remote=None, wall: WallClock | None = None,
                 **cfg) -> None:
        self.param_file = str(tmp_path / f"{name}.param")
        self.wall = ManualClock() if wall is None else wall
        self.fw = Firmware(FirmwareConfig(hil_port=cfg.pop("hil_port", None) or free_port(), gcs_port=0, api_port=0, gcs_remote=remote,
                                          api_remote=remote, param_file=cfg.pop("param_file", self.param_file),
                                          controller=cfg.pop("controller", core_controller()),
                                          quiet=cfg.pop("quiet", True),
                                          # the bench feeds exact plant states (the truth frames)
                                          state_source=cfg.pop("state_source", "truth"), **cfg), wall=self.wall)
        self.fw.handler.notice_interval_s = 0.0          # every refusal of a stream says why (no rate limit)
        self.fw.repeats.interval_s = 0.0                 # and every repeated warning goes out (tests of the limit set it)
        self.sent: list = []          # what the API link (the one the bench talks on) sent
        self.sent_gcs: list = []      # what the other GCS link sent (broadcasts appear on both)
        if capture:
            self.fw.gcs_links[1].send = capture_into(self.sent)      # capture, do not transmit
            self.fw.gcs_links[0].send = capture_into(self.sent_gcs)
        self.link = self.fw.gcs_links[1]
        self.t_us = 0
        af = self.fw.airframe
        self.lengths = [float(af.arm_length_nominal)] * 4
        self.folds = [0.0] * 4

    # --- plant side ----------------------------------------------------------------------------------
    def state(self, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0), n: int = 1) -> None:
        """Feed ``n`` plant states 1 ms apart (each runs one control tick)."""
        for _ in range(n):
            self.t_us += 1000
            t = self.t_us
            self.fw._hil_rx.append((MSG_HIL_STATE_QUATERNION, (t, *quat, 0.0, 0.0, 0.0) + (0,) * 11))
            self.fw._hil_rx.append((MSG_PRUNEFC_HIL_STATE, (t, *pos, *vel, *self.lengths, *self.folds)))
            self.fw._on_hil_messages()

    # --- GCS side ------------------------------------------------------------------------------------
    def send(self, msg, srcsys: int = 255, srccomp: int = 190) -> list:
        """Hand one message to the firmware as if it came from ``srcsys``; returns what it sent back."""
        mav = m.MAVLink(None, srcSystem=srcsys, srcComponent=srccomp)
        decoded = m.MAVLink(None).decode(bytearray(msg.pack(mav)))   # through the wire format: float32 fields
        n = len(self.sent)
        self.fw.handler.handle(self.link, decoded)
        return self.sent[n:]

    def deliver(self, frame: bytes) -> None:
        """Send raw bytes to the API link's UDP port and let the firmware read them (parse, signing, dispatch)."""
        import socket
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(frame, ("127.0.0.1", self.link.port))
        import select
        select.select([self.link.sock], [], [], 1.0)
        self.fw._service_gcs(self.link)

    def command(self, cmd: int, *p: float, use_int: bool = False, target=(1, 1)):
        """COMMAND_LONG (or COMMAND_INT) -> (COMMAND_ACK or None, texts)."""
        p = list(p) + [0.0] * (7 - len(p))
        if use_int:
            msg = m.MAVLink_command_int_message(*target, m.MAV_FRAME_LOCAL_NED, cmd, 0, 0, *p[:4],
                                                0, 0, p[6])
        else:
            msg = m.MAVLink_command_long_message(*target, cmd, 0, *p)
        out = self.send(msg)
        acks = [x for x in out if x.get_type() == "COMMAND_ACK"]
        return (acks[0] if acks else None), texts(out)

    # --- states used by the catalogue ----------------------------------------------------------------
    def on_ground(self, armed: bool) -> "Bench":
        """Standing at home, armed or not."""
        self.state(n=20)
        if armed:
            ack, _ = self.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == m.MAV_RESULT_ACCEPTED
            self.state(n=5)
        return self

    def airborne(self, height: float = 2.0) -> "Bench":
        """Armed, took off and hovering ``height`` m above home (position mode)."""
        self.on_ground(armed=True)
        ack, _ = self.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, height)
        assert ack.result == m.MAV_RESULT_ACCEPTED
        self.state(pos=(0.0, 0.0, -height), n=20)
        veh = self.fw.vehicle
        assert veh.mode == V.MODE_POSITION and veh.landed_state == V.LANDED_IN_AIR
        return self

    def falling(self, height: float = 2.0) -> "Bench":
        """Disarmed, 2 m above home and falling."""
        self.state(n=20)
        self.state(pos=(0.0, 0.0, -height), vel=(0.0, 0.0, 3.0), n=5)
        return self

    def snapshot(self) -> tuple:
        """Everything a refusal must leave alone: vehicle state, core setpoint, arms, controller, parameters."""
        fw = self.fw
        veh = fw.vehicle
        lc, fc = fw.core.deform_command()
        return (veh.armed, veh.mode, veh.landed_state, veh.home, veh.target_pos, veh.target_yaw, veh.target_att,
                tuple(fw.core.setpoint.tolist()), fw.core.armed, tuple(lc.tolist()), tuple(fc.tolist()),
                fw.core.controller, fw.core.kernels, tuple(fw.params.values().items()))

    def close(self) -> None:
        """Close the firmware's sockets."""
        self.fw.close()


def texts(msgs) -> list[str]:
    """STATUSTEXTs among ``msgs``, chunks (MAVLink 2 ``id``/``chunk_seq``) joined."""
    out, parts = [], {}
    for msg in msgs:
        if msg.get_type() != "STATUSTEXT":
            continue
        t = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else msg.text
        t = t.split("\x00", 1)[0]
        if not msg.id:
            out.append(t)
            continue
        parts.setdefault(msg.id, []).append(t)
        if len(t) < 50:
            out.append("".join(parts.pop(msg.id)))
    return out


def f32(x: float) -> float:
    """float32 rounding (what the wire does to a float field)."""
    return float(np.float32(x))
