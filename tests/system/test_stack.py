"""The product as users meet it: sim and firmware as two OS processes, flown by the gcs library.

Positions are checked twice, against the firmware's telemetry
(``LOCAL_POSITION_NED``) and against the plant's own truth read from the
simulator's control port (``PRUNEFC_HIL_STATE``), which does not pass
through the firmware at all.

The gcs script runs as its own process where its exit status is the point (a
refusal, a whole mission); its other commands run as ``gcs.cli.main`` here
(:func:`_script`: the same code, its exit code and output, and no thread left
behind that would keep a process alive), which saves an interpreter start each.
"""
from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from support.deadlines import DEADLINE_S
from support.stack import needs_firmware, running_stack

from gcs import GcsError, Vehicle
from gcs.sim import SimControl
from prunefc.conventions import MODE_ATTITUDE, mode_of_custom_mode

pytestmark = [pytest.mark.processes, needs_firmware]

TARGET = np.array([2.0, 4.0, -6.0])


class Recorder:
    """Collects (vehicle time, value) samples of chosen messages from the reader thread."""

    def __init__(self, v: Vehicle) -> None:
        self.on = False
        self.pos: list[tuple[int, np.ndarray]] = []
        self.deform: list = []
        v.add_listener(self._on)

    def _on(self, msg) -> None:
        if not self.on:
            return
        t = msg.get_type()
        if t == "LOCAL_POSITION_NED":
            self.pos.append((msg.time_boot_ms, np.array([msg.x, msg.y, msg.z])))
        elif t == "PRUNEFC_DEFORM_STATUS":
            self.deform.append(msg)

    def max_error(self, target) -> float:
        return max(float(np.linalg.norm(p - target)) for _, p in self.pos)


def _script(capsys, *argv: str) -> tuple[int, str, str]:
    """``prunefc gcs ARGV`` in this process: (exit code, stdout, stderr); fails if it leaves a thread running."""
    from gcs import cli
    capsys.readouterr()
    before = set(threading.enumerate())
    code = cli.main(list(argv))
    left = [t for t in threading.enumerate() if t not in before and t.is_alive() and not t.daemon]
    assert not left, f"gcs {' '.join(argv)} left threads that would keep its process alive: {left}"
    out, err = capsys.readouterr()
    return code, out, err


def test_fly_the_mission_through_two_processes(tmp_path):
    with running_stack(tmp_path) as st, Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v, \
            SimControl(*st.control_addr) as sim:
        rec = Recorder(v)
        v.wait_heartbeat()
        v.arm()
        assert v.wait_until(lambda: v.armed, DEADLINE_S, "armed heartbeat")
        v.takeoff(2.0)
        # settled first (the estimate within 2 cm: the x/y loop takes ~10 s to settle in 2 %), so the hold
        # that follows is the hold, not the tail of the approach
        v.goto(*TARGET, tolerance=0.02)
        # hold: 3 s of vehicle time, every sample within 5 cm
        rec.on = True
        v.sleep(3.0)
        rec.on = False
        assert len(rec.pos) > 100
        assert rec.max_error(TARGET) < 0.05
        truth = sim.latest["PRUNEFC_HIL_STATE"]
        assert np.linalg.norm(np.array(truth.position_ned) - TARGET) < 0.05, "plant truth agrees"

        # fold arm 1 to 30 deg and keep position while the measured fold converges to the command
        rec.pos.clear()
        rec.on = True
        v.deform(1, fold_deg=30.0, wait=True, timeout=60)
        v.sleep(2.0)
        rec.on = False
        assert rec.max_error(TARGET) < 0.05
        folds = [(d.fold_cmd[0], d.fold_meas[0]) for d in rec.deform if abs(d.fold_cmd[0] - math.radians(30)) < 1e-6]
        gaps = [abs(c - m) for c, m in folds]
        assert len(gaps) > 10 and gaps[0] > math.radians(10), "the status was seen while the arm moved"
        assert all(b <= a + 1e-6 for a, b in zip(gaps, gaps[1:])), "the measured fold converges monotonically"
        assert gaps[-1] < 1e-3
        assert all(abs(d.fold_meas[i]) < 1e-6 for d in rec.deform for i in (1, 2, 3)), "only arm 1 moves"
        assert max(abs(d.length_meas[0] - 0.2) for d in rec.deform) < 1e-6, "length untouched"

        # extend (unfold) back, land, disarm; from 6 m at 1.5 m/s (the default 0.5 m/s landing is the
        # script's mission's, in test_script_exits_nonzero_with_the_reason_on_refusal)
        v.deform(1, fold_deg=0.0, wait=True, timeout=60)
        assert v.param_set("LND_SPEED", 1.5) == 1.5
        v.land(timeout=120)
        assert not v.armed
        v.disarm()                      # already disarmed by the landing: accepted, nothing changes
        pos = v.position()
        assert abs(pos[2]) < 0.05 and np.linalg.norm(pos[:2] - TARGET[:2]) < 0.10


def test_refusals_answer_right_and_change_nothing(tmp_path):
    m = __import__("gcs.client", fromlist=["_m"])._m
    with running_stack(tmp_path) as st, Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
        v.wait_heartbeat()
        v.arm()
        v.takeoff(1.0)
        v.goto(0.0, 0.0, -1.5)

        def snapshot():
            v.wait_message("PRUNEFC_DEFORM_STATUS")
            pt = v.wait_message("POSITION_TARGET_LOCAL_NED")
            ds = v.latest["PRUNEFC_DEFORM_STATUS"]
            return (v.armed, (pt.x, pt.y, pt.z, pt.yaw), tuple(ds.length_cmd), tuple(ds.fold_cmd))

        before = snapshot()
        t0 = time.monotonic()
        with pytest.raises(GcsError) as e:
            v.deform(2, fold_deg=60.0)
        assert e.value.result == m.MAV_RESULT_DENIED and "outside" in str(e.value)
        with pytest.raises(GcsError) as e:
            v.deform(1, length=0.40)
        assert e.value.result == m.MAV_RESULT_DENIED
        with pytest.raises(GcsError) as e:
            v.command(31999)            # no such command anywhere
        assert e.value.result == m.MAV_RESULT_UNSUPPORTED
        with pytest.raises(GcsError) as e:
            v.goto(float("nan"), 0.0, -1.5, wait=False)
        assert "non-finite" in str(e.value) or "rejected" in str(e.value)
        assert any("rejected" in s or "non-finite" in s for s in v.statustexts_since(t0)), "STATUSTEXT names it"
        with pytest.raises(GcsError, match="attitude refused"):
            v.attitude(float("nan"), 0.0, 0.0)
        assert mode_of_custom_mode(v.latest["HEARTBEAT"].custom_mode) != MODE_ATTITUDE, "still not in attitude mode"
        v.sleep(0.5)
        assert snapshot() == before, "no refusal changed the vehicle's state"
        pos = v.position()
        assert np.linalg.norm(pos - np.array([0.0, 0.0, -1.5])) < 0.05


def _colocated(st) -> bool:
    """True when sim and firmware share exactly one CPU (or pinning cannot apply on this host)."""
    import os
    if not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2 or os.environ.get("PRUNEFC_NO_PIN"):
        return True
    a, b = os.sched_getaffinity(st.sim.pid), os.sched_getaffinity(st.fw.pid)
    return len(a) == 1 and a == b


def test_a_picked_port_taken_before_the_firmware_binds_it_is_picked_again(tmp_path, monkeypatch):
    """The launcher's free-port retry: the first port it picks is already held (as when another process
    takes it between the pick and the firmware's bind); the firmware exits, and the launcher starts it
    again on new ports. A port given explicitly is tried once, and the failure names the firmware."""
    import socket

    from lab import launcher
    from prunefc.ports import free_port
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", 0))
        taken = held.getsockname()[1]
        picks = iter([taken])
        monkeypatch.setattr(launcher, "free_port", lambda: next(picks, 0) or free_port())
        with running_stack(tmp_path / "retry") as st:
            assert taken not in (st.gcs_port, st.api_port)
            with Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
                v.wait_heartbeat(timeout=DEADLINE_S)
        with pytest.raises(launcher.StackError, match="firmware exited at start"):
            with running_stack(tmp_path / "fixed", api_port=taken, gcs_port=free_port()):
                pass


def test_colocate_pins_processes_to_one_cpu_and_can_be_turned_off(monkeypatch):
    import os

    from lab.placement import colocate
    if not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs sched_setaffinity and two CPUs")
    kids = [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"]) for _ in range(2)]
    try:
        monkeypatch.setenv("PRUNEFC_NO_PIN", "1")
        assert colocate([k.pid for k in kids]) is None
        assert all(len(os.sched_getaffinity(k.pid)) > 1 for k in kids)
        monkeypatch.delenv("PRUNEFC_NO_PIN")
        cpu = colocate([k.pid for k in kids])
        assert cpu in os.sched_getaffinity(0)
        assert all(os.sched_getaffinity(k.pid) == {cpu} for k in kids)
        late = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
        kids.append(late)
        assert colocate([kids[0].pid, late.pid]) == cpu, "a restarted process joins the pinned one"
    finally:
        for k in kids:
            k.kill()
            k.wait()


def test_parameters_survive_a_firmware_restart_and_param_files_round_trip(tmp_path, capsys):
    store = tmp_path / "params.store"
    with running_stack(tmp_path, param_file=str(store)) as st:
        assert _colocated(st), "a lockstep pair runs on one CPU (lab.placement)"
        with Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
            v.wait_heartbeat()
            assert v.param_set("TKO_ALT", 3.25) == 3.25
            assert v.param_get("TKO_ALT") == 3.25
            default_lnd = v.param_get("LND_SPEED")
            with pytest.raises(GcsError):
                v.param_set("LND_SPEED", 1e6)              # out of range: refused, value kept
            assert v.param_get("LND_SPEED") == default_lnd
        st.stop_firmware()
        st.start_firmware()                                  # a new process, same store (new API port)
        assert _colocated(st), "the restarted firmware joins the sim's CPU"
        with Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
            v.wait_heartbeat()
            assert v.param_get("TKO_ALT") == 3.25
            # .param round trip through the script: save, change, load, compare every value
            url = st.endpoints()["gcs_url"]
            path = tmp_path / "saved.param"
            gcs = [sys.executable, "-m", "gcs", "--connect", url]
            r = subprocess.run(gcs + ["param", "save", str(path)], capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, r.stderr
            saved = v.param_list()
            v.param_set("TKO_ALT", 4.5)
            code, _, err = _script(capsys, "--connect", url, "param", "load", str(path))
            assert code == 0, err
            assert v.param_list() == saved
            from gcs.paramfile import read_params
            f32 = lambda d: {k: float(np.float32(x)) for k, x in d.items()}   # noqa: E731
            assert f32(read_params(path)) == saved, "9 digits in the file round-trip every float32 exactly"


def test_script_exits_nonzero_with_the_reason_on_refusal(tmp_path, capsys):
    with running_stack(tmp_path) as st:
        url = st.endpoints()["gcs_url"]
        gcs = [sys.executable, "-m", "gcs", "--connect", url]
        r = subprocess.run(gcs + ["takeoff", "2"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 1 and "TEMPORARILY_REJECTED" in r.stderr and "disarmed" in r.stderr
        code, _, err = _script(capsys, "--connect", url, "deform", "1", "--fold", "90")
        assert code == 1 and "DENIED" in err
        mission = tmp_path / "m.txt"
        mission.write_text("# a short mission\narm\ntakeoff 1\ngoto 0.5 0 -1.5\ndeform 1 --fold 10 --wait\n"
                           "deform all --length 0.22 --wait\nattitude 2 0 0 hover --for 1\ngoto 0.5 0 -1.5\n"
                           "land\n")
        r = subprocess.run(gcs + ["mission", str(mission)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "8 steps done" in r.stdout
        code, out, err = _script(capsys, "--connect", url, "status")
        assert code == 0 and "disarmed pos=(" in out, out + err
        # the firmware reports its estimate: on the ground within the RTK-class error of the sensors
        z = float(out.split("pos=(")[1].split(")")[0].split(",")[2])
        assert abs(z) < 0.05, out
        code, out, err = _script(capsys, "--connect", url, "watch", "--duration", "0.6", "--rate", "5")
        assert code == 0 and out.count("pos=(") >= 2, out + err


def test_up_starts_both_and_ctrl_c_leaves_no_orphan(tmp_path):
    # prunefc.ports.free_port, still importable where prunefc up lives
    from lab.up import free_port
    ports = [str(free_port(kind)) for kind in (1, 2)] + [str(free_port()), str(free_port())]  # tcp, udp, udp, udp
    cmd = [sys.executable, "-m", "lab", "up", "--lockstep", "--hil-port", ports[0], "--control-port", ports[1],
           "--gcs-port", ports[2], "--api-port", ports[3], "--gcs-remote", "none", "--api-remote", "none"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()
    try:
        with Vehicle(f"udpout:127.0.0.1:{ports[3]}", timeout=DEADLINE_S) as v:
            v.wait_heartbeat(timeout=DEADLINE_S)
        text = "".join(lines)
        pids = [int(w) for w in text.split("pid ")[1:3] for w in [w.split(",")[0].split()[0]]]
        assert f"tcp:127.0.0.1:{ports[0]}" in text
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=DEADLINE_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            import os
            os.kill(pid, 0)


def test_kill_9_firmware_in_flight_plant_falls_then_a_restarted_firmware_reconnects(tmp_path):
    """The plant notices a dead firmware, stops the motors and lets the robot fall; a new firmware resumes."""
    height = 3.0
    with running_stack(tmp_path, sim_args=["--on-silence", "freerun", "--watchdog", "0.3"],
                       param_file=str(tmp_path / "store")) as st, SimControl(*st.control_addr) as sim:
        states: list = []
        with Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
            v.wait_heartbeat()
            v.param_set("LND_SPEED", 0.7)
            v.arm()
            v.takeoff(height)
            v.goto(0.0, 0.0, -height)
        st.stop_firmware(kill=True)
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            msg = sim.latest.get("PRUNEFC_HIL_STATE")
            if msg is not None and (not states or msg.time_usec != states[-1].time_usec):
                states.append(msg)
            if states and states[-1].position_ned[2] > -0.01 and abs(states[-1].velocity_ned[2]) < 0.01 \
                    and len(states) > 20:
                break
            time.sleep(0.005)
        assert any("no actuator message" in t for t in sim.statustexts), "the plant said the firmware went quiet"
        vz = np.array([s.velocity_ned[2] for s in states])
        # a drop from `height` with the motors stopped: the impact speed of a free fall, less a little for the
        # rotor spin-down (tau 30 ms) and air drag
        v_free = math.sqrt(2 * 9.76 * height)
        assert 0.8 * v_free < vz.max() <= v_free * 1.01
        assert states[-1].position_ned[2] > -0.01, "it reached the ground"
        st.start_firmware()
        with Vehicle(st.endpoints()["gcs_url"], timeout=DEADLINE_S) as v:
            v.wait_heartbeat(timeout=DEADLINE_S)
            assert v.param_get("LND_SPEED") == pytest.approx(0.7, abs=1e-6), "persisted across the crash"
            # Wait on the plant's own clock, not vehicle time: the new firmware's clock is 0 until its first
            # plant state and then jumps to the plant's time, so a vehicle-time sleep can end at once.
            t0 = sim.plant_time_usec()
            deadline = time.monotonic() + 15
            while sim.plant_time_usec() < t0 + 500_000 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert sim.plant_time_usec() >= t0 + 500_000, "lockstep resumed with the new firmware"
            v.arm()                                   # on the ground again, the robot can fly again
