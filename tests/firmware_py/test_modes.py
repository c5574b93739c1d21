"""Flight modes: the state machine alone (firmware_py.modes), then through the firmware's handler.

The machine is pure, so every transition is a table row here: from each mode,
to each requestable mode, in each vehicle situation, the expected MAV_RESULT and
the words of the reason.  Then the firmware in process (``support.bench.Bench``,
a plant that follows the target exactly): DO_SET_MODE in both links'
conventions and the SET_MODE message, HEARTBEAT.custom_mode per link, return to
launch leg by leg, a landing that a setpoint stream does not cancel, velocity
targets integrated at the tick rate with their timeout, the body and offset
frames, SET_POSITION_TARGET_GLOBAL_INT and DO_REPOSITION.
"""
from __future__ import annotations

import math

import pytest
from support.bench import Bench, texts
from support.fakes import m

from firmware_py import modes as M
from firmware_py import vehicle as V
from prunefc import conventions as C
from prunefc.geodesy import HOME_ALT_M, geodetic

NAN = math.nan
ACC, TMP, DEN = M.ACCEPTED, M.TEMPORARILY_REJECTED, M.DENIED
ALL = tuple(C.MODE_NAMES)
AIR = M.Facts(armed=True, on_ground=False)
GROUND_ARMED = M.Facts(armed=True, on_ground=True)
DISARMED = M.Facts(armed=False, on_ground=True)
POS_MASK = 0b0000100111111000
VEL_MASK = 0b0000110111000111


# --- the machine alone ------------------------------------------------------------------------------
def _expected(current: int, requested: int, facts: M.Facts) -> tuple[int, tuple[str, ...], bool]:
    """The documented rule (docs/ground-stations.md "Modes"), written out independently of the code."""
    if requested == current:
        return ACC, ("already",), False
    if not facts.armed:
        if requested == C.MODE_POSITION and current == C.MODE_IDLE:
            return ACC, ("disarmed",), False
        return TMP, ("disarmed",), False
    if requested == C.MODE_MISSION:
        return TMP, ("no mission",), False
    if requested == C.MODE_ATTITUDE and not facts.attitude_stream:
        return TMP, ("no attitude target stream",), False
    if requested == C.MODE_TAKEOFF and (not facts.on_ground or current in (C.MODE_LAND, C.MODE_RTL)):
        return TMP, ("already flying",), False
    if requested == C.MODE_RTL and facts.on_ground and current != C.MODE_TAKEOFF:
        return TMP, ("on the ground",), False
    return ACC, (), True


@pytest.mark.parametrize("facts", [AIR, GROUND_ARMED, DISARMED, M.Facts(True, False, attitude_stream=True)],
                         ids=["air", "ground-armed", "disarmed", "air-attitude-stream"])
@pytest.mark.parametrize("current", ALL, ids=lambda c: C.MODE_NAMES[c])
def test_every_transition_follows_the_documented_rule(current, facts):
    for requested in M.REQUESTABLE:
        d = M.transition(current, requested, facts)
        result, words, change = _expected(current, requested, facts)
        assert (d.result, d.change) == (result, change), (C.MODE_NAMES[current], C.MODE_NAMES[requested], d)
        assert all(w in d.reason for w in words), d.reason
        if d.result != ACC:
            assert C.MODE_NAMES[requested] in d.reason      # every refusal names the mode it refused


def test_idle_cannot_be_requested_and_a_mission_needs_one():
    assert M.transition(C.MODE_POSITION, C.MODE_IDLE, AIR).result == DEN
    assert M.transition(C.MODE_POSITION, C.MODE_MISSION, M.Facts(True, False, has_mission=True)).ok


@pytest.mark.parametrize("current", ALL, ids=lambda c: C.MODE_NAMES[c])
def test_setpoints_take_over_only_where_the_firmware_flies_no_plan_of_its_own(current):
    pos, why = M.setpoint_mode(current, "position")
    att, why_att = M.setpoint_mode(current, "attitude")
    if current in (C.MODE_LAND, C.MODE_RTL, C.MODE_MISSION):
        assert pos is None and att is None
        assert f"ignored in {C.MODE_NAMES[current]}" in why and "OFFBOARD" in why and "attitude" in why_att
    else:
        assert pos == (C.MODE_TAKEOFF if current == C.MODE_TAKEOFF else C.MODE_OFFBOARD) and not why
        assert att == C.MODE_ATTITUDE


@pytest.mark.parametrize("args,table,want", [
    ((1, 6, 0), C.TABLE_PX4, C.MODE_OFFBOARD), ((1, 3, 0), C.TABLE_PX4, C.MODE_POSITION),
    ((1, 4, 6), C.TABLE_PX4, C.MODE_LAND), ((1, 4, 5), C.TABLE_PX4, C.MODE_RTL),
    ((1, 4, 3), C.TABLE_PX4, C.MODE_POSITION), ((1, 2, 0), C.TABLE_PX4, C.MODE_POSITION),
    ((1, 4, 4), C.TABLE_PX4, C.MODE_MISSION), ((1, 4, 2), C.TABLE_PX4, C.MODE_TAKEOFF),
    ((1, 7, 0), C.TABLE_PX4, C.MODE_ATTITUDE), ((1 | 128 | 32, 6, 0), C.TABLE_PX4, C.MODE_OFFBOARD),
    # MAVProxy: `mode LAND` = DO_SET_MODE(1, 9), `mode RTL` (1, 6), `mode GUIDED` (1, 4) ...
    ((1, 9, 0), C.TABLE_COPTER, C.MODE_LAND), ((1, 6, 0), C.TABLE_COPTER, C.MODE_RTL),
    ((1, 4, 0), C.TABLE_COPTER, C.MODE_OFFBOARD), ((1, 16, 0), C.TABLE_COPTER, C.MODE_POSITION),
    ((1, 5, 0), C.TABLE_COPTER, C.MODE_POSITION), ((1, 17, 0), C.TABLE_COPTER, C.MODE_POSITION),
    ((1, 2, 0), C.TABLE_COPTER, C.MODE_POSITION), ((1, 0, 0), C.TABLE_COPTER, C.MODE_ATTITUDE),
    ((1, 3, 0), C.TABLE_COPTER, C.MODE_MISSION)])
def test_do_set_mode_reads_as_each_convention_sends_it(args, table, want):
    assert M.decode_do_set_mode(table, *args) == (want, "")


@pytest.mark.parametrize("args,table,words", [
    ((0, 6, 0), C.TABLE_PX4, "CUSTOM_MODE_ENABLED"), ((1, 1, 0), C.TABLE_PX4, "PX4 mode 1.0 unsupported"),
    ((1, 4, 9), C.TABLE_PX4, "unsupported"), ((1, 7, 0), C.TABLE_COPTER, "ArduCopter mode 7 unsupported"),
    ((1, 9, 1), C.TABLE_COPTER, "no sub mode"), ((1, NAN, 0), C.TABLE_PX4, "finite"),
    ((1, 2.5, 0), C.TABLE_COPTER, "not mode numbers")])
def test_do_set_mode_refuses_what_names_no_mode(args, table, words):
    mode, why = M.decode_do_set_mode(table, *args)
    assert mode is None and words in why


def test_set_mode_message_is_unambiguous_in_either_convention():
    for mode in M.REQUESTABLE:
        for table in (C.TABLE_PX4, C.TABLE_COPTER):
            got, _ = M.decode_set_mode(1, C.custom_mode_of(mode, table))
            assert got == (C.MODE_OFFBOARD if (mode, table) == (C.MODE_TAKEOFF, C.TABLE_COPTER) else mode)
    assert M.decode_set_mode(0, 9)[0] is None


# --- through the firmware -----------------------------------------------------------------------------
@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


def _follow(b: Bench, n: int, until=None) -> int:
    """``n`` ticks of a plant that is exactly where the target is (stops early when ``until()``)."""
    for k in range(n):
        b.state(pos=b.fw.vehicle.target_pos)
        if until is not None and until():
            return k + 1
    return n


def _on_gcs_link(b: Bench, msg) -> list:
    """Hand ``msg`` to the firmware as if it came on the GCS link (MAVProxy's); what that link sent back."""
    mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
    decoded = m.MAVLink(None).decode(bytearray(msg.pack(mav)))
    n = len(b.sent_gcs)
    b.fw.handler.handle(b.fw.gcs_links[0], decoded)
    return b.sent_gcs[n:]


def _mode(b: Bench, *p) -> tuple:
    ack, found = b.command(m.MAV_CMD_DO_SET_MODE, *p)
    return ack.result, found


def test_heartbeat_names_the_mode_in_each_links_convention(bench):
    bench.airborne()
    assert _mode(bench, 1, 6, 0)[0] == ACC                       # PX4 OFFBOARD, on the API link
    assert bench.fw.vehicle.mode == C.MODE_OFFBOARD
    req = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_HEARTBEAT,
                                         0, 0, 0, 0, 0, 0)
    api = [x for x in bench.send(req) if x.get_type() == "HEARTBEAT"]
    gcs = [x for x in _on_gcs_link(bench, req) if x.get_type() == "HEARTBEAT"]
    assert api[0].custom_mode == C.px4_custom_mode(C.PX4_MAIN_OFFBOARD)
    assert gcs[0].custom_mode == C.COPTER_GUIDED
    for hb in (api[0], gcs[0]):
        assert hb.autopilot == m.MAV_AUTOPILOT_GENERIC and hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    # the periodic heartbeat too, on both links
    n_api, n_gcs = len(bench.sent), len(bench.sent_gcs)
    _follow(bench, 1100)
    hb_api = [x for x in bench.sent[n_api:] if x.get_type() == "HEARTBEAT"]
    hb_gcs = [x for x in bench.sent_gcs[n_gcs:] if x.get_type() == "HEARTBEAT"]
    assert hb_api and hb_gcs and hb_api[-1].custom_mode == 6 << 16 and hb_gcs[-1].custom_mode == 4


def test_mavproxy_mode_commands_on_the_gcs_link(bench):
    """What MAVProxy sends for `mode LAND`, `mode POSHOLD`, `mode GUIDED`, `mode RTL` (ArduCopter numbers)."""
    bench.airborne()
    veh = bench.fw.vehicle
    for number, want in ((16, C.MODE_POSITION), (4, C.MODE_OFFBOARD), (6, C.MODE_RTL), (9, C.MODE_LAND)):
        out = _on_gcs_link(bench, m.MAVLink_command_long_message(1, 0, m.MAV_CMD_DO_SET_MODE, 0, 1, number,
                                                                 0, 0, 0, 0, 0))
        acks = [x for x in out if x.get_type() == "COMMAND_ACK"]
        assert acks[0].result == ACC and veh.mode == want, (number, texts(out))
        bench.state(pos=veh.target_pos, n=3)


def test_set_mode_message_is_acknowledged_and_changes_the_mode(bench):
    bench.airborne()
    out = bench.send(m.MAVLink_set_mode_message(1, 1, C.px4_custom_mode(4, 6)))
    acks = [x for x in out if x.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(m.MAVLINK_MSG_ID_SET_MODE, ACC)]
    assert bench.fw.vehicle.mode == C.MODE_LAND
    out = bench.send(m.MAVLink_set_mode_message(1, 1, 16))         # ArduCopter POSHOLD: unambiguous here too
    assert bench.fw.vehicle.mode == C.MODE_POSITION and not texts(out)


def test_position_hold_holds_where_it_is_and_offboard_keeps_the_target(bench):
    bench.airborne()
    veh = bench.fw.vehicle
    bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, POS_MASK, 3.0, 0.0, -2.0, 0, 0, 0,
                                                                0, 0, 0, 0, 0))
    assert veh.mode == C.MODE_OFFBOARD and veh.target_pos == (3.0, 0.0, -2.0)
    bench.state(pos=(1.0, 0.0, -2.0), n=3)                         # on its way
    assert _mode(bench, 1, 3, 0)[0] == ACC                          # POSCTL: stop here
    assert veh.mode == C.MODE_POSITION and veh.target_pos == (1.0, 0.0, -2.0)
    assert _mode(bench, 1, 6, 0)[0] == ACC and veh.target_pos == (1.0, 0.0, -2.0)
    assert _mode(bench, 1, 6, 0) == (ACC, [])                        # already there: accepted, nothing said


def test_a_landing_is_not_cancelled_by_a_setpoint_stream_and_its_refusal_is_rate_limited(bench):
    bench.airborne()
    veh = bench.fw.vehicle
    bench.fw.handler.notice_interval_s = 1.0
    bench.fw.repeats.interval_s = 10.0
    ack, _ = bench.command(m.MAV_CMD_NAV_LAND)
    assert ack.result == ACC
    n0 = len(bench.sent)
    sp = m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, POS_MASK, 0.0, 0.0, -2.0, 0, 0, 0, 0, 0, 0,
                                                         0, 0)
    for k in range(200):                                           # MAVSDK's offboard stream goes on
        bench.send(sp)
        bench.state(pos=veh.target_pos, n=5)
        bench.wall.advance(0.05)
        assert veh.mode == C.MODE_LAND or not veh.armed
    said = [t for t in texts(bench.sent[n0:]) if "ignored in LAND" in t]
    assert len(said) == 1, said                                    # 10 s of wall time: one notice per link
    # and the landing goes on to the ground
    _follow(bench, 8000, lambda: not veh.armed)
    assert not veh.armed and veh.landed_state == V.LANDED_ON_GROUND


def test_return_to_launch_climbs_flies_home_and_lands(bench):
    bench.airborne(height=2.0)
    fw, veh = bench.fw, bench.fw.vehicle
    for name, value in (("RTL_ALT", 3.0), ("RTL_SPEED", 5.0), ("LND_SPEED", 2.0), ("LND_DISARM_S", 0.1)):
        assert fw.set_param(name, value)[0]
    bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, POS_MASK, 4.0, 3.0, -2.0, 0, 0, 0,
                                                                0, 0, 0, 0, 0))
    _follow(bench, 5)
    ack, _ = bench.command(m.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack.result == ACC and veh.mode == C.MODE_RTL and veh.rtl_leg == V.RTL_CLIMB
    top = []
    _follow(bench, 3000, lambda: veh.rtl_leg != V.RTL_CLIMB)
    assert veh.rtl_leg == V.RTL_HOME and math.isclose(veh.target_pos[2], -3.0, abs_tol=1e-6)
    assert veh.target_pos[:2] == (4.0, 3.0)                        # straight up first
    _follow(bench, 3000, lambda: veh.rtl_leg != V.RTL_HOME or top.append(veh.target_pos[2]))
    assert veh.rtl_leg == V.RTL_LAND and all(math.isclose(z, -3.0, abs_tol=1e-6) for z in top)
    assert math.dist(veh.target_pos[:2], veh.home[:2]) < 1e-9
    assert veh.mode == C.MODE_RTL and veh.landed_state == V.LANDED_LANDING
    assert any("over home, landing" in t for t in texts(bench.sent))
    _follow(bench, 5000, lambda: not veh.armed)
    assert not veh.armed and veh.mode == C.MODE_IDLE and veh.landed_state == V.LANDED_ON_GROUND


def test_return_to_launch_above_rtl_alt_flies_home_at_its_height(bench):
    bench.airborne(height=2.0)
    fw, veh = bench.fw, bench.fw.vehicle
    assert fw.set_param("RTL_ALT", 1.0)[0] and fw.set_param("RTL_SPEED", 5.0)[0]
    bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, POS_MASK, 2.0, 0.0, -2.0, 0, 0, 0,
                                                                0, 0, 0, 0, 0))
    _follow(bench, 5)
    assert _mode(bench, 1, 4, 5)[0] == ACC and veh.rtl_leg == V.RTL_HOME   # no climb, no descent first
    _follow(bench, 3000, lambda: veh.rtl_leg != V.RTL_HOME)
    assert veh.rtl_leg == V.RTL_LAND and math.isclose(veh.pos[2], -2.0, abs_tol=0.01)


def test_an_explicit_mode_change_ends_a_return(bench):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    assert _mode(bench, 1, 4, 5)[0] == ACC
    _follow(bench, 50)
    assert _mode(bench, 1, 6, 0)[0] == ACC                          # OFFBOARD: stop where it is
    assert veh.mode == C.MODE_OFFBOARD and veh.rtl_leg == 0 and veh.target_pos == veh.pos


def test_velocity_targets_move_the_target_at_the_tick_rate_and_time_out(bench):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    z0 = veh.target_pos[2]
    sp = m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, VEL_MASK, 0, 0, 0, 1.0, -0.5, 0.0, 0, 0, 0,
                                                         0, 0)
    bench.send(sp)
    assert veh.mode == C.MODE_OFFBOARD and veh.target_vel == (1.0, -0.5, 0.0)
    x0, y0, _ = veh.target_pos
    _follow(bench, 200)                                             # 0.2 s of firmware time
    assert math.isclose(veh.target_pos[0] - x0, 0.2, abs_tol=2e-3)
    assert math.isclose(veh.target_pos[1] - y0, -0.1, abs_tol=2e-3) and math.isclose(veh.target_pos[2], z0)
    _follow(bench, 600)                                             # no new target: stops at OFF_VEL_TOUT = 0.5 s
    assert veh.target_vel == (None, None, None)
    assert math.isclose(veh.target_pos[0] - x0, 0.5, abs_tol=3e-3)
    assert any("OFF_VEL_TOUT" in t for t in texts(bench.sent))
    held = veh.target_pos
    _follow(bench, 100)
    assert veh.target_pos == held


def test_a_velocity_target_stops_at_the_geofence(bench):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    assert bench.fw.set_param("GF_RADIUS", 1.0)[0]
    for _ in range(30):
        bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, VEL_MASK, 0, 0, 0, 5.0, 0, 0, 0, 0, 0,
                                                                    0, 0))
        _follow(bench, 20)
    assert veh.target_pos[0] <= 1.0 and veh.target_vel == (None, None, None)
    assert any("geofence" in t for t in texts(bench.sent))


@pytest.mark.parametrize("frame", [m.MAV_FRAME_BODY_NED, m.MAV_FRAME_BODY_OFFSET_NED, m.MAV_FRAME_BODY_FRD])
def test_body_frames_are_offsets_turned_by_the_heading(bench, frame):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    yaw = math.radians(90.0)                                        # facing east
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    bench.state(pos=(1.0, 1.0, -2.0), quat=q, n=3)
    # MAVProxy's `position 2 0 -1`: 2 m forward, 1 m up
    bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, 3576, 2.0, 0.0, -1.0, 0, 0, 0, 0, 0, 0,
                                                                0, 0))
    x, y, z = veh.target_pos
    assert math.isclose(x, 1.0, abs_tol=1e-6) and math.isclose(y, 3.0, abs_tol=1e-6) and math.isclose(z, -3.0)
    assert veh.mode == C.MODE_OFFBOARD
    # MAVProxy's `velocity 1 0 0`: forward is east
    bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, 4039, 0, 0, 0, 1.0, 0.0, 0.0, 0, 0, 0,
                                                                0, 0))
    vx, vy, vz = veh.target_vel
    assert math.isclose(vx, 0.0, abs_tol=1e-6) and math.isclose(vy, 1.0) and vz == 0.0


def test_local_offset_frame_is_an_offset_from_where_it_is(bench):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    bench.state(pos=(1.0, 1.0, -2.0), n=3)
    bench.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, m.MAV_FRAME_LOCAL_OFFSET_NED, POS_MASK,
                                                                2.0, -1.0, 0.5, 0, 0, 0, 0, 0, 0, 0.3, 0))
    assert veh.target_pos == (3.0, 0.0, -1.5) and math.isclose(veh.target_yaw, 0.3, rel_tol=1e-6)


def test_global_int_targets_are_the_plants_geodesy(bench):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    lat, lon, alt = geodetic(5.0, -3.0, -4.0)
    for frame, a in ((m.MAV_FRAME_GLOBAL_INT, alt), (m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, alt - HOME_ALT_M)):
        bench.send(m.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, POS_MASK, round(lat * 1e7),
                                                                     round(lon * 1e7), a, 0, 0, 0, 0, 0, 0, 0, 0))
        x, y, z = veh.target_pos
        assert abs(x - 5.0) < 0.02 and abs(y + 3.0) < 0.02 and abs(z + 4.0) < 1e-3, (frame, veh.target_pos)
        assert veh.mode == C.MODE_OFFBOARD


def test_reposition_as_mavproxy_guided_sends_it(bench):
    bench.airborne(height=2.0)
    veh = bench.fw.vehicle
    ack, _ = bench.command(m.MAV_CMD_NAV_LAND)
    assert veh.mode == C.MODE_LAND
    lat, lon, _ = geodetic(3.0, 4.0, 0.0)
    # MAVProxy: COMMAND_INT, frame GLOBAL_RELATIVE_ALT, p1 -1, p2 CHANGE_MODE, x/y degE7, z altitude
    msg = m.MAVLink_command_int_message(1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0,
                                        0, round(lat * 1e7), round(lon * 1e7), 5.0)
    acks = [x for x in bench.send(msg) if x.get_type() == "COMMAND_ACK"]
    assert acks[0].result == ACC and veh.mode == C.MODE_OFFBOARD
    x, y, z = veh.target_pos
    assert abs(x - 3.0) < 0.02 and abs(y - 4.0) < 0.02 and abs(z - (veh.home[2] - 5.0)) < 1e-3
    assert veh.target_yaw == 0.0
    # without the mode flag a return is not ended
    assert _mode(bench, 1, 4, 5)[0] == ACC
    msg.param2 = 0
    acks = [x for x in bench.send(msg) if x.get_type() == "COMMAND_ACK"]
    assert acks[0].result == TMP and veh.mode == C.MODE_RTL
    # COMMAND_LONG: NaN keeps a coordinate; the altitude is above mean sea level
    assert _mode(bench, 1, 6, 0)[0] == ACC
    ack, _ = bench.command(m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, HOME_ALT_M + 3.0)
    assert ack.result == ACC and abs(veh.target_pos[2] - (-3.0)) < 1e-3
    ack, found = bench.command(m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat + 0.01, lon, NAN)
    assert ack.result == DEN and any("GF_RADIUS" in t for t in found)


def test_mavproxy_land_is_a_landing_here(bench):
    bench.airborne()
    ack, _ = bench.command(m.MAV_CMD_DO_LAND_START)
    assert ack.result == ACC and bench.fw.vehicle.mode == C.MODE_LAND


def test_attitude_mode_is_entered_by_its_stream_and_then_requestable(bench):
    bench.airborne()
    veh = bench.fw.vehicle
    bench.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
    assert veh.mode == C.MODE_ATTITUDE
    assert _mode(bench, 1, 7, 0) == (ACC, [])
    assert _mode(bench, 1, 3, 0)[0] == ACC and veh.mode == C.MODE_POSITION


def _qgc_generic_mode_name(base_mode: int, custom_mode: int, listed: dict[int, str] | None = None) -> str:
    """What QGroundControl's generic firmware plugin (the one it picks for MAV_AUTOPILOT_GENERIC) shows as the
    flight mode, restated from its FirmwarePlugin::flightMode: "PreFlight" for base_mode 0; with
    CUSTOM_MODE_ENABLED the name the AVAILABLE_MODES list gave that custom_mode (``listed``: custom_mode -> name,
    as StandardModes fills it; tests/firmware_py/test_standard_modes.py restates that naming), else "Custom:0x"
    and custom_mode in lowercase hex; otherwise the base_mode flag names."""
    if base_mode == 0:
        return "PreFlight"
    if base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return (listed or {}).get(custom_mode, f"Custom:0x{custom_mode:x}")
    names = ((m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, "Manual"), (m.MAV_MODE_FLAG_STABILIZE_ENABLED, "Stabilize"),
             (m.MAV_MODE_FLAG_GUIDED_ENABLED, "Guided"), (m.MAV_MODE_FLAG_AUTO_ENABLED, "Auto"),
             (m.MAV_MODE_FLAG_TEST_ENABLED, "Test"))
    return " ".join(n for bit, n in names if base_mode & bit)


#: the table of docs/ground-stations.md "QGroundControl": mode -> (GCS link, API link) as QGroundControl shows it
#: once it has the AVAILABLE_MODES list it asks for on connect
QGC_NAMES = {C.MODE_IDLE: ("Position", "Position"), C.MODE_TAKEOFF: ("Guided", "Takeoff"),
             C.MODE_POSITION: ("Position", "Position"), C.MODE_OFFBOARD: ("Guided", "Offboard"),
             C.MODE_ATTITUDE: ("Stabilize", "Stabilized"), C.MODE_LAND: ("Land", "Land"),
             C.MODE_RTL: ("Safe Recovery", "Safe Recovery"), C.MODE_MISSION: ("Mission", "Mission")}
#: and before it has the list (or from a QGroundControl release that does not ask for it): custom_mode in hex
QGC_NAMES_WITHOUT_LIST = {
    C.MODE_IDLE: ("Custom:0x10", "Custom:0x30000"), C.MODE_TAKEOFF: ("Custom:0x4", "Custom:0x2040000"),
    C.MODE_POSITION: ("Custom:0x10", "Custom:0x30000"), C.MODE_OFFBOARD: ("Custom:0x4", "Custom:0x60000"),
    C.MODE_ATTITUDE: ("Custom:0x0", "Custom:0x70000"), C.MODE_LAND: ("Custom:0x9", "Custom:0x6040000"),
    C.MODE_RTL: ("Custom:0x6", "Custom:0x5040000"), C.MODE_MISSION: ("Custom:0x3", "Custom:0x4040000")}


#: QGroundControl's StandardModes naming, in short (tests/firmware_py/test_standard_modes.py has it whole): a
#: standard mode gets QGroundControl's name, another its mode_name, ArduPilot's upper-case ones in display case
_QGC_STANDARD = {m.MAV_STANDARD_MODE_POSITION_HOLD: "Position", m.MAV_STANDARD_MODE_SAFE_RECOVERY: "Safe Recovery",
                 m.MAV_STANDARD_MODE_MISSION: "Mission", m.MAV_STANDARD_MODE_LAND: "Land",
                 m.MAV_STANDARD_MODE_TAKEOFF: "Takeoff"}
_QGC_DISPLAY = {"GUIDED": "Guided", "STABILIZE": "Stabilize"}


def _qgc_list(out) -> dict[int, str]:
    """custom_mode -> the name QGroundControl gives it, from the AVAILABLE_MODES among ``out``."""
    names = {}
    for a in out:
        if a.get_type() == "AVAILABLE_MODES":
            raw = a.mode_name.decode() if isinstance(a.mode_name, bytes) else a.mode_name
            raw = raw.split("\x00", 1)[0]
            names[a.custom_mode] = _QGC_STANDARD.get(a.standard_mode, _QGC_DISPLAY.get(raw, raw))
    return names


def test_what_qgroundcontrol_shows_as_the_mode_on_each_link(bench):
    """The documented QGroundControl names are what its generic plugin makes of our HEARTBEATs with the
    AVAILABLE_MODES list of that link: for every mode from the links' encodings, and for a real heartbeat on
    each link (OFFBOARD, in the air)."""
    assert set(QGC_NAMES) == set(C.MODE_NAMES) == set(QGC_NAMES_WITHOUT_LIST)
    bench.airborne()
    req = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_HEARTBEAT,
                                         0, 0, 0, 0, 0, 0)
    modes_req = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                               m.MAVLINK_MSG_ID_AVAILABLE_MODES, 0, 0, 0, 0, 0, 0)
    on_api, on_gcs = _qgc_list(bench.send(modes_req)), _qgc_list(_on_gcs_link(bench, modes_req))
    idle_base = [x for x in bench.send(req) if x.get_type() == "HEARTBEAT"][0].base_mode
    assert idle_base != 0 and idle_base & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED     # never "PreFlight"
    for mode in QGC_NAMES:
        gcs_custom, api_custom = C.custom_mode_of(mode, C.TABLE_COPTER), C.custom_mode_of(mode, C.TABLE_PX4)
        assert _qgc_generic_mode_name(idle_base, gcs_custom, on_gcs) == QGC_NAMES[mode][0], C.MODE_NAMES[mode]
        assert _qgc_generic_mode_name(idle_base, api_custom, on_api) == QGC_NAMES[mode][1], C.MODE_NAMES[mode]
        assert _qgc_generic_mode_name(idle_base, gcs_custom) == QGC_NAMES_WITHOUT_LIST[mode][0]
        assert _qgc_generic_mode_name(idle_base, api_custom) == QGC_NAMES_WITHOUT_LIST[mode][1]
    assert _mode(bench, 1, 6, 0)[0] == ACC                       # PX4 OFFBOARD, on the API link
    api = [x for x in bench.send(req) if x.get_type() == "HEARTBEAT"][0]
    gcs = [x for x in _on_gcs_link(bench, req) if x.get_type() == "HEARTBEAT"][0]
    assert _qgc_generic_mode_name(gcs.base_mode, gcs.custom_mode, on_gcs) == QGC_NAMES[C.MODE_OFFBOARD][0]
    assert _qgc_generic_mode_name(api.base_mode, api.custom_mode, on_api) == QGC_NAMES[C.MODE_OFFBOARD][1]
