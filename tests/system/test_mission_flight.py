"""The example pruning mission (prunefc/missions/pruning.waypoints) flown end to end through the two processes.

The gcs library uploads the file over MAVLink, starts it (MAV_CMD_MISSION_START), and the
firmware flies it in MISSION on its sensors in lockstep with the plant: every item must be
reached (MISSION_ITEM_REACHED, in order), arm 1 must fold to 30 deg and back (the plant's
encoders, PRUNEFC_DEFORM_STATUS), and the vehicle must land and disarm.
"""
from __future__ import annotations

import math
from importlib import resources

import pytest
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

from gcs import Vehicle
from gcs.waypoints import read_waypoints

pytestmark = [pytest.mark.processes, needs_firmware]


def example_mission() -> str:
    """The path of the shipped example (package data)."""
    return str(resources.files("prunefc") / "missions" / "pruning.waypoints")


def test_the_example_mission_reads_and_checks():
    from firmware_py import mission as MS
    from prunefc.geodesy import ned_from_geodetic
    items = read_waypoints(example_mission())
    assert [w.command for w in items] == [22, 16, 45400, 19, 45400, 16, 21]
    for w in items:
        x, y = w.int_xy()
        it = MS.MissionItem(w.seq, w.frame, w.command, w.current, w.autocontinue, w.param1, w.param2, w.param3,
                            w.param4, x, y, w.z)
        assert MS.check_item(it, lambda la, lo, al, rel: ned_from_geodetic(la, lo, al + 488.0)) == (MS.ACCEPTED, "")


def test_fly_the_example_pruning_mission_through_two_processes(tmp_path):
    items = read_waypoints(example_mission())
    reached: list[int] = []
    folds: list[float] = []

    def on(msg) -> None:
        t = msg.get_type()
        if t == "MISSION_ITEM_REACHED":
            reached.append(int(msg.seq))
        elif t == "PRUNEFC_DEFORM_STATUS":
            folds.append(math.degrees(msg.fold_meas[0]))

    with running_stack(tmp_path, lockstep=True) as st, \
            Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
        v.add_listener(on)
        v.wait_heartbeat()
        v.mission_upload(items)
        assert [w.command for w in v.mission_download()] == [w.command for w in items]
        v.arm()
        v.mission_start()
        # vehicle time ~40 s; the deadline bounds only a failure, on a loaded machine
        v.wait_until(lambda: len(reached) == len(items) and not v.armed, 6 * DEADLINE_S,
                     "every item reached, landed and disarmed")
        assert reached == list(range(len(items)))
        assert max(folds) == pytest.approx(30.0, abs=1.0), "arm 1 never folded to 30 deg"
        assert abs(folds[-1]) < 1.0, "arm 1 did not come back"
