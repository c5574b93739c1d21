"""Signing under attack and across restarts, beyond tests/firmware_py/test_links_signing.py.

- A forged frame (wrong key) that spoofs the ground station's stream id with a
  huge timestamp must not lock the genuine ground station out (pymavlink
  records the timestamp before checking the signature; the firmware's links
  restore it on failure: ``firmware_py.links.harden_signature_check``).
- The signing timestamp stays monotonic across restarts, after a crash (no
  clean exit) and with the wall clock stepped back an hour; oracle: a
  pymavlink parser holding the key, which followed the first run's stream,
  accepts the restarted firmware's frames (it refuses any timestamp that does
  not increase).
- The key never appears on stderr, in a repr of the configuration, in the
  timestamp file or in the tlog.
"""
from __future__ import annotations

import hashlib
import socket
import struct

from support.bench import Bench, capture_into
from support.fakes import m

from firmware_py.links import SigningTimestampStore, signing_timestamp_now
from prunefc.wallclock import ManualClock, WallClock

KEY = hashlib.sha256(b"prunefc reliability key").digest()
OTHER = hashlib.sha256(b"intruder").digest()


def _signer(key: bytes, wall: WallClock, link_id: int = 7, ts: int | None = None, sysid: int = 255,
            compid: int = 190):
    """A GCS's signing MAVLink instance whose clock is ``wall`` (the firmware's, unless a test says otherwise)."""
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = signing_timestamp_now(wall) if ts is None else ts
    mav.signing.sign_outgoing = True
    return mav


def _arm(mav, value: int = 1) -> bytes:
    return m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, value, 0, 0, 0, 0, 0, 0).pack(mav)


def test_a_forged_frame_with_a_huge_timestamp_cannot_lock_the_gcs_out(tmp_path):
    b = Bench(tmp_path, signing_key=KEY).on_ground(armed=False)
    try:
        forged = _arm(_signer(OTHER, b.wall, ts=(1 << 48) - 10))          # the GCS's stream id, the wrong key
        b.deliver(forged)
        assert not b.fw.vehicle.armed and b.fw.signing_rejects() == 1
        n = len(b.sent)
        b.deliver(_arm(_signer(KEY, b.wall)))                     # the genuine GCS, a current timestamp
        acks = [x for x in b.sent[n:] if x.get_type() == "COMMAND_ACK"]
        assert acks and acks[0].result == m.MAV_RESULT_ACCEPTED and b.fw.vehicle.armed
        assert b.fw.signing_rejects() == 1
        # only streams that hold the key are remembered
        assert set(b.link.parser.signing.stream_timestamps) == {(7, 255, 190)}
    finally:
        b.close()


def test_forged_frames_on_many_stream_ids_leave_no_trace(tmp_path):
    b = Bench(tmp_path, signing_key=KEY).on_ground(armed=False)
    try:
        for i in range(200):
            b.deliver(_arm(_signer(OTHER, b.wall, link_id=i % 256, ts=(1 << 47) + i, sysid=1 + i % 250, compid=i % 256)))
        assert b.fw.signing_rejects() == 200 and not b.fw.vehicle.armed
        assert b.link.parser.signing.stream_timestamps == {}
    finally:
        b.close()


class _Receiver:
    """A ground station's socket and pymavlink parser holding the key: it refuses non-increasing timestamps."""

    def __init__(self, wall: WallClock) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.0)
        self.addr = self.sock.getsockname()
        self.parser = m.MAVLink(None)
        self.parser.signing.secret_key = KEY
        self.parser.signing.timestamp = signing_timestamp_now(wall)
        self.parser.signing.allow_unsigned_callback = lambda *_: False
        self.timestamps: list[int] = []

    def drain(self) -> None:
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            i = 0
            while i < len(data):    # a datagram may carry several whole frames (a telemetry pass)
                end = i + 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
                frame = data[i:end]
                link_id = frame[-13]
                tlow, thigh = struct.unpack("<IH", frame[-12:-6])
                if link_id == 1:    # the API link's stream (the GCS link sends the same frames as link 0)
                    self.timestamps.append(tlow + (thigh << 32))
                i = end
            self.parser.parse_buffer(data)

    def close(self) -> None:
        self.sock.close()


def test_signing_timestamp_is_monotonic_across_a_crash_and_a_clock_step_back(tmp_path):
    wall1 = ManualClock()
    rx = _Receiver(wall1)
    param = str(tmp_path / "fw.param")
    try:
        b1 = Bench(tmp_path, capture=False, remote=rx.addr, signing_key=KEY, param_file=param, wall=wall1)
        b1.on_ground(armed=False)
        b1.state(n=300)
        # a run whose timestamp got two minutes ahead of the wall clock (bursts at > 100,000 frames per second)
        for lk in b1.fw.gcs_links:
            lk.mav.signing.timestamp = signing_timestamp_now(wall1) + 120 * 100_000
        b1.state(n=300)
        rx.drain()
        first_run = list(rx.timestamps)
        good1 = rx.parser.signing.goodsig_count
        assert len(first_run) > 50 and rx.parser.signing.reject_count == 0
        assert all(b > a for a, b in zip(first_run, first_run[1:]))
        for lk in b1.fw.gcs_links:             # crash: sockets gone, no clean exit, no final write
            lk.close()
        # the restarted firmware's wall clock is an hour behind the first run's
        wall2 = ManualClock(epoch_s=wall1.time() - 3600.0)
        b2 = Bench(tmp_path, name="second", capture=False, remote=rx.addr, signing_key=KEY, param_file=param,
                   wall=wall2)
        b2.state(n=300)
        rx.drain()
        second_run = rx.timestamps[len(first_run):]
        assert len(second_run) > 20
        assert min(second_run) > max(first_run), "a timestamp of the first run was used again"
        assert rx.parser.signing.reject_count == 0, "the ground station refused the restarted firmware"
        assert rx.parser.signing.goodsig_count > good1
        # its outgoing stream starts at the reservation (ahead of the clock); a GCS on time is still obeyed
        b2.sent = []
        b2.fw.gcs_links[1].send = capture_into(b2.sent)
        b2.deliver(_arm(_signer(KEY, wall1, link_id=5)))
        assert b2.fw.vehicle.armed and b2.fw.signing_rejects() == 0
        # a clean exit stores the exact next timestamp: the next run continues without a gap
        nxt = max(lk.next_signing_timestamp() for lk in b2.fw.gcs_links)
        b2.close()
        assert SigningTimestampStore(param + ".sigts").load() == nxt
    finally:
        rx.close()


def test_outgoing_timestamp_follows_the_wall_clock_so_a_late_gcs_accepts_it(tmp_path):
    b = Bench(tmp_path, capture=False, signing_key=KEY)
    rx = _Receiver(b.wall)
    for lk in b.fw.gcs_links:
        lk.remote = rx.addr
    try:
        for lk in b.fw.gcs_links:     # as after hours of a run at ~1,000 frames/s: 1 per frame, far behind
            lk.mav.signing.timestamp = signing_timestamp_now(b.wall) - 2 * 3600 * 100_000
        b.state(n=100)
        rx.drain()
        assert rx.timestamps and rx.parser.signing.reject_count == 0 and rx.parser.signing.goodsig_count > 0
    finally:
        b.close()
        rx.close()


def test_timestamp_store_reserves_ahead_and_survives_damage(tmp_path):
    path = str(tmp_path / "ts")
    wall = ManualClock()
    st = SigningTimestampStore(path, reserve=1000, wall=wall)
    t0 = st.start()
    assert st.load() == t0 + 1000 and st.writes == 1
    st.ensure(t0 + 999)
    assert st.writes == 1                       # still inside the reservation: no write
    st.ensure(t0 + 1000)
    assert st.load() == t0 + 2000 and st.writes == 2
    for junk in (b"", b"garbage\n", b"\xff\xfe", b"-5\n", str(1 << 60).encode()):
        open(path, "wb").write(junk)
        assert SigningTimestampStore(path, wall=wall).load() == 0      # the wall clock still applies
        assert SigningTimestampStore(path, wall=wall).start() == signing_timestamp_now(wall)
    bad = SigningTimestampStore(str(tmp_path / "missing-dir" / "ts"))
    bad.start()
    assert "not saved" in bad.error


def test_the_key_never_reaches_stderr_a_repr_or_the_timestamp_file(tmp_path, capfd):
    from firmware_py import cli
    keyfile = tmp_path / "key.txt"
    keyfile.write_text("correct horse battery staple\n")
    args = cli.build_parser().parse_args(["--signing-key", str(keyfile), "--param-file", str(tmp_path / "p.param"),
                                          "--gcs-remote", "none", "--api-remote", "none",
                                          "--gcs-port", "0", "--api-port", "0",
                                          "--state-source", "truth"])   # the bench feeds exact states
    cfg = cli.config_from_args(args)
    key = cfg.signing_key
    assert key == hashlib.sha256(b"correct horse battery staple").digest()
    cfg.quiet = False
    from firmware_py.app import Firmware
    wall = ManualClock()
    fw = Firmware(cfg, wall=wall)
    try:
        b = Bench.__new__(Bench)          # drive this firmware with the bench's helpers
        b.fw, b.link, b.sent, b.t_us = fw, fw.gcs_links[1], [], 0
        b.lengths, b.folds = [0.2] * 4, [0.0] * 4
        b.state(n=50)
        b.deliver(_arm(_signer(key, wall)))             # accepted
        b.deliver(_arm(m.MAVLink(None, 255, 190), 0))   # unsigned: refused
        b.deliver(_arm(_signer(OTHER, wall), 0))        # wrong key: refused
        fw.statustext("a long notice " * 10)
        assert fw.vehicle.armed and fw.signing_rejects() == 2
    finally:
        fw.close()
    out, err = capfd.readouterr()
    text = out + err + repr(cfg) + str(vars(args).get("signing_key"))
    stored = open(str(tmp_path / "p.param.sigts"), "rb").read()
    for needle in (key.hex(), key.hex().upper(), "correct horse"):
        assert needle not in text
    assert key not in stored and key.hex().encode() not in stored
    assert "[firmware" in err            # stderr did carry the firmware's log lines


def test_cli_without_a_param_file_reserves_next_to_the_key(tmp_path):
    from firmware_py import cli
    keyfile = tmp_path / "k.hex"
    keyfile.write_text(KEY.hex())
    cfg = cli.config_from_args(cli.build_parser().parse_args(["--signing-key", str(keyfile)]))
    assert cfg.signing_ts_file == str(keyfile) + ".sigts"
    cfg = cli.config_from_args(cli.build_parser().parse_args([]))
    assert cfg.signing_key is None
