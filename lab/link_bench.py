"""Link figures for ``prunefc bench``: lockstep rate through two processes, a bare ping-pong, real-time jitter.

- ``lockstep_ticks_per_s``: ``prunefc sim`` and ``prunefc firmware`` as two OS
  processes in lockstep, the vehicle armed and hovering; plant ticks per wall
  second, from the plant time the sim reports on its control port;
  ``lockstep_sim_cpu_us`` / ``lockstep_fw_cpu_us`` the CPU time (user + system)
  each process spends per tick in that window.
- ``pingpong_per_s``: the bare reference, in the same run: two processes, one
  blocking UDP socket each on loopback, stock pymavlink (its bundled
  ``common`` dialect, ``pack`` and ``parse_buffer``) and nothing of ours but
  the placement: one ``HIL_STATE_QUATERNION`` goes one way, one
  ``HIL_ACTUATOR_CONTROLS`` comes back.  Both ends share one CPU, as the
  lockstep pair does (``lab.placement``).  ``lockstep_vs_pingpong`` is
  ``lockstep_ticks_per_s / pingpong_per_s``: the fraction of the simplest
  MAVLink exchange's rate that the whole plant + firmware lockstep keeps.
- ``pingpong_hil_set_per_s``: the same exchange with our full HIL message set
  over our TCP transport (four state frames out, two actuator frames back,
  still pymavlink on both ends): what the transport and the message set cost
  before any plant or controller runs.
- Real time at 1x: ``rt_period_p50_us`` / ``p99`` / ``max`` are the intervals
  between consecutive ``HIL_ACTUATOR_CONTROLS`` as they reach the plant
  (so they include the loopback and the sim's own scheduling: an upper bound
  on the control task's own jitter), ``rt_jitter_p99_us`` / ``max`` the
  deviation from 1000 us; ``rt_deadline_miss_rate`` is the firmware's own
  count from ``PRUNEFC_TIMING`` (misses / runs of the control task) over the
  same window; ``rt_window_s`` the window (60 s, 5 s with ``--quick``).
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from prunefc.wallclock import SYSTEM, WallClock

from .placement import colocate


# ---------------------------------------------------------------------------------------- ping-pong
def _round_trips_per_s(exchange, seconds: float, wall: WallClock) -> float:
    """``exchange(time_usec)`` (one round trip) per second over ``seconds``, after 200 to warm up."""
    for k in range(200):
        exchange(k * 1000)
    n = 0
    t0 = wall.perf_counter()
    while wall.perf_counter() - t0 < seconds:
        for _ in range(100):
            exchange((200 + n) * 1000)
            n += 1
    return n / (wall.perf_counter() - t0)


def _hil_set_client(port: int) -> None:
    """The child: parse the state set with pymavlink, answer with arm + actuator controls, until EOF."""
    from prunefc.dialect import mavlink

    m = mavlink()
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    sock = socket.create_connection(("127.0.0.1", port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    controls = [0.5] * 4 + [0.0] * 12
    while True:
        data = sock.recv(65536)
        if not data:
            return
        for msg in mav.parse_buffer(data) or []:
            if msg.get_type() == "HIL_SENSOR":
                out = m.MAVLink_prunefc_hil_arm_controls_message(msg.time_usec, [0.2] * 4, [0.0] * 4).pack(mav)
                out += m.MAVLink_hil_actuator_controls_message(msg.time_usec, controls, 0, 1).pack(mav)
                sock.sendall(out)


def hil_set_pingpong_rate(seconds: float, wall: WallClock = SYSTEM) -> float:
    """Round trips per second of our HIL message set over our TCP transport, pymavlink on both ends."""
    from prunefc.dialect import mavlink

    m = mavlink()
    mav = m.MAVLink(None, srcSystem=1, srcComponent=25)
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    child = subprocess.Popen([sys.executable, "-m", "lab.link_bench", "--hil-set-client", str(port)])
    # the same placement as the lockstep pair (lab.placement): both ends on one CPU, restored after
    own = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    colocate([os.getpid(), child.pid])
    try:
        listener.settimeout(30)
        conn, _ = listener.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

        def state(t: int) -> bytes:
            return (m.MAVLink_hil_state_quaternion_message(t, [1, 0, 0, 0], 0, 0, 0, 473977420, 85455940, 488000,
                                                           0, 0, 0, 0, 0, 0, 0, -1000).pack(mav)
                    + m.MAVLink_prunefc_hil_state_message(t, [0.1, 0.2, -3.0], [0, 0, 0], [0.2] * 4, [0] * 4).pack(mav)
                    + m.MAVLink_prunefc_hil_truth_message(t, [0.1, 0, 0], [0, 0.01, 0]).pack(mav)
                    + m.MAVLink_hil_sensor_message(t, 0, 0, -9.76, 0, 0, 0, 0.2, 0, 0.4, 950.0, 0, 488.0, 15.0,
                                                   0x1FFF, 0).pack(mav))

        def exchange(t: int) -> None:
            conn.sendall(state(t))
            while True:
                for msg in mav.parse_buffer(conn.recv(65536)) or []:
                    if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                        return

        rate = _round_trips_per_s(exchange, seconds, wall)
        conn.close()
        return rate
    finally:
        listener.close()
        child.wait(timeout=10)
        if own is not None:
            os.sched_setaffinity(0, own)


# ------------------------------------------------------------------------------ the bare reference
def _bare_client(port: int) -> None:
    """The bare child: answer every HIL_STATE_QUATERNION on UDP ``port`` with one HIL_ACTUATOR_CONTROLS."""
    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.sendto(b"hello", ("127.0.0.1", port))
    controls = [0.5] * 4 + [0.0] * 12
    while True:
        data, addr = sock.recvfrom(2048)
        if data == b"bye":
            return
        for msg in mav.parse_buffer(data) or []:
            if msg.get_type() == "HIL_STATE_QUATERNION":
                sock.sendto(m.MAVLink_hil_actuator_controls_message(msg.time_usec, controls, 0, 1).pack(mav), addr)


def pingpong_rate(seconds: float, wall: WallClock = SYSTEM) -> float:
    """Round trips per second of the bare pymavlink exchange: one state message out, one actuator message back.

    Two processes (this one and a child), one blocking UDP socket each, stock
    pymavlink packing and parsing, both pinned to one CPU as the lockstep pair is.
    """
    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=25)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    child = subprocess.Popen([sys.executable, "-m", "lab.link_bench", "--pingpong-client", str(port)])
    own = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    colocate([os.getpid(), child.pid])
    peer = None
    try:
        sock.settimeout(30)
        _, peer = sock.recvfrom(64)

        def exchange(t: int) -> None:
            sock.sendto(m.MAVLink_hil_state_quaternion_message(t, [1, 0, 0, 0], 0, 0, 0, 473977420, 85455940, 488000,
                                                                0, 0, 0, 0, 0, 0, 0, -1000).pack(mav), peer)
            while True:
                for msg in mav.parse_buffer(sock.recv(2048)) or []:
                    if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                        return

        return _round_trips_per_s(exchange, seconds, wall)
    finally:
        if peer is not None:
            sock.sendto(b"bye", peer)
        sock.close()
        child.wait(timeout=10)
        if own is not None:
            os.sched_setaffinity(0, own)


# ---------------------------------------------------------------------------------------- processes
def _plant_time_usec(sim) -> int:
    st = sim.latest.get("PRUNEFC_HIL_STATE")
    return 0 if st is None else int(st.time_usec)


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds a process has used (``/proc/PID/stat``; NaN where there is no procfs)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_run(seconds: float, wall: WallClock = SYSTEM) -> dict[str, float]:
    """Sim and firmware as two processes in lockstep, hovering at 1 m: ticks per wall second and CPU per tick.

    ``lockstep_ticks_per_s`` is what the user gets; the CPU microseconds each
    process spends per tick (``lockstep_sim_cpu_us``, ``lockstep_fw_cpu_us``,
    system time included: the socket calls and wake-ups) say where the tick
    goes, and move much less with the machine's load than the rate does.
    """
    from gcs import Vehicle
    from gcs.sim import SimControl

    from .launcher import Stack, StackConfig

    with tempfile.TemporaryDirectory() as tmp:
        with Stack(StackConfig(lockstep=True, quiet=True, log_dir=tmp)) as st, \
                SimControl(*st.control_addr) as sim, Vehicle(st.endpoints()["gcs_url"]) as v:
            v.wait_heartbeat()
            v.wait_until(lambda: v.position() is not None, 60.0, "the plant's first state")  # arming needs it
            v.arm()
            v.takeoff(1.0)
            t_a, w_a = _plant_time_usec(sim), wall.perf_counter()
            cpu_a = (_cpu_s(st.sim.pid), _cpu_s(st.fw.pid))
            wall.sleep(seconds)
            t_b, w_b = _plant_time_usec(sim), wall.perf_counter()
            cpu_b = (_cpu_s(st.sim.pid), _cpu_s(st.fw.pid))
    ticks = (t_b - t_a) / 1000.0
    per_tick = [(b - a) * 1e6 / ticks if ticks > 0 else float("nan") for a, b in zip(cpu_a, cpu_b)]
    out = {"lockstep_ticks_per_s": ticks / (w_b - w_a),
           "lockstep_sim_cpu_us": per_tick[0], "lockstep_fw_cpu_us": per_tick[1]}
    return out


def lockstep_rate(seconds: float) -> float:
    """Plant ticks per wall second, sim and firmware as two processes in lockstep, hovering at 1 m."""
    return lockstep_run(seconds)["lockstep_ticks_per_s"]


def realtime_jitter(seconds: float, wall: WallClock = SYSTEM) -> dict[str, float]:
    """The 1 kHz control task at 1x real time, seen at the plant, plus the firmware's own deadline count."""
    from gcs import Vehicle

    from .launcher import Stack, StackConfig

    with tempfile.TemporaryDirectory() as tmp:
        arrivals = Path(tmp) / "arrivals.npy"
        timing: list = []
        st = Stack(StackConfig(lockstep=False, quiet=True, log_dir=tmp, sim_args=["--arrivals", str(arrivals)]))
        with st, Vehicle(st.endpoints()["gcs_url"]) as v:
            v.add_listener(lambda msg: timing.append(msg) if msg.get_type() == "PRUNEFC_TIMING"
                           and msg.task_id == 0 else None)
            v.wait_heartbeat()
            v.wait_until(lambda: v.position() is not None, 60.0, "the plant's first state")
            v.arm()
            v.takeoff(1.0, timeout=60)
            t0 = wall.monotonic()
            first = len(timing)
            wall.sleep(seconds)
            window = timing[max(first - 1, 0):]
            st.stop()
        t_ns = np.load(arrivals)
    t_ns = t_ns[t_ns >= int(t0 * 1e9)] if t_ns.size else t_ns
    periods = np.diff(t_ns) / 1000.0
    out: dict[str, float] = {"rt_window_s": float(seconds)}
    if periods.size:
        jitter = np.abs(periods - 1000.0)
        out.update(rt_period_p50_us=float(np.percentile(periods, 50)),
                   rt_period_p99_us=float(np.percentile(periods, 99)),
                   rt_period_max_us=float(periods.max()),
                   rt_jitter_p50_us=float(np.percentile(jitter, 50)),
                   rt_jitter_p99_us=float(np.percentile(jitter, 99)),
                   rt_jitter_max_us=float(jitter.max()),
                   rt_ticks_per_s=float(periods.size / (periods.sum() * 1e-6)))
    if len(window) >= 2:
        runs = window[-1].runs - window[0].runs
        misses = window[-1].deadline_misses - window[0].deadline_misses
        out["rt_deadline_miss_rate"] = float(misses / runs) if runs else float("nan")
        out["rt_exec_p99_us"] = float(window[-1].exec_p99_us)
    return out


def bench(quick: bool = False) -> dict[str, float]:
    """The link figures (see the module docstring)."""
    out: dict[str, float] = {}
    out.update(lockstep_run(3.0 if quick else 10.0))
    out["pingpong_per_s"] = pingpong_rate(2.0 if quick else 5.0)
    out["pingpong_hil_set_per_s"] = hil_set_pingpong_rate(2.0 if quick else 5.0)
    out.update(realtime_jitter(5.0 if quick else 60.0))
    return out


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--pingpong-client":
        _bare_client(int(sys.argv[2]))
    elif len(sys.argv) == 3 and sys.argv[1] == "--hil-set-client":
        _hil_set_client(int(sys.argv[2]))
    else:
        import json
        print(json.dumps(bench(quick="--quick" in sys.argv), indent=2))
