"""What each kernel set is fed: typical input, random and extreme inputs, closed-loop
traces, and how its branchy leaf kernels are forced for the worst-path bound.

A workload knows the kernel set's input layout; the rest of the harness only sees
raw words.  ``float32`` is the real tick (cext); ``selftest_q`` is the harness's own
Q16.16 stand-in for the FPU-less route.  The cext fixed-point kernels get a workload
when they exist (their input layout is theirs to define).
"""
from __future__ import annotations

import struct
from typing import Any, Callable

import numpy as np

from . import vectors
from .emulator import SCRATCH, Counter, Machine

CostFn = Callable[..., int]


class Workload:
    """Inputs of one kernel set."""

    reset_every = 20          # random vectors: state reset period (keeps observers finite)

    def bind(self, host: vectors.HostTick) -> None:
        """Called once the host build is loaded (workloads that convert inputs use it)."""

    def typical(self) -> bytes:
        raise NotImplementedError

    def randoms(self, rng: np.random.Generator, n: int) -> list[bytes]:
        raise NotImplementedError

    def extremes(self) -> list[bytes]:
        return []

    def traces(self, host: vectors.HostTick, n: int, seed: int) -> dict[str, list[bytes] | None]:
        """Named closed-loop traces recorded on the host build (None: not available)."""
        return {}

    def leaf_worst(self, machine: Machine, counter: Counter) -> dict[str, dict[str, Any]]:
        """Per-branch cost of the leaf kernels, by direct calls (see budget.worst_bound)."""
        return {}


def _cost(machine: Machine, counter: Counter, name: str, ints=(), floats=()) -> int:
    _, _, trace = machine.traced_call(name, ints, floats)
    return counter.profile(trace, 0, entry=name, count=name).cycles


class Float32Workload(Workload):
    """The cext float32 tick (``pfc_input_t`` words, lab.mcu.vectors)."""

    def typical(self) -> bytes:
        return vectors.hover_input()

    def randoms(self, rng, n):
        return vectors.random_inputs(rng, n)

    def extremes(self):
        return vectors.extreme_inputs()

    def traces(self, host, n, seed):
        return {"trace": vectors.record_closed_loop(host, n, seed),
                "plant_trace": vectors.record_plant_loop(host, n, seed)}

    #: leaf kernels whose branches are forced directly for the worst-path bound
    LEAF_KERNELS = ("pfc_fhan", "pfc_fal_half", "pfc_fal_quarter", "pfc_alloc_saturate")

    def leaf_worst(self, machine, counter):
        res: dict[str, dict[str, Any]] = {}

        def cost(name: str, ints=(), floats=()) -> int:
            return _cost(machine, counter, name, ints, floats)

        # fhan(x1, x2, r, h): the four branch combinations of Han's form, at the gains in use
        fh = {}
        for r, h in ((0.98, 0.001), (21.0, 0.001), (5.81, 0.001), (0.42, 5.1), (2.11, 1.0), (4.0, 1.0)):
            pairs = [(x1, x2) for x1 in (0.0, 1e-7, -1e-7, 1e-4, -3e-3, 0.5, -20.0, 300.0)
                     for x2 in (0.0, 1e-4, -1e-3, 0.05, -2.0, 40.0)]
            pairs += [(-h * x2, x2) for x2 in (40.0, -3.0, 0.5)]     # y = 0 with a fast x2: |y| <= d0, |a| > d
            d = r * h
            for y in (3 * h * d, 0.7, -25.0):                        # on the switching curve: |y| > d0, a ~ 0
                x2 = -0.5 * (float(np.sqrt(d * d + 8 * r * abs(y))) - d) * float(np.sign(y))
                pairs.append((y - h * x2, x2))
            for x1, x2 in pairs:
                c = cost("pfc_fhan", (), (x1, x2, r, h))
                code = _fhan_branch(machine, x1, x2, r, h)
                fh[code] = max(fh.get(code, 0), c)
        # branch code bit 0: |y| > d0 (square-root branch), bit 1: |a| > d (bang-bang branch)
        res["pfc_fhan"] = {"worst": max(fh.values()), "per_branch": {f"{k:02b}": v for k, v in sorted(fh.items())}}
        for name in ("pfc_fal_half", "pfc_fal_quarter"):
            inside = max(cost(name, (), (e, 0.004)) for e in (0.0, 0.002, -0.001, 0.004))
            outside = max(cost(name, (), (e, 0.004)) for e in (0.0041, -0.5, 30.0))
            res[name] = {"worst": max(inside, outside), "per_branch": {"inside": inside, "outside": outside}}
        res["pfc_alloc_saturate"] = saturate_worst(machine, counter)
        return res


def saturate_worst(machine: Machine, counter: Counter) -> dict[str, Any]:
    """pfc_alloc_saturate's stages by direct calls (the float32 tick's and the baselines'):
    the nominal inverse map, then wrenches that saturate nothing, thrust, roll/pitch, yaw."""
    def cost(name: str, ints=(), floats=()) -> int:
        return _cost(machine, counter, name, ints, floats)
    cn_inv, u_addr, n2_addr = SCRATCH + 0x1000, SCRATCH + 0x1100, SCRATCH + 0x1200
    c_addr, len_addr, fold_addr = SCRATCH + 0x1300, SCRATCH + 0x1400, SCRATCH + 0x1500
    kf, km, lref = 6.33e-5, 6.1e-7, 0.2
    machine.write(len_addr, struct.pack("<4f", *(0.2,) * 4))
    machine.write(fold_addr, struct.pack("<4f", *(0.0,) * 4))
    machine.call_vfp("pfc_wrench_map", (len_addr, fold_addr, c_addr), (kf, km))
    machine.call_vfp("pfc_alloc_invert", (c_addr, cn_inv), (kf, km, lref, 0.0))
    sat = {}
    for label, U in (("none", (363.0, 0.0, 0.0, 0.0)), ("thrust_high", (2000.0, 0.0, 0.0, 0.0)),
                     ("thrust_low", (-50.0, 5.0, -5.0, 0.1)), ("roll_pitch", (363.0, 60.0, -60.0, 0.0)),
                     ("yaw", (363.0, 0.0, 0.0, 5.0)), ("all", (1500.0, 80.0, 80.0, 8.0)),
                     ("all_low", (5.0, -80.0, 80.0, -8.0))):
        machine.write(u_addr, struct.pack("<4f", *U))
        sat[label] = cost("pfc_alloc_saturate", (cn_inv, u_addr, n2_addr), (kf, km, lref, 0.0, 1800.0 ** 2))
    return {"worst": max(sat.values()), "per_branch": sat}


def _fhan_branch(machine: Machine, x1: float, x2: float, r: float, h: float) -> int:
    """Which branches fhan takes at these arguments (the kernels' own pfc_fhan_branch), -1 if absent."""
    if "pfc_fhan_branch" not in machine.elf.symbols:
        return -1
    machine.call_vfp("pfc_fhan_branch", (), (x1, x2, r, h))
    return machine.uc.reg_read(machine._arm.UC_ARM_REG_R0)


Q_ONE = 65536


def _q(x: float) -> int:
    return int(round(x * Q_ONE)) & 0xFFFFFFFF


class SelftestQWorkload(Workload):
    """The harness's Q16.16 stand-in (runtime/selftest_q.c): 4 set points, 4 measurements."""

    def typical(self) -> bytes:
        return struct.pack("<8i", *(Q_ONE,) * 4, *(Q_ONE,) * 4)

    def randoms(self, rng, n):
        return [struct.pack("<8i", *rng.integers(-20 * Q_ONE, 20 * Q_ONE, 8)) for _ in range(n)]

    def extremes(self):
        return [struct.pack("<8i", *(30000 * Q_ONE,) * 4, *(-30000 * Q_ONE,) * 4),
                struct.pack("<8i", 5 * Q_ONE, -5 * Q_ONE, 0, 1, 0, 0, 0, 0)]

    def traces(self, host, n, seed):
        y = np.zeros(4)
        v = np.zeros(4)
        host.reset()
        trace = []
        for k in range(n):
            ref = np.array([1.0, -0.5, 0.25, 2.0]) if k > 100 else np.zeros(4)
            words = struct.pack("<8i", *[int(round(x * Q_ONE)) for x in (*ref, *y)])
            trace.append(words)
            u = np.array(struct.unpack("<4i", host.tick(words))) / Q_ONE
            v += 0.001 * u               # double integrator plant
            y += 0.001 * v
        return {"trace": trace}

    def leaf_worst(self, machine, counter):
        fh = {}
        for x1 in (0, 1, -1, 66, -3 * Q_ONE, 40 * Q_ONE):
            for x2 in (0, 3, -2 * Q_ONE, 50 * Q_ONE):
                c = _cost(machine, counter, "stq_fhan", (_q(x1 / Q_ONE), _q(x2 / Q_ONE), _q(20.0), 655))
                fh[len(fh)] = c
        fal = {"inside": max(_cost(machine, counter, "stq_fal_half", (e & 0xFFFFFFFF, 655)) for e in (0, 300, -600)),
               "outside": max(_cost(machine, counter, "stq_fal_half", (e & 0xFFFFFFFF, 655))
                              for e in (700, -5 * Q_ONE, 30000 * Q_ONE))}
        return {"stq_fhan": {"worst": max(fh.values()), "per_branch": {"grid": max(fh.values())}},
                "stq_fal_half": {"worst": max(fal.values()), "per_branch": fal}}


def _i32(x: float, fb: int) -> int:
    v = int(round(x * (1 << fb)))
    return max(-(1 << 31), min((1 << 31) - 1, v)) & 0xFFFFFFFF


class _QFacade:
    """Looks like the float host tick (float words in and out) but runs the Q tick and
    logs the Q words it was fed, so the float closed-loop recorders drive the fixed build."""

    def __init__(self, host: vectors.HostTick, load: "FixedWorkload"):
        self.host, self.load, self.log = host, load, []

    def reset(self) -> None:
        self.host.reset()

    def tick(self, float_words: bytes) -> bytes:
        q = self.load.to_q(float_words)
        self.log.append(q)
        return self.load.from_q(self.host.tick(q))


class FixedWorkload(Workload):
    """The cext fixed-point tick (``pfc_input_q_t`` words): the float32 workload's inputs
    converted with the kernels' own ``pfc_input_to_q`` (host build, through the shim)."""

    def bind(self, host):
        import ctypes
        self._ct = ctypes
        self._host = host
        self._in_f = ctypes.create_string_buffer(4 * vectors.N_IN)
        self._in_q = ctypes.create_string_buffer(4 * host.words_in)
        self._out_q = ctypes.create_string_buffer(4 * host.words_out)
        self._out_f = ctypes.create_string_buffer(4 * vectors.N_OUT)

    def to_q(self, float_words: bytes) -> bytes:
        self._ct.memmove(self._in_f, float_words, len(float_words))
        self._host.lib.shim_in_to_q(self._in_f, self._in_q)
        return self._in_q.raw

    def from_q(self, q_words: bytes) -> bytes:
        self._ct.memmove(self._out_q, q_words, len(q_words))
        self._host.lib.shim_out_from_q(self._out_q, self._out_f)
        return self._out_f.raw

    def typical(self):
        return self.to_q(vectors.hover_input())

    def randoms(self, rng, n):
        return [self.to_q(w) for w in vectors.random_inputs(rng, n)]

    def extremes(self):
        return [self.to_q(w) for w in vectors.extreme_inputs()]

    def traces(self, host, n, seed):
        out = {}
        for name, recorder in (("trace", vectors.record_closed_loop), ("plant_trace", vectors.record_plant_loop)):
            facade = _QFacade(host, self)
            out[name] = facade.log if recorder(facade, n, seed) is not None else None
        return out

    def leaf_worst(self, machine, counter):
        arg = lambda i: machine.call("shim_q_arg", i)
        fh = 0
        fal = {f: {"inside": 0, "outside": 0} for f in ("pfc_fal_half_q", "pfc_fal_quarter_q")}
        for ch in range(6):
            fb = 22 if ch < 3 else 24
            lim = 500.0 if ch < 3 else 120.0
            vals = (0.0, 1e-6, -1e-6, 1e-3, -0.05, 0.5, -20.0, lim, -lim)
            for x1 in vals:
                for x2 in vals[::2]:
                    for k in (arg(ch), arg(10 + ch)):
                        fh = max(fh, _cost(machine, counter, "pfc_fhan_q", (_i32(x1, fb), _i32(x2, fb), k)))
            for f, side in fal.items():
                for label, errs in (("inside", (0.0, 1e-4, -1e-3)), ("outside", (0.01, -0.5, 30.0))):
                    side[label] = max(side[label], *(_cost(machine, counter, f, (_i32(e, fb), arg(20 + ch)))
                                                     for e in errs))
        u_addr, w_addr = SCRATCH + 0x1100, SCRATCH + 0x1200
        sat = {}
        for label, U in (("none", (363.0, 0.0, 0.0, 0.0)), ("thrust_high", (2000.0, 0.0, 0.0, 0.0)),
                         ("thrust_low", (-50.0, 5.0, -5.0, 0.1)), ("roll_pitch", (363.0, 60.0, -60.0, 0.0)),
                         ("yaw", (363.0, 0.0, 0.0, 5.0)), ("all", (1500.0, 80.0, 80.0, 8.0)),
                         ("all_low", (5.0, -80.0, 80.0, -8.0))):
            machine.write(u_addr, struct.pack("<4I", *(_i32(x, 16) for x in U)))
            sat[label] = _cost(machine, counter, "pfc_alloc_saturate_q", (arg(31), u_addr, arg(30), w_addr))
        return {"pfc_fhan_q": {"worst": fh, "per_branch": {"grid": fh}},
                **{f: {"worst": max(side.values()), "per_branch": side} for f, side in fal.items()},
                "pfc_alloc_saturate_q": {"worst": max(sat.values()), "per_branch": sat}}


def workload(kset_name: str) -> Workload:
    """The workload of a kernel set."""
    if kset_name == "float32":
        return Float32Workload()
    if kset_name == "fixed":
        return FixedWorkload()
    if kset_name == "selftest_q":
        return SelftestQWorkload()
    raise KeyError(f"no workload for kernel set '{kset_name}' yet")
