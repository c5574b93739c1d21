"""The HIL link against a plant that accepts TCP connections in the kernel but never talks.

A connect() completes as soon as the server's listen queue has room, even if
the server never calls accept(); "connected" alone then says nothing about the
plant.  The firmware reports such a mute connection once (it does not drop it:
a plant held at t = 0 is legitimately silent until released).  Oracle: the
counters and the STATUSTEXT; a connection that delivered bytes is never
reported.
"""
from __future__ import annotations

import select
import socket

from support.bench import Bench, texts

from firmware_py.links import MUTE_PLANT_S, HilLink


def _listener() -> socket.socket:
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)                 # not accepted until the test says so
    return srv


def test_a_mute_connection_is_reported_once_and_a_talking_one_never():
    srv = _listener()
    link = HilLink("127.0.0.1", srv.getsockname()[1], 1)
    try:
        assert link.ensure_connected()
        t0 = link._connected_at
        assert not link.newly_mute(now=t0 + MUTE_PLANT_S - 0.1)
        assert link.newly_mute(now=t0 + MUTE_PLANT_S + 0.1)
        assert not link.newly_mute(now=t0 + 100.0)                     # once per connection
        assert link.connected and link.mute_reports == 1               # not dropped
        conn, _ = srv.accept()
        conn.sendall(b"\x00junk")
        select.select([link.sock], [], [], 2.0)
        link.poll([])
        assert link.counters.rx_bytes > 0
        link.close()
        link._next_try = 0.0
        assert link.ensure_connected()                                  # a new connection: a fresh report
        conn2, _ = srv.accept()
        conn2.sendall(b"\x00")
        select.select([link.sock], [], [], 2.0)
        link.poll([])
        assert not link.newly_mute(now=link._connected_at + 1000.0)    # it talked: a hold is not mute
        conn.close()
        conn2.close()
    finally:
        link.close()
        srv.close()


def test_the_firmware_says_so(tmp_path):
    srv = _listener()
    b = Bench(tmp_path, hil_port=srv.getsockname()[1])
    try:
        assert b.fw.hil.ensure_connected()
        n = len(b.sent)
        b.fw._wall_fallback()
        assert not [t for t in texts(b.sent[n:]) if "mute" in t]
        b.fw.hil._connected_at -= MUTE_PLANT_S + 1
        b.fw._wall_fallback()
        b.fw._wall_fallback()
        found = [t for t in texts(b.sent[n:]) if "plant link mute" in t]
        assert len(found) == 1 and b.fw.hil.connected                          # once, not dropped
    finally:
        b.close()
        srv.close()
