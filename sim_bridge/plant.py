"""The plant: the paper's 6-DOF model of the deformable quadrotor (Section 2), stepped at fixed dt.

Two backends behind one :class:`Plant`:

- ``"python"``: :class:`ReferenceEngine`, a readable float64 transcription of the
  equations (this file, ``wind.py``, ``dryden.py``, ``prunefc.massprops``);
- ``"c"``: ``sim_bridge._cplant.CEngine``, the same equations in C
  (``csrc/plant.c``) for speed; tests check that the two agree.

State integrated by RK4: position ``p`` (NED), velocity ``v`` (NED), attitude
quaternion ``q = [w, x, y, z]`` (body -> NED), body rates ``omega`` (FRD) and the
four rotor speeds ``n`` (first-order lag).  Arm lengths and fold angles are
rate-limited servos advanced once per step (piecewise linear in time); the mass
properties inside the step follow that line, and the moment balance carries the
reaction torques of the rotors' spin-up and of the moving arms, so that body,
arms and rotors together conserve angular momentum.  See docs/model.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from prunefc import attitude as _attitude
from prunefc.airframe import Airframe
from prunefc.geometry import REACTION_SIGN, SPIN_SIGN, arm_azimuths, rotor_positions
from prunefc.massprops import body_inertia, mass_properties

from . import dryden
from .wind import drag, rotor_wind_lift, rotor_wind_wrench

E_Z = np.array([0.0, 0.0, 1.0])
N_STATE = 17     #: p(3) v(3) q(4) omega(3) n(4)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


# --------------------------------------------------------------------------- kinematics
def rotation_matrix(q) -> np.ndarray:
    """``E_R_B`` (body -> NED) of a quaternion ``[w, x, y, z]`` (normalised here)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_rate(q, omega) -> np.ndarray:
    """``dq/dt = 1/2 q (x) [0, omega]`` for body rates ``omega`` (replaces eq. 2's ``W``)."""
    w, x, y, z = q
    p, qq, r = omega
    return 0.5 * np.array([-x * p - y * qq - z * r,
                           w * p + y * r - z * qq,
                           w * qq + z * p - x * r,
                           w * r + x * qq - y * p])


def euler_from_quaternion(q) -> np.ndarray:
    """ZYX Euler angles ``(roll, pitch, yaw)`` of a unit quaternion ``[w, x, y, z]`` (prunefc.attitude)."""
    return np.array(_attitude.euler_from_quaternion(q))


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of ZYX Euler angles (eq. 1's ``E_R_B``; prunefc.attitude)."""
    return np.array(_attitude.quaternion_from_euler(roll, pitch, yaw))


# --------------------------------------------------------------------------- actuators
def servo_advance(current, command, rate: float, lo: float, hi: float, dt: float) -> np.ndarray:
    """One step of a rate-limited servo: move toward the clamped command by at most ``rate dt``."""
    target = np.clip(np.asarray(command, dtype=float), lo, hi)
    cur = np.asarray(current, dtype=float)
    return cur + np.clip(target - cur, -rate * dt, rate * dt)


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class Configuration:
    """Mass properties and rotor positions at one arm state (eqs. 6-10, 13)."""

    mass: float
    cog: np.ndarray          # r_CoG, body frame
    inertia: np.ndarray      # about the CoG
    positions: np.ndarray    # L_i, 4 x 3

    @classmethod
    def at(cls, af: Airframe, lengths, folds) -> "Configuration":
        """Evaluate the configuration for arm ``lengths`` (m) and ``folds`` (rad)."""
        m, cog, inertia = mass_properties(af, lengths, folds)
        return cls(m, cog, inertia, rotor_positions(lengths, folds))


@dataclass
class Inputs:
    """What is held constant over one RK4 step besides the configuration."""

    rotor_cmd: np.ndarray      # clamped rotor speed commands, rad/s
    wind_ned: np.ndarray       # steady + turbulence, NED
    contact_force: np.ndarray  # summed contact force, body frame
    contact_moment: np.ndarray # summed contact moment about the body origin, body frame


@dataclass
class Wrench:
    """The parts of the force and moment at one state (for outputs and tests)."""

    force_ned: np.ndarray        # total force including gravity, NED
    disturbance_force: np.ndarray   # rotor-wind + drag + contact, NED
    disturbance_moment: np.ndarray  # rotor-wind + gravitational + contact, body
    moment: np.ndarray           # total moment about the body origin, body


def wrench(af: Airframe, x: np.ndarray, cfg: Configuration, inp: Inputs) -> Wrench:
    """Forces (eqs. 5, 21, 24) and moments about the body origin (eqs. 11-16, 20, 22) at state ``x``."""
    v, q, omega, n = x[3:6], x[6:10], x[10:13], x[13:17]
    r_eb = rotation_matrix(q)
    thrust = af.kf * n * n                                           # eq. 5
    wind_body = r_eb.T @ inp.wind_ned
    extra = rotor_wind_lift(af.kf, af.rho, af.rotor_radius, n, wind_body)   # eqs. 17-19
    f_wind_b, m_wind_b = rotor_wind_wrench(af.kf, af.km, cfg.positions, extra)  # eqs. 20-22
    f_rotor_b = np.array([0.0, 0.0, -thrust.sum()])
    d_ned = drag(af.drag_cd, af.rho, af.drag_area, inp.wind_ned, v)  # eq. 24
    gravity_ned = cfg.mass * af.g * E_Z
    dist_force = r_eb @ (f_wind_b + inp.contact_force) + d_ned
    force_ned = gravity_ned + r_eb @ f_rotor_b + dist_force

    l = cfg.positions
    m_thrust = np.array([np.sum(-l[:, 1] * thrust), np.sum(l[:, 0] * thrust), 0.0])   # eq. 12: L_i x T_i
    m_anti = np.array([0.0, 0.0, af.km * np.sum(REACTION_SIGN * n * n)])              # eq. 14
    h_rotors = af.jp * np.sum(SPIN_SIGN * n) * E_Z
    m_gyro = -np.cross(omega, h_rotors)                                             # eq. 15, physical sign
    m_grav = np.cross(cfg.cog, r_eb.T @ gravity_ned)                                 # eq. 16
    dist_moment = m_wind_b + m_grav + inp.contact_moment
    return Wrench(force_ned, dist_force, dist_moment, m_thrust + m_anti + m_gyro + dist_moment)


def arm_momentum(af: Airframe, lengths, folds, length_rates, fold_rates, cog) -> np.ndarray:
    """Angular momentum of the arms relative to the body, about the CoG, body frame (kg m^2/s).

    ``h_rel = sum_k m_k (r_k - c) x (dr_k/dt - dc/dt) + sum_arms J_own,z ddelta/dt e_z`` over the
    parts of :func:`prunefc.airframe.arm_parts` moving with arm ``lengths`` (m) and ``folds``
    (rad) at ``length_rates`` (m/s) and ``fold_rates`` (rad/s); ``cog`` is the CoG at that arm
    state.  All parts lie in the body x-y plane and move radially (telescope) or about z_B
    (fold), so ``sum m r x dr/dt`` about the origin is ``I_zz,origin ddelta/dt`` per arm and the
    CoG's own motion subtracts ``c x p_rel`` (``p_rel = sum m dr/dt``).  docs/model.md derives it;
    ``csrc/plant.c`` computes the same in the same order.
    """
    m_tip = af.motor_mass + af.rotor_mass
    lever_per_l = af.arm_mass * 0.5 + af.motor_mass + af.rotor_mass   # d(sum m r)/dl along one arm
    k_per_l2 = af.arm_mass / 3.0 + m_tip                              # I_zz about the origin per l^2
    el, ew, _ = af.elo_size
    k0 = (af.arm_mass * af.arm_width * af.arm_width / 12.0
          + af.elo_mass * (af.elo_offset * af.elo_offset + (ew * ew + el * el) / 12.0)
          + af.motor_mass * af.motor_radius * af.motor_radius * 0.5
          + af.rotor_mass * af.rotor_radius * af.rotor_radius * 0.5)
    az = arm_azimuths(folds)
    hz = 0.0
    px = 0.0
    py = 0.0
    for i in range(4):
        c, s = math.cos(az[i]), math.sin(az[i])
        l, ld, fd = float(lengths[i]), float(length_rates[i]), float(fold_rates[i])
        lever = lever_per_l * l + af.elo_mass * af.elo_offset
        hz += (k_per_l2 * l * l + k0) * fd
        px += lever_per_l * ld * c - lever * fd * s
        py += lever_per_l * ld * s + lever * fd * c
    return np.array([0.0, 0.0, hz]) - np.cross(np.asarray(cog, dtype=float), np.array([px, py, 0.0]))


def derivative(af: Airframe, x: np.ndarray, cfg: Configuration, inertia_rate: np.ndarray,
               inp: Inputs, h_arms: np.ndarray = _ZERO3, h_arms_rate: np.ndarray = _ZERO3,
               spin_up: bool = True) -> np.ndarray:
    """``dx/dt`` of the 17-element state (eqs. 2, 4, 25 with the ``dI/dt omega`` term).

    ``h_arms`` and ``h_arms_rate`` are the arms' relative angular momentum (body, about the
    CoG) and its rate at this instant; ``spin_up`` adds the rotors' spin-up reaction
    ``-J_P sum SPIN_SIGN_i dn_i/dt e_z``.  Zeros and ``False`` give the model without them.
    """
    w = wrench(af, x, cfg, inp)
    omega, n = x[10:13], x[13:17]
    dx = np.empty(N_STATE)
    dx[0:3] = x[3:6]
    dx[3:6] = w.force_ned / cfg.mass
    dx[6:10] = quaternion_rate(x[6:10], omega)
    dx[13:17] = (inp.rotor_cmd - n) / af.motor_time_constant
    i_omega = cfg.inertia @ omega
    # d/dt (I omega + h_arms + h_rotors) + omega x (...) = M, body axes; the gyro term
    # -omega x h_rotors is in w.moment
    rhs = w.moment - np.cross(omega, i_omega) - inertia_rate @ omega - np.cross(omega, h_arms) - h_arms_rate
    if spin_up:
        rhs[2] -= af.jp * np.sum(SPIN_SIGN * dx[13:17])
    dx[10:13] = np.linalg.solve(cfg.inertia, rhs)
    return dx


def rk4(af: Airframe, x: np.ndarray, dt: float, cfgs: tuple[Configuration, Configuration, Configuration],
        inertia_rate: np.ndarray, inp: Inputs,
        h_arms: tuple[np.ndarray, np.ndarray, np.ndarray] = (_ZERO3, _ZERO3, _ZERO3),
        h_arms_rate: np.ndarray = _ZERO3, spin_up: bool = True) -> np.ndarray:
    """One classical RK4 step; ``cfgs`` and ``h_arms`` are at t, t + dt/2 and t + dt."""
    c0, c_mid, c1 = cfgs
    h0, h_mid, h1 = h_arms
    k1 = derivative(af, x, c0, inertia_rate, inp, h0, h_arms_rate, spin_up)
    k2 = derivative(af, x + 0.5 * dt * k1, c_mid, inertia_rate, inp, h_mid, h_arms_rate, spin_up)
    k3 = derivative(af, x + 0.5 * dt * k2, c_mid, inertia_rate, inp, h_mid, h_arms_rate, spin_up)
    k4 = derivative(af, x + dt * k3, c1, inertia_rate, inp, h1, h_arms_rate, spin_up)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


# --------------------------------------------------------------------------- reference engine
class ReferenceEngine:
    """The float64 Python backend: state, one step, outputs.  Used through :class:`Plant`.

    ``reaction_torques=False`` drops the rotors' spin-up reaction and the moving arms'
    reaction (the model before they were added), so tests can show what they change.
    """

    def __init__(self, af: Airframe, dt: float, reaction_torques: bool = True) -> None:
        self.af = af
        self.dt = dt
        self.reaction_torques = bool(reaction_torques)
        self.x = np.zeros(N_STATE)
        self.arm_lengths = np.full(4, af.arm_length_nominal)
        self.fold_angles = np.zeros(4)
        self.on_ground = True
        self.eta = np.zeros(3)
        self.wind_steady = np.zeros(3)
        self.w20 = 0.0
        self.wind_ned = np.zeros(3)
        self.accel_body = np.zeros(3)
        self.dist_force = np.zeros(3)
        self.dist_moment = np.zeros(3)
        self.arm_momentum = np.zeros(3)   # h_rel at the end of the last step (body, about the CoG)
        self._cfg = Configuration.at(af, self.arm_lengths, self.fold_angles)

    # -- setup
    def reset(self, x: np.ndarray, lengths: np.ndarray, folds: np.ndarray, on_ground: bool,
              eta: np.ndarray, contact_force: np.ndarray, contact_moment: np.ndarray) -> None:
        """Set the full state and recompute the outputs."""
        self.x[:] = x
        self.arm_lengths = np.array(lengths, dtype=float)
        self.fold_angles = np.array(folds, dtype=float)
        self.on_ground = bool(on_ground)
        self.eta = np.array(eta, dtype=float)
        self.arm_momentum = np.zeros(3)   # the arms start at rest
        self._cfg = Configuration.at(self.af, self.arm_lengths, self.fold_angles)
        self._refresh(contact_force, contact_moment)

    def set_wind(self, steady_ned, w20: float, contact_force, contact_moment) -> None:
        """Change the steady wind and the turbulence intensity; outputs follow at once."""
        self.wind_steady = np.array(steady_ned, dtype=float)
        self.w20 = float(w20)
        self._refresh(contact_force, contact_moment)

    # -- one step
    def step(self, rotor_cmd, length_cmd, fold_cmd, fc0, mc0, fc1, mc1, xi) -> None:
        """Advance one dt with contact wrench (fc0, mc0) over the step, (fc1, mc1) after it."""
        af, dt = self.af, self.dt
        for name, value in (("rotor", rotor_cmd), ("length", length_cmd), ("fold", fold_cmd)):
            if not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise ValueError(f"non-finite {name} command: {list(value)}")
        cmd = np.clip(np.asarray(rotor_cmd, dtype=float), af.speed_min, af.speed_max)
        new_lengths = servo_advance(self.arm_lengths, length_cmd, af.arm_length_rate,
                                    af.arm_length_min, af.arm_length_max, dt)
        new_folds = servo_advance(self.fold_angles, fold_cmd, af.arm_fold_rate, af.fold_min, af.fold_max, dt)
        c0 = self._cfg
        h_end = np.zeros(3)
        if np.array_equal(new_lengths, self.arm_lengths) and np.array_equal(new_folds, self.fold_angles):
            cfgs = (c0, c0, c0)
            inertia_rate = np.zeros((3, 3))
        else:
            c_mid = Configuration.at(af, 0.5 * (self.arm_lengths + new_lengths), 0.5 * (self.fold_angles + new_folds))
            c1 = Configuration.at(af, new_lengths, new_folds)
            cfgs = (c0, c_mid, c1)
            inertia_rate = (c1.inertia - c0.inertia) / dt    # dI/dt over the step (arms move linearly)
            if self.reaction_torques:
                h_end = arm_momentum(af, new_lengths, new_folds, (new_lengths - self.arm_lengths) / dt,
                                     (new_folds - self.fold_angles) / dt, c1.cog)
        # h_rel goes linearly from its value at the end of the last step to the one at the end of
        # this step (a change of servo rate is spread over the step that makes it)
        h_start = self.arm_momentum
        h_arms = (h_start, 0.5 * (h_start + h_end), h_end)
        h_arms_rate = (h_end - h_start) / dt
        inp = Inputs(cmd, self.wind_ned, np.asarray(fc0, dtype=float), np.asarray(mc0, dtype=float))

        x0 = self.x
        held = self.on_ground and derivative(af, x0, c0, inertia_rate, inp)[5] >= 0.0
        x1 = rk4(af, x0, dt, cfgs, inertia_rate, inp, h_arms, h_arms_rate, self.reaction_torques)
        x1[6:10] /= np.linalg.norm(x1[6:10])
        if held:
            # resting on the ground, weight not yet overcome: the ground holds the body
            x1[0:13] = x0[0:13]
        else:
            self.on_ground = False
            if x1[2] > 0.0:        # touchdown: the ground stops the vehicle
                x1[2] = 0.0
                x1[3:6] = 0.0
                x1[10:13] = 0.0
                self.on_ground = True
        # Dryden: advance the normalised gusts with the conditions at the step's start
        a, b = dryden.step_coefficients(-x0[2], float(np.linalg.norm(self.wind_steady - x0[3:6])), dt)
        self.eta = a * self.eta + b * np.asarray(xi, dtype=float)

        self.x = x1
        self.arm_lengths, self.fold_angles = new_lengths, new_folds
        self.arm_momentum = h_end
        self._cfg = cfgs[2]
        self._refresh(fc1, mc1)

    # -- outputs
    def _refresh(self, contact_force, contact_moment) -> None:
        """Wind at the current state, then accelerometer and disturbance outputs."""
        af, x = self.af, self.x
        self.wind_ned = self.wind_steady + dryden.gust_ned(self.eta, -x[2], self.wind_steady, self.w20)
        inp = Inputs(np.zeros(4), self.wind_ned, np.asarray(contact_force, dtype=float),
                     np.asarray(contact_moment, dtype=float))
        w = wrench(af, x, self._cfg, inp)
        r_eb = rotation_matrix(x[6:10])
        resting = self.on_ground and w.force_ned[2] >= 0.0
        accel_ned = np.zeros(3) if resting else w.force_ned / self._cfg.mass
        self.accel_body = r_eb.T @ (accel_ned - af.g * E_Z)     # specific force, what an IMU measures
        self.dist_force = w.disturbance_force
        self.dist_moment = w.disturbance_moment


def _make_engine(af: Airframe, dt: float, backend: str):
    if backend == "python":
        return ReferenceEngine(af, dt)
    if backend == "c":
        try:
            from ._cplant import CEngine
        except ImportError as exc:   # not built: say how, rather than fail deep inside
            raise ImportError("sim_bridge._cplant is not built; run `make setup` or "
                              "`PRUNEFC_BUILD_ONLY=sim_bridge/ python setup.py build_ext --inplace` "
                              "(or use backend='python')") from exc
        return CEngine(af, dt, body_inertia(af))
    raise ValueError(f"backend must be 'c' or 'python', got {backend!r}")


def _vec(value, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: non-finite value {arr}")
    return arr


# --------------------------------------------------------------------------- public class
class Plant:
    """The simulated robot.  See docs/api.md and docs/model.md.

    >>> from sim_bridge import load_airframe
    >>> plant = Plant(load_airframe("paper"), dt=0.001, seed=0, backend="python")
    >>> plant.reset(position_ned=(0, 0, -5), on_ground=False)   # hovering start
    >>> plant.step([plant.airframe.hover_speed] * 4, [0.2] * 4, [0.0] * 4)
    >>> plant.time_usec
    1000
    """

    def __init__(self, airframe: Airframe, dt: float = 0.001, seed: int = 0, backend: str = "c") -> None:
        dt_usec = round(dt * 1e6)
        if dt_usec <= 0 or abs(dt_usec - dt * 1e6) > 1e-6:
            raise ValueError(f"dt must be a positive whole number of microseconds, got {dt}")
        self.airframe = airframe
        self.dt = dt
        self.seed = seed
        self.backend = backend
        self._dt_usec = dt_usec
        self._engine = _make_engine(airframe, dt, backend)
        self._contacts: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        self._steady = np.zeros(3)
        self._w20 = 0.0
        self.reset()

    # -- setup
    def reset(self, position_ned: Sequence[float] = (0.0, 0.0, 0.0), on_ground: bool = True,
              rotor_speeds: Sequence[float] | None = None, arm_lengths: Sequence[float] | None = None,
              fold_angles: Sequence[float] | None = None, velocity_ned: Sequence[float] = (0.0, 0.0, 0.0),
              quaternion: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
              omega_body: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Start a new run at time 0: state, arms, rotor speeds; contacts cleared; gusts re-seeded.

        ``on_ground=True`` puts the vehicle at rest on the ground (z = 0, no
        motion).  ``rotor_speeds=None`` means stopped on the ground and the
        equal-speed hover speed (``airframe.hover_speed``) in the air.  Arms
        default to the nominal length and no fold; values are clamped to ranges.
        The steady wind and W20 set by :meth:`set_wind` are kept.
        """
        af = self.airframe
        p = _vec(position_ned, 3, "position_ned")
        v = _vec(velocity_ned, 3, "velocity_ned")
        q = _vec(quaternion, 4, "quaternion")
        q = q / np.linalg.norm(q)
        w = _vec(omega_body, 3, "omega_body")
        if on_ground:
            p[2] = 0.0
            v[:] = 0.0
            w[:] = 0.0
        if rotor_speeds is None:
            n = np.zeros(4) if on_ground else np.full(4, af.hover_speed)
        else:
            n = np.clip(_vec(rotor_speeds, 4, "rotor_speeds"), af.speed_min, af.speed_max)
        lengths = np.full(4, af.arm_length_nominal) if arm_lengths is None else _vec(arm_lengths, 4, "arm_lengths")
        folds = np.zeros(4) if fold_angles is None else _vec(fold_angles, 4, "fold_angles")
        lengths = np.clip(lengths, af.arm_length_min, af.arm_length_max)
        folds = np.clip(folds, af.fold_min, af.fold_max)
        self._time_usec = 0
        self._contacts = []
        self._normals = dryden.NormalStream(self.seed)
        eta0 = self._normals.next()          # stationary start: eta_0 ~ N(0, 1)
        x = np.concatenate([p, v, q, w, n])
        zero = np.zeros(3)
        self._engine.reset(x, lengths, folds, bool(on_ground), eta0, zero, zero)
        self._engine.set_wind(self._steady, self._w20, zero, zero)

    def set_wind(self, steady_ned: Sequence[float] = (0.0, 0.0, 0.0), w20: float = 0.0) -> None:
        """Steady wind (NED, m/s) and Dryden intensity W20 (m/s, wind at 20 ft); ``w20=0`` = no turbulence."""
        self._steady = _vec(steady_ned, 3, "steady_ned")
        if not (math.isfinite(w20) and w20 >= 0.0):
            raise ValueError(f"w20 must be a finite non-negative speed, got {w20}")
        self._w20 = float(w20)
        f, m = self._contact_wrench(self._time_usec)
        self._engine.set_wind(self._steady, self._w20, f, m)

    def add_contact(self, t_start: float, t_end: float, force_body: Sequence[float],
                    point_body: Sequence[float]) -> None:
        """A pruning contact: body-frame ``force_body`` (N) at ``point_body`` (m), for ``t_start <= t < t_end`` (s)."""
        if not t_end > t_start:
            raise ValueError(f"contact must end after it starts ({t_start} .. {t_end})")
        f = _vec(force_body, 3, "force_body")
        r = _vec(point_body, 3, "point_body")
        self._contacts.append((round(t_start * 1e6), round(t_end * 1e6), f, np.cross(r, f)))
        f_now, m_now = self._contact_wrench(self._time_usec)
        self._engine.set_wind(self._steady, self._w20, f_now, m_now)

    def _contact_wrench(self, t_usec: int) -> tuple[np.ndarray, np.ndarray]:
        """Summed body force and moment (about the body origin) of the contacts active at ``t_usec``."""
        force = np.zeros(3)
        moment = np.zeros(3)
        for start, end, f, m in self._contacts:
            if start <= t_usec < end:
                force += f
                moment += m
        return force, moment

    # -- stepping
    def step(self, rotor_cmd: Sequence[float], arm_length_cmd: Sequence[float], fold_cmd: Sequence[float]) -> None:
        """Advance one ``dt``: rotor speed commands (rad/s), arm length (m) and fold (rad) commands, 4 each."""
        t0 = self._time_usec
        t1 = t0 + self._dt_usec
        if self._contacts:
            fc0, mc0 = self._contact_wrench(t0)
            fc1, mc1 = self._contact_wrench(t1)
        else:
            fc0 = mc0 = fc1 = mc1 = _ZERO3
        row = self._normals.take()
        try:
            self._engine.step(rotor_cmd, arm_length_cmd, fold_cmd, fc0, mc0, fc1, mc1, self._normals.buffer[row])
        except ValueError:
            self._normals.row -= 1      # refused command: the gust sequence does not advance either
            raise
        self._time_usec = t1

    # -- state
    def views(self) -> tuple | None:
        """The C engine's ``(x, arm_lengths, fold_angles, accel_body, dist_force, dist_moment)`` as read-only
        arrays over its own memory (no copies; they follow every step), or None on the Python backend.

        For the per-tick packers; everything else reads the copying properties below.
        """
        views = getattr(self._engine, "views", None)
        return None if views is None else views()

    @property
    def time_usec(self) -> int:
        """Simulated time, integer microseconds since reset."""
        return self._time_usec

    @property
    def time_s(self) -> float:
        """Simulated time, seconds since reset."""
        return self._time_usec * 1e-6

    @property
    def state(self) -> np.ndarray:
        """The integrated state ``[p(3), v(3), q(4), omega(3), n(4)]`` (a copy)."""
        return np.array(self._engine.x)

    @property
    def position_ned(self) -> np.ndarray:
        """Body origin position, NED, m."""
        return np.array(self._engine.x[0:3])

    @property
    def velocity_ned(self) -> np.ndarray:
        """Velocity, NED, m/s."""
        return np.array(self._engine.x[3:6])

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude ``[w, x, y, z]``, body -> NED."""
        return np.array(self._engine.x[6:10])

    @property
    def euler(self) -> np.ndarray:
        """ZYX Euler angles ``(roll, pitch, yaw)``, rad."""
        return euler_from_quaternion(np.asarray(self._engine.x[6:10]))

    @property
    def omega_body(self) -> np.ndarray:
        """Body rates ``(p, q, r)``, rad/s, FRD."""
        return np.array(self._engine.x[10:13])

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Actual rotor speeds, rad/s."""
        return np.array(self._engine.x[13:17])

    @property
    def arm_lengths(self) -> np.ndarray:
        """Actual arm lengths, m."""
        return np.array(self._engine.arm_lengths)

    @property
    def fold_angles(self) -> np.ndarray:
        """Actual fold angles ``delta_i``, rad."""
        return np.array(self._engine.fold_angles)

    @property
    def on_ground(self) -> bool:
        """True while the vehicle rests on (or has just touched) the ground."""
        return bool(self._engine.on_ground)

    @property
    def accel_body(self) -> np.ndarray:
        """Specific force (what an accelerometer measures), body frame, m/s^2; ``[0, 0, -g]`` at rest level."""
        return np.array(self._engine.accel_body)

    @property
    def wind_ned(self) -> np.ndarray:
        """Wind at the vehicle now: steady plus turbulence, NED, m/s."""
        return np.array(self._engine.wind_ned)

    @property
    def turbulence_ned(self) -> np.ndarray:
        """The Dryden part of :attr:`wind_ned`, NED, m/s."""
        return np.array(self._engine.wind_ned) - self._steady

    def mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(mass, r_CoG, inertia about the CoG)`` at the current arm state."""
        return mass_properties(self.airframe, self.arm_lengths, self.fold_angles)

    def disturbance(self) -> tuple[np.ndarray, np.ndarray]:
        """The true external wrench at the current state: ``(force_ned[3], moment_body[3])``.

        Force: rotor-wind extra lift, drag and contact (NED).  Moment about the
        body origin (body frame): rotor-wind, contact and the gravitational
        moment of the CoG offset.  This is what an ESO should estimate.
        """
        return np.array(self._engine.dist_force), np.array(self._engine.dist_moment)
