"""MAVLink 2 signing on the GCS links: only correctly signed frames are acted on, the rest counted.

Oracle: pymavlink's own signing implementation on the client side (a parser
holding the key verifies every frame the firmware sends), and the vehicle's
armed state, which a refused command must not change.
"""
from __future__ import annotations

import hashlib

import pytest
from support.fakes import Gcs, m
from support.rig import Rig

from firmware_py.links import load_signing_key, signing_timestamp_now

KEY = hashlib.sha256(b"prunefc test key").digest()
OTHER = hashlib.sha256(b"someone else").digest()


@pytest.fixture
def signed(tmp_path):
    r = Rig(tmp_path, gcs_key=KEY, signing_key=KEY, tlog=str(tmp_path / "signed.tlog"))
    yield r
    r.close()


def _arm_command(gcs: Gcs, arm: int) -> bytes:
    return m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0).pack(gcs.mav)


def test_signed_commands_work_and_every_reply_is_signed_with_our_key(signed):
    g, fw = signed.gcs, signed.fw
    signed.wait_steps(20)
    assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    assert fw.vehicle.armed
    g.pump(0.3)
    # our parser holds the key and refuses unsigned frames: everything we got passed its check
    assert g.parser.signing.goodsig_count >= len(g.received) > 10
    assert g.parser.signing.reject_count == 0 and g.parser.signing.badsig_count == 0


def test_unsigned_wrong_key_and_replayed_frames_are_refused_and_counted(signed):
    g, fw = signed.gcs, signed.fw
    signed.wait_steps(20)
    disarm = _arm_command(g, 0)            # signed, kept for a replay
    g.send_raw(disarm)
    arm = _arm_command(g, 1)
    assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    assert fw.vehicle.armed
    base = fw.signing_rejects()

    plain = Gcs(fw.gcs_links[1].port)      # unsigned client
    plain.heartbeats = False
    plain.send_raw(m.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(plain.mav))
    stranger = Gcs(fw.gcs_links[1].port)   # signs with the wrong key
    stranger.heartbeats = False
    stranger.sign_with(OTHER)
    stranger.send_raw(m.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(stranger.mav))
    g.send_raw(disarm)                     # replay: the stream's timestamp does not increase
    stale = Gcs(fw.gcs_links[1].port)      # right key, a new stream two minutes in the past
    stale.heartbeats = False
    stale.sign_with(KEY, link_id=9, timestamp=signing_timestamp_now() - 120 * 100_000)
    stale.send_raw(m.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(stale.mav))
    signed.wait_steps(signed.plant.steps + 300)
    g.pump(0.2)
    assert fw.vehicle.armed, "a refused frame disarmed the vehicle"
    assert fw.signing_rejects() - base == 4
    since = g.mark()
    ss = g.wait("SYS_STATUS", timeout=10, since=since)
    assert ss.errors_count4 == fw.signing_rejects()
    for c in (plain, stranger, stale):
        c.close()
    assert arm  # the fresh signed command was accepted above (armed)


def test_the_key_never_reaches_the_tlog(signed, tmp_path):
    signed.wait_steps(200)
    assert signed.gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    signed.gcs.pump(0.7)
    signed.fw._tlog_writer.flush()
    data = (tmp_path / "signed.tlog").read_bytes()
    assert len(data) > 10_000
    assert KEY not in data and KEY.hex().encode() not in data


def test_key_files(tmp_path):
    hexfile = tmp_path / "k.hex"
    hexfile.write_text(KEY.hex() + "\n")
    assert load_signing_key(str(hexfile)) == KEY
    phrase = tmp_path / "k.txt"
    phrase.write_text("prunefc test key\n")
    assert load_signing_key(str(phrase)) == KEY
    empty = tmp_path / "e"
    empty.write_text("")
    with pytest.raises(ValueError):
        load_signing_key(str(empty))
