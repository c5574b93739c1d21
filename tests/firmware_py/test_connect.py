"""What ground stations ask on connect, answered at once: versions, FTP, PING, the mission list, SYS_STATUS.

In process (``support.bench.Bench``: the firmware with captured links and a
ManualClock).  The oracles are the MAVLink specification's: a reply's sequence
number and addressing, the FTP NAK layout and error codes, the capability bits
of what the firmware does (and only that), PROTOCOL_VERSION's CRC extra as the
upstream definition has it (217), so real clients decode it.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from support.bench import Bench
from support.fakes import m

from firmware_py import ftp
from firmware_py.scheduler import Scheduler
from firmware_py.status import FirmwareStatus
from firmware_py.telemetry import GPS_STALE_US, PACKAGE_VERSION, Telemetry
from prunefc.airframe import load_airframe
from prunefc.wallclock import ManualClock

FTP_HEADER = struct.Struct("<HBBBBBBI")


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


def _ftp_request(seq: int, session: int, opcode: int, data: bytes = b"", offset: int = 0) -> list[int]:
    head = FTP_HEADER.pack(seq, session, opcode, len(data), 0, 0, 0, offset)
    return list((head + data).ljust(251, b"\0"))


def _ftp_replies(out) -> list:
    return [x for x in out if x.get_type() == "FILE_TRANSFER_PROTOCOL"]


@pytest.mark.parametrize("opcode, data, answer, error", [
    (ftp.OP_OPEN_FILE_RO, b"@PARAM/param.pck?withdefaults=1", ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),  # MAVProxy
    (ftp.OP_LIST_DIRECTORY, b"/", ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),
    (ftp.OP_CALC_FILE_CRC32, b"/x", ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),
    (ftp.OP_CREATE_FILE, b"/x", ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),
    (ftp.OP_BURST_READ_FILE, b"", ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_READ_FILE, b"", ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_TERMINATE_SESSION, b"", ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_RESET_SESSIONS, b"", ftp.OP_ACK, None),
    (0, b"", ftp.OP_NAK, ftp.ERR_UNKNOWN_COMMAND),
    (77, b"", ftp.OP_NAK, ftp.ERR_UNKNOWN_COMMAND),
])
def test_every_ftp_request_is_answered_at_once_so_clients_fall_back(bench, opcode, data, answer, error):
    before = bench.snapshot()
    out = bench.send(m.MAVLink_file_transfer_protocol_message(0, 1, 1, _ftp_request(65535, 3, opcode, data)))
    replies = _ftp_replies(out)
    assert len(replies) == 1
    r = replies[0]
    assert (r.target_system, r.target_component) == (255, 190)          # to the client that asked
    seq, session, op, size, req_opcode, _burst, _pad, _offset = FTP_HEADER.unpack_from(bytes(r.payload))
    assert seq == 0 and session == 3 and op == answer and req_opcode == opcode    # seq + 1 wraps at 16 bits
    if error is None:
        assert size == 0
    else:
        assert size == 1 and r.payload[12] == error
    assert bench.snapshot() == before


def test_ftp_answers_and_junk_get_no_reply_and_change_nothing(bench):
    bench.on_ground(armed=False)
    before = bench.snapshot()
    rng = np.random.default_rng(7)
    for opcode in (ftp.OP_ACK, ftp.OP_NAK):      # another server's answers are not requests
        assert not _ftp_replies(bench.send(m.MAVLink_file_transfer_protocol_message(0, 1, 1,
                                                                                    _ftp_request(1, 0, opcode))))
    for _ in range(200):                          # random payloads: each one answered or ignored, never a crash
        out = bench.send(m.MAVLink_file_transfer_protocol_message(0, 1, 1, rng.integers(0, 256, 251).tolist()))
        assert len(_ftp_replies(out)) <= 1
    assert bench.snapshot() == before
    assert ftp.reply(b"\x01\x02") is None         # shorter than a header


def test_ping_is_answered_to_its_sender_and_a_ping_answer_is_not(bench):
    out = bench.send(m.MAVLink_ping_message(123456789, 42, 0, 0))
    pings = [x for x in out if x.get_type() == "PING"]
    assert len(pings) == 1
    assert (pings[0].time_usec, pings[0].seq, pings[0].target_system, pings[0].target_component) == \
        (123456789, 42, 255, 190)
    assert not [x for x in bench.send(m.MAVLink_ping_message(1, 1, 255, 190)) if x.get_type() == "PING"]


@pytest.mark.parametrize("mission_type", [m.MAV_MISSION_TYPE_MISSION, m.MAV_MISSION_TYPE_FENCE,
                                          m.MAV_MISSION_TYPE_RALLY])
def test_the_mission_lists_are_empty_not_silent(bench, mission_type):
    out = bench.send(m.MAVLink_mission_request_list_message(1, 1, mission_type))
    counts = [x for x in out if x.get_type() == "MISSION_COUNT"]
    assert len(counts) == 1
    c = counts[0]
    assert (c.count, c.mission_type, c.target_system, c.target_component) == (0, mission_type, 255, 190)


#: what QGroundControl sends a vehicle while it connects (its InitialConnectStateMachine, StandardModes, camera
#: manager; REQUEST_MESSAGE param2 is AVAILABLE_MODES' 1-based index) and the answer it must get at once
QGC_CONNECT = [
    (m.MAV_CMD_REQUEST_MESSAGE, (m.MAVLINK_MSG_ID_AUTOPILOT_VERSION,), m.MAV_RESULT_ACCEPTED, "AUTOPILOT_VERSION"),
    (m.MAV_CMD_REQUEST_MESSAGE, (m.MAVLINK_MSG_ID_PROTOCOL_VERSION,), m.MAV_RESULT_ACCEPTED, "PROTOCOL_VERSION"),
    (m.MAV_CMD_REQUEST_MESSAGE, (397,), m.MAV_RESULT_UNSUPPORTED, None),       # COMPONENT_METADATA
    (m.MAV_CMD_REQUEST_MESSAGE, (395,), m.MAV_RESULT_UNSUPPORTED, None),       # COMPONENT_INFORMATION
    (m.MAV_CMD_REQUEST_MESSAGE, (435, 1), m.MAV_RESULT_ACCEPTED, "AVAILABLE_MODES"),   # its StandardModes, mode 1
    (m.MAV_CMD_REQUEST_MESSAGE, (m.MAVLINK_MSG_ID_CAMERA_INFORMATION,), m.MAV_RESULT_UNSUPPORTED, None),
    (m.MAV_CMD_REQUEST_CAMERA_INFORMATION, (1,), m.MAV_RESULT_UNSUPPORTED, None),
    (m.MAV_CMD_REQUEST_MESSAGE, (m.MAVLINK_MSG_ID_HOME_POSITION,), m.MAV_RESULT_ACCEPTED, "HOME_POSITION"),
]


@pytest.mark.parametrize("cmd,args,result,reply", QGC_CONNECT)
def test_what_qgroundcontrol_asks_on_connect_is_answered_at_once(bench, cmd, args, result, reply):
    bench.state(n=3)                                         # a plant state: home is known
    n = len(bench.sent)
    ack, _ = bench.command(cmd, *args)
    assert ack.result == result
    if reply is not None:
        assert [x for x in bench.sent[n:] if x.get_type() == reply]
    else:
        said = [x.text for x in bench.sent[n:] if x.get_type() == "STATUSTEXT"]
        assert any("unsupported" in t for t in said), said    # and says why, once


def test_protocol_version_says_mavlink2_and_decodes_as_upstream_defines_it(bench):
    assert m.MAVLink_protocol_version_message.crc_extra == 217 and m.MAVLINK_MSG_ID_PROTOCOL_VERSION == 300
    for cmd, args in ((m.MAV_CMD_REQUEST_PROTOCOL_VERSION, (1,)),
                      (m.MAV_CMD_REQUEST_MESSAGE, (m.MAVLINK_MSG_ID_PROTOCOL_VERSION,))):
        n = len(bench.sent)
        ack, found = bench.command(cmd, *args)
        assert ack.result == m.MAV_RESULT_ACCEPTED and not found
        pv = [x for x in bench.sent[n:] if x.get_type() == "PROTOCOL_VERSION"]
        assert len(pv) == 1 and pv[0].version == 200 and pv[0].max_version == 200


def test_autopilot_version_declares_what_is_implemented_and_only_that(bench, tmp_path):
    # MAVSDK asks with every other parameter NaN
    n = len(bench.sent)
    ack, _ = bench.command(m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, math.nan, math.nan, math.nan, math.nan,
                           math.nan, math.nan, math.nan)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    av = [x for x in bench.sent[n:] if x.get_type() == "AUTOPILOT_VERSION"]
    assert len(av) == 1
    caps = av[0].capabilities
    for bit in (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2, m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST, m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET, m.MAV_PROTOCOL_CAPABILITY_MISSION_INT):
        assert caps & bit, bit
    for bit in (m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
                m.MAV_PROTOCOL_CAPABILITY_FTP, m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                m.MAV_PROTOCOL_CAPABILITY_TERRAIN, m.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION):
        assert not caps & bit, bit
    # C-cast parameter encoding, as declared: an INT32 travels as the float of its value
    out = bench.send(m.MAVLink_param_request_read_message(1, 1, b"FC_KERNELS", -1))
    pv = [x for x in out if x.get_type() == "PARAM_VALUE"][0]
    assert pv.param_type == m.MAV_PARAM_TYPE_INT32 and pv.param_value == float(bench.fw.params.get("FC_KERNELS"))
    major, minor = (int(x) for x in PACKAGE_VERSION.split(".")[:2])
    assert av[0].flight_sw_version >> 24 == major and (av[0].flight_sw_version >> 16) & 0xFF == minor
    # the uid is the same on another run of the same airframe and system id (ground stations key on it)
    other = Bench(tmp_path / "other")
    try:
        assert av[0].uid != 0 and other.fw.telemetry.autopilot_version().uid == av[0].uid
    finally:
        other.close()


def test_request_data_stream_is_ignored_and_changes_no_stream(bench):
    intervals = {k: s.interval_us for k, s in bench.fw.telemetry.streams.items()}
    out = bench.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 4, 1))
    assert out == [] and {k: s.interval_us for k, s in bench.fw.telemetry.streams.items()} == intervals


# --- SYS_STATUS as clients read it ----------------------------------------------------------------
def _telemetry(**fields) -> tuple[Telemetry, FirmwareStatus]:
    st = FirmwareStatus(max_thrust=1000.0)
    for k, v in fields.items():
        setattr(st, k, v)
    return Telemetry(st, lambda msg: None, load_airframe("paper"), Scheduler(ManualClock()), 1, ManualClock()), st


def _fix(time_us: int, fix_type: int = 6) -> tuple:
    return (time_us, 473977420, 85455940, 488000, 1, 2, 0, 0, 0, 0, 0, fix_type, 20, 0, 0)


def test_sys_status_fence_bits_say_ok_while_the_vehicle_is_inside(bench):
    """MAVProxy announces "fence breach" when the geofence health bit is clear: set it unless breached."""
    g = m.MAV_SYS_STATUS_GEOFENCE
    tel, st = _telemetry(plant_alive=True, fence_ok=True)
    present, enabled, health = tel.sys_status_bits()
    assert present & g and enabled & g and health & g
    st.fence_ok = False
    assert not tel.sys_status_bits()[2] & g
    # through the firmware: inside, then pushed 60 m out by the plant (beyond GF_RADIUS = 50 m)
    bench.on_ground(armed=False)
    assert _sys_status(bench).onboard_control_sensors_health & g
    bench.state(pos=(60.0, 0.0, 0.0), n=2)
    assert not _sys_status(bench).onboard_control_sensors_health & g
    bench.state(pos=(10.0, 0.0, 0.0), n=2)                          # back inside
    assert _sys_status(bench).onboard_control_sensors_health & g


def _sys_status(bench):
    out = bench.send(m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_SYS_STATUS,
                                                    0, 0, 0, 0, 0, 0))
    return [x for x in out if x.get_type() == "SYS_STATUS"][0]


def test_sys_status_prearm_and_gnss_bits():
    prearm, gps = m.MAV_SYS_STATUS_PREARM_CHECK, m.MAV_SYS_STATUS_SENSOR_GPS
    tel, st = _telemetry(plant_alive=True, prearm_ok=False, gnss_used=True, plant_time_us=5_000_000)
    present, _, health = tel.sys_status_bits()
    assert present & prearm and not health & prearm
    assert present & gps and not health & gps                       # no fix yet
    st.prearm_ok = True
    st.gps_raw = _fix(4_900_000)
    assert tel.sys_status_bits()[2] & prearm and tel.sys_status_bits()[2] & gps
    st.gps_raw = _fix(5_000_000 - GPS_STALE_US)                      # a fix a second old: stale
    assert not tel.sys_status_bits()[2] & gps
    st.gps_raw = _fix(4_900_000, fix_type=2)                         # 2D fix
    assert not tel.sys_status_bits()[2] & gps
    st.gnss_used = False                                             # flown on the truth: no receiver in use
    assert not tel.sys_status_bits()[0] & gps


def test_prearm_bit_follows_what_an_arm_request_would_get(bench):
    veh = bench.fw.vehicle
    assert not veh.arm_ready()                                       # no plant state yet
    bench.on_ground(armed=False)
    assert veh.arm_ready()
    bench.state(pos=(0.0, 0.0, -2.0), vel=(0.0, 0.0, 1.0), n=2)       # falling: arm would be refused
    assert not veh.arm_ready()
    ack, found = bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and found
    bench.state(pos=(0.0, 0.0, 0.0), n=3)                            # standing again
    assert veh.arm_ready() and bench.fw.status.prearm_ok is False    # no HIL link in the bench: plant not alive
