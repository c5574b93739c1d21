"""MAVProxy, unmodified and headless, flies ``prunefc up``: connect, parameters, home, arm, takeoff, land.

MAVProxy is typed to through its stdin and read from its console, as a person
at a terminal would use it, against the two processes in real time (the way
``prunefc up`` runs for people).  What is checked is what that person sees:
the vehicle detected, every parameter received (the fetch on connect first
tries MAVLink-FTP, which the firmware refuses at once: the firmware's tlog
shows one FTP open, its NAK and then the parameter list, no retry), the home
and the position on the earth, the acknowledgements, the vehicle's own
messages, and none of the noise it printed before (a "fence breach" on
connect, a refusal every 2 s).
"""
from __future__ import annotations

from collections import Counter

import pytest
from support.clients import MavProxy, needs_mavproxy
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

from firmware_py import ftp
from firmware_py.params import PARAMS
from firmware_py.vehicle import FIRMWARE_PARAMS
from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG
from prunefc.ports import free_port
from prunefc.tlog import read_tlog
from prunefc.wallclock import SYSTEM

pytestmark = [pytest.mark.processes, needs_firmware, needs_mavproxy]

N_PARAMS = len(PARAMS) + len(FIRMWARE_PARAMS)


def _wait_status(mp: MavProxy, message: str, field: str, ok, what: str) -> dict:
    """Ask ``status MESSAGE`` until ``ok(float(field))`` holds (the vehicle gets there in its own time)."""
    end = SYSTEM.monotonic() + DEADLINE_S
    last: dict = {}
    while SYSTEM.monotonic() < end:
        last = mp.status(message, 5.0)
        if field in last and ok(float(last[field])):
            return last
        SYSTEM.sleep(0.5)
    pytest.fail(f"{what}: last {message} {last}\n{mp.tail()}")


def test_mavproxy_connects_fetches_parameters_and_flies_a_takeoff_and_landing(tmp_path):
    port = free_port()
    tlog = tmp_path / "firmware.tlog"
    with running_stack(tmp_path, lockstep=False, gcs_remote=f"127.0.0.1:{port}", fw_tlog=str(tlog)), \
            MavProxy(f"udpin:127.0.0.1:{port}", tmp_path / "mavproxy") as mp:
        assert mp.wait(r"Detected vehicle 1:1", DEADLINE_S), mp.tail()
        # the fetch MAVProxy starts by itself on connect, then one asked for
        assert mp.wait(rf"Received {N_PARAMS} parameters", DEADLINE_S), mp.tail()
        assert mp.wait(rf"Received {N_PARAMS} parameters", DEADLINE_S, mp.send("param fetch")), mp.tail()
        assert mp.wait(r"GF_RADIUS\s+50", DEADLINE_S, mp.send("param show GF_RADIUS")), mp.tail()
        mp.send("param set GF_RADIUS 45")
        assert mp.wait(r"GF_RADIUS\s+45", DEADLINE_S, mp.send("param show GF_RADIUS")) or \
            mp.wait(r"GF_RADIUS\s+45", DEADLINE_S, mp.send("param show GF_RADIUS")), mp.tail()
        # the mission list is empty, and says so (it used to get no answer at all)
        assert mp.wait(r"Requesting 0 waypoints", DEADLINE_S, mp.send("wp list")), mp.tail()
        # home on the earth: the vehicle stands at the local origin
        home = _wait_status(mp, "HOME_POSITION", "latitude", lambda v: v != 0, "no home")
        assert abs(int(home["latitude"]) - round(HOME_LAT_DEG * 1e7)) < 100          # within ~1 m
        assert abs(int(home["longitude"]) - round(HOME_LON_DEG * 1e7)) < 150
        gps = mp.status("GPS_RAW_INT", DEADLINE_S)
        assert int(gps["fix_type"]) >= 3 and abs(int(gps["lat"]) - round(HOME_LAT_DEG * 1e7)) < 100, gps

        assert mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", DEADLINE_S, since := mp.send("arm throttle")), mp.tail()
        assert mp.wait(r"^ARMED", DEADLINE_S, since), mp.tail()
        assert mp.wait(r"NAV_TAKEOFF: ACCEPTED", DEADLINE_S, since := mp.send("takeoff 2")), mp.tail()
        assert mp.wait(r"AP: takeoff complete", DEADLINE_S, since), mp.tail()
        _wait_status(mp, "GLOBAL_POSITION_INT", "relative_alt", lambda mm: mm > 1700, "not 2 m up")
        assert mp.wait(r"NAV_LAND: ACCEPTED", DEADLINE_S, since := mp.send("long MAV_CMD_NAV_LAND 0 0 0 0 0 0 0")), \
            mp.tail()
        assert mp.wait(r"AP: landed, disarmed", DEADLINE_S, since), mp.tail()
        assert mp.wait(r"^DISARMED", DEADLINE_S, since), mp.tail()
        _wait_status(mp, "GLOBAL_POSITION_INT", "relative_alt", lambda mm: mm < 300, "not back on the ground")
        console = list(mp.lines)
        print("\n".join(console))

    # none of the noise of before
    assert not [ln for ln in console if "fence breach" in ln], "\n".join(console)
    said = Counter(ln.split("AP: ", 1)[1] for ln in console if "AP: " in ln)
    assert said["takeoff complete at 1.80 m"] + said["takeoff complete at 1.81 m"] <= 1
    assert all(n == 1 for n in said.values()), f"a vehicle message repeated: {said}"
    assert not [t for t in said if "unsupported" in t or "refused" in t or "not available" in t], said

    # the parameter fetch on connect: one FTP open of the parameter file, refused at once, then the plain list
    ftp_in, first_list = [], None
    for k, (_, msg) in enumerate(read_tlog(tlog, {"FILE_TRANSFER_PROTOCOL", "PARAM_REQUEST_LIST"})):
        if msg.get_type() == "PARAM_REQUEST_LIST" and first_list is None:
            first_list = k
        elif msg.get_type() == "FILE_TRANSFER_PROTOCOL":
            ftp_in.append((k, msg.get_srcSystem(), list(msg.payload[:13])))
    opens = [e for e in ftp_in if e[1] != 1 and e[2][3] == ftp.OP_OPEN_FILE_RO]
    naks = [e for e in ftp_in if e[1] == 1 and e[2][3] == ftp.OP_NAK and e[2][5] == ftp.OP_OPEN_FILE_RO]
    assert len(opens) == 1, f"FTP open retried (the refusal was not understood): {ftp_in}"
    assert len(naks) == 1 and naks[0][2][12] == ftp.ERR_FILE_NOT_FOUND
    assert first_list is not None and opens[0][0] < naks[0][0] < first_list
