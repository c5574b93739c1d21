"""Input vectors for the float32 tick (``pfc_input_t`` as raw words), and a host
closed loop that records a realistic trace.

Layout (cext/include/pfc.h): pos[3] vel[3] quat[4] omega[3] arm_len[4] fold[4]
sp[4] (float32), mode, armed (int32) = 27 words.
"""
from __future__ import annotations

import ctypes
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
