"""Each failsafe, in simulated time, in-process: trigger, behaviour, STATUSTEXT, and recovery.

The plant is scripted (``support.bench.Bench`` feeds states), so the
trigger instants are exact: the oracle is the documented parameter (the
failsafe fires on the first tick past its timeout, not before) and the
documented action and recovery of docs/mavlink.md's failsafe table.  Rotor
commands are read from the actuator frames the firmware sends to the plant.
"""
from __future__ import annotations

import math

import pytest
from support.bench import Bench, texts
from support.fakes import m

from firmware_py import vehicle as V

_parser = m.MAVLink(None)


class Flight(Bench):
    """A bench that records the rotor commands of every tick (decoded with pymavlink)."""

    def __init__(self, tmp_path, **kw) -> None:
        super().__init__(tmp_path, **kw)
        self.rotors: list[list[float]] = []
        self.fw.hil.send_bytes = self._record

    def _record(self, data: bytes) -> bool:
        for msg in _parser.parse_buffer(data) or []:
            if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                self.rotors.append(list(msg.controls[:4]))
        return True

    def param(self, name: str, value: float) -> None:
        ok, reason = self.fw.set_param(name, value)
        assert ok, reason

    def text_since(self, n: int) -> list[str]:
        return texts(self.sent[n:])

    def gcs_heartbeat(self, wall_age_s: float = 0.0) -> None:
        """A GCS HEARTBEAT now, then ``wall_age_s`` of wall time passes (plant time stands still)."""
        self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        self.wall.advance(wall_age_s)


H = 2.0
HOVER = (0.0, 0.0, -H)


@pytest.fixture
def flight(tmp_path):
    f = Flight(tmp_path)
    yield f
    f.close()


def test_gcs_lost_holds_at_the_timeout_lands_after_the_hold_and_a_heartbeat_recovers(flight):
    f, veh = flight, flight.fw.vehicle
    f.param("FS_GCS_TIMEOUT", 0.5)
    f.param("FS_GCS_LAND_S", 1.0)
    f.airborne(H)
    f.gcs_heartbeat(wall_age_s=100.0)          # the last heartbeat; by the wall clock long ago already
    t_hb = veh.gcs_seen_us
    n = len(f.sent)
    drift = (0.375, -0.25, -H)                 # it drifted a little since (float32-exact)
    while not veh.gcs_lost:
        f.state(pos=drift)
        assert veh.time_us - t_hb <= 500_000 + 1000, "fired late"
    assert veh.time_us - t_hb > 500_000, "fired early"
    assert veh.mode == V.MODE_POSITION and veh.target_pos == drift      # hold where it is
    assert any("GCS lost" in t for t in f.text_since(n))
    t_lost = veh.time_us
    while veh.mode != V.MODE_LAND:
        f.state(pos=drift)
    assert 1_000_000 < veh.time_us - t_lost <= 1_001_000
    assert any("still lost, landing" in t for t in f.text_since(n))
    z = -H
    while veh.armed:                           # the plant follows the landing target down
        z = min(0.0, z + 0.0005)
        f.state(pos=(0.375, -0.25, z), vel=(0.0, 0.0, 0.5 if z < 0 else 0.0))
        assert veh.time_us - t_lost < 10_000_000
    assert math.dist(veh.target_pos[:2], drift[:2]) < 1e-9                # landed where it held
    assert any("landed, disarmed" in t for t in f.text_since(n)) and f.rotors[-1] == [0.0] * 4
    # recovery: a heartbeat is heard, the vehicle can be armed and flown again
    n = len(f.sent)
    f.gcs_heartbeat()
    f.state(n=10)                              # (vehicle notices go out with the next tick)
    assert not veh.gcs_lost and any("GCS regained" in t for t in f.text_since(n))
    ack, _ = f.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED


def test_gcs_regained_during_the_hold_cancels_the_landing(flight):
    f, veh = flight, flight.fw.vehicle
    f.param("FS_GCS_TIMEOUT", 0.5)
    f.param("FS_GCS_LAND_S", 1.0)
    f.airborne(H)
    f.gcs_heartbeat(wall_age_s=100.0)
    while not veh.gcs_lost:
        f.state(pos=HOVER)
    f.state(pos=HOVER, n=200)
    f.gcs_heartbeat()
    f.state(pos=HOVER, n=3000)                 # well past FS_GCS_LAND_S
    assert veh.mode == V.MODE_POSITION and veh.armed, "landed although the GCS came back"
    # and the new GCS's setpoint is obeyed
    f.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b0000100111111000, 1.0, 1.0, -3.0,
                                                           0, 0, 0, 0, 0, 0, 0, 0))
    assert veh.target_pos == (1.0, 1.0, -3.0)


def test_gcs_failsafe_needs_both_clocks_and_can_be_switched_off(flight):
    f, veh = flight, flight.fw.vehicle
    f.param("FS_GCS_TIMEOUT", 0.5)
    f.airborne(H)
    f.gcs_heartbeat(wall_age_s=0.0)            # silent in firmware time, not by the wall clock
    f.state(pos=HOVER, n=1500)
    assert not veh.gcs_lost
    f.gcs_heartbeat(wall_age_s=100.0)          # silent by the wall clock, not in firmware time (plant held)
    f.state(pos=HOVER, n=400)
    assert not veh.gcs_lost
    f.state(pos=HOVER, n=101)                  # now both: fires
    assert veh.gcs_lost and veh.failsafes == 1
    f.gcs_heartbeat()
    f.state(pos=HOVER)
    assert not veh.gcs_lost
    f.param("FS_GCS_TIMEOUT", 0.0)
    f.wall.advance(100.0)
    f.state(pos=HOVER, n=1500)
    assert not veh.gcs_lost and veh.failsafes == 1


def _attitude(f: Flight, roll_deg: float = 0.0) -> None:
    r = math.radians(roll_deg)
    f.send(m.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [math.cos(r / 2), math.sin(r / 2), 0.0, 0.0],
                                                 0, 0, 0, f.fw.vehicle.hover_thrust_fraction()))


def test_attitude_stream_lost_holds_and_a_new_target_resumes_attitude_mode(flight):
    f, veh = flight, flight.fw.vehicle
    f.airborne(H)
    timeout_us = int(V.FIRMWARE_PARAMS["FS_SP_TIMEOUT"].default * 1e6)
    for cycle in range(2):                     # fires, recovers, fires again
        _attitude(f, 5.0)
        assert veh.mode == V.MODE_ATTITUDE
        t_sp, n = veh.att_sp_us, len(f.sent)
        here = (0.125 * cycle, 0.0, -H)
        while veh.mode == V.MODE_ATTITUDE:
            f.state(pos=here)
            assert veh.time_us - t_sp <= timeout_us + 1000, "fired late"
        assert veh.time_us - t_sp > timeout_us
        assert veh.mode == V.MODE_POSITION and veh.target_pos == here and veh.armed
        assert any("no attitude target" in t for t in f.text_since(n))
        f.state(pos=here, n=100)
    assert veh.failsafes == 2


@pytest.mark.parametrize("action", [0, 1], ids=["disarm", "land"])
def test_tilt_beyond_the_limit_runs_the_action_and_the_vehicle_can_be_rearmed(flight, action):
    f, veh = flight, flight.fw.vehicle
    f.param("FS_TILT_MAX", 30.0)
    f.param("FS_ACTION", action)
    f.airborne(H)
    n = len(f.sent)
    for deg in (10, 20, 29):                   # below the limit: nothing happens
        r = math.radians(deg)
        f.state(pos=HOVER, quat=(math.cos(r / 2), math.sin(r / 2), 0.0, 0.0), n=5)
    assert veh.failsafes == 0 and veh.armed
    r = math.radians(31.0)
    f.state(pos=HOVER, quat=(math.cos(r / 2), 0.0, math.sin(r / 2), 0.0))   # pitch this time
    assert veh.failsafes == 1
    found = f.text_since(n)
    assert any("tilt 31 deg beyond FS_TILT_MAX=30" in t for t in found), found
    if action == 0:
        assert not veh.armed and f.rotors[-1] == [0.0] * 4 and any("disarmed" in t for t in found)
    else:
        assert veh.armed and veh.mode == V.MODE_LAND and any("landing" in t for t in found)
        f.state(pos=HOVER, n=50)
        assert veh.failsafes == 1                      # one landing, not one per tick
        f.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    # recovery: on the ground, level, it arms again
    f.state(n=20)
    ack, _ = f.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED and veh.armed


def test_non_finite_state_disarms_or_waits_then_recovers(flight):
    f, veh = flight, flight.fw.vehicle
    f.airborne(H)
    n, ticks = len(f.sent), len(f.rotors)
    f.state(pos=(math.nan, 0.0, -H), n=3)
    assert not veh.armed and f.rotors[-1] == [0.0] * 4
    assert len(f.rotors) == ticks + 3, "every non-finite step must still be answered"
    found = f.text_since(n)
    assert any("not finite: disarmed" in t for t in found) and any("not fed to the controller" in t for t in found)
    ack, found = f.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_DENIED and any("not finite" in t for t in found)
    f.state(n=20)                                        # finite again, on the ground
    ack, _ = f.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED


def test_non_finite_with_land_action_rides_out_a_short_glitch(tmp_path):
    f = Flight(tmp_path)
    veh = f.fw.vehicle
    try:
        f.param("FS_ACTION", 1)
        f.airborne(H)
        last = f.rotors[-1]
        f.state(pos=HOVER, quat=(math.inf, 0.0, 0.0, 0.0), n=50)      # 50 ms glitch: commands held
        assert veh.armed and f.rotors[-50:] == [last] * 50
        f.state(pos=HOVER, n=20)
        assert veh.armed and veh.failsafes == 0 and veh.state_finite
        f.state(pos=HOVER, quat=(math.nan, 0.0, 0.0, 0.0), n=150)     # 150 ms: past the 0.1 s allowance
        assert not veh.armed and veh.failsafes == 1 and f.rotors[-1] == [0.0] * 4
        assert sum(1 for r in f.rotors[-150:] if r == [0.0] * 4) in range(48, 51)
    finally:
        f.close()
