"""The firmware's published status, the telemetry that reads only it, and the vehicle's outside clock.

In-process (``support.bench.Bench``, lockstep, a ManualClock): the snapshot is one
object overwritten in place and read-only to its readers; it agrees with the
vehicle and the plant state after each tick; messages built on request see a
command handled between two ticks; a Telemetry built around a hand-filled
status (no firmware at all) sends from it; the vehicle logic runs on the
firmware time it is given and on the wall clock it was handed.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from support.bench import Bench
from support.fakes import m

from firmware_py import vehicle as V
from firmware_py.scheduler import Scheduler
from firmware_py.status import FirmwareStatus
from firmware_py.telemetry import Telemetry, vehicle_uid
from prunefc import conventions
from prunefc.airframe import load_airframe
from prunefc.wallclock import ManualClock


@pytest.fixture
def bench(tmp_path):
    b = Bench(tmp_path)
    yield b
    b.close()


def test_the_status_is_one_object_updated_in_place_every_tick(bench):
    fw, veh = bench.fw, bench.fw.vehicle
    st = fw.status
    assert fw.telemetry.status is st
    measured = st.measured
    bench.on_ground(armed=True)
    bench.state(pos=(0.25, -0.5, -0.125), vel=(0.0, 0.0, 0.5), quat=(0.96875, 0.25, 0.0, 0.0))
    assert fw.status is st and st.measured is measured                    # nothing reallocated
    assert st.time_us == bench.t_us == fw.now_us()
    assert st.armed and st.mode == veh.mode and st.landed_state == veh.landed_state
    assert st.target_pos == veh.target_pos and st.target_yaw == veh.target_yaw
    assert st.pos.tolist() == [0.25, -0.5, -0.125] and st.vel.tolist() == [0.0, 0.0, 0.5]
    assert st.quat_list() == [0.96875, 0.25, 0.0, 0.0] and st.state_valid and st.plant_alive is False  # no HIL socket
    assert st.flags == int(fw.core.out.flags)


def test_readers_cannot_write_the_plant_state_of_the_status(bench):
    bench.state(n=3)
    for name in ("pos", "vel", "quat", "omega", "arms", "folds"):
        with pytest.raises(ValueError):
            getattr(bench.fw.status, name)[0] = 1.0
    with pytest.raises(TypeError):
        bench.fw.status.length_cmd[0] = 1.0                               # tuples


def test_a_message_requested_between_ticks_sees_the_command_just_handled(bench):
    bench.on_ground(armed=False)
    t = bench.t_us
    ack, _ = bench.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    out = bench.send(m.MAVLink_command_long_message(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                    m.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))
    (hb,) = [x for x in out if x.get_type() == "HEARTBEAT"]
    assert bench.t_us == t and hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED    # no tick in between
    af = bench.fw.airframe
    length = float(np.float32((af.arm_length_min + af.arm_length_max) / 2))
    ack, _ = bench.command(m.MAV_CMD_PRUNEFC_DEFORM, 1, length, math.nan)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    (ds,) = bench.fw.request(m.MAVLINK_MSG_ID_PRUNEFC_DEFORM_STATUS)
    assert bench.t_us == t and ds.length_cmd[0] == length and ds.length_cmd[1] == af.arm_length_nominal


def _bare_telemetry() -> tuple[Telemetry, FirmwareStatus, list]:
    """No firmware: a hand-filled status, a scheduler for the timing report, a list for the links."""
    wall = ManualClock()
    sched = Scheduler(wall)
    sched.add("control", 1000, lambda now: None)
    st = FirmwareStatus(max_thrust=40.0)
    sent: list = []
    return Telemetry(st, sent.append, load_airframe("paper"), sched, 7, wall), st, sent


def test_telemetry_sends_from_a_status_alone():
    """No firmware: a hand-filled status, a scheduler for the timing report, a list for the links."""
    tel, st, sent = _bare_telemetry()
    st.armed, st.mode, st.plant_alive = True, conventions.MODE_ATTITUDE, True
    st.target_att = (0.1, -0.1, 0.5, 20.0)
    tel.heartbeat(0)
    (hb,) = sent
    assert hb.custom_mode == conventions.MODE_ATTITUDE and hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == m.MAV_STATE_ACTIVE
    (att,) = tel.build(m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 20_000)
    assert att.get_type() == "ATTITUDE_TARGET" and att.thrust == 0.5
    assert tel.build(m.MAVLINK_MSG_ID_ATTITUDE, 0) == []                     # no plant state yet
    st.rx_frames, st.rx_dropped = 30, 10
    (ss,) = tel.build(m.MAVLINK_MSG_ID_SYS_STATUS, 0)
    assert ss.drop_rate_comm == 2500 and ss.errors_comm == 10
    st.rx_frames = 40
    (ss,) = tel.build(m.MAVLINK_MSG_ID_SYS_STATUS, 0)
    assert ss.drop_rate_comm == 0 and ss.errors_comm == 10                # rate per window, count since boot
    assert tel.autopilot_version().uid == vehicle_uid(tel._airframe.name, 7) != 7   # stable, not the sysid


def test_the_vehicle_modes_are_the_shared_conventions():
    for name in ("MODE_IDLE", "MODE_TAKEOFF", "MODE_POSITION", "MODE_ATTITUDE", "MODE_LAND", "MODE_NAMES"):
        assert getattr(V, name) is getattr(conventions, name)


class _Core:
    """The few FlightCore calls the vehicle makes, recorded."""

    def __init__(self) -> None:
        self.targets: list[tuple] = []

    def set_position_target(self, x, y, z, yaw):
        self.targets.append((x, y, z))

    def set_attitude_target(self, *a):
        pass

    def arm(self):
        pass

    def disarm(self):
        pass


def test_the_vehicle_runs_on_the_firmware_time_it_is_given_and_its_injected_wall_clock():
    wall = ManualClock()
    veh = V.Vehicle(_Core(), load_airframe("paper"), wall)
    here = np.zeros(3)
    veh.observe(1_000, here, here, np.array([1.0, 0.0, 0.0, 0.0]))
    assert veh.arm().ok
    veh.observe(2_000, np.array([0.0, 0.0, -2.0]), here, np.array([1.0, 0.0, 0.0, 0.0]))
    assert veh.land(5_000_000).ok                       # the ramp starts at the time given, not the last state's
    veh.observe(6_000_000, np.array([0.0, 0.0, -2.0]), here, np.array([1.0, 0.0, 0.0, 0.0]))
    assert veh.target_pos[2] == pytest.approx(-2.0 + veh.values["LND_SPEED"] * 1.0)
    veh.gcs_heartbeat(6_000_000)
    assert veh.gcs_seen_us == 6_000_000 and veh.gcs_seen_wall == wall.monotonic()


def test_after_a_plant_restart_the_vehicle_keeps_the_firmware_clock(bench):
    bench.on_ground(armed=False)
    t_before = bench.fw.vehicle.time_us
    bench.t_us = 0                                      # the plant restarts from zero
    bench.state(n=5)
    veh, fw = bench.fw.vehicle, bench.fw
    assert veh.time_us == fw.now_us() > t_before        # monotonic, as the scheduler's time


class FakeProcessor:
    """The accounting face of the processor in the loop (lab.mcu.pil.Processor): per-tick cycles and a clock."""

    clock_hz = 168_000_000
    budget_cycles = 168_000

    def __init__(self) -> None:
        self.recorded: list[int] = []

    @property
    def ticks(self) -> int:
        return len(self.recorded)

    def cycles_since(self, index: int) -> np.ndarray:
        return np.asarray(self.recorded[index:], dtype=np.int64)


def test_with_the_processor_in_the_loop_load_and_timing_are_the_mcu_cycles():
    """SYS_STATUS.load is the target's load (mean cycles over the period, per mille) and PRUNEFC_TIMING has a task
    `mcu` whose times are the window's cycles on the target's clock; each report covers the ticks since the last."""
    tel, _, _ = _bare_telemetry()
    tel.mcu = mcu = FakeProcessor()
    mcu.recorded += [8_400, 16_800, 200_000]                 # the last tick over the 1 ms period
    (status,) = tel.build(m.MAVLINK_MSG_ID_SYS_STATUS, 0)
    assert status.load == round(1000 * (8_400 + 16_800 + 200_000) / 3 / 168_000)
    timing = tel.build(m.MAVLINK_MSG_ID_PRUNEFC_TIMING, 0)
    (t_mcu,) = [t for t in timing if t.task_name == "mcu"]
    assert t_mcu.task_id == len(timing) - 1 and t_mcu.period_us == 1000
    assert t_mcu.exec_max_us == pytest.approx(200_000 / 168.0, rel=1e-6)    # 168 cycles per microsecond
    assert t_mcu.exec_min_us == pytest.approx(50.0, rel=1e-6)
    assert t_mcu.runs == 3 and t_mcu.deadline_misses == 1
    mcu.recorded += [16_800]
    t_next = [t for t in tel.build(m.MAVLINK_MSG_ID_PRUNEFC_TIMING, 0) if t.task_name == "mcu"][0]
    assert t_next.exec_max_us == pytest.approx(100.0, rel=1e-6) and t_next.deadline_misses == 1   # a new window
    # back to cycles exactly, as the MAVLink runner reads it
    assert round(t_mcu.exec_max_us * mcu.clock_hz / 1e6) == 200_000
