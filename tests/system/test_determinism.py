"""Lockstep through two OS processes and MAVLink gives the in-process trajectory, bit for bit.

The MAVLink side: ``prunefc sim`` (plant, with wind, Dryden turbulence, a
pruning contact and a 1-cosine gust from a world file) and ``prunefc firmware`` as separate
processes; the gcs library arms, sets the target and folds an arm, each
while the plant holds at the event's tick (hold-at-event, docs/gcs.md), so
each command takes effect exactly at that tick.  The oracle: ``lab.loop.run``
(FlightCore and Plant in one process, no sockets) with the same events at the
same ticks.  The comparison uses the sim's tlog of the HIL link, which records
every tick's state and the firmware's rotor commands as they crossed the wire.

Why bit-identical is the right bar: both paths feed the controller the same
float32-rounded state (prunefc.hilcodec) and the plant the same float32
commands; every GCS value that crosses the wire as float32 (setpoint, fold) is
rounded the same way for the oracle.  Any difference is a tick-order or
timing bug, not rounding.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

from gcs import Vehicle
from gcs.sim import SimControl
from lab import loop
from prunefc.airframe import load_airframe
from prunefc.tlog import read_tlog
from sim_bridge.world import Gust

pytestmark = [pytest.mark.processes, needs_firmware]

WORLD = """
seed = 7
hold_at = [0.1, 1.5]
[wind]
steady_ned = [1.0, -0.5, 0.0]
w20 = 2.0
[[contacts]]
t_start = 2.0
t_end = 2.3
force_body = [-10.0, 0.0, -10.0]
point_body = [1.0, 0.0, 0.0]
[[gusts]]
t = 2.5
duration = 0.2
peak_ned = [3.0, -1.0, 0.5]
"""
DURATION = 3.0
TARGET = (2.0, 4.0, -6.0)
FOLD_DEG = 20.0
LENGTH = 0.2


def f32(x: float) -> float:
    return float(np.float32(x))


def test_lockstep_processes_equal_in_process_loop(tmp_path):
    world = tmp_path / "world.toml"
    world.write_text(WORLD)
    tlog = tmp_path / "sim.tlog"
    with running_stack(tmp_path, sim_args=["--world", str(world), "--duration", str(DURATION)],
                       sim_tlog=str(tlog)) as st:
        with SimControl(*st.control_addr) as sim, Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
            assert sim.wait_held(0.1, timeout=60) == 100_000
            v.wait_heartbeat()
            v.arm()
            v.goto(*TARGET, yaw=0.0, wait=False)
            sim.resume()
            assert sim.wait_held(1.5, timeout=60) == 1_500_000
            v.deform(1, LENGTH, FOLD_DEG)
            sim.resume()
            assert st.sim.wait(timeout=120) == 0      # the sim stops by itself at DURATION

    records = list(read_tlog(tlog, {"PRUNEFC_HIL_STATE", "HIL_ACTUATOR_CONTROLS"}))
    states = [m for _, m in records if m.get_type() == "PRUNEFC_HIL_STATE"]
    acts = [m for _, m in records if m.get_type() == "HIL_ACTUATOR_CONTROLS"]
    n = int(round(DURATION * 1000))
    assert [s.time_usec for s in states] == [k * 1000 for k in range(n)], "one state per tick, none twice"
    assert [a.time_usec for a in acts] == [k * 1000 for k in range(n)], "one actuator message per tick"
    mav_pos = np.array([s.position_ned for s in states], dtype=np.float32)
    mav_ctl = np.array([a.controls[:4] for a in acts], dtype=np.float32)

    af = load_airframe("paper")
    # the sim applies the 1-cosine gust before every tick inside it and restores the steady wind after:
    # the oracle gets the same as one scheduled wind event per tick
    gust = Gust(2.5, 0.2, (3.0, -1.0, 0.5))
    steady = np.array([1.0, -0.5, 0.0])
    gust_events = [(k / 1000, "wind", (tuple(steady + gust.value(k * 1000)), 2.0)) for k in range(2500, 2700)]
    gust_events.append((2.7, "wind", (tuple(steady), 2.0)))
    traj = loop.run(af, DURATION, armed=False, seed=7, wind=((1.0, -0.5, 0.0), 2.0),
                    contacts=[(2.0, 2.3, (-10.0, 0.0, -10.0), (1.0, 0.0, 0.0))],
                    schedule=[(0.1, "arm"), (0.1, "position", tuple(f32(c) for c in TARGET) + (0.0,)),
                              (1.5, "deform", (0, f32(LENGTH), math.radians(f32(FOLD_DEG))))] + gust_events)
    ref_pos = traj.position.astype(np.float32)
    ref_ctl = np.clip(traj.rotor_cmd / af.speed_max, 0, 1).astype(np.float32)

    assert np.linalg.norm(ref_pos[-1] - ref_pos[0]) > 1.0, "the run must fly for the comparison to mean anything"
    assert abs(traj.fold_angles[-1, 0] - math.radians(FOLD_DEG)) < 0.2, "the fold must be under way"
    first_pos = np.flatnonzero(np.any(mav_pos != ref_pos, axis=1))
    first_ctl = np.flatnonzero(np.any(mav_ctl != ref_ctl, axis=1))
    assert first_ctl.size == 0, f"rotor commands differ first at tick {first_ctl[:1]}"
    # and the world events mattered: without the gust the oracle flies differently after 2.5 s
    calm = loop.run(af, DURATION, armed=False, seed=7, wind=((1.0, -0.5, 0.0), 2.0),
                    contacts=[(2.0, 2.3, (-10.0, 0.0, -10.0), (1.0, 0.0, 0.0))],
                    schedule=[(0.1, "arm"), (0.1, "position", tuple(f32(c) for c in TARGET) + (0.0,)),
                              (1.5, "deform", (0, f32(LENGTH), math.radians(f32(FOLD_DEG))))])
    assert np.array_equal(calm.position[:2500], traj.position[:2500])
    assert not np.array_equal(calm.position[2501:], traj.position[2501:])
    assert first_pos.size == 0, f"positions differ first at tick {first_pos[:1]}"
