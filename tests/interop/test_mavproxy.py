"""MAVProxy, unmodified and headless, flies ``prunefc up``: connect, parameters, home, modes, guided, RTL, land,
and the shipped pruning mission (``wp load``, ``mode AUTO``) with its arm-fold item.

MAVProxy is typed to through its stdin and read from its console, as a person
at a terminal would use it, against the two processes (``prunefc up --lockstep``:
the plant steps with the firmware, so a loaded test machine slows the flight but
cannot upset it; MAVProxy's side is the same as in real time).  What is checked is what that person sees:
the vehicle detected, every parameter received (the fetch on connect first
tries MAVLink-FTP, which the firmware refuses at once: the firmware's tlog
shows one FTP open, its NAK and then the parameter list, no retry), the home
and the position on the earth, the acknowledgements, the vehicle's own
messages, and none of the noise it printed before (a "fence breach" on
connect, a refusal every 2 s).
"""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import pytest
from support.clients import MavProxy, needs_mavproxy
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

import prunefc
from firmware_py import ftp
from firmware_py.params import PARAMS
from firmware_py.vehicle import FIRMWARE_PARAMS
from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG
from prunefc.ports import free_port
from prunefc.tlog import read_tlog
from prunefc.wallclock import SYSTEM

#: lockstep paced at 2x real time: the clients see a vehicle about as fast as a real one, and the pair spends
#: its CPU on the flight, not on racing through the minute MAVProxy takes to start and fetch parameters
PACE = 2.0

pytestmark = [pytest.mark.processes, needs_firmware, needs_mavproxy]

N_PARAMS = len(PARAMS) + len(FIRMWARE_PARAMS)

#: the example mission that ships with the project, in the QGC WPL 110 format MAVProxy's `wp load` reads
MISSION = Path(prunefc.__file__).parent / "missions" / "pruning.waypoints"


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


def test_mavproxy_connects_fetches_parameters_changes_modes_and_flies(tmp_path):
    """One MAVProxy session as a person types it: connect, parameters, home, arm, takeoff, `mode GUIDED`,
    `guided LAT LON ALT`, `mode RTL`, `mode LAND`, with the mode shown by name.

    MAVProxy reads a non-PX4 quadrotor's modes through ArduCopter's table, which is what the GCS link
    speaks (docs/ground-stations.md): its `mode X` sends DO_SET_MODE with ArduCopter's number, its
    `guided` a DO_REPOSITION, and its prompt and "Mode X" lines name the mode from the HEARTBEAT.
    The two processes run in lockstep: MAVProxy sees the same messages as in real time, and the flight
    cannot be tipped over by a host too loaded to keep a 1 kHz loop on the wall clock."""
    from prunefc.geodesy import geodetic
    port = free_port()
    tlog = tmp_path / "firmware.tlog"
    with running_stack(tmp_path, lockstep=True, pace=PACE, gcs_remote=f"127.0.0.1:{port}", fw_tlog=str(tlog)), \
            MavProxy(f"udpin:127.0.0.1:{port}", tmp_path / "mavproxy") as mp:
        assert mp.wait(r"Detected vehicle 1:1", DEADLINE_S), mp.tail()
        assert mp.wait(r"Mode POSHOLD", DEADLINE_S), mp.tail()          # disarmed: a hold on the ground
        # the fetch MAVProxy starts by itself on connect
        assert mp.wait(rf"Received {N_PARAMS} parameters", DEADLINE_S), mp.tail()
        assert mp.wait(r"GF_RADIUS\s+50", DEADLINE_S, mp.send("param show GF_RADIUS")), mp.tail()
        mp.send("param set RTL_ALT 3")
        assert mp.wait(r"RTL_ALT\s+3.0", DEADLINE_S, mp.send("param show RTL_ALT")) or \
            mp.wait(r"RTL_ALT\s+3.0", DEADLINE_S, mp.send("param show RTL_ALT")), mp.tail()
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

        assert mp.wait(r"Mode GUIDED", DEADLINE_S, since), mp.tail()    # ArduCopter takes off in GUIDED
        assert mp.wait(r"DO_SET_MODE: ACCEPTED", DEADLINE_S, mp.send("mode GUIDED")), mp.tail()
        # GUIDED: OFFBOARD here; the mode shows in the next 1 Hz HEARTBEAT, which may not be in yet
        _wait_status(mp, "HEARTBEAT", "custom_mode", lambda m: m == 4, "not in GUIDED")
        lat, lon, _ = geodetic(1.2, 0.8, 0.0)      # short moves: little time in the air
        assert mp.wait(r"DO_REPOSITION: ACCEPTED", DEADLINE_S, mp.send(f"guided {lat:.7f} {lon:.7f} 2.5")), mp.tail()
        _wait_status(mp, "LOCAL_POSITION_NED", "x", lambda x: x > 1.0, "not at the guided point")
        _wait_status(mp, "GLOBAL_POSITION_INT", "relative_alt", lambda mm: mm > 2300, "not 2.5 m up")

        # RTL from the guided point (climb to RTL_ALT, fly home), then LAND over home
        assert mp.wait(r"DO_SET_MODE: ACCEPTED", DEADLINE_S, since := mp.send("mode RTL")), mp.tail()
        assert mp.wait(r"Mode RTL", DEADLINE_S, since), mp.tail()
        _wait_status(mp, "GLOBAL_POSITION_INT", "relative_alt", lambda mm: mm > 2750, "no climb to RTL_ALT")
        assert mp.wait(r"AP: return to launch: over home, landing", 2 * DEADLINE_S, since), mp.tail()
        assert mp.wait(r"DO_SET_MODE: ACCEPTED", DEADLINE_S, since := mp.send("mode LAND")), mp.tail()
        assert mp.wait(r"Mode LAND", DEADLINE_S, since), mp.tail()
        assert mp.wait(r"AP: landed, disarmed", 2 * DEADLINE_S, since), mp.tail()
        assert mp.wait(r"^DISARMED", DEADLINE_S, since), mp.tail()
        _wait_status(mp, "GLOBAL_POSITION_INT", "relative_alt", lambda mm: mm < 300, "not back on the ground")
        pos = mp.status("LOCAL_POSITION_NED", DEADLINE_S)
        assert math.hypot(float(pos["x"]), float(pos["y"])) < 0.5, pos                  # landed at home
        console = list(mp.lines)        # the first flight's console, checked for noise below

        # the shipped pruning mission as a person flies one: `wp load`, arm, `mode AUTO` (ArduCopter's name
        # for the mission mode); it takes off, flies to the branch, folds arm 1 to 30 deg, holds, comes back, lands
        assert mp.wait(r"Sent all 7 waypoints", DEADLINE_S, since := mp.send(f"wp load {MISSION}")), mp.tail()
        assert mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", DEADLINE_S, since := mp.send("arm throttle")), mp.tail()
        assert mp.wait(r"DO_SET_MODE: ACCEPTED", DEADLINE_S, since := mp.send("mode AUTO")), mp.tail()
        assert mp.wait(r"Mode AUTO", DEADLINE_S, since), mp.tail()
        assert mp.wait(r"AP: mission started at item 0 of 7", DEADLINE_S, since), mp.tail()
        assert mp.wait(r"AP: landed, disarmed", 3 * DEADLINE_S, since), mp.tail()
        assert mp.wait(r"^DISARMED", DEADLINE_S, since), mp.tail()
        mission_console = list(mp.lines)[len(console):]
        print("\n".join(list(mp.lines)))

    # the mission flew every item, folded the arm at the branch and said nothing twice
    assert not [ln for ln in mission_console if "refused" in ln or "skipped" in ln or "not at their targets" in ln
                or "ERROR" in ln], "\n".join(mission_console)
    reached = sorted({int(m.seq) for _, m in read_tlog(tlog, {"MISSION_ITEM_REACHED"})})
    assert reached == list(range(7)), reached
    folds = [float(m.fold_meas[0]) for _, m in read_tlog(tlog, {"PRUNEFC_DEFORM_STATUS"})]
    assert max(folds) == pytest.approx(math.radians(30.0), abs=math.radians(1.0)) and abs(folds[-1]) < 0.02

    # none of the noise of before
    assert not [ln for ln in console if "fence breach" in ln], "\n".join(console)
    said = Counter(ln.split("AP: ", 1)[1] for ln in console if "AP: " in ln)
    assert all(n == 1 for n in said.values()), f"a vehicle message repeated: {said}"
    assert not [t for t in said if "unsupported" in t or "refused" in t or "not available" in t
                or "ignored" in t], said
    assert not [ln for ln in console if "ERROR in command" in ln or "Unknown mode" in ln], "\n".join(console)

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
