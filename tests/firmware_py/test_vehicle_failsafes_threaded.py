"""Failsafes in simulated time: GCS lost, attitude stream lost, excessive tilt, non-finite state.

Each test triggers one failsafe on a flying vehicle (firmware thread + fake
lockstep plant), checks the behaviour (hold = target at the position where it
triggered, land = descent to the ground and disarm, disarm = rotors commanded to
zero) and the STATUSTEXT that names it, and the recovery where there is one.
"""
from __future__ import annotations

import math
import time

import numpy as np
from support.fakes import FakePlant, m
from support.rig import Rig, param_set

from firmware_py import vehicle as V


def _fly(r: Rig, height: float = 1.0) -> None:
    g = r.gcs
    r.wait_steps(20)
    assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    assert g.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, height).result == m.MAV_RESULT_ACCEPTED
    assert g.wait("EXTENDED_SYS_STATE", lambda e: e.landed_state == m.MAV_LANDED_STATE_IN_AIR, 60) is not None


def _wait_disarmed(r: Rig, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while r.fw.vehicle.armed:
        assert time.monotonic() < end, "never disarmed"
        r.gcs.pump(0.02)


def test_gcs_lost_holds_then_lands_and_recovers(tmp_path):
    r = Rig(tmp_path)
    g, veh = r.gcs, r.fw.vehicle
    try:
        for name, value in (("FS_GCS_TIMEOUT", 0.5), ("FS_GCS_LAND_S", 1.0)):
            assert param_set(g, name, value)[0].param_value == value
        _fly(r)
        since = g.mark()
        g.heartbeats = False
        assert g.wait_text("GCS lost", 30, since) is not None
        hold = veh.target_pos
        assert veh.mode in (V.MODE_POSITION, V.MODE_LAND)
        assert g.wait_text("still lost, landing", 30, since) is not None
        assert math.dist(hold[:2], veh.target_pos[:2]) < 1e-3          # lands where it held
        _wait_disarmed(r)
        assert veh.height() < V.FIRMWARE_PARAMS["LND_HEIGHT"].default
        g.heartbeats = True
        g.pump(0.6)
        assert g.wait_text("GCS regained", 10, since) is not None
    finally:
        r.close()


def test_attitude_stream_lost_switches_to_position_hold(tmp_path):
    r = Rig(tmp_path)
    g, veh = r.gcs, r.fw.vehicle
    try:
        _fly(r)
        since = g.mark()
        g.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0, 0, 0,
                                                     veh.hover_thrust_fraction()))
        end = time.monotonic() + 10
        while veh.mode != V.MODE_ATTITUDE:
            assert time.monotonic() < end
            g.pump(0.005)
        t_att = veh.att_sp_us
        assert g.wait_text("no attitude target", 30, since) is not None
        assert veh.mode == V.MODE_POSITION and veh.armed
        # it triggered FS_SP_TIMEOUT after the last target, within one tick
        assert r.fw.core.setpoint[2] == veh.target_pos[2]
        assert veh.time_us - t_att >= 500_000
    finally:
        r.close()


def test_excessive_tilt_disarms_or_lands_as_configured(tmp_path):
    for action in (0, 1):
        r = Rig(tmp_path)
        g, veh = r.gcs, r.fw.vehicle
        try:
            assert param_set(g, "FS_TILT_MAX", 10.0)[0].param_value == 10.0
            assert param_set(g, "FS_ACTION", action, m.MAV_PARAM_TYPE_INT32)[0].param_value == action
            _fly(r)
            since = g.mark()
            roll = math.radians(25.0)
            q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
            end = time.monotonic() + 30
            while not any("tilt" in s for s in g.statustexts(since)):
                assert time.monotonic() < end, "tilt failsafe never fired"
                g.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, q, 0, 0, 0, veh.hover_thrust_fraction()))
                g.pump(0.01)
            text = g.wait_text("FS_TILT_MAX", 5, since)
            if action == 0:
                assert "disarmed" in text and not veh.armed
                n = len(r.plant.actuator_msgs)
                r.wait_steps(r.plant.steps + 20)
                assert all(c == [0.0] * 4 for _, c, _, _ in r.plant.actuator_msgs[n:])
            else:
                assert "landing" in text and veh.mode == V.MODE_LAND
                _wait_disarmed(r)
        finally:
            r.close()


def test_non_finite_state_disarms_and_the_firmware_keeps_answering(tmp_path):
    plant = FakePlant()
    r = Rig(tmp_path, plant=plant)
    g, veh = r.gcs, r.fw.vehicle
    try:
        _fly(r)
        k = plant.steps + 50
        plant.nan_steps = range(k, k + 30)
        since = g.mark()
        r.wait_steps(k + 100)
        assert g.wait_text("not finite: disarmed", 10, since) is not None and not veh.armed
        # every NaN step was still answered (the plant never stalled) and the state is finite again
        assert plant.steps >= k + 100 and veh.state_finite
        times = [t for t, _, _, _ in plant.actuator_msgs[k - 5:k + 40]]
        assert np.all(np.diff(times) == 1000)
        assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == m.MAV_RESULT_ACCEPTED
    finally:
        r.close()


def test_plant_restart_is_noticed_and_the_firmware_resynchronises(tmp_path):
    plant = FakePlant()
    r = Rig(tmp_path, plant=plant)
    g, fw = r.gcs, r.fw
    try:
        r.wait_steps(500)
        t_before = fw.now_us()
        since = g.mark()
        plant.stop()
        assert g.wait_text("plant link silent", 20, since) is not None
        hb = g.wait("HEARTBEAT", lambda h: h.system_status == m.MAV_STATE_UNINIT, 10, since)
        assert hb is not None                                   # wall-clock heartbeat while the plant is away
        plant2 = FakePlant(port=plant.port)                     # a new plant process, starting again from t = 0
        plant2.start()
        r.plant = plant2
        r.wait_steps(300)
        assert g.wait_text("plant time went backwards", 10, since) is not None
        assert fw.now_us() > t_before                           # the firmware clock never ran backwards
        assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
        times = [t for t, _, _, _ in plant2.actuator_msgs[:300]]
        assert times == list(range(0, 300_000, 1000))           # one answer per new plant step, its own time
    finally:
        r.close()
