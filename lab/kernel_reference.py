"""Float64 reference of every control kernel and of the whole tick: the oracle of cext.

One function per equation of the paper's Section 3, with the errata of
docs/kernels.md applied, written for clarity and not for speed: numpy float64,
libm trigonometry, ``**`` for powers.  The C kernels (cext/src) are tested
against these (tests/cext) and ``lab.kernel_bench`` times its tick against
theirs; the firmware never runs it.  The wrench map comes from
:func:`prunefc.geometry.wrench_map`, the project's single definition of C, and
the flag bits from :mod:`prunefc.conventions`, which is why it lives here and
not in cext (which imports nothing of ours).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from prunefc import geometry
from prunefc.attitude import euler_from_quaternion
from prunefc.conventions import (
    FLAG_ALLOC_REFUSE,
    FLAG_DISARMED,
    FLAG_SAT_RP,
    FLAG_SAT_THRUST,
    FLAG_SAT_YAW,
    FLAG_TILT_LIMIT,
)

CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
CHANNEL_FIELDS = ("td_r", "td_h", "delta", "beta01", "beta02", "beta03", "b",
                  "nl_h", "nl_c", "nl_r", "k1", "k2")
MODEL_FIELDS = ("dt", "mass", "g", "ixx", "iyy", "izz", "kf", "km", "speed_min",
                "speed_max", "tilt_max", "min_up_acc", "lever_ref", "guard_min")
X, Y, Z, ROLL, PITCH, YAW = range(6)


def sign(x: float) -> float:
    """sign with sign(0) = 0."""
    return float(np.sign(x))


# ------------------------------------------------------------------ eq. 34
def fal(e: float, alpha: float, delta: float) -> float:
    """Han's fal (erratum 2): e / delta^(1-alpha) inside |e| <= delta, sign(e)|e|^alpha outside."""
    if abs(e) <= delta:
        return e / delta ** (1.0 - alpha)
    return sign(e) * abs(e) ** alpha


def _fhan_terms(x1: float, x2: float, r: float, h: float) -> tuple[float, float, float, float]:
    """fhan's intermediates: y with its switching bound d0, a with its bound d."""
    d = r * h
    d0 = h * d
    y = x1 + h * x2
    a0 = math.sqrt(d * d + 8.0 * r * abs(y))
    a = x2 + 0.5 * (a0 - d) * sign(y) if abs(y) > d0 else x2 + y / h
    return y, d0, a, d


def fhan(x1: float, x2: float, r: float, h: float) -> float:
    """Han's (2009) time-optimal synthesis function (erratum 3)."""
    _, _, a, d = _fhan_terms(x1, x2, r, h)
    return -r * sign(a) if abs(a) > d else -r * a / d


def fhan_branch(x1: float, x2: float, r: float, h: float) -> int:
    """Which branches fhan takes: bit 0 |y| > d0, bit 1 |a| > d."""
    y, d0, a, d = _fhan_terms(x1, x2, r, h)
    return (1 if abs(y) > d0 else 0) | (2 if abs(a) > d else 0)


# ------------------------------------------------------------------ eqs. 31-33, 35
def td_step(v1: float, v2: float, v: float, r: float, h0: float, dt: float) -> tuple[float, float]:
    """eq. 31 with filter factor h0 and integration step dt; returns new (v1, v2)."""
    fh = fhan(v1 - v, v2, r, h0)
    return v1 + dt * v2, v2 + dt * fh


def eso_step(z: tuple[float, float, float], err: float, u: float, b01: float, b02: float,
             b03: float, b: float, delta: float, dt: float) -> tuple[float, float, float]:
    """eq. 32 (increment form) with the observation error err = z1 - y given."""
    z1, z2, z3 = z
    fe = fal(err, 0.5, delta)
    fe1 = fal(err, 0.25, delta)
    return (z1 + dt * (z2 - b01 * err),
            z2 + dt * (z3 - b02 * fe + b * u),
            z3 + dt * (-b03 * fe1))


def nlsef_fhan(e1: float, e2: float, c: float, r: float, h1: float) -> float:
    """eq. 33: u0 = -fhan(e1, c e2, r, h1)."""
    return -fhan(e1, c * e2, r, h1)


def nlsef_pd(e1: float, e2: float, k1: float, k2: float) -> float:
    """eq. 35: u0 = k1 e1 + k2 e2."""
    return k1 * e1 + k2 * e2


def nlsef_compensate(u0: float, z3: float, b: float) -> float:
    """Erratum 4, the chosen form: u = (u0 - z3) / b."""
    return (u0 - z3) / b


# ------------------------------------------------------------------ attitude, eq. 30, W
def euler_from_quat(q) -> np.ndarray:
    """ZYX Euler angles [roll, pitch, yaw] of a unit quaternion [w, x, y, z] (body to NED), as an array."""
    return np.array(euler_from_quaternion(q))


def body_z_from_quat(q) -> np.ndarray:
    """Third column of E_R_B: the body z axis expressed in NED."""
    w, x, y, z = (float(v) for v in q)
    return np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])


def virtual_to_thrust(u, psi: float, mass: float, g: float, tan_tilt_max: float,
                      min_up_acc: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """eq. 30 (NED, "u3 - g"), after the documented limits; returns ([U1, phi_d, theta_d], u used, limited)."""
    u1, u2, u3 = (float(v) for v in u)
    limited = False
    up = g - u3
    if up < min_up_acc:
        up, limited = min_up_acc, True
    hmag = math.hypot(u1, u2)
    hmax = tan_tilt_max * up
    if hmag > hmax:
        u1, u2, limited = u1 * hmax / hmag, u2 * hmax / hmag, True
    U1 = math.sqrt((mass * u1) ** 2 + (mass * u2) ** 2 + (mass * (g - up) - mass * g) ** 2)
    phi_d = -math.asin((mass * u1 * math.sin(psi) - mass * u2 * math.cos(psi)) / U1)
    theta_d = -math.asin(max(-1.0, min(1.0, (mass * u1 * math.cos(psi) + mass * u2 * math.sin(psi))
                                        / (U1 * math.cos(phi_d)))))
    return np.array([U1, phi_d, theta_d]), np.array([u1, u2, g - up]), limited


def w_inverse(euler) -> np.ndarray:
    """W^-1 of eq. 3: body rates from Euler rates."""
    ph, th = float(euler[0]), float(euler[1])
    return np.array([[1.0, 0.0, -math.sin(th)],
                     [0.0, math.cos(ph), math.sin(ph) * math.cos(th)],
                     [0.0, -math.sin(ph), math.cos(ph) * math.cos(th)]])


def w_matrix(euler) -> np.ndarray:
    """W of eq. 3 (|cos theta| kept >= 1e-3 as in the C)."""
    ph, th = float(euler[0]), float(euler[1])
    ct = math.cos(th)
    if abs(ct) < 1e-3:
        ct = math.copysign(1e-3, ct)
    tt = math.sin(th) / ct
    return np.array([[1.0, tt * math.sin(ph), tt * math.cos(ph)],
                     [0.0, math.cos(ph), -math.sin(ph)],
                     [0.0, math.sin(ph) / ct, math.cos(ph) / ct]])


def moments_from_virtual(u, euler, inertia) -> np.ndarray:
    """[U2, U3, U4] = I_B W^-1 [u4, u5, u6]."""
    return np.diag(np.asarray(inertia, float)) @ w_inverse(euler) @ np.asarray(u, float)


def virtual_from_moments(moments, euler, inertia) -> np.ndarray:
    """Inverse of :func:`moments_from_virtual`: u = W I_B^-1 M."""
    return w_matrix(euler) @ (np.asarray(moments, float) / np.asarray(inertia, float))


# ------------------------------------------------------------------ allocation, eqs. 26, 28
def wrench_map(lengths, folds, kf: float, km: float) -> np.ndarray:
    """The shared wrench map C (prunefc.geometry)."""
    return geometry.wrench_map(kf, km, geometry.rotor_positions(lengths, folds))


def row_scale(kf: float, km: float, lever_ref: float) -> np.ndarray:
    """S of the normalised map Cn = S C."""
    return np.array([1.0 / kf, 1.0 / (kf * lever_ref), 1.0 / (kf * lever_ref), 1.0 / km])


def guard_measure(C, kf: float, km: float, lever_ref: float) -> float:
    """|det Cn| / ||Cn||_F^3, a lower bound of sigma_min(Cn)."""
    cn = np.asarray(C, float) * row_scale(kf, km, lever_ref)[:, None]
    return abs(np.linalg.det(cn)) / np.linalg.norm(cn) ** 3


def alloc_invert(C, kf: float, km: float, lever_ref: float, guard_min: float):
    """(guard, Cn^-1 or None when refused)."""
    g = guard_measure(C, kf, km, lever_ref)
    if g < guard_min:
        return g, None
    cn = np.asarray(C, float) * row_scale(kf, km, lever_ref)[:, None]
    return g, np.linalg.inv(cn)


def _max_step(base, d, lo, hi) -> float:
    """Largest s in [0, 1] with lo <= base + s d <= hi elementwise, or -1 if none."""
    s_lo, s_hi = 0.0, 1.0
    for bi, di in zip(base, d):
        if di > 0:
            s_lo, s_hi = max(s_lo, (lo - bi) / di), min(s_hi, (hi - bi) / di)
        elif di < 0:
            s_lo, s_hi = max(s_lo, (hi - bi) / di), min(s_hi, (lo - bi) / di)
        elif not lo <= bi <= hi:
            return -1.0
    return s_hi if s_lo <= s_hi else -1.0


def alloc_saturate(cn_inv, U, kf, km, lever_ref, n2_min, n2_max) -> tuple[np.ndarray, int]:
    """n^2 = C^-1 U; out of range: yaw scaled first, then roll/pitch, then thrust (as alloc.c)."""
    su = np.asarray(U, float) * row_scale(kf, km, lever_ref)
    base = cn_inv[:, 0] * su[0]
    rp = cn_inv[:, 1] * su[1] + cn_inv[:, 2] * su[2]
    yw = cn_inv[:, 3] * su[3]
    trp = base + rp
    full = trp + yw
    if np.all((full >= n2_min) & (full <= n2_max)):
        return full, 0
    flags = 0
    s = _max_step(trp, yw, n2_min, n2_max)
    if s < 0:
        s = _max_step(base, rp, n2_min, n2_max)
        if s < 0:
            k = n2_max / base.max() if base.max() > n2_max else 1.0
            base = np.clip(base * k, n2_min, n2_max)
            flags |= FLAG_SAT_THRUST
            s = max(0.0, _max_step(base, rp, n2_min, n2_max))
        if s < 1.0:
            flags |= FLAG_SAT_RP
        trp = base + s * rp
        s = max(0.0, _max_step(trp, yw, n2_min, n2_max))
    if s < 1.0:
        flags |= FLAG_SAT_YAW
    return np.clip(trp + s * yw, n2_min, n2_max), flags


def wrap_pi(x: float) -> float:
    """One wrap into [-pi, pi) (as the C, for |x| < 3 pi)."""
    if x >= math.pi:
        return x - 2.0 * math.pi
    if x < -math.pi:
        return x + 2.0 * math.pi
    return x


# ------------------------------------------------------------------ the tick
@dataclass
class TickOutput:
    """What one reference tick produces (same fields as pfc_output_t)."""
    rotor_cmd: np.ndarray
    U: np.ndarray
    U_ach: np.ndarray
    att_ref: np.ndarray
    euler: np.ndarray
    guard: float
    flags: int


@dataclass
class ReferenceController:
    """The whole ADRC tick in float64, structured as cext/src/tick.c.

    ``params`` is an array in ``cext.PARAM_NAMES`` order (channels then model).
    """
    params: np.ndarray
    td: np.ndarray = field(default_factory=lambda: np.zeros((6, 2)))
    eso: np.ndarray = field(default_factory=lambda: np.zeros((6, 3)))
    u: np.ndarray = field(default_factory=lambda: np.zeros(6))
    cn_inv: np.ndarray = field(default_factory=lambda: np.eye(4))
    initialised: bool = False

    def __post_init__(self):
        self.params = np.asarray(self.params, dtype=float)
        self.reset()

    def ch(self, i: int) -> dict[str, float]:
        """Gains of channel i by field name."""
        n = len(CHANNEL_FIELDS)
        return dict(zip(CHANNEL_FIELDS, self.params[i * n:(i + 1) * n]))

    @property
    def model(self) -> dict[str, float]:
        """Model values by field name."""
        return dict(zip(MODEL_FIELDS, self.params[6 * len(CHANNEL_FIELDS):]))

    def reset(self) -> None:
        """As pfc_ctrl_reset: zero states, nominal X map as the last good inverse."""
        m = self.model
        self.td[:] = 0.0
        self.eso[:] = 0.0
        self.u[:] = 0.0
        C = wrench_map([m["lever_ref"]] * 4, [0.0] * 4, m["kf"], m["km"])
        self.cn_inv = alloc_invert(C, m["kf"], m["km"], m["lever_ref"], 0.0)[1]
        self.initialised = False

    def _seed(self, pos, euler) -> None:
        for i in range(6):
            y = pos[i] if i < 3 else euler[i - 3]
            self.td[i] = (y, 0.0)
            self.eso[i] = (y, 0.0, 0.0)
            self.u[i] = 0.0
        self.initialised = True

    def _eso(self, i: int, y: float) -> None:
        c, m = self.ch(i), self.model
        err = self.eso[i, 0] - y
        if i == YAW:
            err = wrap_pi(err)
        self.eso[i] = eso_step(self.eso[i], err, self.u[i], c["beta01"], c["beta02"], c["beta03"],
                               c["b"], c["delta"], m["dt"])
        if i == YAW:
            self.eso[i, 0] = wrap_pi(self.eso[i, 0])

    def _td(self, i: int, ref: float) -> None:
        c, m = self.ch(i), self.model
        if i == YAW:
            ref = self.td[i, 0] - wrap_pi(self.td[i, 0] - ref)
        self.td[i] = td_step(self.td[i, 0], self.td[i, 1], ref, c["td_r"], c["td_h"], m["dt"])
        if i == YAW:
            self.td[i, 0] = wrap_pi(self.td[i, 0])

    def _nlsef(self, i: int) -> float:
        c = self.ch(i)
        e1 = self.td[i, 0] - self.eso[i, 0]
        if i == YAW:
            e1 = wrap_pi(e1)
        e2 = self.td[i, 1] - self.eso[i, 1]
        u0 = nlsef_pd(e1, e2, c["k1"], c["k2"]) if i == Z else nlsef_fhan(e1, e2, c["nl_c"], c["nl_r"], c["nl_h"])
        return nlsef_compensate(u0, self.eso[i, 2], c["b"])

    def tick(self, pos, vel, quat, omega, arm_len, fold, sp, mode: int, armed: bool) -> TickOutput:
        """One tick; same inputs as pfc_input_t (vel and omega unused by ADRC)."""
        m = self.model
        flags = 0
        euler = euler_from_quat(quat)
        zb = body_z_from_quat(quat)
        C = wrench_map(arm_len, fold, m["kf"], m["km"])
        guard, inv = alloc_invert(C, m["kf"], m["km"], m["lever_ref"], m["guard_min"])
        if inv is None:
            flags |= FLAG_ALLOC_REFUSE
        else:
            self.cn_inv = inv
        if not armed or not self.initialised:
            self._seed(pos, euler)
        if not armed:
            z4 = np.zeros(4)
            return TickOutput(np.full(4, m["speed_min"]), z4, z4.copy(), euler.copy(), euler,
                              guard, flags | FLAG_DISARMED)
        for i in range(3):
            self._eso(i, float(pos[i]))
        if mode == 0:
            uv = np.zeros(3)
            for i in range(3):
                self._td(i, float(sp[i]))
                uv[i] = self._nlsef(i)
            tilt = min(max(m["tilt_max"], 0.0), float(np.float32(1.4)))     # as tick.c
            conv, _, limited = virtual_to_thrust(uv, euler[2], m["mass"], m["g"], math.tan(tilt),
                                                 m["min_up_acc"])
            if limited:
                flags |= FLAG_TILT_LIMIT
            U1, att_ref = conv[0], np.array([conv[1], conv[2], float(sp[3])])
        else:
            for i in range(3):
                self.td[i] = self.eso[i, :2]
            U1, att_ref = float(sp[3]), np.array([float(sp[0]), float(sp[1]), float(sp[2])])
        ua = np.zeros(3)
        for j in range(3):
            i = ROLL + j
            self._eso(i, euler[j])
            self._td(i, att_ref[j])
            ua[j] = self._nlsef(i)
        U = np.concatenate([[U1], moments_from_virtual(ua, euler, [m["ixx"], m["iyy"], m["izz"]])])
        n2, sflags = alloc_saturate(self.cn_inv, U, m["kf"], m["km"], m["lever_ref"],
                                    m["speed_min"] ** 2, m["speed_max"] ** 2)
        flags |= sflags
        Wa = C @ n2
        acc = Wa[0] / m["mass"]
        self.u[X], self.u[Y], self.u[Z] = -acc * zb[0], -acc * zb[1], m["g"] - acc * zb[2]
        self.u[ROLL:] = virtual_from_moments(Wa[1:], euler, [m["ixx"], m["iyy"], m["izz"]])
        return TickOutput(np.sqrt(n2), U, Wa, att_ref, euler, guard, flags)
