"""The MAVLink lockstep transport of the scenario runner: real firmware and sim processes.

``prunefc sim`` (the plant behind its HIL server) and ``prunefc firmware`` run as
separate processes in lockstep, started, watched and stopped by the one
launcher, :class:`lab.launcher.Stack`; this module is the ground station.  Every
scheduled command is issued with the gcs library while the plant **holds** at
the command's tick (sim_bridge/hil.py "hold-at-event"): the firmware is then
waiting for the state of that tick, so a command it has acknowledged takes
effect exactly there, and the run is deterministic.

What is recorded, and where it comes from:

- plant ground truth every tick: the sim's own tlog of the HIL link
  (``--tlog``): ``PRUNEFC_HIL_STATE`` (position, velocity, arms),
  ``HIL_STATE_QUATERNION`` (attitude), ``PRUNEFC_HIL_TRUTH`` (the true external
  wrench) and the firmware's answers ``HIL_ACTUATOR_CONTROLS`` /
  ``PRUNEFC_HIL_ARM_CONTROLS``;
- the firmware's telemetry on the GCS side: ``PRUNEFC_ESO_STATE`` (raised to its
  fastest stream rate, 100 Hz), ``ATTITUDE_TARGET`` (attitude mode only),
  ``PRUNEFC_TIMING`` (deadline misses);
- setpoints and mode: the schedule the runner itself applied.

Differences from the in-process run, by construction: the firmware accepts an
arm command only once it has a plant state, so the commands scheduled at
t = 0 are issued at the hold of tick 1 (t = 1 ms; tick 0 is flown disarmed);
the ESO is sampled at 100 Hz, not every tick (``eso_valid`` marks the samples);
the attitude reference of the position loop is not on the wire, so
``pitch_recovery_s`` is not available; attitude targets are sent once per event
(not streamed), so the firmware's stream-lost failsafe ``FS_SP_TIMEOUT`` is
switched off for scenarios that use them; a hovering start arms with the force
flag (param2 = 21196).  :func:`inprocess_equivalent` runs the
in-process loop with exactly the MAVLink run's schedule, which a test compares
tick for tick.

A **mission scenario** (``mission = FILE``) has no schedule: at the hold of tick 1
the ground station uploads the file's items with the gcs library's mission
protocol, arms and sends ``MAV_CMD_MISSION_START``; the firmware then flies the
items itself in its MISSION mode until the scenario's duration.  The firmware's
``MISSION_ITEM_REACHED`` messages are recorded, each timed by the telemetry
sample (``LOCAL_POSITION_NED``, every 10 ms) that came just before it, and the
armed flag of every tick by the firmware's own ``HIL_ACTUATOR_CONTROLS`` in the
sim's tlog; :func:`mission_metrics` scores the flight from those and the plant's
truth.  It has no in-process twin (the vehicle logic lives in the firmware).
"""
from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from prunefc import hilcodec
from prunefc.airframe import Airframe
from prunefc.scenario import Scenario
from prunefc.wallclock import SYSTEM, WallClock

from . import loop
from .launcher import Stack, StackConfig, StackError
from .schedule import loop_schedule
from .sensing import SensingOptions
from .transport import TransportUnavailable

#: the commands scheduled at t = 0 are issued here (the firmware needs one plant state to arm)
FIRST_COMMAND_T = 0.001
#: fastest stream interval the firmware accepts (us)
STREAM_US = 10_000
#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces it (arming in the air)
FORCE_MAGIC = 21196
#: wall-clock limits
START_TIMEOUT_S = 30.0
RUN_TIMEOUT_S = 900.0
#: HIL_ACTUATOR_CONTROLS.mode bit of an armed vehicle (MAV_MODE_FLAG_SAFETY_ARMED)
SAFETY_ARMED = 128
#: the firmware's land detector (LND_HEIGHT, its ground speed): what "landed" means for a mission's end
LANDED_HEIGHT_M = 0.15
LANDED_SPEED_MS = 0.3
#: mission commands whose point the vehicle flies to and holds (their position error is scored)
_NAV_WAYPOINT, _NAV_LOITER_TIME, _NAV_LAND, _NAV_TAKEOFF = 16, 19, 21, 22
_LOCAL_NED = 1
_RELATIVE_FRAMES = (3, 6)


@dataclass
class MavTrajectory(loop.Trajectory):
    """A :class:`lab.loop.Trajectory` recorded over MAVLink, with the ESO sample mask."""

    eso_valid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    est_valid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: with the processor in the loop: the worst tick the firmware's PRUNEFC_TIMING reported (cycles)
    mcu_cycles_max_reported: int | None = None
    #: whether the firmware said it was armed, every tick (its HIL_ACTUATOR_CONTROLS mode flags)
    armed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: a mission scenario's record (:func:`mission_record`): items, points, reach times; None otherwise
    mission: dict | None = None


def command_plan(scn: Scenario, af: Airframe) -> list[tuple[float, list[tuple]]]:
    """The hold times and, at each, the loop-schedule entries to issue there (arm first).

    Entries are :func:`lab.schedule.loop_schedule`'s; those at t < 1 ms move to 1 ms.  A mission
    scenario has one hold, at 1 ms: upload its mission, arm, start it (the firmware flies the rest).
    """
    if scn.is_mission:
        # upload, arm, start: the firmware flies the items from here on (no schedule)
        t = FIRST_COMMAND_T
        return [(t, [(t, "mission_upload", (scn.mission,)), (t, "arm", (False,)), (t, "mission_start", ())])]
    # a hovering start arms in the air: ARM with param2 = 21196 (force), as PX4 has it
    plan: dict[float, list[tuple]] = {FIRST_COMMAND_T: [(FIRST_COMMAND_T, "arm", (bool(scn.initial_hover),))]}
    for t, kind, args in loop_schedule(scn, af):
        t = max(t, FIRST_COMMAND_T)
        plan.setdefault(t, []).append((t, kind, args))
    return sorted(plan.items())


def inprocess_equivalent(scn: Scenario, af: Airframe, controller: str, kernels: str, duration: float,
                         params=None, sensing=None, **loop_options) -> loop.Trajectory:
    """The in-process loop flying exactly what the MAVLink run flies (disarmed tick 0, commands at 1 ms).

    Setpoints go through float32 as they do on the wire.  ``loop_options`` go to
    :func:`lab.loop.run` (e.g. ``plant``: a plant of another airframe than the
    controller's, for model-error studies).
    """
    if scn.is_mission:
        raise ValueError(f"{scn.name} flies a mission: the firmware's mission logic has no in-process twin")
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    sched = []
    for _, entries in command_plan(scn, af):
        for t, kind, args in entries:
            if kind == "position":
                args = tuple(f32(a) for a in args)
            elif kind == "attitude":
                args = attitude_as_received(af, *args)
            sched.append((t, kind, args))
    contacts = [(c.t_start, c.t_end, c.force_body, c.point_body) for c in scn.contacts]
    return loop.run(af, duration, controller=controller, kernels=kernels, schedule=sched,
                    wind=(scn.wind_steady_ned, scn.wind_w20), contacts=contacts, seed=scn.seed, params=params,
                    initial_position=scn.initial_position_ned, on_ground=not scn.initial_hover, armed=False,
                    **_sensing(sensing).loop_options(scn), **loop_options)


def as_carried(traj: loop.Trajectory) -> MavTrajectory:
    """What the MAVLink run records of an in-process trajectory: the same numbers as :func:`_from_logs` gets.

    The plant's state, the true wrench and the arm commands cross the HIL link as float32 (the attitude as a
    float32 quaternion, turned into Euler angles on arrival); the ESO and the estimate arrive as telemetry
    every ``STREAM_US`` (the ticks at multiples of 10 ms, sample-and-hold between ESO samples); the
    rotor speeds are not on the link.  Metrics computed on this view equal the MAVLink run's to the bit.
    """
    from sim_bridge.plant import euler_from_quaternion
    f32 = lambda a: np.asarray(a, dtype=np.float32).astype(float)  # noqa: E731
    n = len(traj.time)
    valid = np.arange(n) % (STREAM_US // 1000) == 0
    eso = np.where(valid[:, None], f32(traj.eso_z3), 0.0)
    eso = eso[np.maximum.accumulate(np.where(valid, np.arange(n), 0))]
    nan3 = np.full((n, 3), np.nan)
    est_pos, est_vel, est_euler = nan3.copy(), nan3.copy(), nan3.copy()
    for dst, src in ((est_pos, traj.est_position), (est_vel, traj.est_velocity), (est_euler, traj.est_euler)):
        if src is not None:
            dst[valid] = f32(src[valid])
    euler = np.array([euler_from_quaternion(q) for q in f32(traj.quaternion)]) if n else np.zeros((0, 3))
    return MavTrajectory(
        # the tick clock exactly as _from_logs builds it
        time=np.arange(n) * 0.001, position=f32(traj.position), velocity=f32(traj.velocity), euler=euler,
        rotor_speed=np.full((n, 4), np.nan), rotor_cmd=traj.rotor_cmd.copy(), est_position=est_pos,
        est_velocity=est_vel, est_euler=est_euler, arm_lengths=f32(traj.arm_lengths),
        fold_angles=f32(traj.fold_angles), arm_length_cmd=f32(traj.arm_length_cmd), fold_cmd=f32(traj.fold_cmd),
        eso_z3=eso, dist_force=f32(traj.dist_force), dist_moment=f32(traj.dist_moment),
        setpoint=traj.setpoint.copy(), att_ref=traj.att_ref.copy(), mode=traj.mode.copy(),
        flags=np.zeros(n, dtype=np.int32), controller=traj.controller, kernels=traj.kernels, eso_valid=valid,
        est_valid=valid & ~np.isnan(est_pos[:, 0]), state_source=traj.state_source, events=list(traj.events))


def _sensing(sensing: SensingOptions | None) -> SensingOptions:
    return sensing if sensing is not None else SensingOptions()


def thrust_fraction(af: Airframe, thrust_n: float) -> float:
    """SET_ATTITUDE_TARGET thrust: newtons as a fraction of four rotors at ``speed_max``."""
    return thrust_n / (4.0 * af.kf * af.speed_max ** 2)


def attitude_as_received(af: Airframe, roll: float, pitch: float, yaw: float, thrust_n: float) -> tuple:
    """The attitude target the firmware applies after the wire: float32 quaternion and thrust, back to Euler."""
    from prunefc.attitude import euler_from_quaternion, quaternion_from_euler
    q = [float(v) for v in np.float32(quaternion_from_euler(roll, pitch, yaw))]
    n = math.sqrt(sum(v * v for v in q))
    r, p, y = euler_from_quaternion([v / n for v in q])
    return (r, p, y, float(np.float32(thrust_fraction(af, thrust_n))) * 4.0 * af.kf * af.speed_max ** 2)


def run(scn: Scenario, af: Airframe, controller: str, kernels: str, duration: float, params=None,
        keep_dir: str | None = None, wall: WallClock = SYSTEM, sensing=None):
    """Fly ``scn`` through the processes; returns ``(trajectory, wall_s, deadline_misses, notes)``.

    ``keep_dir``: copy the run's folder there (the sim's tlog, both processes' logs, the parameter store).
    """
    plan = command_plan(scn, af)
    sensing = _sensing(sensing)
    work = Path(tempfile.mkdtemp(prefix="prunefc-mav-"))
    try:
        telemetry, elapsed, notes = _fly(scn, af, controller, kernels, duration, params, plan, work, wall, sensing)
        traj = _from_logs(work / "sim.tlog", telemetry, scn, af, plan, duration, controller, kernels)
        traj.state_source = sensing.state_source
        if scn.is_mission:
            traj.mission = mission_record(scn, traj, telemetry)
    finally:
        if keep_dir:
            shutil.copytree(work, keep_dir, dirs_exist_ok=True)
        shutil.rmtree(work, ignore_errors=True)
    misses = max((t.deadline_misses for t in telemetry["timing"] if t.task_id == 0), default=0)
    _mcu_reported(traj, telemetry["timing"], kernels)
    return traj, elapsed, int(misses), notes


def _mcu_reported(traj: "MavTrajectory", timing: list, kernels: str) -> None:
    """The processor in the loop's worst tick as the firmware reported it (PRUNEFC_TIMING task ``mcu``, its
    windows' maxima in microseconds of the target's clock, back to cycles: exact, a float32 microsecond
    figure of a tick under 2^24 cycles rounds back to its integer)."""
    reports = [t for t in timing if str(t.task_name).rstrip("\0") == "mcu"]
    if not reports or not kernels.startswith("mcu:"):
        return
    from .mcu.targets import load_target
    target = load_target(kernels.split(":", 1)[1])
    traj.mcu_cycles_max_reported = int(round(max(t.exec_max_us for t in reports) * target.clock_hz / 1e6))
    traj.mcu_budget_cycles = int(target.budget_cycles)


def _fly(scn: Scenario, af: Airframe, controller: str, kernels: str, duration: float, params, plan,
         work: Path, wall: WallClock, sensing) -> tuple[dict[str, list], float, list[str]]:
    """Start the processes, issue ``plan`` at its holds, wait for the sim's end; the GCS telemetry, wall s, notes."""
    from gcs.client import GcsError, Vehicle
    from gcs.sim import SimControl

    m = _mavlink()
    sim_args = ["--world", scn.source, "--seed", str(scn.seed), "--duration", f"{duration:.6f}",
                "--watchdog", "30"]
    if sensing.noise_scale is not None:
        sim_args += ["--sensor-noise-scale", repr(float(sensing.noise_scale))]
    for t, _ in plan:
        sim_args += ["--hold-at", f"{t:.6f}"]
    telemetry: dict[str, list] = {"eso": [], "att": [], "timing": [], "lpos": [], "attitude": [], "reached": [],
                                  "landed_state": [], "heartbeat_armed": []}
    notes: list[str] = []
    v = sc = stack = None
    t0 = wall.perf_counter()
    try:
        # the ground station binds first, on a port of its own choosing (no free-port race), and the
        # firmware's API link sends there; the sim binds port 0 too and names its ports in its ready line
        v = Vehicle("udpin:127.0.0.1:0", timeout=START_TIMEOUT_S)
        v.add_listener(lambda msg: _capture(msg, telemetry))
        station_port = v.conn.port.getsockname()[1]
        stack = Stack(StackConfig(
            lockstep=True, gcs_remote="none", api_remote=f"127.0.0.1:{station_port}",
            param_file=str(work / "params.txt"), sim_tlog=str(work / "sim.tlog"), sim_args=sim_args,
            fw_args=["--controller", controller, "--kernels", kernels, "--state-source", sensing.state_source],
            log_dir=str(work), quiet=True))
        stack.start(timeout=START_TIMEOUT_S)
        sc = SimControl(*stack.control_addr, timeout=START_TIMEOUT_S)
        v.wait_heartbeat(START_TIMEOUT_S)
        first = True
        for t_hold, entries in plan:
            sc.wait_held(t_hold, timeout=RUN_TIMEOUT_S)
            if first:
                first = False
                for msg_id in (m.MAVLINK_MSG_ID_PRUNEFC_ESO_STATE, m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
                               m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, m.MAVLINK_MSG_ID_ATTITUDE):
                    v.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, STREAM_US)
                for name, value in (params or {}).items():
                    v.param_set(name, value)
                if any(kind == "attitude" for _, es in plan for _, kind, _ in es):
                    # the schedule sends each attitude target once (as the in-process loop does),
                    # not as a stream: the firmware's stream-lost failsafe would end attitude mode
                    v.param_set("FS_SP_TIMEOUT", 0.0)
                    notes.append("FS_SP_TIMEOUT = 0: attitude targets are sent once per event, not streamed")
            for _, kind, args in entries:
                try:
                    _issue(v, m, af, kind, args)
                except GcsError as exc:
                    if kind == "arm" and "not on the ground" in str(exc):
                        raise TransportUnavailable(
                            f"{scn.name} starts in the air and this firmware refuses to arm in the air "
                            f"even when forced ({exc}); run it with --inprocess") from None
                    notes.append(f"t={t_hold:g} s {kind} {args} refused: {exc}")
            sc.resume()
        if stack.sim.wait(timeout=RUN_TIMEOUT_S) != 0:
            raise RuntimeError(f"sim exited with {stack.sim.returncode}: {stack.log_tail('sim')}")
        elapsed = wall.perf_counter() - t0
        wall.sleep(0.05)   # the last telemetry datagrams
        if scn.is_mission:
            telemetry["heartbeat_armed"].append(bool(v.armed))
    except (StackError, GcsError, subprocess.TimeoutExpired) as exc:
        logs = "" if stack is None else (f"\n--- sim:\n{stack.log_tail('sim')}\n"
                                         f"--- firmware:\n{stack.log_tail('firmware')}")
        raise RuntimeError(f"MAVLink run of {scn.name} failed: {exc}{logs}") from exc
    finally:
        for h in (v, sc):
            if h is not None:
                h.close()
        if stack is not None:
            stack.stop()
    return telemetry, elapsed, notes


def _mavlink():
    from prunefc.dialect import mavlink
    return mavlink()


def _capture(msg, telemetry: dict) -> None:
    t = msg.get_type()
    if t == "PRUNEFC_ESO_STATE":
        telemetry["eso"].append((int(msg.time_usec), list(msg.z3)))
    elif t == "ATTITUDE_TARGET":
        telemetry["att"].append((int(msg.time_boot_ms), list(msg.q)))
    elif t == "PRUNEFC_TIMING":
        telemetry["timing"].append(msg)
    elif t == "LOCAL_POSITION_NED":
        telemetry["lpos"].append((int(msg.time_boot_ms), (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)))
    elif t == "ATTITUDE":
        telemetry["attitude"].append((int(msg.time_boot_ms), (msg.roll, msg.pitch, msg.yaw)))
    elif t == "MISSION_ITEM_REACHED":
        # no time in the message: the telemetry sample just before it (the firmware sends both in tick order)
        last = telemetry["lpos"][-1][0] if telemetry["lpos"] else 0
        telemetry["reached"].append((last, int(msg.seq)))
    elif t == "EXTENDED_SYS_STATE":
        telemetry["landed_state"].append(int(msg.landed_state))


def _issue(v, m, af: Airframe, kind: str, args: tuple) -> None:
    """One schedule entry as the GCS sends it; returns once the firmware has processed it."""
    from gcs.client import GcsError, quaternion_from_euler
    if kind == "arm":
        if args and args[0]:
            v.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_MAGIC)
        else:
            v.arm()
        return
    since = v.wall.monotonic()
    if kind == "position":
        x, y, z, yaw = args
        v.send(m.MAVLink_set_position_target_local_ned_message(
            v.time_boot_ms, v.target_system, v.target_component, m.MAV_FRAME_LOCAL_NED, 0b0000100111111000,
            x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0))
        _confirm(v, m, m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, "POSITION_TARGET_LOCAL_NED",
                 lambda pt: (pt.x, pt.y, pt.z) == tuple(float(np.float32(a)) for a in (x, y, z)), since)
        return
    if kind == "attitude":
        roll, pitch, yaw, thrust_n = args
        frac = thrust_fraction(af, thrust_n)
        v.send(m.MAVLink_set_attitude_target_message(v.time_boot_ms, v.target_system, v.target_component,
                                                     0b00000111, quaternion_from_euler(roll, pitch, yaw),
                                                     0, 0, 0, frac))
        _confirm(v, m, m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, "ATTITUDE_TARGET",
                 lambda at: abs(at.thrust - np.float32(frac)) < 1e-6, since)
        return
    if kind == "deform":
        arm, length, fold = args
        v.deform(0 if arm is None else arm + 1, length, math.degrees(fold))
        return
    if kind == "mission_upload":
        from gcs.plan import read_mission
        v.mission_upload(read_mission(args[0]))
        return
    if kind == "mission_start":
        v.mission_start()
        return
    raise GcsError(f"schedule entry {kind} cannot be sent over MAVLink")


def _confirm(v, m, request_id: int, mtype: str, ok, since: float) -> None:
    """Setpoints have no ACK: a request acknowledged after them proves they were processed in order;
    the requested message (sent at once, also while the plant holds) shows the value in force.
    A setpoint not in force is reported with what the vehicle said since ``since`` (its refusal)."""
    from gcs.client import GcsError
    with v._cond:
        v.latest.pop(mtype, None)
    v.command(m.MAV_CMD_REQUEST_MESSAGE, request_id)
    msg = v.wait_until(lambda: v.latest.get(mtype), 5.0, mtype)
    if not ok(msg):
        said = "; ".join(v.statustexts_since(since)) or "no STATUSTEXT"
        raise GcsError(f"setpoint not in force after it was sent ({said}): {msg}")


def _from_logs(tlog_path: Path, telemetry: dict, scn: Scenario, af: Airframe, plan, duration: float,
               controller: str, kernels: str) -> MavTrajectory:
    """Per-tick arrays from the sim's HIL tlog, the GCS telemetry and the applied schedule."""
    from prunefc.tlog import read_tlog
    from sim_bridge.plant import euler_from_quaternion
    n = int(round(duration / 0.001))
    nan = lambda *s: np.full((n,) + s, np.nan)  # noqa: E731
    pos, vel, euler, rotor_cmd = nan(3), nan(3), nan(3), nan(4)
    lengths, folds, len_cmd, fold_cmd = nan(4), nan(4), nan(4), nan(4)
    dforce, dmoment = nan(3), nan(3)
    armed = np.zeros(n, dtype=bool)
    for _, msg in read_tlog(tlog_path):
        t = msg.get_type()
        k = int(getattr(msg, "time_usec", -1)) // 1000
        if not 0 <= k < n:
            continue
        if t == "PRUNEFC_HIL_STATE":
            pos[k], vel[k], lengths[k], folds[k] = msg.position_ned, msg.velocity_ned, msg.length, msg.fold
        elif t == "HIL_STATE_QUATERNION":
            euler[k] = euler_from_quaternion(np.array(msg.attitude_quaternion, dtype=float))
        elif t == "PRUNEFC_HIL_TRUTH":
            dforce[k], dmoment[k] = msg.force_ned, msg.moment_body
        elif t == "HIL_ACTUATOR_CONTROLS":
            rotor_cmd[k] = hilcodec.decode_rotor_controls(np.array(msg.controls[:4], dtype=np.float32), af.speed_max)
            armed[k] = bool(int(msg.mode) & SAFETY_ARMED)
        elif t == "PRUNEFC_HIL_ARM_CONTROLS":
            len_cmd[k], fold_cmd[k] = msg.length, msg.fold
    missing = int(np.isnan(pos[:, 0]).sum())
    if missing:
        raise RuntimeError(f"sim tlog lacks the state of {missing} of {n} ticks")
    eso = np.zeros((n, 6))
    valid = np.zeros(n, dtype=bool)
    for t_us, z3 in telemetry["eso"]:
        k = t_us // 1000
        if 0 <= k < n:
            eso[k], valid[k] = z3, True
    # sample-and-hold between ESO samples, for plots
    idx = np.maximum.accumulate(np.where(valid, np.arange(n), 0))
    eso = eso[idx]
    setpoint, mode = np.zeros((n, 4)), np.zeros(n, dtype=np.int8)
    setpoint[:, :3] = scn.initial_position_ned
    for t_hold, entries in plan:
        k = int(round(t_hold * 1000))
        for _, kind, args in entries:
            if kind == "position":
                setpoint[k:] = [float(np.float32(a)) for a in args]
                mode[k:] = 0
            elif kind == "attitude":
                setpoint[k:] = args
                mode[k:] = 1
    att_ref = np.full((n, 3), np.nan)
    for t_ms, q in telemetry["att"]:
        k = t_ms
        if 0 <= k < n:
            att_ref[k] = euler_from_quaternion(np.array(q, dtype=float))
    # what the firmware believed, at the ticks its telemetry reported it (position and attitude both)
    est_pos, est_vel, est_euler = nan(3), nan(3), nan(3)
    for t_ms, p, v in telemetry["lpos"]:
        if 0 <= t_ms < n:
            est_pos[t_ms], est_vel[t_ms] = p, v
    for t_ms, e in telemetry["attitude"]:
        if 0 <= t_ms < n:
            est_euler[t_ms] = e
    est_valid = ~(np.isnan(est_pos[:, 0]) | np.isnan(est_euler[:, 0]))
    return MavTrajectory(
        time=np.arange(n) * 0.001, position=pos, velocity=vel, euler=euler, rotor_speed=np.full((n, 4), np.nan),
        rotor_cmd=rotor_cmd, est_position=est_pos, est_velocity=est_vel, est_euler=est_euler, arm_lengths=lengths, fold_angles=folds, arm_length_cmd=len_cmd, fold_cmd=fold_cmd,
        eso_z3=eso, dist_force=dforce, dist_moment=dmoment, setpoint=setpoint, att_ref=att_ref, mode=mode,
        flags=np.zeros(n, dtype=np.int32), controller=controller, kernels=kernels, eso_valid=valid,
        est_valid=est_valid, armed=armed)


# ---------------------------------------------------------------- missions
def mission_points(scn: Scenario, items) -> list[tuple[float, float, float] | None]:
    """Each item's point in the plant's local NED frame (None: no point, or "here" as x = y = 0 says).

    Global points go through the fixed home of :mod:`prunefc.geodesy` (the firmware's origin, the
    plant's (0, 0, 0)); a relative altitude is above the start, where the firmware takes home at arming.
    """
    from prunefc.geodesy import HOME_ALT_M, ned_from_geodetic
    out: list[tuple[float, float, float] | None] = []
    z0 = scn.initial_position_ned[2]
    for w in items:
        if w.command not in (_NAV_WAYPOINT, _NAV_LOITER_TIME, _NAV_LAND, _NAV_TAKEOFF) or \
                (w.frame != _LOCAL_NED and w.x == 0 and w.y == 0):
            out.append(None)
            continue
        if w.frame == _LOCAL_NED:
            out.append((float(w.x), float(w.y), float(w.z)))
            continue
        n, e, _ = ned_from_geodetic(w.x, w.y, HOME_ALT_M)
        down = z0 - w.z if w.frame in _RELATIVE_FRAMES else HOME_ALT_M - w.z
        out.append((n, e, down))
    return out


def mission_record(scn: Scenario, traj: MavTrajectory, telemetry: dict) -> dict:
    """What a mission flight did, item by item: the file, every item's point (local NED), when the firmware
    said it was reached and the true position error there; and the end state (armed, landed)."""
    from gcs.plan import read_mission
    items = read_mission(scn.mission)
    points = mission_points(scn, items)
    n = len(traj.time)
    reached: dict[int, int] = {}
    for t_ms, seq in telemetry["reached"]:
        reached.setdefault(seq, min(max(t_ms, 0), n - 1))      # the first report of each item
    rows = []
    k_prev = int(round(FIRST_COMMAND_T * 1000))
    for w, p in zip(items, points):
        k = reached.get(w.seq)
        err = closest = None
        # the points flown to and held are scored where the firmware said it reached them (within the
        # acceptance radius by its estimate, so that bounds the error) and by the closest the vehicle came
        # on the way; a takeoff is done at 90 % of its height and a landing is judged where it ends
        if k is not None and p is not None and w.command in (_NAV_WAYPOINT, _NAV_LOITER_TIME):
            d = np.linalg.norm(traj.position[k_prev:k + 1] - np.asarray(p), axis=1)
            err, closest = float(d[-1]), float(d.min())
        rows.append({"seq": w.seq, "command": w.command, "point_ned": None if p is None else [float(v) for v in p],
                     "reached_t_s": None if k is None else round(k * 0.001, 6), "error_m": err,
                     "closest_m": closest})
        k_prev = k if k is not None else k_prev
    landed_states = telemetry["landed_state"]
    return {"file": str(scn.mission), "items": rows, "start_t_s": FIRST_COMMAND_T,
            "ground_z": float(scn.initial_position_ned[2]),
            "landed_state": landed_states[-1] if landed_states else None,
            "heartbeat_armed": telemetry["heartbeat_armed"][-1] if telemetry["heartbeat_armed"] else None}


def mission_metrics(traj) -> dict[str, float | None]:
    """The metrics of a mission flight (:data:`prunefc.scenario.MISSION_METRICS`); empty for another run.

    - ``mission_items``, ``mission_items_reached``: the items, and those the firmware reported reached
      (``MISSION_ITEM_REACHED``), in order from the first;
    - ``mission_time_s``: from the mission start to the disarm after its landing (a mission without a
      landing: to its last item); None when it did not get there;
    - ``mission_wp_err_max_m``: the largest distance of the true position from a waypoint's (or loiter's)
      point at the tick the firmware reported it reached;
    - ``mission_land_err_m``: horizontal distance of the final true position from where the landing was
      to be (the land item's point, or the last point flown to before it);
    - ``mission_landed``: 1 when the run ends on the ground (within ``LND_HEIGHT`` of the ground it started on,
      slower than 0.3 m/s) and the firmware's last EXTENDED_SYS_STATE says ON_GROUND, else 0;
    - ``mission_disarmed``: 1 when the firmware ends disarmed (its last actuator frame and HEARTBEAT), else 0.
    """
    rec = getattr(traj, "mission", None)
    if not rec:
        return {}
    rows = rec["items"]
    in_order = 0
    for r in rows:
        if r["reached_t_s"] is None:
            break
        in_order += 1
    t = traj.time
    armed = traj.armed
    land_seq = next((r["seq"] for r in rows if r["command"] == _NAV_LAND), None)
    t_done = None
    if in_order == len(rows) and rows:
        t_last = max(r["reached_t_s"] for r in rows)
        if land_seq is None:
            t_done = t_last
        else:
            after = np.flatnonzero((t >= t_last - 1e-9) & ~armed)
            t_done = float(t[after[0]]) if len(after) else None
    errs = [r["error_m"] for r in rows if r["error_m"] is not None]
    land_err = None
    if land_seq is not None:
        target = rows[land_seq]["point_ned"] or next(
            (r["point_ned"] for r in reversed(rows[:land_seq]) if r["point_ned"] is not None), None)
        if target is not None:
            land_err = float(math.hypot(traj.position[-1][0] - target[0], traj.position[-1][1] - target[1]))
    z0 = rec["ground_z"]
    on_ground = abs(float(traj.position[-1][2]) - z0) <= LANDED_HEIGHT_M and \
        float(np.linalg.norm(traj.velocity[-1])) < LANDED_SPEED_MS
    landed = on_ground and rec.get("landed_state") == 1        # MAV_LANDED_STATE_ON_GROUND
    disarmed = len(armed) > 0 and not bool(armed[-1]) and rec.get("heartbeat_armed") is False
    return {"mission_items": float(len(rows)), "mission_items_reached": float(in_order),
            "mission_time_s": None if t_done is None else t_done - rec["start_t_s"],
            "mission_wp_err_max_m": max(errs) if errs else None, "mission_land_err_m": land_err,
            "mission_landed": float(landed), "mission_disarmed": float(disarmed)}
