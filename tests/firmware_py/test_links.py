"""The firmware's HIL scanner against pymavlink's framing (independent oracle), under segmentation and damage."""
from __future__ import annotations

import numpy as np
from support.fakes import m

from firmware_py.links import HilLink, HilScanner

CLASSES = HilLink("127.0.0.1", 1, 1)._classes


def _frames(mav, rng, n):
    out = []
    for k in range(n):
        t = 1000 * k
        q = rng.normal(size=4).tolist()
        out.append(("HIL_STATE_QUATERNION", t, m.MAVLink_hil_state_quaternion_message(
            t, q, *rng.normal(size=3).tolist(), 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)))
        out.append(("PRUNEFC_HIL_STATE", t, m.MAVLink_prunefc_hil_state_message(
            t, rng.normal(size=3).tolist(), rng.normal(size=3).tolist(), [0.2] * 4, [0.0] * 4).pack(mav)))
    return out


def test_every_frame_survives_any_segmentation():
    rng = np.random.default_rng(1)
    mav = m.MAVLink(None, 1, 25)
    frames = _frames(mav, rng, 200)
    stream = b"".join(f for _, _, f in frames)
    sc = HilScanner(CLASSES)
    got = []
    i = 0
    while i < len(stream):
        step = int(rng.integers(1, 90))
        got += sc.feed(stream[i:i + step])
        i += step
    assert [g[0] for g in got] == [getattr(m, f"MAVLINK_MSG_ID_{name}") for name, _, _ in frames]
    assert [g[3][0] for g in got] == [t for _, t, _ in frames]       # time_usec is the first wire field
    assert sc.bad == 0


def test_damage_is_counted_and_never_hides_a_following_frame():
    rng = np.random.default_rng(2)
    mav = m.MAVLink(None, 1, 25)
    frames = _frames(mav, rng, 300)
    sc = HilScanner(CLASSES)
    kept = 0
    for k in range(0, len(frames), 2):
        a, b = frames[k][2], frames[k + 1][2]
        bogus = bytearray(a)
        bogus[1] = int(rng.integers(0, 256))                  # a damaged length byte
        junk = rng.integers(0, 256, int(rng.integers(0, 30)), dtype=np.uint8).tobytes()
        out = sc.feed(junk + bytes(bogus) + a + b)            # lockstep: nothing more until we answer
        ids = [o[0] for o in out]
        assert m.MAVLINK_MSG_ID_PRUNEFC_HIL_STATE in ids, k
        kept += ids.count(m.MAVLINK_MSG_ID_HIL_STATE_QUATERNION) >= 1
    assert kept == len(frames) // 2
    assert sc.bad >= len(frames) // 2


def test_random_bytes_never_decode_as_frames():
    rng = np.random.default_rng(3)
    sc = HilScanner(CLASSES)
    for _ in range(2000):
        assert sc.feed(rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes()) == []
    assert sc.bad > 0 and len(sc._buf) <= 1 << 16


def test_held_frames_go_out_whole_in_order_in_datagrams_under_the_mtu():
    import socket

    from firmware_py.links import MAX_DATAGRAM, GcsLink
    from prunefc.dialect import mavlink
    m = mavlink()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    link = GcsLink("gcs", 0, rx.getsockname(), sysid=1)
    try:
        link.hold()
        for k in range(120):           # ~40 bytes each: several datagrams' worth
            link.send(m.MAVLink_statustext_message(6, f"frame {k}".encode(), k, 0))
        link.release()
        parser = m.MAVLink(None)
        got, sizes = [], []
        while len(got) < 120:
            data = rx.recv(65535)
            sizes.append(len(data))
            msgs = parser.parse_buffer(data) or []
            assert parser.buf_len() == 0   # only whole frames in a datagram
            got += msgs
        assert [g.id for g in got] == list(range(120))
        assert [g.get_seq() for g in got] == [k % 256 for k in range(120)]
        assert 1 < len(sizes) < 120 and max(sizes) <= MAX_DATAGRAM
        assert link.counters.tx_frames == 120
        link.send(m.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))   # not held: its own datagram
        assert parser.parse_buffer(rx.recv(65535))[0].get_type() == "HEARTBEAT"
    finally:
        link.close()
        rx.close()
