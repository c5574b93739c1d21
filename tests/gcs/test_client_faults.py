"""The gcs side of reliability: long STATUSTEXT reassembled whole, and MAVLink 2 signing with ``--signing-key``.

Oracles: the original text (chunked by the firmware's own STATUSTEXT
encoder, then delivered in order, reversed, shuffled, duplicated, interleaved
or with a chunk lost), and the firmware's signing counters and armed state.
"""
from __future__ import annotations

import hashlib
import random

import pytest
from support.bench import Bench
from support.fakes import m
from support.rig import Rig

from gcs.client import GcsError, StatusTextAssembler, Vehicle

KEY = hashlib.sha256(b"prunefc gcs key").digest()
TEXTS = ["", "short", "x" * 49, "y" * 50, "z" * 51, "a" * 100, "set controller: 5 is not 0 (ADRC), 1 (PID) or 2 (LQR)",
         "param store corrupt, defaults loaded: CRC mismatch (line 97 of /very/long/path/to/the/store.param)" * 2,
         "é" * 60]


def _wire(msgs, sysid=1):
    """Messages as a GCS decodes them (through the wire, float32 and all)."""
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=1)
    parser = m.MAVLink(None)
    return [parser.decode(bytearray(x.pack(mav))) for x in msgs]


@pytest.fixture(scope="module")
def encoder(tmp_path_factory):
    b = Bench(tmp_path_factory.mktemp("st"))
    yield lambda text: _wire(b.fw._statustext_msgs(text, m.MAV_SEVERITY_WARNING))
    b.close()


def _expected(text: str) -> str:
    # STATUSTEXT is ASCII on the wire: anything else is sent as "?"
    return text.encode("ascii", "replace").decode()


@pytest.mark.parametrize("order", ["in-order", "reversed", "shuffled", "duplicated"])
def test_chunked_texts_come_back_whole_in_any_order(encoder, order):
    rng = random.Random(7)
    for text in TEXTS:
        chunks = encoder(text)
        if order == "reversed":
            chunks = chunks[::-1]
        elif order == "shuffled":
            rng.shuffle(chunks)
        elif order == "duplicated":
            chunks = [c for c in chunks for _ in range(2)]
        asm = StatusTextAssembler()
        got = [t for c in chunks for t in asm.feed(c, now=0.0)]
        # a single-frame text repeated is two events; a chunk repeated is the same text
        copies = 2 if order == "duplicated" and len(encoder(text)) == 1 else 1
        assert got == [(m.MAV_SEVERITY_WARNING, _expected(text))] * copies, (text, got)
        assert asm.flush_stale(now=100.0) == []


def test_interleaved_texts_from_two_senders_and_a_lost_chunk(encoder):
    a, b = encoder(TEXTS[5]), encoder(TEXTS[7])
    other = m.MAVLink(None, srcSystem=2, srcComponent=1)
    b_from_2 = [m.MAVLink(None).decode(bytearray(x.pack(other))) for x in b]
    asm = StatusTextAssembler(max_age_s=2.0)
    mixed = [x for pair in zip(a, b_from_2) for x in pair] + a[len(b_from_2):] + b_from_2[len(a):]
    got = sorted(t for c in mixed for _, t in asm.feed(c, now=0.0))
    assert got == sorted([TEXTS[5], TEXTS[7]])
    lossy = encoder(TEXTS[7])
    del lossy[1]
    asm = StatusTextAssembler(max_age_s=2.0)
    assert [t for c in lossy for t in asm.feed(c, now=0.0)] == []
    (sev, text), = asm.flush_stale(now=3.0)
    assert text.startswith(TEXTS[7][:50]) and "[...]" in text and text.endswith(TEXTS[7][-(len(TEXTS[7]) % 50):])


def test_the_gcs_library_reports_a_long_reason_whole_over_signed_links(tmp_path):
    r = Rig(tmp_path, gcs_key=KEY, signing_key=KEY)
    try:
        r.wait_steps(20)
        port = r.fw.gcs_links[1].port
        with Vehicle(f"udpout:127.0.0.1:{port}", timeout=10, signing_key=KEY, signing_link_id=3) as v:
            v.wait_heartbeat()
            with pytest.raises(GcsError) as err:
                v.command(m.MAV_CMD_PRUNEFC_SET_CONTROLLER, 5, -1)
            assert "set controller: 5 is not 0 (ADRC), 1 (PID) or 2 (LQR)" in str(err.value)
            assert err.value.result == m.MAV_RESULT_DENIED
            v.arm()
            assert r.fw.vehicle.armed
            assert v.conn.mav.signing.goodsig_count > 0 and v.conn.mav.signing.reject_count == 0
        rejects = r.fw.signing_rejects()
        with Vehicle(f"udpout:127.0.0.1:{port}", timeout=1.5) as plain:      # no key: not obeyed
            with pytest.raises(GcsError, match="no COMMAND_ACK"):
                plain.target_system, plain.target_component = 1, 1
                plain.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0, retries=1)
        assert r.fw.vehicle.armed and r.fw.signing_rejects() > rejects
        wrong = hashlib.sha256(b"not the key").digest()
        with Vehicle(f"udpout:127.0.0.1:{port}", timeout=1.5, signing_key=wrong) as v:
            with pytest.raises(GcsError, match="no HEARTBEAT"):
                v.wait_heartbeat()          # the firmware's frames fail our check; ours fail its check
        assert r.fw.signing_rejects() > rejects + 1 and r.fw.vehicle.armed   # its requests were refused
    finally:
        r.close()


def test_gcs_script_signing_key_option(tmp_path, capsys):
    from gcs import cli
    keyfile = tmp_path / "key"
    keyfile.write_text(KEY.hex() + "\n")
    r = Rig(tmp_path, gcs_key=KEY, signing_key=KEY)
    try:
        r.wait_steps(20)
        url = f"udpout:127.0.0.1:{r.fw.gcs_links[1].port}"
        assert cli.main(["--connect", url, "--signing-key", str(keyfile), "--timeout", "10", "arm"]) == 0
        assert r.fw.vehicle.armed
        assert cli.main(["--connect", url, "--signing-key", str(tmp_path / "missing"), "arm"]) == 2
        empty = tmp_path / "empty"
        empty.write_text("")
        assert cli.main(["--connect", url, "--signing-key", str(empty), "arm"]) == 2
    finally:
        r.close()
    out, err = capsys.readouterr()
    assert "--signing-key" in err and KEY.hex() not in out + err
