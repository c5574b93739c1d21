"""The onboard state estimator's share of the 1 ms tick on one target: build, replay, count.

The firmware runs ``pfc_est_step`` (cext/include/pfc_est.h) once per tick before the
controller tick ``pfc_tick``.  ``measure_estimator(target)`` cross-builds the estimator
with its own shim (runtime/shim_est.c: the shim ABI of build.py), replays recorded
sensor traces through it in unicorn and through two host builds, and prices its ticks.

Which filter: EST_TYPE 0 (the EKF, the default) on the FPU targets; on the FPU-less
F103 EST_TYPE 1, the complementary filter in software float (docs/estimator.md: no
Q-format estimator exists; the fixed build flies the float CF).

Bit-exactness: every tick of every trace, the MCU's 34 output words (the output struct
and the job) against the lab's host build of the same shim (and the whole state struct),
and against ``cext._kernels.Estimator.run``, the build the Python firmware flies.

Worst tick, "one heavy job per tick" (est_ekf.c ``pfc_est_ekf_tick``): every EKF tick
propagates the nominal state, forms the innovation of a magnetometer or baro sample that
arrived, stores the GPS sample, pushes the delay buffer every fourth tick, writes the
outputs, and runs at most one heavy job (covariance prediction every EKF_PRED_DIV = 4
ticks, else the first pending of GPS position half, GPS velocity half, heading, baro),
followed by the covariance conditioning.  The bound takes every profiled EKF tick and
replaces its job slot (the job's function and ``pfc_est_ekf_condition``) by the most
expensive job seen on any tick plus the conditioning's forced worst path, with the leaf
functions (atan2, sincos, wrap, and in software float every float helper) priced at
their worst branch (found by direct calls, as budget.worst_bound does for the
controller); the maximum over the ticks is ``estimator_cycles_worst``.  The traces put
every sensor on one tick every 100 ms, so the heaviest arrival work (two atan2 of the
heading, the baro offset, the GPS store, the buffer push) is in the sample together.
Forced ticks add what a trace does not show: a numerical failure (the recovery path)
and a filter switch (EST_TYPE changed in flight).  The CF has no job scheduler (every
sample is handled on its arrival tick), so its bound is the most expensive profiled tick
with the leaves at their worst; the all-sensors tick is in the sample.
"""
from __future__ import annotations

import ctypes
import functools
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import vectors
from .build import cext_dir, cross_build, host_build, kernel_set
from .emulator import SCRATCH, Counter, Machine, TickProfile
from .targets import Target, load_target

#: the EKF's heavy jobs (PFC_EST_JOB_*, named as cext EST_JOBS) -> the function doing each
JOB_FUNCTIONS = {"predict": "pfc_est_ekf_predict_cov", "gps_vel": "pfc_est_ekf_fuse_gps",
                 "gps_pos": "pfc_est_ekf_fuse_gps_pos", "mag": "pfc_est_ekf_fuse_heading",
                 "gps_yaw": "pfc_est_ekf_fuse_heading", "baro": "pfc_est_ekf_fuse_baro"}
CONDITION = "pfc_est_ekf_condition"
EKF_TICK = "pfc_est_ekf_tick"
_JOB_MACROS = {"NONE": "none", "PRED": "predict", "GPS": "gps_vel", "GPS_POS": "gps_pos", "MAG": "mag",
               "BARO": "baro", "GPS_YAW": "gps_yaw"}
_ARRIVALS = ((vectors.SENS_MAG, "mag"), (vectors.SENS_BARO, "baro"), (vectors.SENS_GPS, "gps"),
             (vectors.SENS_GPS_YAW, "gps_yaw"))
#: profiled ticks per category (job, sensors arriving, buffer-push phase, GPS age; see _select):
#: software float is slow to count
PER_CATEGORY_HARD, PER_CATEGORY_SOFT = 6, 2
_HEAD = 3                       # the first ticks (alignment, yaw, first fix) are always profiled
FILTER_NAMES = {0: "ekf", 1: "cf"}


def job_names() -> dict[int, str]:
    """PFC_EST_JOB_* codes -> names, read from cext/include/pfc_est.h."""
    text = (cext_dir() / "include" / "pfc_est.h").read_text()
    out = {int(v): _JOB_MACROS.get(k, k.lower()) for k, v in re.findall(r"#define PFC_EST_JOB_(\w+)\s+(\d+)", text)}
    return out or {0: "none"}


def arrival_label(updated: int) -> str:
    """'imu', 'mag', 'mag+baro', 'mag+baro+gps', ...: the samples a tick carries besides the IMU."""
    parts = [name for bit, name in _ARRIVALS if updated & bit]
    return "+".join(parts) if parts else ("imu" if updated & vectors.SENS_IMU else "nothing")


@functools.lru_cache(maxsize=4)
def sensor_traces(n_ticks: int, sim_ticks: int, seed: int) -> dict[str, tuple[bytes, ...] | str]:
    """The recorded inputs (target-independent, so cached for the process): the synthetic
    kinematic flight (vectors.synthetic_sensor_trace) and, when the simulator runs, the
    plant + sensor-model flight (vectors.record_sim_sensor_trace); a string says why a
    trace is not available (the MCU figures do not depend on the simulator)."""
    out: dict[str, tuple[bytes, ...] | str] = {
        "estimator_trace": tuple(vectors.synthetic_sensor_trace(n_ticks, seed))}
    sim: tuple[bytes, ...] | str = "not requested"
    if sim_ticks > 0:
        try:
            ctrl = vectors.HostTick(host_build(kernel_set("float32")))
            rec = vectors.record_sim_sensor_trace(ctrl, sim_ticks, seed)
            sim = tuple(rec) if rec is not None else "not available (import failed)"
        except Exception as exc:        # the simulator is another package's: report, do not fail the budget
            sim = f"not available ({type(exc).__name__}: {exc})"
    out["estimator_sim_trace"] = sim
    return out


def _set_type(lib_or_machine, est_type: int) -> None:
    if isinstance(lib_or_machine, Machine):
        lib_or_machine.call("shim_est_type", est_type)
    else:
        lib_or_machine.lib.shim_est_type(ctypes.c_uint32(est_type))
    lib_or_machine.reset()


def _cext_outputs(trace: tuple[bytes, ...], est_type: int) -> tuple[list[bytes] | None, str]:
    """The output words (as the shim's) of ``cext._kernels.Estimator.run`` on a trace."""
    try:
        from cext import _kernels as k
    except ImportError as exc:
        return None, f"skipped: cext._kernels not importable ({exc})"
    est = k.Estimator()
    est.set_param("type", float(est_type))
    est.reset()
    tus, sens, upd = vectors.unpack_sens_trace(list(trace))
    n = len(trace)
    out = np.zeros((n, k.EST_OUTPUT_NFLOATS), dtype=np.float32)
    status = np.zeros(n, dtype=np.uint32)
    jobs = np.zeros(n, dtype=np.int32)
    est.run(tus, sens, upd, out, status, jobs=jobs)
    words = np.concatenate([out.view(np.uint32), status[:, None], jobs.view(np.uint32)[:, None]], axis=1)
    words = np.ascontiguousarray(words.astype("<u4"))
    return [w.tobytes() for w in words], "compared"


def _cext_stale() -> bool:
    """The compiled cext extension is older than the estimator's C (a rebuild is due)."""
    try:
        from cext import _kernels as k
    except ImportError:
        return False
    so = Path(k.__file__).stat().st_mtime
    srcs = [*(cext_dir() / "src").glob("est_*.c"), cext_dir() / "src" / "trig.c", cext_dir() / "include" / "pfc_est.h"]
    return any(p.stat().st_mtime > so for p in srcs if p.exists())


def _select(trace: tuple[bytes, ...], jobs: list[int], per_category: int) -> tuple[set[int], dict[tuple, list[int]]]:
    """Which ticks to count: the first few, and up to ``per_category`` of every category
    (job, sensors arriving, tick mod 4: the delay-buffer push phase, time since the last GPS
    sample in 0.5 s steps: the baro fallback and the held innovations' expiry), spread over
    the trace."""
    cats: dict[tuple, list[int]] = {}
    last_gps = -(10 ** 9)
    for k, w in enumerate(trace):
        upd = struct.unpack_from("<I", w, 4 * (vectors.EST_N_IN - 1))[0]
        if upd & vectors.SENS_GPS:
            last_gps = k
        stale = min((k - last_gps) // 500, 3)
        cats.setdefault((jobs[k], upd & ~vectors.SENS_IMU, k % 4, stale), []).append(k)
    chosen = set(range(min(_HEAD, len(trace))))
    for ks in cats.values():
        if len(ks) <= per_category:
            chosen.update(ks)
        else:
            chosen.update(ks[int(i)] for i in np.linspace(0, len(ks) - 1, per_category).round())
    return chosen, cats


@dataclass
class EstTick:
    """One profiled estimator tick."""

    trace: str
    k: int                  # tick index in the trace (-1: forced)
    job: str
    arrivals: str
    profile: TickProfile
    forced: str = ""        # what was forced on this tick ("" for a replayed tick)


# ------------------------------------------------------------------ direct calls (leaves)
def _f2u(x: float) -> int:
    return struct.unpack("<I", struct.pack("<f", x))[0]


def _direct_cost(machine: Machine, counter: Counter, name: str, soft: bool, ints=(), floats=()) -> int:
    """Cycles of one direct call (AAPCS: floats in s0.. on a hard-float build; on a
    soft-float build every argument is a core register word, floats as their bits, in order)."""
    if soft:
        ints, floats = tuple(ints) + tuple(_f2u(f) for f in floats), ()
    _, _, trace = machine.traced_call(name, tuple(ints), tuple(floats))
    return counter.profile(trace, 0, entry=name, count=name).cycles


#: operands of the software-float helpers: zero and finite normal values of both signs from
#: 1e-12 to 1e6 (the estimator's range: inputs are range-checked, and inf/NaN arise only on
#: the fault path, which a forced tick prices as it runs); integers for int -> float
_HELPER_FLOATS = (0.0, 1e-12, -3.3e-7, 1e-3, -0.37, 1.0, -2.7182817, 9.80665, -123.4, 6.1e4, -1e6, 0.5)
_HELPER_INTS = (0, 1, 0xFFFFFFFF, 1000, 0xFFFF_FC18, 123456789, 0x7FFFFFFF, 0x80000000)
_INT_TO_FLOAT = re.compile(r"^__aeabi_u?[il]2f$|^__floatu?n?[sd]isf$")
_UNARY = re.compile(r"^__aeabi_(?:f2u?iz|f2u?lz|u?[il]2f|fneg)$|^__(?:fixu?n?s?sf[sd]i|floatu?n?[sd]isf|negsf2)$|"
                    r"sqrtf$")


def leaf_worst(machine: Machine, counter: Counter, soft: bool, est_type: int, called: set[str],
               state_backup: bytes | None) -> dict[str, dict[str, Any]]:
    """Worst branch of the estimator's branchy leaf functions, by direct calls."""
    res: dict[str, dict[str, Any]] = {}
    syms = machine.elf.symbols

    def cost(name, ints=(), floats=()):
        return _direct_cost(machine, counter, name, soft, ints, floats)

    grid = (0.0, 1e-6, -1e-6, 0.1, -0.3, 1.0, -2.5, 30.0, -1e4)
    if "pfc_atan2f" in syms:
        # octants: |y| <= |x| or not, the pi/6 shift inside or not, x < 0, y < 0, (0, 0)
        res["pfc_atan2f"] = {"worst": max(cost("pfc_atan2f", (), (y, x)) for y in grid for x in grid),
                             "per_branch": {"grid": len(grid) ** 2}}
    if "pfc_sincosf" in syms:
        s_addr = SCRATCH + 0x2000
        xs = (0.0, 0.3, -0.7, 1.2, 2.0, -2.9, 3.1415927, 4.5, -5.0, 100.0, -1000.0)
        res["pfc_sincosf"] = {"worst": max(cost("pfc_sincosf", (s_addr, s_addr + 4), (x,)) if not soft
                                           else _direct_cost(machine, counter, "pfc_sincosf", True,
                                                             (_f2u(x), s_addr, s_addr + 4))
                                           for x in xs),
                              "per_branch": {"quadrants": len(xs)}}
    if "pfc_wrap_pi" in syms:
        res["pfc_wrap_pi"] = {"worst": max(cost("pfc_wrap_pi", (), (x,)) for x in (0.0, 3.5, -3.5, 3.1415927, -3.1416)),
                              "per_branch": {"three": 5}}
    if est_type == 0 and CONDITION in syms and state_backup is not None:
        res[CONDITION] = _condition_worst(machine, counter, state_backup)
    if soft:
        from .symbols import SOFT_FLOAT, SOFT_FLOAT_LIBM
        helpers = sorted(f for f in called if (SOFT_FLOAT.match(f) or f in SOFT_FLOAT_LIBM) and f in syms)
        words = tuple(_f2u(x) for x in _HELPER_FLOATS)
        for name in helpers:
            ops = _HELPER_INTS if _INT_TO_FLOAT.match(name) else words
            pairs = [(a, 0) for a in ops] if _UNARY.search(name) else [(a, b) for a in ops for b in words]
            res[name] = {"worst": max(cost(name, pair) for pair in pairs), "per_branch": {"operands": len(pairs)}}
    return res


def _condition_worst(machine: Machine, counter: Counter, state_backup: bytes) -> dict[str, Any]:
    """pfc_est_ekf_condition's paths on a real covariance: as it is, every bias variance over
    its cap (six congruence scalings, its most expensive path), and the same with the attitude,
    velocity and position variances under their floors."""
    p_addr = machine.call("shim_est_ptr", 0)
    params = machine.call("shim_params")
    nx = 15
    base = np.frombuffer(state_backup[p_addr - machine.state_addr:][:4 * nx * nx], dtype="<f4").copy()
    variants = {}
    for label in ("as_is", "bias_capped", "bias_capped_floors"):
        P = base.reshape(nx, nx).copy()
        if label != "as_is":
            for i in range(9, 15):
                P[i, i] = np.float32(max(float(P[i, i]), 1e-3) * 1e4)
        if label == "bias_capped_floors":
            for i in range(9):
                P[i, i] = np.float32(1e-20)
        machine.write(machine.state_addr, state_backup)
        machine.write(p_addr, P.astype("<f4").tobytes())
        _, _, trace = machine.traced_call(CONDITION, (machine.state_addr, params))
        variants[label] = counter.profile(trace, 0, entry=CONDITION, count=CONDITION).cycles
    machine.write(machine.state_addr, state_backup)
    return {"worst": max(variants.values()), "per_branch": variants}


def _leaf_extras(p: TickProfile, leaves: dict[str, dict[str, Any]]) -> list[tuple[int, int]]:
    """(start, extra cycles) of every outermost leaf call priced at the leaf's worst."""
    return [(s, max(0, leaves[n]["worst"] - (e - s))) for n, s, e in p.outermost(leaves)]


def _bounded(start: int, end: int, extras: list[tuple[int, int]]) -> int:
    return end - start + sum(x for s, x in extras if start <= s < end)


def _upd(words: bytes) -> int:
    return struct.unpack_from("<I", words, 4 * (vectors.EST_N_IN - 1))[0]


def _job(out_words: bytes) -> int:
    return struct.unpack_from("<i", out_words, 4 * (vectors.EST_N_OUT - 1))[0]


class _Run:
    """One target's estimator build, its two machines' worth of unicorn, its host build."""

    def __init__(self, target: Target, est_type: int):
        self.target, self.est_type = target, est_type
        self.soft = not target.has_fpu
        self.kset = kernel_set("estimator")
        self.build = cross_build(target, self.kset)
        self.machine = Machine(self.build, counting=True)
        self.counter = Counter(self.build)
        self.host = vectors.HostTick(host_build(self.kset))
        m, h = self.machine, self.host
        if (h.words_in, h.words_out, h.state_bytes) != (m.words_in, m.words_out, m.state_bytes):
            raise RuntimeError("host and MCU layouts of the estimator shim structs differ")
        if (m.words_in, m.words_out) != (vectors.EST_N_IN, vectors.EST_N_OUT):
            raise RuntimeError(f"estimator shim words {m.words_in}/{m.words_out}, "
                               f"lab.mcu.vectors expects {vectors.EST_N_IN}/{vectors.EST_N_OUT}")
        _set_type(m, est_type)
        _set_type(h, est_type)
        self.names = job_names()
        self.ticks: list[EstTick] = []

    def traced(self, trace_name: str, k: int, words: bytes, job: int | None = None, forced: str = "") -> bytes:
        out, btrace, stack = self.machine.traced_tick(words)
        job = _job(out) if job is None else job
        self.ticks.append(EstTick(trace_name, k, self.names.get(job, str(job)), arrival_label(_upd(words)),
                                  self.counter.profile(btrace, stack, count=self.kset.tick), forced))
        return out

    def replay(self, name: str, trace: tuple[bytes, ...], per_category: int, snap_at: str | None = None):
        """Every tick through the host build and the MCU (bit for bit), the selected ticks
        counted; returns (bit-exactness entry, categories, snapshot (state, tick) or None)."""
        host, machine = self.host, self.machine
        host.reset()
        ref_out, ref_state = [], []
        for w in trace:
            ref_out.append(host.tick(w))
            ref_state.append(hash(host.state()))
        jobs = [_job(o) for o in ref_out]
        cext_out, cext_note = _cext_outputs(trace, self.est_type)
        chosen, cats = _select(trace, jobs, per_category)
        snap_k = None
        if snap_at:      # the first GPS-velocity job (EKF) / all-sensors tick (CF) after the first fix
            snap_k = next((k for k in range(100, len(trace) - 1)
                           if (self.names.get(jobs[k]) == "gps_vel" if self.est_type == 0
                               else _upd(trace[k]) & vectors.SENS_GPS)), None)
        snapshot = None
        machine.reset()
        n_host = n_cext = n_any = 0
        first = None
        for k, w in enumerate(trace):
            if k == snap_k:
                snapshot = (machine.state(), k)
            out = self.traced(name, k, w, jobs[k]) if k in chosen else machine.tick(w)
            bad_h = out != ref_out[k] or hash(machine.state()) != ref_state[k]
            bad_c = cext_out is not None and out != cext_out[k]
            n_host += bad_h
            n_cext += bad_c
            if bad_h or bad_c:
                n_any += 1
                first = k if first is None else first
        entry = {"vectors": len(trace), "mismatches": n_any, "first_mismatch": first,
                 "host_mismatches": n_host, "cext_mismatches": n_cext if cext_out is not None else None,
                 "cext": cext_note}
        if n_cext and _cext_stale():
            entry["note"] = "cext._kernels is older than cext/src/est_*.c: rebuild it (make setup)"
        return entry, cats, snapshot

    def forced(self, main: tuple[bytes, ...], snapshot: tuple[bytes, int]) -> dict[str, int]:
        """Ticks a trace does not show, from the snapshot: a numerical failure (NaN in the
        covariance / the velocity: the recovery path) and a filter switch into EST_TYPE
        (EST_TYPE changed in flight).  Returns the other filter's tick (not in the bound)."""
        m = self.machine
        state, k0 = snapshot
        other = 1 - self.est_type
        type_addr = m.call("shim_est_ptr", 2)
        m.write(m.state_addr, state)
        m.write(m.call("shim_est_ptr", 0 if self.est_type == 0 else 1), struct.pack("<f", float("nan")))
        self.traced("forced", k0, main[k0], forced="recovery (NaN in the state)")
        m.write(m.state_addr, state)
        m.write(type_addr, struct.pack("<f", float(other)))
        _, btrace, stack = m.traced_tick(main[k0])
        cycles = self.counter.profile(btrace, stack, count=self.kset.tick).cycles
        m.write(type_addr, struct.pack("<f", float(self.est_type)))
        self.traced("forced", k0 + 1, main[k0 + 1], forced=f"switch from EST_TYPE {other} to {self.est_type}")
        m.reset()
        return {f"switch to EST_TYPE {other} (the other filter's tick, not in this bound)": cycles}


def _bound(ticks: list[EstTick], leaves: dict[str, dict[str, Any]], est_type: int) -> dict[str, Any]:
    """The worst-tick bound (module docstring): per tick, the leaves at their worst and (EKF)
    the job slot at the most expensive job plus the conditioning's worst; the maximum."""
    problems: list[str] = []
    job_worst: dict[str, int] = {}
    extras = [_leaf_extras(t.profile, leaves) for t in ticks]
    slots = [0] * len(ticks)
    ekf = [est_type == 0 and EKF_TICK in t.profile.functions for t in ticks]
    for i, t in enumerate(ticks):
        if not ekf[i]:
            continue
        spans = t.profile.outermost(set(JOB_FUNCTIONS.values()) | {CONDITION})
        slots[i] = sum(_bounded(s, e, extras[i]) for _, s, e in spans)
        for kind, fn in JOB_FUNCTIONS.items():
            for n, s, e in spans:
                if n == fn:
                    job_worst[kind] = max(job_worst.get(kind, 0), _bounded(s, e, extras[i]))
        if t.job in JOB_FUNCTIONS and not any(n == JOB_FUNCTIONS[t.job] for n, _, _ in spans):
            problems.append(f"{t.trace} tick {t.k}: job {t.job} without a call of {JOB_FUNCTIONS[t.job]} "
                            "(inlined?): its whole tick taken as the job")
            job_worst[t.job] = max(job_worst.get(t.job, 0), t.profile.cycles + sum(x for _, x in extras[i]))
    cond = leaves.get(CONDITION, {}).get("worst", 0)
    slot_kind = max(job_worst, key=job_worst.get) if job_worst else None
    slot = job_worst[slot_kind] + cond if slot_kind else 0
    bounds = []
    for i, t in enumerate(ticks):
        lb = t.profile.cycles + sum(x for _, x in extras[i])
        bounds.append(lb - slots[i] + slot if ekf[i] else lb)
    w = int(np.argmax(bounds))
    t = ticks[w]
    detail: dict[str, Any] = {"trace": t.trace, "tick": t.k, "job_observed": t.job, "arrivals": t.arrivals,
                              "cycles_observed": t.profile.cycles, "forced": t.forced or None,
                              "bound": bounds[w]}
    if ekf[w]:
        detail.update({"base_cycles": bounds[w] - slot, "job_slot": slot_kind,
                       "job_cycles": job_worst[slot_kind], "condition_cycles": cond})
    return {"worst": bounds[w], "detail": detail, "job_worst": job_worst, "problems": problems}


def _typical(ticks: list[EstTick], cats: dict[tuple, list[int]]) -> tuple[int, float, EstTick | None]:
    """Median and mean tick of the main trace, every tick at its category's mean profiled
    cycles (ticks of one category cost nearly the same); a profiled tick representing the median."""
    by_k = {t.k: t for t in ticks if t.trace == "estimator_trace" and not t.forced}
    per_tick = []
    for ks in cats.values():
        got = [by_k[k].profile.cycles for k in ks if k in by_k]
        if got:
            per_tick += [float(np.mean(got))] * len(ks)
    if not per_tick:
        return 0, 0.0, None
    typical = round(float(np.median(per_tick)))
    rep = min(by_k.values(), key=lambda t: (abs(t.profile.cycles - typical), t.k))
    return typical, float(np.mean(per_tick)), rep


def _group_stats(group: list[EstTick]) -> dict[str, int]:
    c = [t.profile.cycles for t in group]
    return {"ticks_profiled": len(c), "tick_cycles_max": max(c), "tick_cycles_median": int(np.median(c))}


def _per_kernel(p: TickProfile) -> dict[str, dict[str, int]]:
    return {name: {"cycles": fc.cycles, "self_cycles": fc.self_cycles, "calls": fc.calls,
                   "instructions": fc.instructions}
            for name, fc in sorted(p.functions.items(), key=lambda kv: -kv[1].cycles) if name != "shim_tick"}


# ------------------------------------------------------------------ the measurement
def measure_estimator(target: Target | str, est_type: int | None = None, n_ticks: int = 3000,
                      sim_ticks: int = 1000, seed: int = 0, per_category: int | None = None) -> dict[str, Any]:
    """The estimator figures of ``prunefc mcu-budget`` for one target: ``estimator_*`` keys,
    the bit-exactness entries under ``estimator_bit_exact``.

    ``est_type``: EST_TYPE measured (default: 0, the EKF, with an FPU; 1, the CF, without);
    ``n_ticks``: the synthetic trace; ``sim_ticks``: the simulator trace (0: none)."""
    from . import symbols as B
    if isinstance(target, str):
        target = load_target(target)
    soft = not target.has_fpu
    est_type = (1 if soft else 0) if est_type is None else est_type
    per_category = per_category or (PER_CATEGORY_SOFT if soft else PER_CATEGORY_HARD)
    run = _Run(target, est_type)
    traces = sensor_traces(n_ticks, sim_ticks, seed)
    exact: dict[str, dict[str, Any]] = {}
    main_cats: dict[tuple, list[int]] = {}
    snapshot = None
    for name, trace in traces.items():
        if isinstance(trace, str):
            exact[name] = {"vectors": 0, "mismatches": 0, "skipped": trace}
            continue
        main = name == "estimator_trace"
        exact[name], cats, snap = run.replay(name, trace, per_category, snap_at="gps" if main else None)
        if main:
            main_cats, snapshot = cats, snap
    other_tick = run.forced(traces["estimator_trace"], snapshot) if snapshot else {}
    ticks = run.ticks
    called = {n for t in ticks for n in t.profile.functions}
    leaves = leaf_worst(run.machine, run.counter, soft, est_type, called, snapshot[0] if snapshot else None)
    run.machine.reset()
    bound = _bound(ticks, leaves, est_type)
    typical, mean, rep = _typical(ticks, main_cats)

    names = list(run.names.values())
    replayed = [t for t in ticks if t.trace == "estimator_trace" and not t.forced]
    in_trace: dict[str, int] = {}
    arr_in_trace: dict[str, int] = {}
    for (job, upd, _, _), ks in main_cats.items():
        jn = run.names.get(job, str(job))
        in_trace[jn] = in_trace.get(jn, 0) + len(ks)
        lab = arrival_label(upd | vectors.SENS_IMU)
        arr_in_trace[lab] = arr_in_trace.get(lab, 0) + len(ks)
    jobs_report = {}
    for kind in sorted({t.job for t in replayed}, key=lambda j: names.index(j) if j in names else 99):
        jobs_report[kind] = {**_group_stats([t for t in replayed if t.job == kind]),
                             "ticks_in_trace": in_trace.get(kind, 0)}
        if kind in bound["job_worst"]:
            jobs_report[kind]["job_cycles_worst"] = bound["job_worst"][kind]
    arrivals_report = {lab: {**_group_stats([t for t in replayed if t.arrivals == lab]),
                             "ticks_in_trace": arr_in_trace.get(lab, 0)}
                       for lab in sorted({t.arrivals for t in replayed}, key=lambda s: (s.count("+"), s))}

    build, kset = run.build, run.kset
    symbols = B.symbol_check(build, soft_float_ok=soft)
    fcalled = sorted(called)

    def allowed(f: str) -> bool:
        return (f in symbols.defined or f == "shim_tick" or f in B.ALLOWED_UNDEFINED
                or (soft and (bool(B.SOFT_FLOAT.match(f) and not B.SOFT_DOUBLE.match(f))
                              or f in B.SOFT_FLOAT_LIBM or bool(B.INTEGER_HELPERS.match(f)))))
    fp = B.footprint(build, set(kset.roots) - called)
    cov = run.counter.coverage([n for n in fcalled if n in symbols.defined])
    cov_done, cov_all = sum(d for d, _ in cov.values()), sum(n for _, n in cov.values())
    worst = int(bound["worst"])
    return {
        "estimator_type": est_type,
        "estimator_filter": FILTER_NAMES.get(est_type, str(est_type)),
        "estimator_float": "software" if soft else "hardware",
        "estimator_tick_function": kset.tick,
        "estimator_cycles_typical": typical,
        "estimator_cycles_mean": round(mean, 1),
        "estimator_cycles_worst": worst,
        "estimator_cycles_max_observed": max(t.profile.cycles for t in ticks),
        "estimator_budget_fraction_worst": worst / target.budget_cycles,
        "estimator_instructions_typical": rep.profile.instructions if rep else 0,
        "estimator_taken_branches_typical": rep.profile.taken_branches if rep else 0,
        "estimator_jobs": jobs_report,
        "estimator_arrivals": arrivals_report,
        "estimator_worst_tick": bound["detail"],
        "estimator_forced_ticks": {**{t.forced: t.profile.cycles for t in ticks if t.forced}, **other_tick},
        "estimator_leaf_worst": leaves,
        "estimator_ticks_profiled": len(ticks),
        "estimator_per_kernel": _per_kernel(rep.profile) if rep else {},
        "estimator_instruction_classes": dict(sorted(rep.profile.classes.items())) if rep else {},
        "estimator_functions_called": fcalled,
        "estimator_called_outside_kernels": [f for f in fcalled if not allowed(f)],
        "estimator_soft_float_helpers": [f for f in fcalled if B.SOFT_FLOAT.match(f) or f in B.SOFT_FLOAT_LIBM],
        "estimator_coverage_fraction": cov_done / cov_all if cov_all else 0.0,
        "estimator_bit_exact_vectors": sum(e["vectors"] for e in exact.values()),
        "estimator_bit_exact_mismatches": sum(e["mismatches"] for e in exact.values()),
        "estimator_bit_exact": exact,
        "estimator_flash_bytes": fp["flash_bytes"],
        "estimator_static_ram_bytes": fp["kernel_static_ram_bytes"],
        "estimator_state_bytes": run.machine.state_bytes,
        "estimator_params_bytes": run.machine.call("shim_info", 3),
        "estimator_stack_bytes": max(t.profile.stack_bytes for t in ticks),
        "estimator_stack_usage_static": {k: v for k, v in sorted(build.stack_usage.items()) if v},
        "estimator_symbol_problems": symbols.forbidden,
        "estimator_unknown_mnemonics": {m: c for t in ticks for m, c in t.profile.unknown_mnemonics.items()},
        "estimator_compiler_warnings": [w for w in build.warnings.splitlines() if "warning:" in w],
        "estimator_problems": bound["problems"],
    }
