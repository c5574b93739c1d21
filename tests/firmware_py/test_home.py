"""Home and the global position: HOME_POSITION, GPS_GLOBAL_ORIGIN, GLOBAL_POSITION_INT, GPS_RAW_INT, DO_SET_HOME.

In process (``support.bench.Bench``).  The oracle for every latitude, longitude
and altitude is ``prunefc.geodesy.geodetic``, the conversion the plant uses to
produce its GNSS fixes, so "the firmware's global position" means the point the
plant would report.  Also here: NaN in the parameters MAVSDK leaves unset means
"unchanged / default" where the MAVLink command definitions say so.
"""
from __future__ import annotations

import math

import pytest
from support.bench import Bench
from support.fakes import m

from firmware_py.app import MSG_HIL_GPS
from prunefc.geodesy import HOME_ALT_M, HOME_LAT_DEG, HOME_LON_DEG, geodetic

NAN = math.nan


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


def _e7(deg: float) -> int:
    return int(round(deg * 1e7))


def _request(bench, msg_id: int, cmd=m.MAV_CMD_REQUEST_MESSAGE):
    n = len(bench.sent)
    ack, found = bench.command(cmd, *((msg_id,) if cmd == m.MAV_CMD_REQUEST_MESSAGE else ()))
    name = m.mavlink_map[msg_id].msgname
    return ack, found, [x for x in bench.sent[n:] if x.get_type() == name]


def test_home_is_the_first_state_then_the_arm_point_and_every_client_hears_it(bench):
    ack, found, got = _request(bench, m.MAVLINK_MSG_ID_HOME_POSITION, m.MAV_CMD_GET_HOME_POSITION)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and found and not got    # no plant state: no home
    bench.state(pos=(1.0, 2.0, 0.0), n=3)
    # broadcast at once on both links, without being asked
    assert [x for x in bench.sent if x.get_type() == "HOME_POSITION"]
    assert [x for x in bench.sent_gcs if x.get_type() == "HOME_POSITION"]
    ack, found, got = _request(bench, m.MAVLINK_MSG_ID_HOME_POSITION, m.MAV_CMD_GET_HOME_POSITION)
    assert ack.result == m.MAV_RESULT_ACCEPTED and not found and len(got) == 1
    h = got[0]
    lat, lon, alt = geodetic(1.0, 2.0, 0.0)
    assert (h.latitude, h.longitude, h.altitude) == (_e7(lat), _e7(lon), int(round(alt * 1000)))
    assert (h.x, h.y, h.z) == (1.0, 2.0, 0.0) and list(h.q) == [1.0, 0.0, 0.0, 0.0]
    # the vehicle is carried 3 m north on the ground and armed there: home follows
    bench.state(pos=(4.0, 2.0, 0.0), n=3)
    n_gcs = len(bench.sent_gcs)
    ack, _ = bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    bench.state(pos=(4.0, 2.0, 0.0))
    moved = [x for x in bench.sent_gcs[n_gcs:] if x.get_type() == "HOME_POSITION"]
    assert moved and moved[-1].x == 4.0 and moved[-1].latitude == _e7(geodetic(4.0, 2.0, 0.0)[0])


def test_gps_global_origin_is_the_local_frames_origin(bench):
    ack, _, got = _request(bench, m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    o = got[0]
    assert (o.latitude, o.longitude, o.altitude) == (_e7(HOME_LAT_DEG), _e7(HOME_LON_DEG), int(HOME_ALT_M * 1000))


def test_global_position_is_the_estimate_on_the_earth(bench):
    bench.on_ground(armed=False)
    yaw = math.radians(90.0)
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    bench.state(pos=(5.0, -3.0, -2.0), vel=(1.0, 0.0, -0.5), quat=q, n=2)
    ack, _, got = _request(bench, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    g = got[0]
    lat, lon, alt = geodetic(5.0, -3.0, -2.0)
    assert (g.lat, g.lon) == (_e7(lat), _e7(lon))
    assert g.alt == int(round(alt * 1000)) and g.relative_alt == 2000        # 2 m above home
    assert (g.vx, g.vy, g.vz) == (100, 0, -50) and g.hdg == 9000
    # streamed by default, at 10 Hz of vehicle time
    n = len(bench.sent)
    bench.state(pos=(5.0, -3.0, -2.0), n=1000)
    assert 9 <= len([x for x in bench.sent[n:] if x.get_type() == "GLOBAL_POSITION_INT"]) <= 11


def test_gps_raw_int_is_the_receivers_latest_fix(bench):
    bench.on_ground(armed=False)
    ack, found, got = _request(bench, m.MAVLINK_MSG_ID_GPS_RAW_INT)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and found and not got   # no fix received yet
    lat, lon, alt = geodetic(0.5, 0.25, -0.1)
    fix = (bench.t_us, _e7(lat), _e7(lon), int(round(alt * 1000)), 2, 3, 12, 10, 5, -2, 2700, 6, 21, 0, 0)
    bench.fw._hil_rx.append((MSG_HIL_GPS, fix))
    bench.state()
    ack, _, got = _request(bench, m.MAVLINK_MSG_ID_GPS_RAW_INT)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    r = got[0]
    assert (r.time_usec, r.fix_type, r.lat, r.lon, r.alt) == (fix[0], 6, fix[1], fix[2], fix[3])
    assert (r.eph, r.epv, r.vel, r.cog, r.satellites_visible) == (2, 3, 12, 2700, 21)
    assert (r.h_acc, r.v_acc) == (20, 30)        # the fix's accuracies, cm -> mm


def test_home_and_origin_streams_follow_set_message_interval(bench):
    bench.on_ground(armed=False)
    ack, _ = bench.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 100_000)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    ack, _ = bench.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_HOME_POSITION, 200_000)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    n = len(bench.sent)
    bench.state(n=1000)
    got = [x.get_type() for x in bench.sent[n:]]
    assert 9 <= got.count("GPS_GLOBAL_ORIGIN") <= 11 and 4 <= got.count("HOME_POSITION") <= 6
    ack, _ = bench.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0)  # default: off
    assert ack.result == m.MAV_RESULT_ACCEPTED
    n = len(bench.sent)
    bench.state(n=500)
    assert "GPS_GLOBAL_ORIGIN" not in [x.get_type() for x in bench.sent[n:]]


def test_set_home_here_and_at_a_point_moves_home_not_the_ground(bench):
    veh = bench.fw.vehicle
    bench.on_ground(armed=False)
    bench.state(pos=(3.0, 4.0, 0.0), n=3)
    n_gcs = len(bench.sent_gcs)
    ack, found = bench.command(m.MAV_CMD_DO_SET_HOME, 1, NAN, NAN, NAN, NAN, NAN, NAN)   # here (MAVSDK-style NaNs)
    assert ack.result == m.MAV_RESULT_ACCEPTED and not found
    assert veh.home == (3.0, 4.0, 0.0)
    assert [x for x in bench.sent_gcs[n_gcs:] if x.get_type() == "HOME_POSITION" and x.x == 3.0]   # told to all
    # a point 10 m north, 5 m west, 5 m up (COMMAND_LONG: degrees as float32, so to ~0.4 m)
    lat, lon, alt = geodetic(13.0, -1.0, -5.0)
    ack, _ = bench.command(m.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, lat, lon, alt)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    assert veh.home == pytest.approx((13.0, -1.0, -5.0), abs=0.5)
    # COMMAND_INT, degE7 and the altitude relative to the current home: exact to the centimetre
    lat, lon, _ = geodetic(-7.0, 2.0, 0.0)
    msg = m.MAVLink_command_int_message(1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_DO_SET_HOME, 0, 0,
                                        0, 0, 0, NAN, _e7(lat), _e7(lon), 1.0)
    acks = [x for x in bench.send(msg) if x.get_type() == "COMMAND_ACK"]
    assert acks[0].result == m.MAV_RESULT_ACCEPTED
    assert veh.home == pytest.approx((-7.0, 2.0, veh.home[2]), abs=0.01)
    assert veh.home[2] == pytest.approx(-6.0, abs=0.5)               # 1 m above the previous home
    # home is now 6 m up in the air, but the vehicle on the ground is still on the ground, and takes off
    # above it (the land detector and the takeoff height do not follow home)
    bench.state(pos=(3.0, 4.0, 0.0), n=3)
    assert veh.on_ground() and veh.ground_z == 0.0
    ack, _ = bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED and veh.home == (3.0, 4.0, 0.0)   # arming takes home here again


@pytest.mark.parametrize("index, value, words", [
    (4, NAN, ("required",)), (5, NAN, ("required",)), (6, NAN, ("required",)),
    (4, math.inf, ("required",)), (4, 91.0, ("no latitude",)), (5, -181.0, ("no latitude",)),
    (4, HOME_LAT_DEG + 1.0, ("km", "beyond")),
])
def test_set_home_to_a_bad_point_is_refused_and_home_stays(bench, index, value, words):
    bench.on_ground(armed=False)
    home = bench.fw.vehicle.home
    p = [0.0, 0.0, 0.0, NAN, HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M]
    p[index] = value
    ack, found = bench.command(m.MAV_CMD_DO_SET_HOME, *p)
    assert ack.result == m.MAV_RESULT_DENIED
    assert any(all(w in t for w in words) for t in found), found
    assert bench.fw.vehicle.home == home


def test_set_home_in_an_unsupported_frame_is_refused(bench):
    bench.on_ground(armed=False)
    home = bench.fw.vehicle.home
    msg = m.MAVLink_command_int_message(1, 1, m.MAV_FRAME_LOCAL_NED, m.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, NAN,
                                        _e7(HOME_LAT_DEG), _e7(HOME_LON_DEG), HOME_ALT_M)
    out = bench.send(msg)
    ack = [x for x in out if x.get_type() == "COMMAND_ACK"][0]
    assert ack.result == m.MAV_RESULT_DENIED and bench.fw.vehicle.home == home
    assert any("frame" in x.text for x in out if x.get_type() == "STATUSTEXT")


def test_nan_means_unchanged_where_the_definitions_say_so(bench):
    """A session as MAVSDK sends it: every parameter it does not set is NaN."""
    fw, veh = bench.fw, bench.fw.vehicle
    bench.on_ground(armed=False)

    def cmd(command, *given):
        p = list(given) + [NAN] * (7 - len(given))
        ack, found = bench.command(command, *p)
        assert ack.result == m.MAV_RESULT_ACCEPTED, (command, ack.result, found)

    kernels = fw.params.get("FC_KERNELS")
    cmd(m.MAV_CMD_PRUNEFC_SET_CONTROLLER, 1)                              # kernels NaN: unchanged
    assert fw.params.get("FC_CONTROLLER") == 1 and fw.params.get("FC_KERNELS") == kernels
    cmd(m.MAV_CMD_PRUNEFC_SET_CONTROLLER, 0)
    cmd(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)    # response target NaN: the requester
    cmd(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 40_000)
    cmd(m.MAV_CMD_GET_HOME_POSITION)
    cmd(m.MAV_CMD_REQUEST_PROTOCOL_VERSION)
    cmd(m.MAV_CMD_PRUNEFC_DEFORM, 1, NAN, 10.0)                           # length NaN: unchanged
    cmd(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)                                # force (param2) NaN: no force
    cmd(m.MAV_CMD_NAV_TAKEOFF)                                            # height NaN: TKO_ALT; yaw NaN: current
    assert veh.home[2] - veh.target_pos[2] == pytest.approx(fw.params.get("TKO_ALT"))
    bench.state(pos=(0.0, 0.0, -fw.params.get("TKO_ALT")), n=20)
    cmd(m.MAV_CMD_NAV_LAND)                                               # yaw, lat, lon NaN: here, as it is
    # and where a value is required, NaN stays refused with its reason
    ack, found = bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, NAN)
    assert ack.result == m.MAV_RESULT_DENIED and any("param1" in t for t in found)
    ack, found = bench.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, NAN)
    assert ack.result == m.MAV_RESULT_DENIED and found
