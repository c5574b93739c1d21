"""The mission protocol through the firmware's GCS handler (in-process bench): upload, download, clear, current."""
from __future__ import annotations

import math

import pytest
from support.bench import Bench, texts
from support.fakes import m

from firmware_py import mission as MS
from firmware_py import modes as M
from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG

LAT7, LON7 = int(HOME_LAT_DEG * 1e7), int(HOME_LON_DEG * 1e7)
REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path).on_ground(armed=False)
    yield b
    b.close()


def item(seq, cmd=m.MAV_CMD_NAV_WAYPOINT, frame=REL, p=(0.0, 0.0, 0.0, 0.0), x=LAT7 + 200, y=LON7 + 200, z=4.0,
         current=0, mission_type=0):
    return m.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, current, 1, *p, x, y, z, mission_type)


PRUNING = [
    dict(seq=0, cmd=m.MAV_CMD_NAV_TAKEOFF, x=0, y=0, z=3.0),
    dict(seq=1, x=LAT7 + 180, y=LON7 + 150, z=4.0, p=(0.0, 0.3, 0.0, math.nan)),
    dict(seq=2, cmd=m.MAV_CMD_PRUNEFC_DEFORM, frame=m.MAV_FRAME_MISSION, p=(1, 0.25, -20.0, 0), x=0, y=0, z=0),
    dict(seq=3, cmd=m.MAV_CMD_NAV_LOITER_TIME, p=(8.0, 0, 0, math.nan), x=LAT7 + 180, y=LON7 + 150, z=4.0),
    dict(seq=4, cmd=m.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=m.MAV_FRAME_MISSION, x=0, y=0, z=0),
]


def of(out, kind):
    return [x for x in out if x.get_type() == kind]


def upload(b: Bench, items) -> list:
    out = b.send(m.MAVLink_mission_count_message(1, 1, len(items), 0))
    for it in items:
        req = of(out, "MISSION_REQUEST_INT")
        assert req and req[-1].seq == it["seq"], out
        out = b.send(item(**it))
    return out


def test_upload_then_download_returns_what_was_sent(bench):
    out = upload(bench, PRUNING)
    ack = of(out, "MISSION_ACK")
    assert [a.type for a in ack] == [m.MAV_MISSION_ACCEPTED] and ack[0].target_system == 255
    assert of(out, "MISSION_CURRENT"), "an accepted mission is announced at once"
    out = bench.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert [c.count for c in of(out, "MISSION_COUNT")] == [len(PRUNING)]
    for it in PRUNING:
        got = of(bench.send(m.MAVLink_mission_request_int_message(1, 1, it["seq"], 0)), "MISSION_ITEM_INT")
        assert len(got) == 1
        g, want = got[0], item(**it)
        for f in ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type"):
            assert getattr(g, f) == getattr(want, f), f
        for f in ("param1", "param2", "param3", "param4", "z"):
            a, w = getattr(g, f), getattr(want, f)
            assert (math.isnan(a) and math.isnan(w)) or a == pytest.approx(w), f
    assert bench.send(m.MAVLink_mission_ack_message(1, 1, 0, 0)) == []


def test_legacy_mission_request_is_answered_with_mission_item_int(bench):
    upload(bench, PRUNING[:2])
    out = bench.send(m.MAVLink_mission_request_message(1, 1, 1, 0))
    assert [x.seq for x in of(out, "MISSION_ITEM_INT")] == [1]


def test_the_legacy_float_mission_item_is_accepted(bench):
    out = bench.send(m.MAVLink_mission_count_message(1, 1, 1, 0))
    out = bench.send(m.MAVLink_mission_item_message(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_NAV_WAYPOINT,
                                                    0, 1, 0, 0, 0, 0, HOME_LAT_DEG, HOME_LON_DEG, 5.0))
    assert [a.type for a in of(out, "MISSION_ACK")] == [m.MAV_MISSION_ACCEPTED]
    # a float32 latitude near 47 deg resolves 3.8e-6 deg (38 degE7): the reason MISSION_ITEM_INT exists
    assert abs(bench.fw.handler.missions.items[0].x - LAT7) <= 40


def test_a_refused_item_keeps_the_old_mission_and_says_why(bench):
    upload(bench, PRUNING)
    before = bench.fw.handler.missions.items
    bench.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    bench.send(item(0))
    out = bench.send(item(1, cmd=31999))
    assert [a.type for a in of(out, "MISSION_ACK")] == [m.MAV_MISSION_UNSUPPORTED]
    assert any("31999" in t for t in texts(out))
    assert bench.fw.handler.missions.items == before


def test_item_request_is_resent_on_timeout_then_the_upload_is_cancelled(bench):
    h = bench.fw.handler
    bench.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    bench.send(item(0))
    n = len(bench.sent)
    bench.wall.advance(MS.ITEM_TIMEOUT_S * 0.5)
    h.poll_missions()
    assert len(bench.sent) == n
    for _ in range(MS.ITEM_RETRIES):
        bench.wall.advance(MS.ITEM_TIMEOUT_S)
        h.poll_missions()
    assert [x.seq for x in of(bench.sent[n:], "MISSION_REQUEST_INT")] == [1] * MS.ITEM_RETRIES
    bench.wall.advance(MS.ITEM_TIMEOUT_S)
    h.poll_missions()
    assert [a.type for a in of(bench.sent[n:], "MISSION_ACK")] == [m.MAV_MISSION_OPERATION_CANCELLED]
    assert len(h.missions) == 0 and h.missions.upload is None


def test_clear_all_and_set_current(bench):
    upload(bench, PRUNING)
    out = bench.send(m.MAVLink_mission_set_current_message(1, 1, 3))
    assert [c.seq for c in of(out, "MISSION_CURRENT")] == [3]
    out = bench.send(m.MAVLink_mission_set_current_message(1, 1, 9))
    assert [c.seq for c in of(out, "MISSION_CURRENT")] == [3] and any("9" in t for t in texts(out))
    out = bench.send(m.MAVLink_mission_clear_all_message(1, 1, 0))
    assert [a.type for a in of(out, "MISSION_ACK")] == [m.MAV_MISSION_ACCEPTED]
    assert of(bench.send(m.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT")[0].count == 0


def test_mission_current_is_streamed(bench):
    upload(bench, PRUNING)
    n = len(bench.sent)
    bench.state(n=1100)
    cur = of(bench.sent[n:], "MISSION_CURRENT")
    assert cur and cur[-1].total == len(PRUNING)


@pytest.mark.parametrize("mt", [m.MAV_MISSION_TYPE_FENCE, m.MAV_MISSION_TYPE_RALLY])
def test_fence_and_rally_are_empty_and_refused(bench, mt):
    out = bench.send(m.MAVLink_mission_request_list_message(1, 1, mt))
    assert [(c.count, c.mission_type) for c in of(out, "MISSION_COUNT")] == [(0, mt)]
    out = bench.send(m.MAVLink_mission_count_message(1, 1, 1, mt))
    assert [(a.type, a.mission_type) for a in of(out, "MISSION_ACK")] == [(m.MAV_MISSION_UNSUPPORTED, mt)]
    assert not of(out, "MISSION_REQUEST_INT")


def test_upload_is_denied_while_flying_the_mission(bench):
    upload(bench, PRUNING)
    before = bench.fw.handler.missions.items
    bench.fw.vehicle.mode = M.MODE_MISSION      # the mode itself is the vehicle's; only the refusal is tested
    try:
        out = bench.send(m.MAVLink_mission_count_message(1, 1, 1, 0))
        assert [a.type for a in of(out, "MISSION_ACK")] == [m.MAV_MISSION_DENIED]
        out = bench.send(m.MAVLink_mission_clear_all_message(1, 1, 0))
        assert [a.type for a in of(out, "MISSION_ACK")] == [m.MAV_MISSION_DENIED]
    finally:
        bench.fw.vehicle.mode = M.MODE_IDLE
    assert bench.fw.handler.missions.items == before


def test_download_of_a_missing_item_is_invalid_sequence(bench):
    out = bench.send(m.MAVLink_mission_request_int_message(1, 1, 0, 0))
    assert [a.type for a in of(out, "MISSION_ACK")] == [m.MAV_MISSION_INVALID_SEQUENCE]


# --- the MISSION mode (firmware_py.auto) on the bench: the plant is replaced by perfect tracking ------------
LOCAL = m.MAV_FRAME_LOCAL_NED


def _track(b: Bench, until, max_ticks: int) -> list:
    """Feed states at the vehicle's target (and arms at their commands) until ``until()``; what was sent."""
    n = len(b.sent)
    veh = b.fw.vehicle
    for _ in range(max_ticks):
        lc, fc = b.fw.core.deform_command()
        b.lengths, b.folds = [float(v) for v in lc], [float(v) for v in fc]
        b.state(pos=veh.target_pos)
        if until():
            break
    return b.sent[n:]


FLIGHT = [
    dict(seq=0, cmd=m.MAV_CMD_NAV_TAKEOFF, frame=LOCAL, x=0, y=0, z=-3.0),
    dict(seq=1, cmd=m.MAV_CMD_DO_CHANGE_SPEED, frame=m.MAV_FRAME_MISSION, p=(1, 5.0, -1, 0), x=0, y=0, z=0),
    dict(seq=2, frame=LOCAL, x=20_000, y=10_000, z=-4.0, p=(0.2, 0.3, 0, math.nan)),
    dict(seq=3, cmd=m.MAV_CMD_PRUNEFC_DEFORM, frame=m.MAV_FRAME_MISSION, p=(1, 0.25, -20.0, 0), x=0, y=0, z=0),
    dict(seq=4, cmd=m.MAV_CMD_NAV_LOITER_TIME, frame=LOCAL, p=(0.5, 0, 0, math.nan), x=20_000, y=10_000, z=-4.0),
    dict(seq=5, cmd=m.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=m.MAV_FRAME_MISSION, x=0, y=0, z=0),
]


def test_a_pruning_mission_is_flown_item_by_item_then_returns(bench):
    upload(bench, FLIGHT)
    veh = bench.fw.vehicle
    assert bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == m.MAV_RESULT_ACCEPTED
    ack, found = bench.command(m.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == m.MAV_RESULT_ACCEPTED, found
    assert veh.mode == M.MODE_MISSION
    # a setpoint stream does not take over a running mission
    out = bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, LOCAL, 0b0000100111111000, 9, 9, -2,
                                                                     0, 0, 0, 0, 0, 0, 0, 0))
    assert veh.mode == M.MODE_MISSION and any("ignored in MISSION" in t for t in texts(out))
    out = _track(bench, lambda: veh.mode != M.MODE_MISSION, 20_000)
    assert [x.seq for x in of(out, "MISSION_ITEM_REACHED")] == [0, 1, 2, 3, 4, 5]
    assert veh.mode == M.MODE_RTL
    lc, fc = bench.fw.core.deform_command()
    assert lc[0] == pytest.approx(0.25) and fc[0] == pytest.approx(math.radians(-20.0), abs=1e-6)
    assert [c.seq for c in of(out, "MISSION_CURRENT")][-1] == 5


def test_a_mission_ending_without_land_holds_and_set_current_jumps(bench):
    upload(bench, FLIGHT[:3])
    veh = bench.fw.vehicle
    bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack, _ = bench.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 4)        # PX4 AUTO.MISSION on the API link
    assert ack.result == m.MAV_RESULT_ACCEPTED
    out = _track(bench, lambda: veh.mode != M.MODE_MISSION, 20_000)
    assert [x.seq for x in of(out, "MISSION_ITEM_REACHED")] == [0, 1, 2]
    assert veh.mode == M.MODE_POSITION and any("mission complete" in t for t in texts(out))
    assert veh.target_pos == pytest.approx((2.0, 1.0, -4.0), abs=0.35)


def test_mission_start_refusals(bench):
    ack, found = bench.command(m.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and any("no mission" in t for t in found)
    upload(bench, [dict(FLIGHT[2], seq=0)])
    bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack, found = bench.command(m.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and any("no takeoff" in t for t in found)
    ack, found = bench.command(m.MAV_CMD_MISSION_START, 7, 0)
    assert ack.result == m.MAV_RESULT_DENIED and any("not in the mission" in t for t in found)
    assert bench.fw.vehicle.mode != M.MODE_MISSION


def test_a_deform_item_whose_arms_never_arrive_goes_on_after_the_timeout(bench):
    upload(bench, FLIGHT[:1] + [dict(FLIGHT[3], seq=1)])
    veh = bench.fw.vehicle
    ok, _ = bench.fw.set_param("MIS_DFM_TOUT", 0.5)
    assert ok
    bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    bench.command(m.MAV_CMD_MISSION_START, 0, 0)
    n = len(bench.sent)
    for _ in range(2000):                         # the arms stay where they were: the encoders never move
        bench.state(pos=veh.target_pos)
        if veh.mode != M.MODE_MISSION:
            break
    out = bench.sent[n:]
    assert [x.seq for x in of(out, "MISSION_ITEM_REACHED")] == [0, 1]
    assert any("not at their targets" in t for t in texts(out))
