"""The cascaded PID baseline of the paper's comparison (Section 4.2), in numpy float64.

The firmware flies its C twin (cext/src/base_pid.c, ``cext._kernels.PidKernel``); this
class is that kernel's specification and float64 oracle (tests/cext/test_baselines.py).

The paper's PID was "set by trial and error" and not specified; this is a fair,
conventional multirotor cascade (docs/controller.md, "Baselines"):

    position P -> velocity PI -> acceleration (NED) -> thrust + attitude reference
    (the same eq. 30 conversion and tilt limit as ADRC) -> attitude P -> rate PI(D)
    -> angular acceleration -> moments I (alpha) + omega x I omega

Integrals are clamped (anti-windup) and frozen while the allocation reports
saturation of the axis they drive.  The output is a wrench ``[T, Mx, My, Mz]``
that goes through the same allocation and saturation as the ADRC.

It is a baseline, not flight code: it allocates nothing per tick beyond small
numpy temporaries and does no I/O.
"""
from __future__ import annotations

import math

import numpy as np

from prunefc.conventions import (
    FLAG_SAT_RP,
    FLAG_SAT_THRUST,
    FLAG_SAT_YAW,
    FLAG_TILT_LIMIT,
)


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def thrust_and_attitude(acc_ned, yaw: float, mass: float, g: float, tilt_max: float,
                        min_up_acc: float = 0.5) -> tuple[float, float, float]:
    """Eq. 30 in NED: desired acceleration -> (thrust N, roll_d, pitch_d).

    The vertical component is kept upward (at least ``min_up_acc`` of specific
    force) and the horizontal part is scaled down so the thrust tilt stays
    within ``tilt_max`` (vertical before horizontal, like the C kernel).
    """
    ax, ay, az = float(acc_ned[0]), float(acc_ned[1]), float(acc_ned[2])
    up = max(g - az, min_up_acc)            # specific force needed upward
    horiz = math.hypot(ax, ay)
    lim = up * math.tan(tilt_max)
    if horiz > lim > 0.0:
        ax *= lim / horiz
        ay *= lim / horiz
    thrust = mass * math.sqrt(ax * ax + ay * ay + up * up)
    sp, cp = math.sin(yaw), math.cos(yaw)
    roll = -math.asin(max(-1.0, min(1.0, mass * (ax * sp - ay * cp) / thrust)))
    pitch = -math.asin(max(-1.0, min(1.0, mass * (ax * cp + ay * sp) / (thrust * math.cos(roll)))))
    return thrust, roll, pitch


class CascadedPID:
    """Position P / velocity PI / attitude P / rate PI(D) cascade producing a wrench."""

    def __init__(self, mass: float, inertia, g: float, dt: float) -> None:
        self.mass = float(mass)
        self.inertia = np.asarray(inertia, dtype=float).copy()
        self.g = float(g)
        self.dt = float(dt)
        self.gains: dict[str, float] = {}
        self.tilt_max = math.radians(30.0)
        self.vel_int = np.zeros(3)
        self.rate_int = np.zeros(3)
        self.prev_rate_err = np.zeros(3)
        self.att_ref = np.zeros(3)
        self.wrench = np.zeros(4)

    def set_gains(self, values: dict[str, float]) -> None:
        """Take the ``PID_*`` rows of the parameter table (and ``FC_TILT_MAX``)."""
        self.gains = {k: float(v) for k, v in values.items() if k.startswith("PID_")}
        self.tilt_max = float(values.get("FC_TILT_MAX", self.tilt_max))

    def reset(self) -> None:
        """Zero the integrators (on arm)."""
        self.vel_int[:] = 0.0
        self.rate_int[:] = 0.0
        self.prev_rate_err[:] = 0.0

    def _velocity_loop(self, pos, vel, pos_sp, sat_thrust: bool, sat_tilt: bool) -> np.ndarray:
        k = self.gains
        vmax = k["PID_VEL_MAX"]
        v_sp = np.empty(3)
        v_sp[:2] = k["PID_XY_P"] * (pos_sp[:2] - pos[:2])
        v_sp[2] = k["PID_Z_P"] * (pos_sp[2] - pos[2])
        n = float(np.linalg.norm(v_sp))
        if n > vmax:
            v_sp *= vmax / n
        ev = v_sp - vel
        gains_p = np.array([k["PID_VXY_P"], k["PID_VXY_P"], k["PID_VZ_P"]])
        gains_i = np.array([k["PID_VXY_I"], k["PID_VXY_I"], k["PID_VZ_I"]])
        # anti-windup: freeze the integral of an axis whose output is saturated
        freeze = np.array([sat_tilt, sat_tilt, sat_thrust])
        imax = k["PID_ACC_IMAX"]
        self.vel_int = np.where(freeze, self.vel_int, np.clip(self.vel_int + gains_i * ev * self.dt, -imax, imax))
        return gains_p * ev + self.vel_int

    def attitude_to_moments(self, euler, omega, att_sp, sat_rp: bool, sat_yaw: bool) -> np.ndarray:
        """Attitude P -> rate PI(D) -> moments (N m, body)."""
        k = self.gains
        e_att = np.array([att_sp[0] - euler[0], att_sp[1] - euler[1], wrap_pi(att_sp[2] - euler[2])])
        rmax = k["PID_RATE_MAX"]
        rate_sp = np.clip(np.array([k["PID_ATT_P"] * e_att[0], k["PID_ATT_P"] * e_att[1],
                                    k["PID_YAW_P"] * e_att[2]]), -rmax, rmax)
        e_rate = rate_sp - np.asarray(omega, dtype=float)
        kp = np.array([k["PID_RATE_P"], k["PID_RATE_P"], k["PID_YRATE_P"]])
        ki = np.array([k["PID_RATE_I"], k["PID_RATE_I"], k["PID_YRATE_I"]])
        kd = np.array([k["PID_RATE_D"], k["PID_RATE_D"], 0.0])
        freeze = np.array([sat_rp, sat_rp, sat_yaw])
        imax = k["PID_AACC_IMAX"]
        self.rate_int = np.where(freeze, self.rate_int, np.clip(self.rate_int + ki * e_rate * self.dt, -imax, imax))
        d = (e_rate - self.prev_rate_err) / self.dt
        self.prev_rate_err = e_rate
        alpha = kp * e_rate + self.rate_int + kd * d
        w = np.asarray(omega, dtype=float)
        return self.inertia * alpha + np.cross(w, self.inertia * w)

    def update(self, pos, vel, euler, omega, pos_sp, yaw_sp: float, saturation_flags: int,
               attitude_sp=None) -> np.ndarray:
        """One tick; returns the wrench ``[T, Mx, My, Mz]``.

        ``saturation_flags`` are last tick's allocation flags (bit 0 yaw, bit 1
        roll/pitch, bit 2 thrust, bit 4 tilt limit), used for anti-windup.
        ``attitude_sp = (roll, pitch, yaw, thrust)`` bypasses the position loops.
        """
        sat_yaw = bool(saturation_flags & FLAG_SAT_YAW)
        sat_rp = bool(saturation_flags & FLAG_SAT_RP)
        sat_thr = bool(saturation_flags & FLAG_SAT_THRUST)
        sat_tilt = bool(saturation_flags & FLAG_TILT_LIMIT)
        if attitude_sp is None:
            acc = self._velocity_loop(np.asarray(pos, float), np.asarray(vel, float), np.asarray(pos_sp, float),
                                      sat_thr, sat_tilt or sat_rp)
            thrust, roll_d, pitch_d = thrust_and_attitude(acc, float(euler[2]), self.mass, self.g, self.tilt_max)
            self.att_ref[:] = (roll_d, pitch_d, yaw_sp)
        else:
            roll_d, pitch_d, yaw_d, thrust = attitude_sp
            self.att_ref[:] = (roll_d, pitch_d, yaw_d)
        self.wrench[0] = thrust
        self.wrench[1:] = self.attitude_to_moments(euler, omega, self.att_ref, sat_rp, sat_yaw)
        return self.wrench
