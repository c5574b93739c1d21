"""MAVLink standard modes: AVAILABLE_MODES on request, CURRENT_MODE streamed, MAV_CMD_DO_SET_STANDARD_MODE.

In process (``support.bench.Bench``).  The oracles: the documented mode table of docs/ground-stations.md
("Standard modes"), restated below; the HEARTBEAT each link sends in each mode (a listed custom_mode must be the
one the heartbeat carries there, or a ground station names the wrong mode); QGroundControl's naming rule
(``StandardModes::gotMessage``), restated; the standard's result for an unsupported mode (FAILED).  The
messages' wire definitions against upstream are checked in tests/prunefc/test_dialect.py.
"""
from __future__ import annotations

import math

import pytest
from support.bench import Bench, texts
from support.fakes import m

from firmware_py import telemetry as T
from prunefc import conventions as C
from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG

ACC = m.MAV_RESULT_ACCEPTED
AUTO, NOT_SEL = m.MAV_MODE_PROPERTY_AUTO_MODE, m.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE

#: docs/ground-stations.md "Standard modes": per link, in index order, (firmware mode, standard mode,
#: properties, mode_name, what QGroundControl shows)
DOCUMENTED = {
    C.TABLE_COPTER: [
        (C.MODE_POSITION, m.MAV_STANDARD_MODE_POSITION_HOLD, 0, "", "Position"),
        (C.MODE_OFFBOARD, m.MAV_STANDARD_MODE_NON_STANDARD, 0, "GUIDED", "Guided"),
        (C.MODE_ATTITUDE, m.MAV_STANDARD_MODE_NON_STANDARD, NOT_SEL, "STABILIZE", "Stabilize"),
        (C.MODE_LAND, m.MAV_STANDARD_MODE_LAND, AUTO, "", "Land"),
        (C.MODE_RTL, m.MAV_STANDARD_MODE_SAFE_RECOVERY, AUTO, "", "Safe Recovery"),
        (C.MODE_MISSION, m.MAV_STANDARD_MODE_MISSION, AUTO, "", "Mission"),
    ],
    C.TABLE_PX4: [
        (C.MODE_POSITION, m.MAV_STANDARD_MODE_POSITION_HOLD, 0, "", "Position"),
        (C.MODE_TAKEOFF, m.MAV_STANDARD_MODE_TAKEOFF, AUTO, "", "Takeoff"),
        (C.MODE_OFFBOARD, m.MAV_STANDARD_MODE_NON_STANDARD, 0, "Offboard", "Offboard"),
        (C.MODE_ATTITUDE, m.MAV_STANDARD_MODE_NON_STANDARD, NOT_SEL, "Stabilized", "Stabilized"),
        (C.MODE_LAND, m.MAV_STANDARD_MODE_LAND, AUTO, "", "Land"),
        (C.MODE_RTL, m.MAV_STANDARD_MODE_SAFE_RECOVERY, AUTO, "", "Safe Recovery"),
        (C.MODE_MISSION, m.MAV_STANDARD_MODE_MISSION, AUTO, "", "Mission"),
    ],
}

#: QGroundControl's StandardModes::gotMessage: a standard mode gets QGroundControl's own name, whatever mode_name
#: says; otherwise mode_name, ArduPilot's upper-case names turned into its display names (localizedModeName)
_QGC_STANDARD = {m.MAV_STANDARD_MODE_POSITION_HOLD: "Position", m.MAV_STANDARD_MODE_ORBIT: "Orbit",
                 m.MAV_STANDARD_MODE_CRUISE: "Cruise", m.MAV_STANDARD_MODE_ALTITUDE_HOLD: "Altitude",
                 m.MAV_STANDARD_MODE_SAFE_RECOVERY: "Safe Recovery", m.MAV_STANDARD_MODE_MISSION: "Mission",
                 m.MAV_STANDARD_MODE_LAND: "Land", m.MAV_STANDARD_MODE_TAKEOFF: "Takeoff"}
_QGC_LOCALIZED = {"STABILIZE": "Stabilize", "GUIDED": "Guided", "POSHOLD": "Position Hold", "LAND": "Land",
                  "RTL": "RTL", "AUTO": "Auto", "LOITER": "Loiter", "ALT_HOLD": "Altitude Hold"}


def qgc_name(am) -> str:
    """The name QGroundControl gives one AVAILABLE_MODES entry."""
    name = _name(am)
    name = _QGC_LOCALIZED.get(name.upper(), name)
    return _QGC_STANDARD.get(am.standard_mode, name)


def _name(am) -> str:
    raw = am.mode_name
    raw = raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw
    return raw.split("\x00", 1)[0]


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


def _on_link(b: Bench, table: str, msg) -> list:
    """Hand ``msg`` to the firmware on the link of convention ``table``; what that link sent back."""
    link = b.fw.gcs_links[0] if table == C.TABLE_COPTER else b.fw.gcs_links[1]
    assert link.mode_table == table
    out = b.sent_gcs if table == C.TABLE_COPTER else b.sent
    mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
    decoded = m.MAVLink(None).decode(bytearray(msg.pack(mav)))
    n = len(out)
    b.fw.handler.handle(link, decoded)
    return out[n:]


def _request(b: Bench, table: str, msg_id: int, param2: float = 0.0) -> list:
    return _on_link(b, table, m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, param2,
                                                              0, 0, 0, 0, 0))


def _of(out, kind: str) -> list:
    return [x for x in out if x.get_type() == kind]


def _listed(b: Bench, table: str) -> list:
    out = _request(b, table, m.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    assert [a.result for a in _of(out, "COMMAND_ACK")] == [ACC]
    return _of(out, "AVAILABLE_MODES")


def _heartbeat(b: Bench, table: str):
    return _of(_request(b, table, m.MAVLINK_MSG_ID_HEARTBEAT), "HEARTBEAT")[0]


def _current_mode(b: Bench, table: str):
    return _of(_request(b, table, m.MAVLINK_MSG_ID_CURRENT_MODE), "CURRENT_MODE")[0]


# --- the list ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("table", [C.TABLE_COPTER, C.TABLE_PX4])
def test_a_request_for_all_modes_lists_the_documented_modes_in_the_links_convention(bench, table):
    listed = _listed(bench, table)
    want = DOCUMENTED[table]
    assert [(a.number_modes, a.mode_index) for a in listed] == [(len(want), i + 1) for i in range(len(want))]
    for a, (mode, std, props, name, shown) in zip(listed, want):
        assert (a.standard_mode, a.properties, _name(a)) == (std, props, name), C.MODE_NAMES[mode]
        assert a.custom_mode == C.custom_mode_of(mode, table)
        assert qgc_name(a) == shown
    # one entry per custom_mode (QGroundControl keys its mode names by it), each one a mode of ours
    assert len({a.custom_mode for a in listed}) == len(listed)
    assert all(C.mode_of_custom_mode(a.custom_mode) == mode for a, (mode, *_) in zip(listed, want))


@pytest.mark.parametrize("table", [C.TABLE_COPTER, C.TABLE_PX4])
def test_each_mode_is_requestable_alone_as_qgroundcontrol_asks_for_them(bench, table):
    """QGroundControl asks for index 1, then the next one, until mode_index reaches number_modes."""
    every = _listed(bench, table)
    got, index = [], 1
    while True:
        out = _request(bench, table, m.MAVLINK_MSG_ID_AVAILABLE_MODES, index)
        assert [a.result for a in _of(out, "COMMAND_ACK")] == [ACC]
        (a,) = _of(out, "AVAILABLE_MODES")
        got.append(a)
        if a.mode_index >= a.number_modes:
            break
        index = a.mode_index + 1
    assert [x.get_msgbuf() for x in got] == [x.get_msgbuf() for x in every]


@pytest.mark.parametrize("index, words", [(8, "no mode 8"), (255, "no mode 255"), (-1, "no index"),
                                          (1.5, "no index"), (math.inf, "no index")])
def test_an_index_beyond_the_list_or_no_index_is_refused_and_said(bench, index, words):
    before = bench.snapshot()
    out = _request(bench, C.TABLE_PX4, m.MAVLINK_MSG_ID_AVAILABLE_MODES, index)
    assert [a.result for a in _of(out, "COMMAND_ACK")] == [m.MAV_RESULT_DENIED]
    assert not _of(out, "AVAILABLE_MODES")
    assert any(words in t for t in texts(out)), texts(out)
    assert bench.snapshot() == before
    # the GCS link lists 6: its 7 is beyond
    out = _request(bench, C.TABLE_COPTER, m.MAVLINK_MSG_ID_AVAILABLE_MODES, 7)
    assert [a.result for a in _of(out, "COMMAND_ACK")] == [m.MAV_RESULT_DENIED] and "no mode 7" in texts(out)[0]


def test_nan_index_means_not_given_all_modes(bench):
    out = _request(bench, C.TABLE_PX4, m.MAVLINK_MSG_ID_AVAILABLE_MODES, math.nan)
    assert len(_of(out, "AVAILABLE_MODES")) == len(DOCUMENTED[C.TABLE_PX4])


def _upload_one_waypoint(b: Bench) -> None:
    out = b.send(m.MAVLink_mission_count_message(1, 1, 1, 0))
    assert _of(out, "MISSION_REQUEST_INT")
    out = b.send(m.MAVLink_mission_item_int_message(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                    m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan,
                                                    int(HOME_LAT_DEG * 1e7), int(HOME_LON_DEG * 1e7), 2.0, 0))
    assert [a.type for a in _of(out, "MISSION_ACK")] == [m.MAV_MISSION_ACCEPTED]


def _check_links_agree(b: Bench, lists: dict) -> None:
    """In the mode the vehicle is in now: each link's HEARTBEAT and CURRENT_MODE carry the custom_mode its list
    gives that mode (the entry whose custom_mode reads back as it; TAKEOFF on the GCS link reads GUIDED)."""
    mode = b.fw.vehicle.mode
    for table, listed in lists.items():
        hb, cm = _heartbeat(b, table), _current_mode(b, table)
        entry = [a for a in listed if a.custom_mode == hb.custom_mode]
        assert len(entry) == 1, (C.MODE_NAMES[mode], table)
        shown_as = C.mode_of_custom_mode(hb.custom_mode)
        assert shown_as == (C.MODE_POSITION if mode == C.MODE_IDLE else
                            C.MODE_OFFBOARD if (mode, table) == (C.MODE_TAKEOFF, C.TABLE_COPTER) else mode)
        assert cm.custom_mode == hb.custom_mode and cm.standard_mode == C.MODE_STANDARD[mode]


def test_in_every_mode_the_heartbeat_says_the_custom_mode_the_list_gives_it(bench):
    """Switch through every mode (the list's own DO_SET_STANDARD_MODE where one applies) and compare."""
    lists = {t: _listed(bench, t) for t in DOCUMENTED}
    veh = bench.fw.vehicle
    bench.on_ground(armed=True)
    _check_links_agree(bench, lists)                                                  # IDLE
    ack, _ = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_TAKEOFF)
    assert ack.result == ACC and veh.mode == C.MODE_TAKEOFF
    _check_links_agree(bench, lists)
    bench.state(pos=(0.0, 0.0, -bench.fw.vehicle.values["TKO_ALT"]), n=20)           # takeoff complete: a hold
    assert veh.mode == C.MODE_POSITION
    _check_links_agree(bench, lists)
    assert bench.command(m.MAV_CMD_DO_SET_MODE, 1, 6, 0)[0].result == ACC            # PX4 OFFBOARD
    _check_links_agree(bench, lists)
    bench.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
    assert veh.mode == C.MODE_ATTITUDE
    _check_links_agree(bench, lists)
    _upload_one_waypoint(bench)
    for std, mode in ((m.MAV_STANDARD_MODE_MISSION, C.MODE_MISSION), (m.MAV_STANDARD_MODE_SAFE_RECOVERY, C.MODE_RTL),
                      (m.MAV_STANDARD_MODE_LAND, C.MODE_LAND), (m.MAV_STANDARD_MODE_POSITION_HOLD, C.MODE_POSITION)):
        ack, said = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, std)
        assert ack.result == ACC and veh.mode == mode, said
        _check_links_agree(bench, lists)
        bench.state(pos=veh.target_pos, n=2)


# --- CURRENT_MODE and DO_SET_STANDARD_MODE ---------------------------------------------------------------
def test_set_standard_mode_changes_heartbeat_and_current_mode_at_once_on_both_links(bench):
    bench.airborne()
    n_api, n_gcs = len(bench.sent), len(bench.sent_gcs)
    ack, said = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_LAND)
    assert ack.result == ACC and not said and bench.fw.vehicle.mode == C.MODE_LAND
    # CURRENT_MODE went out with the answer, on each link in its convention
    (api,) = _of(bench.sent[n_api:], "CURRENT_MODE")
    (gcs,) = _of(bench.sent_gcs[n_gcs:], "CURRENT_MODE")
    assert (api.standard_mode, api.custom_mode, api.intended_custom_mode) == \
        (m.MAV_STANDARD_MODE_LAND, C.px4_custom_mode(4, 6), C.px4_custom_mode(4, 6))
    assert (gcs.standard_mode, gcs.custom_mode, gcs.intended_custom_mode) == (m.MAV_STANDARD_MODE_LAND, 9, 9)
    assert _heartbeat(bench, C.TABLE_PX4).custom_mode == C.px4_custom_mode(4, 6)
    assert _heartbeat(bench, C.TABLE_COPTER).custom_mode == C.COPTER_LAND
    # an unchanged mode sends no second CURRENT_MODE at the next telemetry tick
    n_api = len(bench.sent)
    bench.state(pos=bench.fw.vehicle.target_pos, n=12)
    assert not _of(bench.sent[n_api:], "CURRENT_MODE")


def test_current_mode_is_a_1hz_stream_and_goes_out_at_once_when_the_vehicle_changes_mode(bench):
    assert bench.fw.telemetry.streams[m.MAVLINK_MSG_ID_CURRENT_MODE].interval_us == 1_000_000
    bench.on_ground(armed=True)
    assert bench.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0)[0].result == ACC
    n = len(bench.sent)
    k = 0
    while bench.fw.vehicle.mode == C.MODE_TAKEOFF and k < 200:     # the takeoff ends by itself: a hold
        bench.state(pos=(0.0, 0.0, -2.0))
        k += 1
    assert bench.fw.vehicle.mode == C.MODE_POSITION
    bench.state(pos=(0.0, 0.0, -2.0), n=10)                          # the next telemetry tick (10 ms)
    cms = _of(bench.sent[n:], "CURRENT_MODE")
    assert cms and cms[-1].standard_mode == m.MAV_STANDARD_MODE_POSITION_HOLD
    assert cms[-1].custom_mode == cms[-1].intended_custom_mode == C.px4_custom_mode(3)   # a normal end: intended
    # periodic: about one a second of firmware time
    n = len(bench.sent)
    bench.state(pos=(0.0, 0.0, -2.0), n=2100)
    assert 2 <= len(_of(bench.sent[n:], "CURRENT_MODE")) <= 3


def test_a_failsafe_mode_keeps_what_the_user_intended(bench):
    """CURRENT_MODE.intended_custom_mode: the last commanded mode when a failsafe has taken the vehicle out of it."""
    bench.airborne()
    veh = bench.fw.vehicle
    bench.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
    assert veh.mode == C.MODE_ATTITUDE
    sp_to = veh.values["FS_SP_TIMEOUT"]
    bench.state(pos=(0.0, 0.0, -2.0), n=int(sp_to * 1000) + 50)    # the stream stops: the failsafe holds
    assert veh.mode == C.MODE_POSITION
    cm = _current_mode(bench, C.TABLE_PX4)
    assert cm.custom_mode == C.px4_custom_mode(3) and cm.intended_custom_mode == C.px4_custom_mode(7)
    # a new command is a new intention
    assert bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_POSITION_HOLD)[0].result == ACC
    cm = _current_mode(bench, C.TABLE_PX4)
    assert cm.custom_mode == cm.intended_custom_mode == C.px4_custom_mode(3)


@pytest.mark.parametrize("value, result, words", [
    (m.MAV_STANDARD_MODE_ORBIT, m.MAV_RESULT_FAILED, "ORBIT unsupported"),
    (m.MAV_STANDARD_MODE_CRUISE, m.MAV_RESULT_FAILED, "CRUISE unsupported"),
    (m.MAV_STANDARD_MODE_ALTITUDE_HOLD, m.MAV_RESULT_FAILED, "ALTITUDE_HOLD unsupported"),
    (42, m.MAV_RESULT_FAILED, "42 unsupported"),                    # a standard mode newer than this firmware
    (m.MAV_STANDARD_MODE_NON_STANDARD, m.MAV_RESULT_DENIED, "NON_STANDARD names no mode"),
    (math.nan, m.MAV_RESULT_DENIED, "no MAV_STANDARD_MODE"), (math.inf, m.MAV_RESULT_DENIED, "no MAV_STANDARD_MODE"),
    (-1, m.MAV_RESULT_DENIED, "no MAV_STANDARD_MODE"), (2.5, m.MAV_RESULT_DENIED, "no MAV_STANDARD_MODE"),
    (256, m.MAV_RESULT_DENIED, "no MAV_STANDARD_MODE")])
def test_set_standard_mode_refuses_what_does_not_map_and_says_why(bench, value, result, words):
    bench.airborne()
    before = bench.snapshot()
    n = len(bench.sent)
    ack, said = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, value)
    assert ack.result == result and any(words in t for t in said), said
    assert bench.snapshot() == before and not _of(bench.sent[n:], "CURRENT_MODE")


def test_set_standard_mode_follows_the_mode_machine(bench):
    """A mapped mode is judged as DO_SET_MODE is: disarmed -> TEMPORARILY_REJECTED with the reason."""
    bench.on_ground(armed=False)
    before = bench.snapshot()
    ack, said = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_LAND)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and any("disarmed" in t for t in said)
    assert bench.snapshot() == before
    bench.on_ground(armed=True)
    ack, said = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_SAFE_RECOVERY)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and any("on the ground" in t for t in said)
    ack, said = bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_MISSION)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and any("no mission" in t for t in said)


def test_the_listed_custom_mode_sets_the_mode_with_do_set_mode_on_either_link(bench):
    """A client that knows only the list sets a custom mode as DO_SET_MODE(CUSTOM_MODE_ENABLED, custom_mode)."""
    bench.airborne()
    veh = bench.fw.vehicle
    for table in DOCUMENTED:
        for a in _listed(bench, table):
            mode = C.mode_of_custom_mode(a.custom_mode)
            if mode in (C.MODE_TAKEOFF, C.MODE_ATTITUDE, C.MODE_MISSION):
                continue          # need the ground, a stream, a mission: the machine's rules, tested elsewhere
            out = _on_link(bench, table, m.MAVLink_command_long_message(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1,
                                                                        a.custom_mode, 0, 0, 0, 0, 0))
            assert [x.result for x in _of(out, "COMMAND_ACK")] == [ACC] and veh.mode == mode, (table, texts(out))
            assert bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_POSITION_HOLD)[0].result == ACC
            bench.state(pos=veh.target_pos, n=2)


def test_available_modes_monitor_seq_is_fixed_and_streamed(bench):
    st = bench.fw.telemetry.streams[m.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR]
    assert st.interval_us == 3_000_000
    seqs = {x.seq for t in DOCUMENTED for x in _of(_request(bench, t, m.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR),
                                                   "AVAILABLE_MODES_MONITOR")}
    assert seqs == {T.MODES_SEQ}
    bench.airborne()
    assert bench.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_LAND)[0].result == ACC
    # a mode change is no change of the set of modes
    assert {x.seq for x in _of(_request(bench, C.TABLE_PX4, m.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR),
                               "AVAILABLE_MODES_MONITOR")} == {T.MODES_SEQ}
