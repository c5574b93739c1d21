"""MAVSDK-Python, unmodified, flies ``prunefc up``: modes by name, arm, takeoff, offboard, land, return to launch,
and the shipped pruning mission (imported from its .plan by MAVSDK, uploaded, flown in the mission mode).

MAVSDK runs in the test (its wrapper starts the bundled ``mavsdk_server``) and
listens where the firmware's API link sends (``udpin://``), as it would for PX4
SITL on 14540.  What is checked is what a MAVSDK script sees: the flight mode by
name (MAVSDK reads a non-ArduPilot ``custom_mode`` as PX4 main/sub modes, which is
what the API link reports), every action acknowledged, offboard started with
``offboard.start()`` and flying to its position, ``action.land()`` not undone
by the offboard stream MAVSDK keeps sending, the vehicle disarmed on the ground
after a landing and after a return to launch.  Real time, so every wait is a
condition with a generous deadline (a loaded 2-core machine runs three busy
processes here).
"""
from __future__ import annotations

import asyncio
import math
from pathlib import Path

import pytest
from support.clients import needs_mavsdk
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

import prunefc
from prunefc.ports import free_port

#: lockstep paced at 2x real time: the clients see a vehicle about as fast as a real one, and the pair spends
#: its CPU on the flight, not on racing through the minute MAVProxy takes to start and fetch parameters
PACE = 2.0

#: the example mission that ships with the project, as a QGroundControl .plan
PLAN = Path(prunefc.__file__).parent / "missions" / "pruning.plan"

pytestmark = [pytest.mark.processes, needs_firmware, needs_mavsdk]


async def _until(stream, ok, what: str, timeout: float = DEADLINE_S):
    """The first item of ``stream`` (an async generator of MAVSDK telemetry) for which ``ok`` holds."""
    async def first():
        async for item in stream:
            if ok(item):
                return item
    try:
        return await asyncio.wait_for(first(), timeout)
    except asyncio.TimeoutError:
        pytest.fail(f"MAVSDK: no {what} within {timeout:g} s")


async def _session(port: int, grpc_port: int) -> list[str]:
    from mavsdk import System
    from mavsdk.offboard import PositionNedYaw, VelocityNedYaw
    from mavsdk.telemetry import FlightMode, LandedState

    drone = System(port=grpc_port)
    seen: list[str] = []
    try:
        await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
        await _until(drone.core.connection_state(), lambda s: s.is_connected, "connection")
        tel, act, off = drone.telemetry, drone.action, drone.offboard
        # a lower return than the default, through MAVSDK's own parameter calls
        for name, value in (("RTL_ALT", 3.5),):
            await drone.param.set_param_float(name, value)
        assert math.isclose(await drone.param.get_param_float("RTL_ALT"), 3.5, rel_tol=1e-6)

        async def mode_is(want):
            await _until(tel.flight_mode(), lambda m: m == want, f"flight mode {want}")
            seen.append(want.name)

        async def fly_up():
            """Arm and take off; returns where it armed (home: the firmware takes home at every arm)."""
            await _until(tel.landed_state(), lambda s: s == LandedState.ON_GROUND, "on the ground")
            here = (await _until(tel.position_velocity_ned(), lambda pv: True, "a position")).position
            await act.arm()
            await _until(tel.armed(), bool, "armed")
            await act.takeoff()
            await _until(tel.landed_state(), lambda s: s == LandedState.IN_AIR, "in the air")
            await mode_is(FlightMode.POSCTL)              # a takeoff ends in position hold
            await _until(tel.position(), lambda p: p.relative_altitude_m > 1.7, "1.7 m up")
            return here.north_m, here.east_m

        async def down_and_disarmed():
            await _until(tel.armed(), lambda a: not a, "disarmed after the landing", 2 * DEADLINE_S)
            await _until(tel.landed_state(), lambda s: s == LandedState.ON_GROUND, "on the ground")

        # flight 1: offboard position, then velocity, then land with the offboard stream still going
        await fly_up()
        await off.set_position_ned(PositionNedYaw(1.5, 1.0, -2.5, 0.0))
        await off.start()
        await mode_is(FlightMode.OFFBOARD)
        assert await off.is_active()
        await _until(tel.position_velocity_ned(),
                     lambda pv: math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m),
                                          (1.5, 1.0, -2.5)) < 0.3, "the offboard position")
        await off.set_velocity_ned(VelocityNedYaw(0.0, -0.5, 0.0, 0.0))
        await _until(tel.position_velocity_ned(), lambda pv: pv.position.east_m < 0.6, "the velocity move east -> west")
        await off.set_position_ned(PositionNedYaw(1.5, 0.5, -2.5, 0.0))
        await act.land()
        await mode_is(FlightMode.LAND)
        await down_and_disarmed()
        try:
            await off.stop()          # MAVSDK's stream ends here (the mode left OFFBOARD already)
        except Exception:             # noqa: BLE001 - stopping an offboard that the vehicle ended is allowed to fail
            pass

        # flight 2: a return to launch from away from home (where it armed: the end of flight 1)
        home = await fly_up()
        away = (home[0] - 1.2, home[1] + 0.8)        # a short way home: gentle on a loaded host (real time)
        await off.set_position_ned(PositionNedYaw(*away, -2.5, 0.0))
        await off.start()
        await _until(tel.position_velocity_ned(),
                     lambda pv: math.dist((pv.position.north_m, pv.position.east_m), away) < 0.3, "away from home")
        await act.return_to_launch()
        await mode_is(FlightMode.RETURN_TO_LAUNCH)
        await _until(tel.position(), lambda p: p.relative_altitude_m > 3.2, "the climb to RTL_ALT")
        await _until(tel.position_velocity_ned(),
                     lambda pv: math.dist((pv.position.north_m, pv.position.east_m), home) < 0.3, "over home")
        await down_and_disarmed()
        pv = await _until(tel.position_velocity_ned(), lambda pv: True, "a position")
        assert math.dist((pv.position.north_m, pv.position.east_m), home) < 1.0

        # flight 3: the shipped pruning mission, as QGroundControl saves it (.plan), through MAVSDK's raw
        # mission plugin: imported by MAVSDK itself, uploaded, read back, started; its deform item folds arm 1
        mr = drone.mission_raw
        plan = await mr.import_qgroundcontrol_mission(str(PLAN))
        items = plan.mission_items
        assert [i.command for i in items] == [22, 16, 45400, 19, 45400, 16, 21]
        await mr.upload_mission(items)
        back = await mr.download_mission()
        assert [(i.command, i.param1, i.x, i.y) for i in back] == [(i.command, i.param1, i.x, i.y) for i in items]
        await _until(tel.landed_state(), lambda s: s == LandedState.ON_GROUND, "on the ground")
        await act.arm()
        await mr.start_mission()
        await mode_is(FlightMode.MISSION)
        await _until(mr.mission_progress(), lambda p: p.current >= 3, "the hold at the branch, after the fold",
                     2 * DEADLINE_S)
        await down_and_disarmed()
        return seen
    finally:
        drone._stop_mavsdk_server()


def test_mavsdk_flies_modes_offboard_land_return_to_launch_and_a_mission(tmp_path):
    port, grpc_port = free_port(), free_port()
    # lockstep: the plant steps with the firmware, so a loaded host slows the flight but cannot upset it
    with running_stack(tmp_path, lockstep=True, pace=PACE, api_remote=f"127.0.0.1:{port}"):
        seen = asyncio.run(asyncio.wait_for(_session(port, grpc_port), 6 * DEADLINE_S))
    assert seen == ["POSCTL", "OFFBOARD", "LAND", "POSCTL", "RETURN_TO_LAUNCH", "MISSION"]
