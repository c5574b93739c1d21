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
