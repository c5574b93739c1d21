"""The LQR baseline of the paper's comparison: a hover LQR with integral action on position (LQI).

The firmware flies its C twin (cext/src/base_lqr.c, ``cext._kernels.LqrKernel``) with the
gains this class solves on the host (``set_gains``); ``update`` is the kernel's float64
oracle (tests/cext/test_baselines.py).

The paper names an LQR but gives neither its model nor its weights.  This is
the standard design (docs/controller.md, "Baselines"): the rigid body linearised
about level hover with the *nominal* airframe (arms at nominal length, no fold,
mass and inertia of Table 2), state

    x = [p_N, p_E, p_D, v_N, v_E, v_D, roll, pitch, yaw, p, q, r]

input ``u = [dT, Mx, My, Mz]`` (thrust deviation from m g, body moments), and

    p' = v,  v_N' = -g pitch,  v_E' = g roll,  v_D' = -dT / m,
    (roll, pitch, yaw)' = (p, q, r),  (p, q, r)' = I^-1 M.

Gains ``K`` from scipy's Riccati solver (the discrete DARE on the ZOH model at
the tick period) with diagonal Q, R (parameters ``LQR_*``); the law is
``u = -K (x - x_ref)``, with the horizontal errors rotated into the yaw frame so
the linearisation about yaw 0 holds at any heading.

Integral action.  The model is augmented with the three integrals of the
(yaw-frame) position error, ``xi' = p - p_ref`` (the textbook LQI: the same
Riccati design on 15 states), weighted like the positions over an integral
time, ``Q_I = diag(Q_XY, Q_XY, Q_Z) / T_I^2`` (``LQI_T_I`` below), so it adds no
weights of its own.  Without it a proportional-only state feedback holds any
steady disturbance with a steady position error, and on the onboard estimate
the dominant one is not the fold: in hover the EKF cannot tell a horizontal
accelerometer bias from a tilt, so its roll/pitch carry a slowly wandering
error ``d`` (0.1-0.3 deg at the nominal sensor noise, up to 1.3 deg at three
times it, and it moves when the fold shifts the CoG).  To hold the true
attitude level the regulator must command the estimated one to ``d``, and a
12-state LQR's only source for that moment is a position error
``d K_att / K_pos`` (19.5 m/rad with weights Q_XY = 1, Q_ATT = 50: 0.34 m per
degree).  Flying on the estimate with only its attitude replaced by the true
one removes most of the growth of the deviation with sensor noise; replacing
the body rates by the true ones removes the rotor-command jitter but not the
deviation (the rate noise is zero-mean and well inside the allocation's
range).  The integral supplies that moment (and the fold's CoG moment, and a
mass error's thrust) with no steady position error, as the PID baseline's
velocity integral does.  What is left is the band around 0.1 Hz, where the
vehicle follows the estimate's own wandering (position, velocity and tilt
errors) by roughly ``g / w_pos^2``, ``w_pos^2 = g K_pos / K_att``: a soft
position weight leaves that large, a stiffer one (Q_XY about 100) brings it
to the PID's.  Anti-windup as in the PID: an axis' integral is frozen while
last tick's allocation saturated it (thrust: z; roll/pitch or thrust: x, y),
and clamped so that its share of the command never exceeds ``LQI_TILT_MAX``
of equivalent tilt (x, y) or ``LQI_THRUST_FRAC`` of the hover weight (z); it
is held, and not applied, in attitude mode, and zeroed on arm.
``LQI_T_I = 0`` gives back the plain 12-state LQR.

Large steps.  The horizontal position error fed back is clipped to the radius
at which its feedback alone would ask for half of ``FC_TILT_MAX`` of steady
tilt (``POS_CLIP_TILT_FRAC K_att tilt_max / K_pos``: 3.0 m with Q_XY = 1,
0.9 m with Q_XY = 100), so a far target is approached at a bounded tilt
instead of with a linear law far outside its model (with Q_XY = 100 an
unclipped 4.5 m step saturates roll/pitch and flips the vehicle); the
integrals are frozen while it is clipped.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_are, solve_discrete_are

from prunefc.conventions import FLAG_SAT_RP, FLAG_SAT_THRUST

# Integral time of the LQI (s): the integrals of the position error are weighted like the positions
# themselves over T_I^2, Q_I = diag(LQR_Q_XY, LQR_Q_XY, LQR_Q_Z) / T_I^2, so the integral action follows
# the position weights and needs no weights of its own.  At 2 s the integrator poles land at about
# -0.5 to -0.6 rad/s (a steady disturbance is taken up in a few seconds) without the low-frequency
# resonance a faster one gives (from a position-estimate error to the true position, Q_XY = 100: peak
# gain 1.7 near 0.1 Hz with T_I = 1 s, 1.4 at 2 s, 1.3 at 3 s; the PID's is 1.1).  The default of the
# parameter LQR_T_I; 0 gives the plain 12-state LQR.
LQI_T_I = 2.0
# Anti-windup clamps of the integral's share of the command: horizontal as equivalent tilt (the tilt whose
# attitude feedback would give the same moment), vertical as a fraction of the hover weight.  Far above
# what the tilt-estimate error (about 1.3 deg at three times the sensor noise), the fold's CoG shift
# (well under 1 deg equivalent) or a 20 % mass error need, small enough that a climb cannot wind it up
# into a large overshoot.
LQI_TILT_MAX = math.radians(5.0)
LQI_THRUST_FRAC = 0.25
# Large steps: the horizontal position error fed back is clipped where its feedback alone would ask for this
# fraction of FC_TILT_MAX of steady tilt.  Half leaves the transient attitude overshoot, the velocity damping
# and the allocation headroom room inside the limit: with Q_XY = 100 and the full limit a 4.5 m step drives
# roll/pitch into saturation and a divergent oscillation, with half it overshoots 2 % at 16 deg of tilt.
POS_CLIP_TILT_FRAC = 0.5


def hover_model(mass: float, inertia, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of the 12-state hover linearisation."""
    ixx, iyy, izz = (float(v) for v in inertia)
    a = np.zeros((12, 12))
    b = np.zeros((12, 4))
    a[0:3, 3:6] = np.eye(3)
    a[3, 7] = -g          # pitch up tilts thrust backwards (NED, FRD)
    a[4, 6] = g           # roll right pushes east
    a[6:9, 9:12] = np.eye(3)
    b[5, 0] = -1.0 / mass  # more thrust accelerates up (-z)
    b[9, 1] = 1.0 / ixx
    b[10, 2] = 1.0 / iyy
    b[11, 3] = 1.0 / izz
    return a, b


def weights(values: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Q (12) and R (4) from the ``LQR_*`` parameters."""
    q = np.array([values["LQR_Q_XY"], values["LQR_Q_XY"], values["LQR_Q_Z"],
                  values["LQR_Q_VXY"], values["LQR_Q_VXY"], values["LQR_Q_VZ"],
                  values["LQR_Q_ATT"], values["LQR_Q_ATT"], values["LQR_Q_YAW"],
                  values["LQR_Q_RATE"], values["LQR_Q_RATE"], values["LQR_Q_YRATE"]])
    r = np.array([values["LQR_R_T"], values["LQR_R_M"], values["LQR_R_M"], values["LQR_R_MZ"]])
    return np.diag(q), np.diag(r)


def integral_model(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hover model augmented with the integrals of the position error: 15 states, ``xi' = p``."""
    n = a.shape[0]
    aa = np.zeros((n + 3, n + 3))
    aa[:n, :n] = a
    aa[n:, 0:3] = np.eye(3)
    ba = np.zeros((n + 3, b.shape[1]))
    ba[:n] = b
    return aa, ba


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, dt: float | None = None) -> np.ndarray:
    """LQR gain K (4 x n): continuous CARE, or the discrete DARE on the ZOH model when ``dt`` is given."""
    if dt is None:
        p = solve_continuous_are(a, b, q, r)
        return np.linalg.solve(r, b.T @ p)
    from scipy.signal import cont2discrete
    n = a.shape[0]
    ad, bd, *_ = cont2discrete((a, b, np.eye(n), np.zeros((n, b.shape[1]))), dt, method="zoh")
    p = solve_discrete_are(ad, bd, q * dt, r * dt)
    return np.linalg.solve(r * dt + bd.T @ p @ bd, bd.T @ p @ ad)


class HoverLQR:
    """State-feedback LQR about hover with integral action on position; output wrench ``[T, Mx, My, Mz]``."""

    def __init__(self, mass: float, inertia, g: float, dt: float) -> None:
        self.mass = float(mass)
        self.inertia = np.asarray(inertia, dtype=float).copy()
        self.g = float(g)
        self.dt = float(dt)
        self.a, self.b = hover_model(self.mass, self.inertia, self.g)
        self.k = np.zeros((4, 12))
        self.k_i = np.zeros((4, 3))              # gain on the position-error integrals (0: plain LQR)
        self.tilt_max = math.radians(30.0)
        self.x_err = np.zeros(12)
        self.pos_int = np.zeros(3)               # yaw-frame integral of the position error (m s)
        self.pos_int_max = np.zeros(3)
        self.pos_err_max = math.inf              # horizontal position-error radius fed back (m)
        self.wrench = np.zeros(4)
        self.att_ref = np.zeros(3)

    def set_gains(self, values: dict[str, float]) -> None:
        """Recompute K from the ``LQR_*`` weights (discrete DARE at the tick period), with the integrals.

        The integral state is kept (it is the disturbance the vehicle is holding, not a property of the
        gains); it is re-clamped to the new limits.
        """
        q, r = weights(values)
        t_i = float(values.get("LQR_T_I", LQI_T_I))
        q_i = np.diag(q)[0:3] / t_i**2 if t_i > 0.0 else np.zeros(3)
        if np.any(q_i > 0.0):
            # an axis with no integral weight would leave an undetectable marginal mode: no integral on it
            on = np.flatnonzero(q_i > 0.0)
            aa, ba = integral_model(self.a, self.b)
            keep = np.r_[np.arange(12), 12 + on]
            qa = np.zeros((keep.size, keep.size))
            qa[:12, :12] = q
            qa[12:, 12:] = np.diag(q_i[on])
            ka = lqr_gain(aa[np.ix_(keep, keep)], ba[keep], qa, r, dt=self.dt)
            self.k = ka[:, :12]
            self.k_i = np.zeros((4, 3))
            self.k_i[:, on] = ka[:, 12:]
        else:
            self.k = lqr_gain(self.a, self.b, q, r, dt=self.dt)
            self.k_i = np.zeros((4, 3))
        self.tilt_max = float(values.get("FC_TILT_MAX", self.tilt_max))
        # clamp: |K_i xi| on My (x), Mx (y) within the attitude feedback of LQI_TILT_MAX, on dT within the fraction
        lim = np.zeros(3)
        shares = (abs(self.k[2, 7]) * LQI_TILT_MAX, abs(self.k[1, 6]) * LQI_TILT_MAX,
                  LQI_THRUST_FRAC * self.mass * self.g)
        for axis, (row, share) in enumerate(zip((2, 1, 0), shares)):
            gain = abs(self.k_i[row, axis])
            if gain > 0.0:
                lim[axis] = share / gain
        self.pos_int_max = lim
        np.clip(self.pos_int, -lim, lim, out=self.pos_int)
        # the radius at which the horizontal position feedback alone asks for POS_CLIP_TILT_FRAC of FC_TILT_MAX
        k_pos = abs(self.k[2, 0])
        tilt = POS_CLIP_TILT_FRAC * self.tilt_max
        self.pos_err_max = abs(self.k[2, 7]) * tilt / k_pos if k_pos > 0.0 else math.inf

    def reset(self) -> None:
        """Zero the position-error integrals (on arm)."""
        self.pos_int[:] = 0.0

    def update(self, pos, vel, euler, omega, pos_sp, yaw_sp: float, saturation_flags: int = 0,
               attitude_sp=None) -> np.ndarray:
        """One tick; returns the wrench.  ``attitude_sp`` = (roll, pitch, yaw, thrust) holds attitude only.

        ``saturation_flags`` are last tick's allocation flags, for the integrals' anti-windup.  In attitude
        mode the integrals are held and not applied.
        """
        yaw = float(euler[2])
        c, s = math.cos(yaw), math.sin(yaw)
        e = self.x_err
        dp = np.asarray(pos, float) - np.asarray(pos_sp, float)
        dv = np.asarray(vel, float)
        # horizontal errors in the yaw-aligned frame (the model is linearised at yaw 0)
        e[0], e[1], e[2] = c * dp[0] + s * dp[1], -s * dp[0] + c * dp[1], dp[2]
        # a far target is flown towards at a bounded tilt, not with a linear law far outside its model
        r_xy = math.hypot(e[0], e[1])
        clipped = r_xy > self.pos_err_max
        if clipped:
            e[0:2] *= self.pos_err_max / r_xy
        e[3], e[4], e[5] = c * dv[0] + s * dv[1], -s * dv[0] + c * dv[1], dv[2]
        e[6], e[7] = float(euler[0]), float(euler[1])
        e[8] = (yaw - yaw_sp + math.pi) % (2.0 * math.pi) - math.pi
        e[9:12] = np.asarray(omega, float)
        thrust0 = self.mass * self.g
        if attitude_sp is not None:
            roll_d, pitch_d, yaw_d, thrust0 = attitude_sp
            e[0:6] = 0.0
            e[6] -= roll_d
            e[7] -= pitch_d
            e[8] = (yaw - yaw_d + math.pi) % (2.0 * math.pi) - math.pi
        u = -self.k @ e
        if attitude_sp is None:
            # anti-windup: freeze an axis whose output the allocation cut last tick, clamp to the limits
            sat_thr = bool(saturation_flags & FLAG_SAT_THRUST)
            sat_xy = sat_thr or clipped or bool(saturation_flags & FLAG_SAT_RP)
            xi = self.pos_int
            if not sat_xy:
                xi[0:2] += e[0:2] * self.dt
            if not sat_thr:
                xi[2] += e[2] * self.dt
            np.clip(xi, -self.pos_int_max, self.pos_int_max, out=xi)
            u -= self.k_i @ xi
        else:
            u[0] = 0.0
        # thrust: hover weight over the tilt, plus the regulator's deviation
        tilt_cos = max(math.cos(float(euler[0])) * math.cos(float(euler[1])), 0.5)
        self.wrench[0] = thrust0 / tilt_cos + u[0]
        self.wrench[1:] = u[1:]
        self.att_ref[:] = (0.0, 0.0, yaw_sp)
        return self.wrench
