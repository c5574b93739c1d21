"""Our framing of pymavlink's payloads against pymavlink's own ``pack``, for every message of the dialect."""
from __future__ import annotations

import numpy as np

from prunefc.dialect import mavlink
from prunefc.mavwire import frame_v2, payload_of

m = mavlink()


def _value(ftype: str, n: int, rng):
    if ftype == "char":
        return "".join(chr(c) for c in rng.integers(33, 127, int(rng.integers(0, n + 1)))).encode()
    if ftype in ("float", "double"):
        v = [float(np.float32(x)) for x in rng.normal(0, 100, n or 1)]
    elif ftype.startswith("uint"):
        v = [int(x) for x in rng.integers(0, 2 ** min(int(ftype[4:-2]), 62), n or 1)]
    else:
        bits = int(ftype[3:-2])
        v = [int(x) for x in rng.integers(-2 ** (min(bits, 62) - 1), 2 ** (min(bits, 62) - 1), n or 1)]
    if rng.random() < 0.3:                  # trailing zeros: MAVLink 2 truncates them
        v = [0 * x for x in v]
    return v if n else v[0]


def _classes():
    return sorted({c for c in m.mavlink_map.values()}, key=lambda c: c.id)


def test_frame_v2_of_payload_of_is_pymavlinks_pack_for_every_message():
    rng = np.random.default_rng(11)
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    checked = 0
    for cls in _classes():
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        for _ in range(3):
            msg = cls(*[_value(t, lengths[f], rng) for f, t in zip(cls.fieldnames, cls.fieldtypes)])
            mav.seq = int(rng.integers(256))
            ref = msg.pack(mav)
            got = frame_v2(mav.seq, 1, 1, cls.id, bytes((cls.crc_extra,)), payload_of(msg))
            assert got == ref, cls.msgname
            assert "_pack" not in vars(msg)       # the instance is left as it was
            checked += 1
    assert checked > 3 * 100


def test_gcs_link_sequence_advances_per_frame():
    """Ground stations count lost frames from sequence gaps: every frame a link sends takes the next number."""
    import socket

    from firmware_py.links import GcsLink
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    link = GcsLink("gcs", 0, rx.getsockname(), sysid=1)
    try:
        parser = m.MAVLink(None)
        seqs = []
        for k in range(300):
            link.send(m.MAVLink_heartbeat_message(2, 12, 0, k, 4, 3))
            data = rx.recv(2048)
            msg = parser.parse_char(data)
            assert msg is not None and msg.custom_mode == k
            seqs.append(msg.get_seq())
        assert seqs == [k % 256 for k in range(300)]
    finally:
        link.close()
        rx.close()


def test_c_framer_is_the_python_definition():
    from prunefc import mavwire
    rng = np.random.default_rng(12)
    for _ in range(2000):
        n = int(rng.integers(0, 256))
        payload = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        if n and rng.random() < 0.4:
            payload = payload[:int(rng.integers(0, n))] + bytes(int(rng.integers(1, 30)))   # trailing zeros
        args = (int(rng.integers(256)), int(rng.integers(256)), int(rng.integers(256)), int(rng.integers(1 << 24)),
                bytes((int(rng.integers(256)),)), payload[:255])
        assert mavwire.frame_v2(*args) == mavwire.frame_v2_python(*args)


def test_the_c_actuator_frames_are_the_two_framer_encoders():
    """``prunefc._mavscan.ActuatorFrames`` against ``Framer.encoder`` of both messages (the definition):
    random and edge values (NaN, infinities, -0.0, denormals, zeros that MAVLink 2 truncates), every
    sequence number including the wrap, both entry points."""
    import pytest

    _mavscan = pytest.importorskip("prunefc._mavscan")
    from prunefc.mavwire import Framer

    arm_cls, act_cls = m.MAVLink_prunefc_hil_arm_controls_message, m.MAVLink_hil_actuator_controls_message
    packer = _mavscan.ActuatorFrames(arm_cls, act_cls, 7, 1)
    ref = Framer(7, 1)
    enc_arm, enc_act = ref.encoder(arm_cls), ref.encoder(act_cls)
    rng = np.random.default_rng(5)
    edge = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1e-42, 1.0, 3.4e38], dtype=np.float32)
    lengths, folds, controls = (np.zeros(n, dtype=np.float32) for n in (4, 4, 16))
    nxt = Framer(7, 1)
    packer.bind(lengths, folds, controls, nxt)
    for k in range(1500):
        for a in (lengths, folds, controls):
            a[:] = rng.normal(0, 2, a.size).astype(np.float32)
            if rng.random() < 0.3:
                a[:] = rng.choice(edge, a.size)
            if rng.random() < 0.2:
                a[:] = 0.0
        t = int(rng.integers(0, 1 << 63)) if k % 3 else 0
        flags, mode = int(rng.integers(0, 1 << 63)) * (k % 2), int(rng.integers(0, 256))
        seq = ref.seq
        want = enc_arm(t, lengths.tolist(), folds.tolist()) + enc_act(t, controls.tolist(), mode, flags)
        assert packer.pack(seq, t, lengths, folds, controls, flags, mode) == want
        assert packer.pack_bound(seq, t, flags, mode) == want
        nxt.seq = seq
        assert packer.pack_next(t, flags, mode) == want and nxt.seq == (seq + 2) & 0xFF
    assert ref.seq == 1500 * 2 % 256
    with pytest.raises(ValueError):
        packer.pack(0, 0, lengths[:3], folds, controls, 0, 0)
    with pytest.raises(ValueError):          # a layout it does not pack
        _mavscan.ActuatorFrames(act_cls, arm_cls, 1, 1)


def test_the_c_actuator_frames_are_what_pymavlink_packs():
    """The protocol's definition itself: pymavlink's own ``pack`` of both messages at the same sequence."""
    import pytest

    _mavscan = pytest.importorskip("prunefc._mavscan")
    arm_cls, act_cls = m.MAVLink_prunefc_hil_arm_controls_message, m.MAVLink_hil_actuator_controls_message
    packer = _mavscan.ActuatorFrames(arm_cls, act_cls, 1, 1)
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    rng = np.random.default_rng(9)
    for k in range(300):
        lengths = rng.uniform(0.1, 0.3, 4).astype(np.float32)
        folds = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
        controls = np.zeros(16, dtype=np.float32)
        controls[:4] = rng.uniform(0.0, 1.0, 4)
        t, seq = int(rng.integers(0, 1 << 40)), k % 256
        mav.seq = seq
        want = arm_cls(t, lengths.tolist(), folds.tolist()).pack(mav)
        mav.seq = (seq + 1) % 256
        want += act_cls(t, controls.tolist(), 129, 1).pack(mav)
        assert packer.pack(seq, t, lengths, folds, controls, 1, 129) == want
