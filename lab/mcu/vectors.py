"""Input vectors for the float32 tick (``pfc_input_t`` as raw words), and a host
closed loop that records a realistic trace; sensor traces for the onboard estimator.

Layout (cext/include/pfc.h): pos[3] vel[3] quat[4] omega[3] arm_len[4] fold[4]
sp[4] (float32), mode, armed (int32) = 27 words.  The estimator's (runtime/shim_est.c):
time_usec (2 words), pfc_sens_t (19 float32, updated) = 22 words in, 34 out.
"""
from __future__ import annotations

import ctypes
import math
import struct

import numpy as np

N_IN = 27
N_OUT = 20
_FMT_IN = "<25f2i"


def pack_input(pos, vel, quat, omega, arm_len, fold, sp, mode: int = 0, armed: int = 1) -> bytes:
    """Raw words of one ``pfc_input_t`` (values rounded to float32)."""
    vals = [*pos, *vel, *quat, *omega, *arm_len, *fold, *sp]
    return struct.pack(_FMT_IN, *np.float32(vals).tolist(), int(mode), int(armed))


def hover_input(z: float = -2.0) -> bytes:
    """Hovering at the set point, level, arms at 0.2 m, no fold: the typical path."""
    return pack_input((0, 0, z), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), (0.2,) * 4, (0,) * 4,
                      (0, 0, z, 0))


def random_inputs(rng: np.random.Generator, n: int) -> list[bytes]:
    """Random but physical inputs: unit quaternions, arms and folds in range, both modes."""
    out = []
    for _ in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        if q[0] < 0:
            q = -q
        tilt_scale = rng.choice([0.05, 0.3, 1.0])
        q[1:] *= tilt_scale
        q /= np.linalg.norm(q)
        mode = 1 if rng.random() < 0.2 else 0
        sp = (rng.uniform(-0.5, 0.5, 3).tolist() + [rng.uniform(20, 600)]) if mode else (
            rng.uniform(-10, 10, 3).tolist() + [rng.uniform(-3.1, 3.1)])
        out.append(pack_input(rng.uniform(-10, 10, 3), rng.uniform(-5, 5, 3), q,
                              rng.uniform(-2, 2, 3), rng.uniform(0.15, 0.25, 4),
                              rng.uniform(-0.785, 0.785, 4), sp, mode, 1 if rng.random() < 0.95 else 0))
    return out


def extreme_inputs() -> list[bytes]:
    """Hand-made inputs that push the tick to its limits: far set points (fhan and fal
    outside their linear zones, tilt limit), saturating thrust both ways, folded arms
    near the allocation guard, attitude mode with a large thrust request."""
    cases = []
    for sp, quat, arms, folds, mode in (
            ((50, -50, -60, 3.0), (1, 0, 0, 0), (0.25,) * 4, (0,) * 4, 0),
            ((-50, 50, 40, -3.0), (0.9, 0.3, -0.3, 0.1), (0.15,) * 4, (0.7, -0.7, 0.7, -0.7), 0),
            ((0, 0, -200, 0), (1, 0, 0, 0), (0.2,) * 4, (0.78, 0.78, 0.78, 0.78), 0),
            ((0.5, -0.5, 3.0, 2000.0), (0.95, 0.2, 0.2, 0.1), (0.25, 0.15, 0.25, 0.15),
             (0.5, -0.5, -0.5, 0.5), 1),
            ((0.0, 0.0, 0.0, 0.0), (1, 0, 0, 0), (0.2,) * 4, (0,) * 4, 1),
            ((3, 3, 30, 1.0), (0.7, 0.7, 0.1, 0.1), (0.25, 0.25, 0.15, 0.15), (0.78, -0.78, 0, 0), 0),
            ((1, 1, -3, -2.5), (0.70710678, 0, 0.70710678, 0), (0.2,) * 4, (0,) * 4, 0),   # pitch 90: gimbal lock
            ((0, 0, -3, 3.1), (0, 1, 0, 0), (0.2,) * 4, (0,) * 4, 0),                      # upside down
            ((0, 0, -3, 0), (1, 0, 0, 0), (0.15, 0.25, 0.15, 0.25), (0.785, 0.785, -0.785, -0.785), 0)):
        q = np.asarray(quat, float)
        q /= np.linalg.norm(q)
        cases.append(pack_input((0, 0, -2), (0, 0, 0), q, (0, 0, 0), arms, folds, sp, mode, 1))
    return cases


class HostTick:
    """The host build of a kernel set through ctypes, with the shim ABI."""

    def __init__(self, library_path: str):
        self.lib = ctypes.CDLL(str(library_path))
        self.lib.shim_info.restype = ctypes.c_uint32
        self.lib.shim_state.restype = ctypes.c_void_p
        self.words_in = self.lib.shim_info(1)
        self.words_out = self.lib.shim_info(2)
        self.state_bytes = self.lib.shim_info(0)
        self._in = ctypes.create_string_buffer(4 * self.words_in)
        self._out = ctypes.create_string_buffer(4 * self.words_out)
        self.lib.shim_init()

    def reset(self) -> None:
        self.lib.shim_init()

    def tick(self, words_in: bytes) -> bytes:
        ctypes.memmove(self._in, words_in, len(words_in))
        self.lib.shim_tick(self._in, self._out)
        return self._out.raw

    def state(self) -> bytes:
        return ctypes.string_at(self.lib.shim_state(), self.state_bytes)


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def record_closed_loop(host: HostTick, n: int = 3000, seed: int = 0) -> list[bytes]:
    """Fly the host tick in a closed loop and return the input of every tick.

    The plant is deliberately simple and independent of sim_bridge: a rigid body
    (m = 37.06 kg, I = diag(16.38, 16.38, 30.65)) driven by the tick's own achieved
    wrench ``U_ach`` (thrust along -z_B, body moments), integrated in float64 with
    1 ms Euler steps, a small seeded force disturbance, and a set-point schedule
    (climb 1.5 m, side step, yaw turn, a fold of two arms halfway).  The trace is
    what the MCU build then replays; its realism only matters for covering typical
    branches, the comparison itself is bit for bit."""
    rng = np.random.Generator(np.random.PCG64(seed))
    m, g, dt = 37.06, 9.76, 0.001
    inertia = np.array([16.38, 16.38, 30.65])
    pos = np.array([0.0, 0.0, -2.0])
    vel = np.zeros(3)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    w = np.zeros(3)
    host.reset()
    trace = []
    for k in range(n):
        t = k * dt
        sp = (0.0, 0.0, -2.0, 0.0) if t < 0.2 else ((0.5, -0.3, -3.5, 0.4) if t < 1.5 else (1.0, 0.5, -3.0, -0.3))
        folds = (0.0,) * 4 if t < 1.0 else (0.3, 0.0, 0.3, 0.0)
        words = pack_input(pos, vel, q, w, (0.2,) * 4, folds, sp, 0, 1)
        trace.append(words)
        out = struct.unpack("<19fI", host.tick(words))
        thrust, moments = out[8], np.array(out[9:12])
        w_, x, y, z = q
        body_z = np.array([2 * (x * z + w_ * y), 2 * (y * z - w_ * x), 1 - 2 * (x * x + y * y)])
        acc = np.array([0.0, 0.0, g]) - thrust / m * body_z + rng.normal(0, 0.05, 3)
        vel = vel + dt * acc
        pos = pos + dt * vel
        wdot = (moments - np.cross(w, inertia * w)) / inertia
        w = w + dt * wdot
        q = q + 0.5 * dt * _quat_mul(q, np.array([0.0, *w]))
        q /= np.linalg.norm(q)
    return trace


def record_plant_loop(host: HostTick, n: int = 2000, seed: int = 0) -> list[bytes] | None:
    """Fly the host tick against the project's own 6-DOF plant (sim_bridge.Plant, paper
    airframe, Dryden turbulence, a fold of two arms) through prunefc.hilcodec, exactly
    as the lockstep HIL path rounds things; return every tick's input words.

    None when the plant is not importable (the MCU figures do not depend on it)."""
    try:
        from prunefc import hilcodec
        from prunefc.airframe import load_airframe
        from sim_bridge.plant import Plant
    except ImportError:
        return None
    af = load_airframe("paper")
    plant = Plant(af, dt=0.001, seed=seed, backend="c")
    plant.set_wind(steady_ned=(1.0, -0.5, 0.0), w20=2.0)
    plant.reset(position_ned=(0.0, 0.0, -2.0), on_ground=False)
    host.reset()
    speed_max = float(af.speed_max)
    trace = []
    for k in range(n):
        t = k * 0.001
        sp = (0.0, 0.0, -2.0, 0.0) if t < 0.3 else (0.4, -0.2, -2.8, 0.3)
        folds_cmd = (0.0,) * 4 if t < 0.8 else (0.35, 0.0, 0.35, 0.0)
        pos, vel, q, w, arms, folds = hilcodec.measurement_from_plant(
            plant.position_ned, plant.velocity_ned, plant.quaternion, plant.omega_body,
            plant.arm_lengths, plant.fold_angles)
        words = pack_input(pos, vel, q, w, arms, folds, sp, 0, 1)
        trace.append(words)
        out = struct.unpack("<19fI", host.tick(words))
        controls = hilcodec.encode_rotor_controls(out[0:4], speed_max)
        lengths, fold_c = hilcodec.arm_commands((0.2,) * 4, folds_cmd)
        plant.step(hilcodec.decode_rotor_controls(controls, speed_max), lengths, fold_c)
    return trace


# ---------------------------------------------------------------------------------------
# The onboard estimator (cext/include/pfc_est.h) through runtime/shim_est.c: in = time_usec
# (2 words, low first), the 19 floats of pfc_sens_t, the updated bits (22 words); out = the
# 33 words of pfc_est_output_t and the job the tick ran (34 words).
SENS_NFLOATS = 19
EST_N_IN = SENS_NFLOATS + 3
EST_N_OUT = 34
SENS_IMU, SENS_MAG, SENS_BARO, SENS_GPS, SENS_GPS_YAW = 1, 2, 4, 8, 16
_SENS = struct.Struct(f"<II{SENS_NFLOATS}fI")
MAG_NED = (0.216, 0.0, 0.424)       # pfc_est_params_default's earth field (gauss)
G_EST = 9.80665                     # pfc_est_params_default's g


def pack_sens(time_usec: int, gyro, accel, mag, baro_alt, gps_pos, gps_vel, gps_eph, gps_epv,
              updated: int, gps_yaw: float = 0.0) -> bytes:
    """Raw words of one estimator input (values rounded to float32)."""
    vals = np.float32([*gyro, *accel, *mag, baro_alt, *gps_pos, *gps_vel, gps_eph, gps_epv, gps_yaw]).tolist()
    t = int(time_usec)
    return _SENS.pack(t & 0xFFFFFFFF, t >> 32, *vals, int(updated))


def unpack_sens_trace(trace: list[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time_usec uint64 (n,), sens float32 (n, SENS_NFLOATS), updated uint32 (n,)) of a packed trace,
    the arrays ``cext._kernels.Estimator.run`` takes."""
    raw = np.frombuffer(b"".join(trace), dtype="<u4").reshape(len(trace), EST_N_IN)
    tus = raw[:, 0].astype(np.uint64) | (raw[:, 1].astype(np.uint64) << np.uint64(32))
    sens = np.ascontiguousarray(raw[:, 2:2 + SENS_NFLOATS]).view(np.float32)
    return tus, np.ascontiguousarray(sens), np.ascontiguousarray(raw[:, 2 + SENS_NFLOATS])


def _quat_exp(a) -> np.ndarray:
    """Unit quaternion of a rotation vector."""
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        return np.array([1.0, 0.5 * a[0], 0.5 * a[1], 0.5 * a[2]])
    s = math.sin(0.5 * n) / n
    return np.array([math.cos(0.5 * n), s * a[0], s * a[1], s * a[2]])


def synthetic_sensor_trace(n: int = 3000, seed: int = 0, gps_gap: tuple[float, float] | None = (1.0, 2.2),
                           t0_usec: int = 5_000_000) -> list[bytes]:
    """A 1 kHz sensor trace of a kinematic flight, packed for the estimator shim.

    Independent of sim_bridge and of the estimator's C: at rest for 0.5 s (the alignment
    sees gravity), then smooth NED accelerations (<= 0.8 m/s^2) and body rates (<= 0.25
    rad/s) ramped in over 1 s, integrated in float64 (midpoint quaternion steps, trapezoidal
    velocity and position).  IMU every tick (constant gyro and accel biases, white noise of
    the ICM-42688-P class), magnetometer every 10 ticks, baro every 20 (0.7 m offset, 0.1 m
    noise), GPS every 100 (RTK-class noise, describing the state 80 ms earlier: the default
    EKF_GPS_DELAY), all four on the same tick every 100 ticks (the estimator's heaviest
    coincidence), and no GPS during ``gps_gap`` (s) so that the baro fallback fusion, the
    held innovations' expiry and the re-acquisition run.  The fixes after the gap carry a
    dual-antenna heading (0.8 deg noise), so both heading sources and the switch between
    them run.  Its realism only matters for the
    branches it covers (gates pass, fusions run); the comparison is bit for bit."""
    rng = np.random.Generator(np.random.PCG64(seed + 7))
    dt = 0.001
    t = np.arange(n) * dt

    def envelope(tt):
        x = np.clip((np.asarray(tt) - 0.5) / 1.0, 0.0, 1.0)
        return x * x * x * (10 - 15 * x + 6 * x * x)

    def accel_ned(tt):
        e = envelope(tt)
        return np.stack([0.8 * e * np.sin(0.9 * tt), 0.6 * e * np.sin(1.3 * tt + 0.5),
                         0.3 * e * np.sin(0.7 * tt)], -1)

    def omega_body(tt):
        e = envelope(tt)
        return np.stack([0.20 * e * np.sin(1.1 * tt), 0.15 * e * np.sin(0.8 * tt + 1.0),
                         0.25 * e * np.sin(0.5 * tt)], -1)

    # translation: trapezoid on a 10x finer grid, sampled at the ticks
    sub = 10
    tf = np.arange(n * sub + 1) * (dt / sub)
    af = accel_ned(tf)
    vf = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (af[1:] + af[:-1]) * (dt / sub), axis=0)])
    pf = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vf[1:] + vf[:-1]) * (dt / sub), axis=0)])
    pf += np.array([0.0, 0.0, -2.0])
    pos, vel, acc = pf[::sub][:n], vf[::sub][:n], af[::sub][:n]
    # rotation: midpoint steps of the body rate (exact exponential per step)
    w_tick = omega_body(t)
    w_mid = omega_body(t + 0.5 * dt)
    roll, pitch, yaw = 0.02, -0.015, 0.3
    cr, sr, cp, sp, cy, sy = (math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2),
                              math.sin(pitch / 2), math.cos(yaw / 2), math.sin(yaw / 2))
    q = np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])
    qs = np.empty((n, 4))
    for k in range(n):
        qs[k] = q
        q = _quat_mul(q, _quat_exp(w_mid[k] * dt))
        q /= math.sqrt(float(q @ q))
    w_, x, y, z = qs.T
    R = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w_ * z), 2 * (x * z + w_ * y)], -1),
                  np.stack([2 * (x * y + w_ * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w_ * x)], -1),
                  np.stack([2 * (x * z - w_ * y), 2 * (y * z + w_ * x), 1 - 2 * (x * x + y * y)], -1)], -2)
    g_bias, a_bias = np.array([0.004, -0.003, 0.002]), np.array([0.03, -0.02, 0.04])
    f_b = np.einsum("nji,nj->ni", R, acc - np.array([0.0, 0.0, G_EST]))
    gyro = w_tick + g_bias + rng.normal(0.0, 4.9e-5 * math.sqrt(1000.0), (n, 3))
    accel = f_b + a_bias + rng.normal(0.0, 6.9e-4 * math.sqrt(1000.0), (n, 3))
    mag = np.einsum("nji,j->ni", R, np.array(MAG_NED)) + rng.normal(0.0, 0.003, (n, 3))
    baro = -pos[:, 2] + 0.7 + rng.normal(0.0, 0.1, n)
    lag = 80                                           # ticks: the 0.08 s GPS delay
    old = np.maximum(np.arange(n) - lag, 0)
    gps_pos = pos[old] + rng.normal(0.0, 1.0, (n, 3)) * np.array([0.015, 0.015, 0.025])
    gps_vel = vel[old] + rng.normal(0.0, 0.02, (n, 3))
    idx = np.arange(n)
    upd = np.full(n, SENS_IMU, dtype=np.uint32)
    upd[idx % 10 == 0] |= SENS_MAG
    upd[idx % 20 == 0] |= SENS_BARO
    gps = idx % 100 == 0
    if gps_gap:
        gps &= ~((gps_gap[0] <= t) & (t < gps_gap[1]))
    upd[gps] |= SENS_GPS
    yaw_from = gps_gap[1] if gps_gap else 0.5 * n * dt
    upd[gps & (t >= yaw_from)] |= SENS_GPS_YAW
    heading = np.arctan2(R[old, 1, 0], R[old, 0, 0]) + rng.normal(0.0, 0.014, n)
    sens = np.concatenate([gyro, accel, mag, baro[:, None], gps_pos, gps_vel,
                           np.full((n, 1), 0.015), np.full((n, 1), 0.025), heading[:, None]], axis=1).astype("<f4")
    tus = (t0_usec + 1000 * idx).astype(np.uint64)
    words = np.empty((n, EST_N_IN), dtype="<u4")
    words[:, 0] = (tus & np.uint64(0xFFFFFFFF)).astype(np.uint32)
    words[:, 1] = (tus >> np.uint64(32)).astype(np.uint32)
    words[:, 2:2 + SENS_NFLOATS] = sens.view("<u4")
    words[:, 2 + SENS_NFLOATS] = upd
    return [row.tobytes() for row in words]


def record_sim_sensor_trace(host: HostTick, n: int = 2000, seed: int = 0) -> list[bytes] | None:
    """The estimator's inputs on a flight of the project's own plant and sensor models:
    sim_bridge.Plant (paper airframe, Dryden turbulence) flown by the float32 host tick on
    the plant's state, as :func:`record_plant_loop`, with the airframe's sensor suite
    (sim_bridge.sensor_models) sampled every tick and decoded by the firmware's drivers
    (firmware_py.sensing, through the HIL wire fields), exactly as the in-process loop
    feeds the onboard estimator.  ``host`` is the float32 controller's host build.

    None when the simulator or the firmware drivers are not importable."""
    try:
        from firmware_py.sensing import SensorInput
        from prunefc import hilcodec
        from prunefc.airframe import load_airframe
        from prunefc.dialect import mavlink
        from sim_bridge.encoders import SensorEncoder
        from sim_bridge.hil import make_sensors
        from sim_bridge.plant import Plant
    except ImportError:
        return None
    af = load_airframe("paper")
    plant = Plant(af, dt=0.001, seed=seed, backend="c")
    plant.set_wind(steady_ned=(1.0, -0.5, 0.0), w20=2.0)
    plant.reset(position_ned=(0.0, 0.0, -2.0), on_ground=False)
    suite = make_sensors(af, None, seed)
    suite.reset(plant)
    fields = SensorEncoder(mavlink()).wire_fields
    sens = SensorInput()
    host.reset()
    speed_max = float(af.speed_max)
    trace = []
    for k in range(n):
        t = k * 0.001
        r = suite.sample(plant)
        for mid, f in fields(r):
            sens.feed(mid, f)
        trace.append(pack_sens(r.time_usec, sens.gyro, sens.accel, sens.mag, sens.baro_alt, sens.gps_pos,
                               sens.gps_vel, sens.gps_eph, sens.gps_epv, sens.updated, sens.gps_yaw))
        sens.consumed()
        sp = (0.0, 0.0, -2.0, 0.0) if t < 0.3 else (0.4, -0.2, -2.8, 0.3)
        pos, vel, q, w, arms, folds = hilcodec.measurement_from_plant(
            plant.position_ned, plant.velocity_ned, plant.quaternion, plant.omega_body,
            plant.arm_lengths, plant.fold_angles)
        out = struct.unpack("<19fI", host.tick(pack_input(pos, vel, q, w, arms, folds, sp, 0, 1)))
        controls = hilcodec.encode_rotor_controls(out[0:4], speed_max)
        lengths, fold_c = hilcodec.arm_commands((0.2,) * 4, (0.0,) * 4)
        plant.step(hilcodec.decode_rotor_controls(controls, speed_max), lengths, fold_c)
    return trace
