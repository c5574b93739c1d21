"""The in-process closed loop: FlightCore and Plant in one process, no sockets.

One tick is exactly what the MAVLink lockstep path does (docs/architecture.md):

    plant at t_k -> sensor models -> the HIL sensor frames' fields (packed and
    unpacked as on the wire) -> the firmware's drivers -> core.estimate
    -> hilcodec.measurement_from_plant(estimate) -> core.tick
    -> hilcodec.rotor_controls / rotor_commands, arm_commands
    -> plant.step -> t_k+1

(with ``state_source="truth"`` the plant's state goes to ``core.tick`` instead
of the estimate), so the firmware sees the same float32 numbers and the plant
the same commands as over the HIL link; tests check the trajectories agree.

Scheduled events (setpoints, deform commands, arm/disarm, wind, contact,
parameters) are applied before the tick at their time.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from prunefc import hilcodec
from prunefc.attitude import euler_from_quaternion

STATE_SOURCES = ("estimated", "truth")
EVENT_KINDS = ("arm", "disarm", "position", "attitude", "deform", "wind", "contact", "param")


@dataclass(frozen=True)
class Event:
    """One scheduled action at time ``t`` (s).

    ``kind`` and ``args``:
    ``arm`` / ``disarm`` (); ``position`` (x, y, z, yaw) NED; ``attitude``
    (roll, pitch, yaw, thrust_n); ``deform`` (arm_index_or_None, length_m,
    fold_rad); ``wind`` (steady_ned(3), w20); ``contact`` (t_end, force_body(3),
    point_body(3)) starting at ``t``; ``param`` (name, value).
    """

    t: float
    kind: str
    args: tuple = ()

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {self.kind!r} (known: {', '.join(EVENT_KINDS)})")


@dataclass
class Trajectory:
    """Recorded run, one row per tick (state at t_k and the commands computed from it)."""

    time: np.ndarray            # s
    position: np.ndarray        # (N, 3) NED m
    velocity: np.ndarray        # (N, 3) NED m/s
    euler: np.ndarray           # (N, 3) roll, pitch, yaw rad
    rotor_speed: np.ndarray     # (N, 4) actual rad/s
    rotor_cmd: np.ndarray       # (N, 4) commanded rad/s (as decoded by the plant)
    arm_lengths: np.ndarray     # (N, 4) measured m
    fold_angles: np.ndarray     # (N, 4) measured rad
    arm_length_cmd: np.ndarray  # (N, 4)
    fold_cmd: np.ndarray        # (N, 4)
    eso_z3: np.ndarray          # (N, 6) ESO disturbance estimates x, y, z, roll, pitch, yaw
    dist_force: np.ndarray      # (N, 3) true external force NED N
    dist_moment: np.ndarray     # (N, 3) true external moment body N m
    setpoint: np.ndarray        # (N, 4) active setpoint ([x, y, z, yaw] or [roll, pitch, yaw, T])
    att_ref: np.ndarray         # (N, 3) attitude reference the inner loop was given (roll, pitch, yaw)
    mode: np.ndarray            # (N,) 0 position, 1 attitude
    flags: np.ndarray           # (N,) FlightCore output flags
    events: list = field(default_factory=list)     # (t, kind, args, result) as applied
    # what the controller flew on (the estimate, or the float32 truth): (N, 3) NED m, m/s, rad
    est_position: np.ndarray | None = None
    est_velocity: np.ndarray | None = None
    est_euler: np.ndarray | None = None
    controller: str = "adrc"
    kernels: str = "float32"
    state_source: str = "estimated"
    est_status: np.ndarray | None = None   # (N,) estimator status bits (None on the truth source)
    # processor in the loop (kernels mcu:TARGET): cycles of every tick on the target's clock
    # (estimator + controller) and the cycles of one control period; None on the host builds
    mcu_cycles: np.ndarray | None = None
    mcu_estimator_cycles: np.ndarray | None = None    # (N,) the estimator's share of mcu_cycles
    mcu_budget_cycles: int | None = None
    quaternion: np.ndarray | None = None   # (N, 4) the plant's attitude quaternion (w, x, y, z)

    def final_position_error(self, target: Sequence[float]) -> float:
        """Euclidean distance of the last recorded position from ``target`` (m)."""
        return float(np.linalg.norm(self.position[-1] - np.asarray(target, float)))

    def max_deviation(self, target: Sequence[float], t_from: float) -> float:
        """Largest distance from ``target`` at or after ``t_from`` (m)."""
        m = self.time >= t_from - 1e-9
        return float(np.max(np.linalg.norm(self.position[m] - np.asarray(target, float), axis=1)))

    def max_tilt_deg(self, t_from: float = 0.0) -> float:
        """Largest |roll| or |pitch| at or after ``t_from`` (deg)."""
        m = self.time >= t_from - 1e-9
        return float(np.degrees(np.max(np.abs(self.euler[m, :2]))))


def _normalise_schedule(schedule: Iterable[Any] | None) -> list[Event]:
    events = []
    for e in schedule or ():
        if isinstance(e, Event):
            events.append(e)
        elif isinstance(e, dict):
            events.append(Event(float(e["t"]), str(e["kind"]), tuple(e.get("args", ()))))
        else:
            t, kind, *args = e
            if len(args) == 1 and isinstance(args[0], (tuple, list)):
                args = tuple(args[0])
            events.append(Event(float(t), str(kind), tuple(args)))
    events.sort(key=lambda ev: ev.t)    # stable: same-time events keep their order
    return events


def apply_event(core, plant, ev: Event):
    """Apply one event to the core (commands) or the plant (world); returns the core's answer."""
    k, a = ev.kind, ev.args
    if k == "arm":
        core.arm()
        return True
    if k == "disarm":
        core.disarm()
        return True
    if k == "position":
        return core.set_position_target(*a)
    if k == "attitude":
        return core.set_attitude_target(*a)
    if k == "deform":
        return core.set_deform(*a)
    if k == "param":
        return core.set_param(*a)
    if k == "wind":
        steady, w20 = a
        plant.set_wind(steady_ned=steady, w20=w20)
        return True
    if k == "contact":
        t_end, force, point = a
        plant.add_contact(ev.t, t_end, force, point)
        return True
    raise ValueError(k)


def load_kernel_backend(kernels: str) -> None:
    """Register the lab's kernel backend a kernels name needs before a FlightCore is built:
    ``mcu:TARGET`` -> :mod:`lab.mcu.pil` (the firmware cannot import it: layers)."""
    if isinstance(kernels, str) and kernels.startswith("mcu:"):
        from .mcu import pil  # noqa: F401 - registers the "mcu" prefix with firmware_py.kernel_backends


def run(airframe, duration_s: float, controller: str = "adrc", kernels: str = "float32",
        schedule: Iterable[Any] | None = None, wind: tuple | None = None, contacts: Iterable[tuple] = (),
        seed: int = 0, record: bool = True, params=None, initial_position: Sequence[float] = (0.0, 0.0, 0.0),
        on_ground: bool = True, plant_backend: str = "c", core=None, plant=None,
        armed: bool = True, state_source: str = "estimated", sensors: dict | None = None,
        sensor_noise_scale: float | None = None, sensor_suite=None) -> Trajectory | None:
    """Fly ``duration_s`` seconds in process and return the recorded :class:`Trajectory`.

    ``wind = (steady_ned, w20)`` and ``contacts = [(t_start, t_end, force_body,
    point_body), ...]`` are set on the plant before the start; ``schedule`` is
    a list of :class:`Event` (or ``(t, kind, *args)`` tuples, or dicts).  The
    vehicle starts at ``initial_position`` (on the ground, or hovering with
    ``on_ground=False``), armed, holding that position as its target unless
    the schedule says otherwise.  ``plant_backend="c"`` falls back to the
    Python reference backend when the C one is not built.

    ``state_source="estimated"`` (default) flies on the onboard estimator fed by
    the sensor models (``sensors``: a ``[sensors]`` table as in a scenario
    file, over the airframe's; ``sensor_noise_scale`` multiplies every noise;
    ``sensor_suite`` replaces both), seeded with ``seed``; ``"truth"`` flies
    on the plant's state.
    """
    from firmware_py.core import FlightCore
    from sim_bridge.plant import Plant

    if state_source not in STATE_SOURCES:
        raise ValueError(f"state_source must be one of {STATE_SOURCES}, got {state_source!r}")

    if plant is None:
        try:
            plant = Plant(airframe, dt=0.001, seed=seed, backend=plant_backend)
        except ImportError:
            plant = Plant(airframe, dt=0.001, seed=seed, backend="python")
    if wind is not None:
        plant.set_wind(steady_ned=wind[0], w20=wind[1])
    plant.reset(position_ned=tuple(initial_position), on_ground=on_ground)
    for c in contacts:
        plant.add_contact(*c)
    if core is None:
        load_kernel_backend(kernels)
        core = FlightCore(airframe, controller=controller, kernels=kernels, params=params)
    backend = getattr(core, "kernel_backend", None)
    ticks_before = len(backend.cycles) if backend is not None else 0
    on_sensors = state_source == "estimated"
    if on_sensors:
        from firmware_py.sensing import make_sensor_input
        from prunefc.dialect import mavlink
        from sim_bridge.encoders import SensorEncoder
        from sim_bridge.hil import make_sensors

        suite = sensor_suite or make_sensors(airframe, sensors, seed, sensor_noise_scale)
        suite.reset(plant)
        encoder = SensorEncoder(mavlink())
        sensor_fields, drive = encoder.wire_fields, encoder.drive
        sens = make_sensor_input()
        sens.bind(core.estimator.sens)      # as the firmware does: the readings land in the estimator's struct
        feed = sens.feed
        # and as the firmware does, the control tick's body in C where the kernels allow it
        nav = np.zeros(21, dtype=np.float32)
        ft = core.bind_flight_tick(nav, sens.enc_lengths, sens.enc_folds)
        if ft is not None:
            meas_views = (nav[0:3], nav[3:6], nav[6:10], nav[10:13], nav[13:17], nav[17:21])
            speeds, fast_estimate, fast_tick, out = ft.speeds, core.fast_estimate, core.fast_tick, core.out
    else:
        ft = None
    # the C plant reads the float32 arm commands as they are (exactly their float64 values: arm_commands)
    arms_direct = ft is not None and getattr(plant, "backend", None) == "c"
    p0 = plant.position_ned
    core.set_position_target(float(p0[0]), float(p0[1]), float(p0[2]), float(plant.euler[2]))
    if armed:
        core.arm()
    events = _normalise_schedule(schedule)
    n = int(round(duration_s / plant.dt))
    speed_max = airframe.speed_max
    rec = _Recorder(n) if record else None
    applied = []
    ei = 0
    for k in range(n):
        t_usec = plant.time_usec
        while ei < len(events) and round(events[ei].t * 1e6) <= t_usec:
            ev = events[ei]
            applied.append((ev.t, ev.kind, ev.args, apply_event(core, plant, ev)))
            ei += 1
        if on_sensors:
            r = suite.sample(plant)
            if not drive(r, sens):
                for msgid, fields in sensor_fields(r):
                    feed(msgid, fields)
        if ft is not None:
            # estimate() then tick() on it, in C (the same values)
            fast_estimate(t_usec, sens)
            out = fast_tick()
            meas, rotor_cmd = meas_views, speeds
        else:
            if on_sensors:
                est = core.estimate(t_usec, sens)
                meas = hilcodec.measurement_from_plant(est.pos, est.vel, est.quat, est.omega, sens.enc_lengths,
                                                       sens.enc_folds)
            else:
                meas = hilcodec.measurement_from_plant(plant.position_ned, plant.velocity_ned, plant.quaternion,
                                                       plant.omega_body, plant.arm_lengths, plant.fold_angles)
            out = core.tick(t_usec, *meas)
            rotor_cmd = hilcodec.rotor_commands(hilcodec.rotor_controls(out.rotor_speed_cmd, speed_max), speed_max)
        if arms_direct:
            lengths_cmd, folds_cmd = out.arm_length_cmd, out.fold_cmd
        else:
            lengths_cmd, folds_cmd = hilcodec.arm_commands(out.arm_length_cmd, out.fold_cmd)
        if rec is not None:
            rec.record(k, plant, meas, core, out, rotor_cmd)
            if on_sensors:
                rec.est_status[k] = core.estimator.status
        plant.step(rotor_cmd, lengths_cmd, folds_cmd)
    if rec is None:
        return None
    traj = rec.finish(core)
    traj.events = applied
    if backend is not None:
        traj.mcu_cycles = backend.cycles[ticks_before:]
        traj.mcu_estimator_cycles = backend.estimator_cycles[ticks_before:]
        traj.mcu_budget_cycles = backend.budget_cycles
    traj.state_source = state_source
    if not on_sensors:
        traj.est_status = None
    return traj


class _Recorder:
    """Preallocated arrays for one run."""

    def __init__(self, n: int) -> None:
        self.n = n
        z = lambda *s: np.zeros((n,) + s)  # noqa: E731
        self.time = np.zeros(n)
        self.position, self.velocity, self.euler = z(3), z(3), z(3)
        self.quaternion = z(4)
        self.rotor_speed, self.rotor_cmd = z(4), z(4)
        self.est_position, self.est_velocity, self.est_euler = z(3), z(3), z(3)
        self.est_status = np.zeros(n, dtype=np.int64)
        self.arm_lengths, self.fold_angles, self.arm_length_cmd, self.fold_cmd = z(4), z(4), z(4), z(4)
        self.eso_z3 = z(6)
        self.dist_force, self.dist_moment = z(3), z(3)
        self.setpoint = z(4)
        self.att_ref = z(3)
        self.mode = np.zeros(n, dtype=np.int8)
        self.flags = np.zeros(n, dtype=np.int32)

    def record(self, k, plant, meas, core, out, rotor_cmd) -> None:
        self.time[k] = plant.time_usec * 1e-6
        self.position[k] = plant.position_ned
        self.velocity[k] = plant.velocity_ned
        self.euler[k] = plant.euler
        self.quaternion[k] = plant.quaternion
        self.rotor_speed[k] = plant.rotor_speeds
        self.rotor_cmd[k] = rotor_cmd
        self.est_position[k] = meas[0]
        self.est_velocity[k] = meas[1]
        self.est_euler[k] = euler_from_quaternion(meas[2])
        self.arm_lengths[k] = meas[4]
        self.fold_angles[k] = meas[5]
        self.arm_length_cmd[k] = out.arm_length_cmd
        self.fold_cmd[k] = out.fold_cmd
        self.eso_z3[k] = core.eso_state()[2]
        f, m = plant.disturbance()
        self.dist_force[k] = f
        self.dist_moment[k] = m
        self.setpoint[k] = core.setpoint
        self.att_ref[k] = out.att_ref
        self.mode[k] = core.mode
        self.flags[k] = out.flags

    def finish(self, core) -> Trajectory:
        return Trajectory(self.time, self.position, self.velocity, self.euler, self.rotor_speed, self.rotor_cmd,
                          self.arm_lengths, self.fold_angles, self.arm_length_cmd, self.fold_cmd, self.eso_z3,
                          self.dist_force, self.dist_moment, self.setpoint, self.att_ref, self.mode, self.flags,
                          controller=core.controller, kernels=core.kernels, est_status=self.est_status,
                          est_position=self.est_position, est_velocity=self.est_velocity, est_euler=self.est_euler,
                          quaternion=self.quaternion)
