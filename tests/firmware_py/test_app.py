"""The firmware over real sockets: parameter and command protocols, setpoints, streams, bad input.

Each test runs the firmware (``firmware_py.app.Firmware``) in a thread against a
fake lockstep plant (``support.fakes.FakePlant``: pymavlink framing and a
real ``sim_bridge`` Plant) and a UDP GCS client, on free loopback ports.
Oracles: the parameter table (``firmware_py.params``), float32 rounding,
the common.xml ``MAV_RESULT`` semantics, the smallest singular value of the
wrench map computed here with numpy, and counts in simulated time.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from support.fakes import FakePlant, m
from support.rig import Rig, param_set, snapshot

from firmware_py import params as P
from firmware_py import vehicle as V
from prunefc.geometry import MIN_SINGULAR_VALUE, min_singular_value, wrench_map_for

F32 = np.float32


# ------------------------------------------------------------------------------------------ parameters
def test_param_list_covers_the_table_with_float32_defaults(rig):
    gcs = rig.gcs
    since = gcs.mark()
    gcs.send(m.MAVLink_param_request_list_message(1, 1))
    expected = {**{n: (p.default, p.integer) for n, p in P.PARAMS.items()},
                **{n: (p.default, p.integer) for n, p in V.FIRMWARE_PARAMS.items()}}
    seen: dict[str, object] = {}
    end = time.monotonic() + 20
    while len(seen) < len(expected) and time.monotonic() < end:
        gcs.pump(0.05)
        for msg in gcs.received[since:]:
            if msg.get_type() == "PARAM_VALUE":
                seen[msg.param_id] = msg
    assert set(seen) == set(expected)
    assert sorted(pv.param_index for pv in seen.values()) == list(range(len(expected)))
    for name, pv in seen.items():
        default, integer = expected[name]
        assert pv.param_count == len(expected)
        assert pv.param_type == (m.MAV_PARAM_TYPE_INT32 if integer else m.MAV_PARAM_TYPE_REAL32)
        want = default if name not in ("FC_CONTROLLER",) else P.FC_DEFAULTS and rig.fw.core.get_param(name)
        assert pv.param_value == float(F32(want)), name


def test_param_read_set_refuse_and_restart(tmp_path):
    r = Rig(tmp_path)
    gcs = r.gcs
    try:
        # read by name and by index agree
        since = gcs.mark()
        gcs.send(m.MAVLink_param_request_read_message(1, 1, b"ADRC_X_B0", -1))
        by_name = gcs.wait("PARAM_VALUE", lambda pv: pv.param_id == "ADRC_X_B0", 10, since)
        since = gcs.mark()
        gcs.send(m.MAVLink_param_request_read_message(1, 1, b"", by_name.param_index))
        by_index = gcs.wait("PARAM_VALUE", lambda pv: pv.param_index == by_name.param_index, 10, since)
        assert by_index.param_id == "ADRC_X_B0" and by_index.param_value == by_name.param_value

        pv, _ = param_set(gcs, "ADRC_X_B0", 1.25)
        assert pv.param_value == 1.25 and r.fw.core.get_param("ADRC_X_B0") == 1.25
        pv, _ = param_set(gcs, "GF_RADIUS", 20.0)
        assert pv.param_value == 20.0 and r.fw.vehicle.get_param("GF_RADIUS") == 20.0

        # refused: out of range, NaN, non-integer for an INT32 -> PARAM_VALUE with the old value + STATUSTEXT
        for name, bad, ptype, old in (("ADRC_X_B0", 1000.0, m.MAV_PARAM_TYPE_REAL32, 1.25),
                                      ("ADRC_X_B0", math.nan, m.MAV_PARAM_TYPE_REAL32, 1.25),
                                      ("FC_KERNELS", 0.5, m.MAV_PARAM_TYPE_INT32, 0.0)):
            pv, since = param_set(gcs, name, bad, ptype)
            assert pv is not None and pv.param_value == old, (name, bad)
            assert gcs.wait_text(name, 5, since) is not None
            assert r.fw.params.get(name) == old

        # unknown name: PARAM_ERROR and a STATUSTEXT, nothing else changes
        since = gcs.mark()
        gcs.send(m.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, m.MAV_PARAM_TYPE_REAL32))
        err = gcs.wait("PARAM_ERROR", timeout=10, since=since)
        assert err is not None and err.error == m.MAV_PARAM_ERROR_DOES_NOT_EXIST
        assert any("NO_SUCH_PARAM" in t for t in gcs.statustexts(since))
    finally:
        r.close()

    # restart on the same store: the accepted values are back, the refused ones never were
    r2 = Rig(tmp_path, param_file=r.param_file)
    try:
        since = r2.gcs.mark()
        r2.gcs.send(m.MAVLink_param_request_read_message(1, 1, b"ADRC_X_B0", -1))
        pv = r2.gcs.wait("PARAM_VALUE", lambda p: p.param_id == "ADRC_X_B0", 10, since)
        assert pv.param_value == 1.25
        assert r2.fw.vehicle.get_param("GF_RADIUS") == 20.0
        assert r2.fw.core.get_param("FC_KERNELS") == 0.0
    finally:
        r2.close()


def test_corrupt_store_loads_defaults_and_says_so(tmp_path):
    store = tmp_path / "fw.param"
    store.write_bytes(b"# prunefc parameter store v1\nADRC_X_B0\t1.5\n# crc32 00000000\n")
    r = Rig(tmp_path, param_file=str(store))
    try:
        st = r.gcs.wait("STATUSTEXT", lambda s: "corrupt" in s.text, 10)
        assert st is not None and st.severity <= m.MAV_SEVERITY_ERROR
        assert r.fw.core.get_param("ADRC_X_B0") == P.PARAMS["ADRC_X_B0"].default
    finally:
        r.close()


# ------------------------------------------------------------------------------------------ commands
def test_refusals_on_the_ground_leave_the_state_unchanged(rig):
    gcs, fw = rig.gcs, rig.fw
    rig.wait_steps(50)
    before = snapshot(fw)
    cases = [
        ((m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0), m.MAV_RESULT_TEMPORARILY_REJECTED, "disarmed"),
        ((m.MAV_CMD_NAV_LAND,), m.MAV_RESULT_TEMPORARILY_REJECTED, "disarmed"),
        ((31999,), m.MAV_RESULT_UNSUPPORTED, "unsupported"),
        ((m.MAV_CMD_PRUNEFC_DEFORM, 1, 0.30, math.nan), m.MAV_RESULT_DENIED, "length"),
        ((m.MAV_CMD_PRUNEFC_DEFORM, 1, math.nan, 60.0), m.MAV_RESULT_DENIED, "fold"),
        ((m.MAV_CMD_PRUNEFC_DEFORM, 7, 0.2, 0.0), m.MAV_RESULT_DENIED, "arm"),
        ((m.MAV_CMD_PRUNEFC_DEFORM, 1, math.inf, 0.0), m.MAV_RESULT_DENIED, "infinite"),
        ((m.MAV_CMD_PRUNEFC_DEFORM, 0, math.nan, math.nan), m.MAV_RESULT_DENIED, "neither"),
        ((m.MAV_CMD_PRUNEFC_SET_CONTROLLER, 5, -1), m.MAV_RESULT_DENIED, "controller"),
        ((m.MAV_CMD_COMPONENT_ARM_DISARM, 0.5), m.MAV_RESULT_DENIED, "param1"),
        ((m.MAV_CMD_REQUEST_MESSAGE, 9999), m.MAV_RESULT_DENIED, "9999"),
    ]
    for cmd, result, word in cases:
        since = gcs.mark()
        ack = gcs.command(*cmd)
        assert ack is not None, cmd
        assert ack.result == result, (cmd, ack.result)
        assert gcs.wait_text(word, 5, since) is not None, (cmd, gcs.statustexts(since))
        assert snapshot(fw) == before, cmd


def test_singular_deform_is_denied_where_the_wrench_map_says(rig):
    gcs, fw, af = rig.gcs, rig.fw, rig.plant.af
    rig.wait_steps(20)
    folds = np.zeros(4)
    for arm, fold in ((1, 45.0), (2, -45.0), (3, 45.0), (4, -45.0)):
        trial = folds.copy()
        trial[arm - 1] = math.radians(fold)
        sv = min_singular_value(wrench_map_for(af, fw.core.deform_command()[0], trial), af.arm_length_nominal)
        # the oracle: numpy's singular values of the normalised map, also at the path's midpoint
        mid = (folds + trial) / 2
        sv = min(sv, min_singular_value(wrench_map_for(af, fw.core.deform_command()[0], mid), af.arm_length_nominal))
        since = gcs.mark()
        before = fw.core.deform_command()
        ack = gcs.command(m.MAV_CMD_PRUNEFC_DEFORM, arm, math.nan, fold)
        if sv >= MIN_SINGULAR_VALUE:
            assert ack.result == m.MAV_RESULT_ACCEPTED, (arm, sv)
            folds = trial
        else:
            assert ack.result == m.MAV_RESULT_DENIED, (arm, sv)
            assert any("conditioned" in t or "singular" in t for t in gcs.statustexts(since))
            after = fw.core.deform_command()
            assert np.array_equal(after[0], before[0]) and np.array_equal(after[1], before[1])
    assert np.allclose(fw.core.deform_command()[1], folds)
    assert math.isclose(folds[3], 0.0), "the fourth fold makes the map singular and must have been refused"


def test_flight_commands_states_and_refusals(rig):
    gcs, fw = rig.gcs, rig.fw
    rig.wait_steps(20)
    ack = gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED and fw.vehicle.armed
    assert gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED   # idempotent
    # beyond the geofence height: denied, nothing changes
    before = snapshot(fw)
    assert gcs.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 100.0).result == m.MAV_RESULT_DENIED
    assert snapshot(fw) == before
    assert gcs.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 1.0).result == m.MAV_RESULT_ACCEPTED
    since = gcs.mark()
    st = gcs.wait("EXTENDED_SYS_STATE", lambda e: e.landed_state == m.MAV_LANDED_STATE_IN_AIR, 60, since)
    assert st is not None, "never reached the air"
    # in the air: takeoff again, disarm without force and a controller change are refused
    before = snapshot(fw)
    assert gcs.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0).result == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == m.MAV_RESULT_DENIED
    assert gcs.command(m.MAV_CMD_PRUNEFC_SET_CONTROLLER, 1, -1).result == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert snapshot(fw) == before and fw.vehicle.armed

    # setpoints: NaN, infinity, outside the fence, body frame -> rejected with a STATUSTEXT, target unchanged
    mask_pos_yaw = 0b0000100111111000
    bad = [(m.MAV_FRAME_LOCAL_NED, math.nan, 0.0, -1.0, 0.0, "non-finite"),
           (m.MAV_FRAME_LOCAL_NED, 0.0, math.inf, -1.0, 0.0, "non-finite"),
           (m.MAV_FRAME_LOCAL_NED, 500.0, 0.0, -1.0, 0.0, "GF_RADIUS"),
           (m.MAV_FRAME_LOCAL_NED, 0.0, 0.0, 1.0, 0.0, "below home"),
           (m.MAV_FRAME_LOCAL_NED, 0.0, 0.0, fw.vehicle.home[2] + 0.11, 0.0, "below home"),   # past the 0.1 m
           (m.MAV_FRAME_MISSION, 0.0, 0.0, -1.0, 0.0, "frame")]
    fw.handler.notice_interval_s = 0.0   # streamed refusals are reported at most 1/s; here every one
    fw.repeats.interval_s = 0.0          # and identical warnings at most once per 10 s; here every one
    for frame, x, y, z, yaw, word in bad:
        since = gcs.mark()
        gcs.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask_pos_yaw, x, y, z,
                                                                 0, 0, 0, 0, 0, 0, yaw, 0))
        assert gcs.wait_text(word, 5, since) is not None, (word, gcs.statustexts(since))
        assert snapshot(fw) == before
    since = gcs.mark()
    gcs.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, math.inf, 0.0], 0, 0, 0, 0.5))
    assert gcs.wait_text("non-finite", 5, since) is not None
    assert snapshot(fw) == before

    # a good setpoint honours type_mask: only z changes when x, y and yaw are masked out
    x0, y0, _ = fw.vehicle.target_pos
    gcs.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, m.MAV_FRAME_LOCAL_NED,
                                                             0b0000110111111011, 9.0, 9.0, -1.5,
                                                             0, 0, 0, 0, 0, 0, 3.0, 0))
    tgt = gcs.wait("POSITION_TARGET_LOCAL_NED", lambda p: abs(p.z + 1.5) < 1e-6, 10, gcs.mark())
    assert tgt is not None and (tgt.x, tgt.y) == (float(F32(x0)), float(F32(y0))) and tgt.yaw == float(F32(before[3]))

    # a target at home's height but a few centimetres under it (home is an estimate) is accepted
    z_near = fw.vehicle.home[2] + 0.05
    gcs.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, m.MAV_FRAME_LOCAL_NED, mask_pos_yaw,
                                                             x0, y0, z_near, 0, 0, 0, 0, 0, 0, 0.0, 0))
    tgt = gcs.wait("POSITION_TARGET_LOCAL_NED", lambda p: abs(p.z - F32(z_near)) < 1e-6, 10, gcs.mark())
    assert tgt is not None, gcs.statustexts(since)

    # land: descends, touches down, disarms by itself, says so
    since = gcs.mark()
    assert gcs.command(m.MAV_CMD_NAV_LAND).result == m.MAV_RESULT_ACCEPTED
    hb = gcs.wait("HEARTBEAT", lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 90, since)
    assert hb is not None, "did not land and disarm"
    assert any("landed" in t for t in gcs.statustexts(since))
    assert abs(fw.vehicle.height()) < V.FIRMWARE_PARAMS["LND_HEIGHT"].default


# ------------------------------------------------------------------------------------------ streams & time
def test_stream_counts_follow_simulated_time(tmp_path):
    n = 3000
    plant = FakePlant()
    plant.hold_at(0)
    r = Rig(tmp_path, plant=plant)
    try:
        since = r.gcs.mark()
        plant.release(next_hold=n)
        assert plant.wait_holding(60)
        r.gcs.pump(0.3)
        got = r.gcs.received[since:]
        # heartbeats released by plant time (the wall-clock fallback ones say UNINIT: no plant state)
        hb = [g for g in got if g.get_type() == "HEARTBEAT" and g.system_status != m.MAV_STATE_UNINIT]
        att = [g for g in got if g.get_type() == "ATTITUDE"]
        lpos = [g for g in got if g.get_type() == "LOCAL_POSITION_NED"]
        assert len(hb) == 3                                   # t = 0, 1, 2 s of 0 .. 2.999 s
        assert len(att) == n // 20 and len(lpos) == n // 20   # 50 Hz
        assert [a.time_boot_ms for a in att] == list(range(0, n, 20))
        timing = [g for g in got if g.get_type() == "PRUNEFC_TIMING" and g.task_name == "control"]
        assert len(timing) == 3 and timing[-1].runs == 2001 and timing[-1].period_us == 1000
    finally:
        r.close()


def test_timesync_version_and_message_interval(rig):
    gcs = rig.gcs
    rig.wait_steps(100)
    since = gcs.mark()
    gcs.send(m.MAVLink_timesync_message(0, 123456789))
    ts = gcs.wait("TIMESYNC", lambda t: t.ts1 == 123456789, 5, since)
    assert ts is not None and ts.tc1 > 0 and ts.tc1 % 1000 == 0
    ack = gcs.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    av = gcs.wait("AUTOPILOT_VERSION", timeout=5, since=since)
    assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert gcs.command(m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == m.MAV_RESULT_ACCEPTED
    # ATTITUDE from 50 Hz to 10 Hz of plant time
    assert gcs.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 100_000).result == \
        m.MAV_RESULT_ACCEPTED
    since = gcs.mark()
    start = rig.plant.steps
    rig.wait_steps(start + 1200)
    times = [a.time_boot_ms for a in gcs.received[since:] if a.get_type() == "ATTITUDE"]
    assert len(times) >= 5 and set(np.diff(times)) == {100}
    assert gcs.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 10).result == m.MAV_RESULT_DENIED


# ------------------------------------------------------------------------------------------ bad input
def test_malformed_frames_are_counted_and_do_not_stop_the_firmware(tmp_path):
    plant = FakePlant(junk_every=25)
    r = Rig(tmp_path, plant=plant)
    gcs = r.gcs
    rng = np.random.default_rng(7)
    try:
        good = m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs.mav)
        n_bad = 0
        for i in range(600):
            kind = i % 4
            if kind == 0:
                data = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
            elif kind == 1:
                data = bytearray(good)
                data[-2] ^= 0x5A                       # bad CRC
            elif kind == 2:
                data = good[: int(rng.integers(1, len(good) - 1))]   # truncated
            else:
                data = bytearray(good)
                data[7] = 0xEE                         # unknown message id 0xEE...
                data[8] = 0xEE
            gcs.send_raw(bytes(data))
            n_bad += 1
            if i % 50 == 49:
                r.wait_steps(plant.steps + 5)   # let the firmware drain: this counts drops, not kernel overflow
        # valid NaN-laden messages are also refused, not acted upon
        gcs.send(m.MAVLink_command_long_message(1, 1, m.MAV_CMD_PRUNEFC_DEFORM, 0, math.nan, math.nan, math.nan,
                                                math.inf, math.nan, 0, 0))
        r.wait_steps(plant.steps + 500)
        ack = gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == m.MAV_RESULT_ACCEPTED, "firmware stopped answering"
        since = gcs.mark()
        ss = gcs.wait("SYS_STATUS", timeout=20, since=since)
        dropped_gcs = r.fw.gcs_links[1].counters.rx_dropped
        assert dropped_gcs >= n_bad
        assert r.fw.hil.counters.rx_dropped >= plant.junk_sent // 2
        assert ss.errors_comm == min(0xFFFF, r.fw.status.rx_dropped) or ss.errors_comm >= n_bad
        assert r.thread.is_alive()
    finally:
        r.close()


# ------------------------------------------------------------------------------------------ real time
def test_real_time_mode_runs_on_the_wall_clock_and_says_so(tmp_path):
    r = Rig(tmp_path, lockstep=False)
    try:
        r.wait_steps(300)
        acts = list(r.plant.actuator_msgs[:300])
        assert all(flags & 1 == 0 for _, _, _, flags in acts)          # not lockstep
        s = r.fw.scheduler.summary(r.fw.t_control)
        assert s.runs >= 300 and s.period_us == 1000
        assert s.late_max_us >= s.late_p99_us >= s.late_p50_us >= 0.0
        ack = r.gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == m.MAV_RESULT_ACCEPTED
        since = r.gcs.mark()
        t = r.gcs.wait("PRUNEFC_TIMING", lambda x: x.task_name == "control", 5, since)
        assert t is not None and t.runs >= 300
    finally:
        r.close()


def test_deform_setpoint_message_and_status_convergence(rig):
    gcs, fw, af = rig.gcs, rig.fw, rig.plant.af
    rig.wait_steps(20)
    lengths = [0.24, 0.2, 0.2, 0.16]
    folds = [0.3, 0.0, 0.0, -0.2]
    gcs.send(m.MAVLink_prunefc_deform_setpoint_message(1, 1, 0b1001, lengths, folds))
    end = time.monotonic() + 10
    while not np.allclose(fw.core.deform_command()[0], [0.24, af.arm_length_nominal, af.arm_length_nominal, 0.16]):
        assert time.monotonic() < end, "deform setpoint not applied"
        gcs.pump(0.01)
    lc, fc = fw.core.deform_command()
    assert np.allclose(fc, np.float32([0.3, 0.0, 0.0, -0.2]))       # arms 2 and 3 were not in the mask
    # the plant's servos are rate limited: DEFORM_STATUS shows the measured arms converge to the command
    since = gcs.mark()
    t_move = max(abs(0.24 - af.arm_length_nominal) / af.arm_length_rate, 0.3 / af.arm_fold_rate)
    rig.wait_steps(rig.plant.steps + int(1000 * t_move) + 300)
    st = [s for s in gcs.received[since:] if s.get_type() == "PRUNEFC_DEFORM_STATUS"]
    first, last = st[0], st[-1]
    assert abs(first.length_meas[0] - first.length_cmd[0]) > abs(last.length_meas[0] - last.length_cmd[0])
    assert abs(last.length_meas[0] - 0.24) < 1e-3 and abs(last.fold_meas[3] + 0.2) < 1e-3
    assert not last.flags & m.PRUNEFC_DEFORM_FLAGS_MOVING
    sv = min_singular_value(wrench_map_for(af, np.array(last.length_meas, float), np.array(last.fold_meas, float)),
                            af.arm_length_nominal)
    assert last.min_singular == pytest.approx(sv, rel=1e-5)
    # a setpoint into the singular configuration is refused as a whole: nothing moves, REFUSED flag set
    before = fw.core.deform_command()
    since = gcs.mark()
    gcs.send(m.MAVLink_prunefc_deform_setpoint_message(1, 1, 0b1111, [0.2] * 4,
                                                       [math.radians(a) for a in (45, -45, 45, -45)]))
    assert gcs.wait_text("refused", 5, since) is not None
    after = fw.core.deform_command()
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    st = gcs.wait("PRUNEFC_DEFORM_STATUS", lambda s: s.flags & m.PRUNEFC_DEFORM_FLAGS_REFUSED, 10, since)
    assert st is not None


def test_arm_refused_while_falling_and_command_int_is_served(tmp_path):
    plant = FakePlant(start=(0.0, 0.0, -3.0), on_ground=False)      # disarmed in the air: it falls
    # held after 0.4 s of free fall (~3.7 m/s): left running, it touches down at step 801 and rests with
    # velocity 0, and the Rig alone can take 1000 steps to start (its first HEARTBEAT missing the t = 0 one)
    plant.hold_at(400)
    r = Rig(tmp_path, plant=plant)
    g, fw = r.gcs, r.fw
    try:
        assert plant.wait_holding(60) and plant.steps == 400
        assert fw.vehicle.vel[2] > 1.0
        since = g.mark()
        ack = g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED and not fw.vehicle.armed
        assert g.wait_text("not on the ground", 5, since) is not None
        # COMMAND_INT goes through the same handler (z is param7)
        since = g.mark()
        g.send(m.MAVLink_command_int_message(1, 1, m.MAV_FRAME_LOCAL_NED, m.MAV_CMD_NAV_TAKEOFF, 0, 0,
                                             0, 0, 0, math.nan, 0, 0, 2.0))
        ack = g.wait("COMMAND_ACK", lambda a: a.command == m.MAV_CMD_NAV_TAKEOFF, 10, since)
        assert ack is not None and ack.result == m.MAV_RESULT_TEMPORARILY_REJECTED
        g.send(m.MAVLink_command_int_message(1, 1, 0, 31998, 0, 0, 0, 0, 0, 0, 0, 0, 0.0))
        ack = g.wait("COMMAND_ACK", lambda a: a.command == 31998, 10, since)
        assert ack is not None and ack.result == m.MAV_RESULT_UNSUPPORTED
    finally:
        plant.release()
        r.close()


def test_accepted_setpoints_are_echoed_while_the_plant_holds(tmp_path):
    plant = FakePlant()
    plant.hold_at(200)
    r = Rig(tmp_path, plant=plant)
    g = r.gcs
    try:
        assert plant.wait_holding(60)
        assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
        since = g.mark()
        g.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, m.MAV_FRAME_LOCAL_NED, 0b0000100111111000,
                                                               0.25, 0.5, -1.25, 0, 0, 0, 0, 0, 0, 0.5, 0))
        echo = g.wait("POSITION_TARGET_LOCAL_NED", lambda p: (p.x, p.y, p.z, p.yaw) == (0.25, 0.5, -1.25, 0.5), 5,
                      since)
        assert echo is not None and plant.steps == 200          # answered with the plant still holding
        assert echo.time_boot_ms == 199                         # stamped with the last tick's time
        g.send(m.MAVLink_prunefc_deform_setpoint_message(1, 1, 0b0010, [0, 0.18, 0, 0], [0, 0.1, 0, 0]))
        st = g.wait("PRUNEFC_DEFORM_STATUS", lambda s: abs(s.length_cmd[1] - 0.18) < 1e-6, 5, since)
        assert st is not None and plant.steps == 200
    finally:
        plant.release()
        r.close()
