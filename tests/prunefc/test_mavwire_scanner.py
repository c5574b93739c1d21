"""The C frame scanner against the Python definition, on streams built to hit every branch."""
from __future__ import annotations

import numpy as np
import pytest

from prunefc import mavwire
from prunefc.dialect import mavlink

m = mavlink()
CLASSES = [m.MAVLink_hil_sensor_message, m.MAVLink_hil_actuator_controls_message,
           m.MAVLink_prunefc_hil_encoders_message, m.MAVLink_hil_gps_message]
_mavscan = pytest.importorskip("prunefc._mavscan")


def _frames(rng, mav) -> list[bytes]:
    """Valid frames of known ids (some with zero fields, so MAVLink 2 truncates them), one unknown id."""
    out = [m.MAVLink_hil_sensor_message(int(rng.integers(1 << 40)), *rng.normal(size=13).tolist(), 0x3F, 0).pack(mav),
           m.MAVLink_hil_actuator_controls_message(int(rng.integers(1 << 40)), rng.random(16).tolist(), 0, 1).pack(mav),
           m.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 0, 0).pack(mav),
           m.MAVLink_prunefc_hil_encoders_message(7, rng.random(4).tolist(), [0.0] * 4).pack(mav),
           m.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(mav)]
    return out


def _stream(seed: int) -> bytes:
    rng = np.random.default_rng(seed)
    mav = m.MAVLink(None, srcSystem=1, srcComponent=25)
    parts = []
    for _ in range(60):
        kind = rng.integers(8)
        frames = _frames(rng, mav)
        f = bytearray(frames[int(rng.integers(len(frames)))])
        if kind == 0:                          # a damaged byte anywhere (CRC, length, magic, msgid)
            f[int(rng.integers(len(f)))] ^= 1 << int(rng.integers(8))
        elif kind == 1:                        # junk, sometimes containing magic bytes
            f = bytearray(rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8).tobytes())
            if rng.random() < 0.5:
                f[0] = 0xFD
        elif kind == 2:                        # a frame cut short
            f = f[:int(rng.integers(1, len(f)))]
        elif kind == 3:                        # flagged as signed (incompat bit): skipped, never read
            f[2] |= 1
            f += bytes(13)
        parts.append(bytes(f))
    return b"".join(parts)


@pytest.mark.parametrize("seed", range(12))
def test_c_scanner_gives_the_python_scanners_frames_counters_and_leftover(seed):
    rng = np.random.default_rng(100 + seed)
    data = _stream(seed)
    wanted = None if seed % 2 else {m.MAVLINK_MSG_ID_HIL_SENSOR, m.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS}
    py, c = mavwire.PyScanner(CLASSES, wanted), _mavscan.CScanner(CLASSES, wanted)
    i = 0
    while i < len(data):                       # the same random chunking for both
        k = int(rng.integers(1, 200))
        chunk = data[i:i + k]
        i += k
        assert c.feed(chunk) == py.feed(chunk)
        assert c.raw == py.raw
        assert (c.bad, c.ignored, c.frames) == (py.bad, py.ignored, py.frames)
        assert bytes(c._buf) == bytes(py._buf)
    assert py.frames > 10                      # the stream did carry frames (the test is not vacuous)


def test_the_module_scanner_is_the_c_one_when_built():
    assert mavwire.Scanner is _mavscan.CScanner


def test_an_endless_unframed_stream_is_dropped_by_both():
    py, c = mavwire.PyScanner(CLASSES), _mavscan.CScanner(CLASSES)
    junk = b"\xfd\xff" + bytes(70000)
    assert c.feed(junk) == py.feed(junk) == []
    assert c.bad == py.bad and len(c._buf) == len(py._buf) <= 1 << 16
