"""Host figures of the firmware process for ``prunefc bench``: its own work per control tick.

The firmware runs in this process with its HIL link on one end of a
``socketpair``; the other end feeds it pre-packed plant states (a hover
at 2 m, the vehicle armed) and swallows its actuator frames, so the figure is
the firmware's work alone: scanning the state frames, the control task
(measurement -> ``FlightCore.tick`` -> actuator frames), the socket write, the
telemetry and heartbeat tasks, and the scheduler's accounting -- without the
plant, the loopback TCP and the other process's scheduling that the
two-process lockstep figure (``lab.link_bench``) includes.

Keys: ``fw_tick_us`` (wall time per tick, all of the above),
``fw_control_task_p50_us`` / ``_p99_us`` / ``_max_us`` (the scheduler's own
accounting of the control task), ``fw_telemetry_task_p50_us``,
``fw_ticks_per_s`` (1e6 / fw_tick_us), ``fw_telemetry_cpu_frac`` (the telemetry task's
time over the firmware's whole time in the window, the bench's own socket calls left out:
its share of the firmware's CPU at the configured stream rates, the streams sent to a real
UDP socket). Measured here rather than against the real sim, where the sim woken by the
actuator frames preempts the firmware on their shared CPU and its tick lands in the
clock of whatever task runs next.
"""
from __future__ import annotations

import socket
from typing import Callable

from prunefc.dialect import mavlink
from prunefc.wallclock import SYSTEM, WallClock


def _state_frames(mav, m, t_usec: int, z: float) -> bytes:
    out = m.MAVLink_hil_state_quaternion_message(t_usec, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)
    out += m.MAVLink_prunefc_hil_state_message(t_usec, [0.0, 0.0, z], [0.0, 0.0, 0.0], [0.2] * 4,
                                               [0.0] * 4).pack(mav)
    out += m.MAVLink_prunefc_hil_truth_message(t_usec, [0.0] * 3, [0.0] * 3).pack(mav)
    out += m.MAVLink_hil_sensor_message(t_usec, 0, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1013, 0, 0, 20, 0x1FFF,
                                        0).pack(mav)
    # the encoders close the sim's step: the firmware's control tick runs on this frame (estimated state)
    out += m.MAVLink_prunefc_hil_encoders_message(t_usec, [0.2] * 4, [0.0] * 4).pack(mav)
    return out


def measure(ticks: int = 5000, controller: str = "adrc", wall: WallClock = SYSTEM,
            between: Callable[[], object] | None = None, chunks: int = 10) -> dict[str, float]:
    """Run ``ticks`` lockstep ticks of the firmware against pre-packed states; return the figures.

    ``between`` (if given) is called ``chunks`` times, evenly through the run, outside the firmware's
    time: a reference measured there sees the same machine as the firmware's figures."""
    from .app import Firmware, FirmwareConfig
    from .scheduler import TaskStats

    m = mavlink()
    # the telemetry goes somewhere real: a bound UDP socket nobody reads (the kernel drops what overflows it),
    # so each send costs what it costs with a ground station listening
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    fw = Firmware(FirmwareConfig(gcs_port=0, api_port=0, gcs_remote=sink.getsockname(),
                                 api_remote=sink.getsockname(), quiet=True, controller=controller))
    # the control task's record spans the whole run (its default window is the last 2048 runs), so that
    # its median and a reference sampled through the run (``between``) cover the same stretch of time
    fw.t_control.stats = TaskStats(window=ticks)
    plant_end, fw_end = socket.socketpair()
    fw_end.setblocking(False)
    plant_end.setblocking(False)
    fw.hil.sock = fw_end
    mav = m.MAVLink(None, srcSystem=1, srcComponent=25)
    frames = [_state_frames(mav, m, 1000 * k, 0.0 if k < 10 else -2.0) for k in range(ticks)]
    try:
        # first state on the ground (arming needs it), then hovering at 2 m
        plant_end.send(frames[0])
        fw._poll_hil(0)
        fw._on_hil_messages()
        fw.vehicle.arm()
        tel_runs_before = fw.t_telemetry.stats.runs
        harness = 0.0           # the bench's own socket calls (the plant's end), left out of the firmware's time
        aside = 0.0             # the time given to ``between``, left out of every figure
        clock = wall.perf_counter
        start = clock()
        every = max(1, (ticks - 1) // chunks) if between is not None else 0
        for k in range(1, ticks):
            if every and k % every == 0:
                b0 = clock()
                between()
                aside += clock() - b0
            h0 = clock()
            plant_end.send(frames[k])
            h1 = clock()
            fw._poll_hil(0)
            fw._on_hil_messages()
            fw._wall_fallback()
            h2 = clock()
            try:
                plant_end.recv(65536)
            except BlockingIOError:
                pass
            harness += (h1 - h0) + (clock() - h2)
        elapsed = clock() - start
        ctl = fw.scheduler.summary(fw.t_control)
        tel = fw.scheduler.summary(fw.t_telemetry)
        runs = fw.t_telemetry.stats.runs - tel_runs_before
        tel_total_us = float(fw.t_telemetry.stats.recent_exec_us()[-runs:].sum()) if runs else 0.0
    finally:
        fw.close()
        plant_end.close()
        sink.close()
    tick_us = 1e6 * (elapsed - aside) / (ticks - 1)
    fw_us = 1e6 * (elapsed - aside - harness)
    return {"fw_tick_us": tick_us, "fw_ticks_per_s": 1e6 / tick_us,
            "fw_control_task_p50_us": ctl.exec_p50_us, "fw_control_task_p99_us": ctl.exec_p99_us,
            "fw_control_task_max_us": ctl.exec_max_us, "fw_telemetry_task_p50_us": tel.exec_p50_us,
            "fw_telemetry_cpu_frac": tel_total_us / fw_us if fw_us > 0 else float("nan")}


def bench(quick: bool = False) -> dict[str, float]:
    """``prunefc bench`` provider."""
    return measure(2000 if quick else 20000)
