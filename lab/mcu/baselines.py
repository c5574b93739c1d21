"""The PID and LQR baselines' ticks on one target: build, check bit for bit, count.

The comparison's baselines fly in the firmware as float32 C kernels (cext/include/pfc_base.h:
``pfc_pid_tick``, ``pfc_lqr_tick``, with the ADRC tick's inputs, outputs and allocation).
``measure_baselines(target)`` cross-builds each with its shim (runtime/shim_pid.c,
shim_lqr.c: the shim ABI of build.py), writes the parameter words the firmware's own
kernels hold (``cext._kernels.PidKernel.params`` / ``LqrKernel.params`` for the paper
airframe and the tuned preset: the LQR's K and K_i solved on the host, as an MCU port would
precompute them) through ``shim_params``, and then, as budget.measure does for the ADRC:

- *bit-exact*: random inputs (state reset every 20), two closed-loop traces and the
  extreme inputs through the MCU build, the lab's host build of the same shim (output words
  and the whole state struct) and the cext kernel the Python firmware flies (output words);
- *typical*: a hover tick after warm-up;
- *worst* (a bound): the most expensive tick of the sample (the closed-loop traces
  sub-sampled, every extreme input after 30 ticks from reset so the anti-windup freezes
  of the previous tick's flags are in, random inputs, the typical tick) with every outermost
  call of a branchy leaf (atan2, asin, sincos, the wrap, the prioritised saturation) priced
  at that leaf's most expensive path, found by direct calls.

The extremes: the ADRC's (lab.mcu.vectors.extreme_inputs: far targets, so the PID's tilt
limit and the LQR's position clip; saturating thrust both ways; folds near the guard; gimbal
lock; upside down) plus disarmed, a refused allocation (the paper's singular fold), attitude
mode at the tilt limit with zero and with excessive thrust, and yaw targets across +-pi.

Only on FPU targets: the baselines are float32 kernels and there are no fixed-point
baselines, so on the FPU-less F103 (the fixed build's target) they are not built.
"""
from __future__ import annotations

import ctypes
import math
import struct
from typing import Any

import numpy as np

from . import symbols as B
from . import vectors
from .build import cross_build, host_build, kernel_set
from .emulator import SCRATCH, Counter, Machine, TickProfile
from .targets import Target, load_target
from .workloads import _cost, saturate_worst

BASELINES = ("pid", "lqr")
NOT_BUILT = "not built (float32 kernels; no fixed-point baselines)"
#: leaves priced at their worst branch (outermost calls only: pfc_asinf calls pfc_atan2f)
LEAVES = ("pfc_atan2f", "pfc_asinf", "pfc_sincosf", "pfc_wrap_pi", "pfc_alloc_saturate")
_RESET_EVERY = 20


def kernel_and_words(kind: str):
    """The cext kernel the firmware flies (paper airframe, tuned preset, as FlightCore builds
    it) and its parameter words."""
    from cext import _kernels as K
    from firmware_py import params as P
    from firmware_py.lqr import HoverLQR
    from prunefc.airframe import load_airframe
    af = load_airframe("paper")
    values = P.preset("tuned")
    model = dict(dt=0.001, mass=af.total_mass, g=af.g, inertia=np.asarray(af.nominal_inertia), kf=af.kf,
                 km=af.km, speed_min=af.speed_min, speed_max=af.speed_max, lever_ref=af.arm_length_nominal,
                 guard_min=0.006)
    if kind == "pid":
        kern = K.PidKernel(model, values)
    else:
        design = HoverLQR(af.total_mass, np.asarray(af.nominal_inertia), af.g, 0.001)
        design.set_gains(values)
        kern = K.LqrKernel(model, design)
    return kern, kern.params.astype("<f4").tobytes()


def extreme_inputs() -> list[bytes]:
    """The ADRC's extreme inputs plus the baselines' own (module docstring)."""
    cases = list(vectors.extreme_inputs())
    lvl, arms, flat = (1, 0, 0, 0), (0.2,) * 4, (0.0,) * 4
    d = math.radians(45.0)
    tilt = math.radians(30.0)
    q_tilt = (math.cos(0.3), math.sin(0.3), 0.0, 0.0)
    for pos, quat, arm, fold, sp, mode, armed in (
            ((0, 0, -2), lvl, arms, flat, (0, 0, -2, 0), 0, 0),                      # disarmed
            ((0, 0, -2), lvl, (0.2,) * 4, (d, -d, d, -d), (1, 1, -3, 0.5), 0, 1),    # refused allocation
            ((0, 0, -2), q_tilt, arms, flat, (tilt, -tilt, 3.1, 0.0), 1, 1),        # attitude, no thrust
            ((0, 0, -2), q_tilt, arms, flat, (-tilt, tilt, -3.1, 5000.0), 1, 1),    # attitude, too much
            ((0, 0, -2), (0.0, 0.0, 0.0, 1.0), arms, flat, (0, 0, -2, 3.14), 0, 1),  # yaw across pi
            ((300, -300, -2), (0.0, 0.0, 0.0, 1.0), arms, flat, (-300, 300, -250, -3.14), 0, 1)):
        q = np.asarray(quat, float)
        q /= np.linalg.norm(q)
        cases.append(vectors.pack_input(pos, (0, 0, 0), q, (0, 0, 0), arm, fold, sp, mode, armed))
    return cases


def record_plant_loop(host: vectors.HostTick, n: int = 3000, seed: int = 0) -> list[bytes] | None:
    """The baseline flying the project's 6-DOF plant (sim_bridge.Plant, paper airframe,
    steady wind and Dryden turbulence) on its own commands through prunefc.hilcodec, with the
    schedule of tests/cext/test_baselines.py: a position step with a yaw target across +-pi,
    one back across it, a far target (tilt limit / position clip), an attitude segment, arm 1
    folding 0.5 rad at n/4; every tick's input words.  None without the plant."""
    try:
        from prunefc import hilcodec
        from prunefc.airframe import load_airframe
        from prunefc.attitude import quaternion_from_euler
        from sim_bridge.plant import Plant
    except ImportError:
        return None
    af = load_airframe("paper")
    m, g = af.total_mass, af.g
    plant = Plant(af, dt=0.001, seed=seed, backend="c")
    plant.reset(position_ned=(0.0, 0.0, -3.0), on_ground=False, quaternion=quaternion_from_euler(0, 0, 3.1))
    plant.set_wind(steady_ned=(2.0, -1.0, 0.0), w20=1.0)
    host.reset()
    speed_max = float(af.speed_max)
    folds_cmd = [0.0] * 4
    trace = []
    for k in range(n):
        if k < n // 3:
            sp, mode = (1.5, -1.0, -3.5, -3.12), 0
        elif k < n // 2:
            sp, mode = (1.5, -1.0, -3.5, 3.1), 0
        elif k < 3 * n // 4:
            sp, mode = (12.0, 6.0, -5.0, 3.1), 0
        else:
            sp, mode = (0.04, -0.03, 3.1, 1.02 * m * g), 1
        if k == n // 4:
            folds_cmd[0] = 0.5
        pos, vel, q, w, arms, folds = hilcodec.measurement_from_plant(
            plant.position_ned, plant.velocity_ned, plant.quaternion, plant.omega_body,
            plant.arm_lengths, plant.fold_angles)
        words = vectors.pack_input(pos, vel, q, w, arms, folds, sp, mode, 1)
        trace.append(words)
        out = struct.unpack("<19fI", host.tick(words))
        controls = hilcodec.encode_rotor_controls(out[0:4], speed_max)
        lengths, fold_c = hilcodec.arm_commands((af.arm_length_nominal,) * 4, folds_cmd)
        plant.step(hilcodec.decode_rotor_controls(controls, speed_max), lengths, fold_c)
    return trace


def _write_params(obj, words: bytes) -> None:
    """The parameter words into a Machine or a HostTick, then shim_init (reset on them)."""
    if isinstance(obj, Machine):
        obj.write(obj.call("shim_params"), words)
    else:
        obj.lib.shim_params.restype = ctypes.c_void_p
        ctypes.memmove(obj.lib.shim_params(), words, len(words))
    obj.reset()


def _compare(machine: Machine, host: vectors.HostTick, kern, vecs: list[bytes], reset_every: int) -> dict[str, Any]:
    """MCU against the lab's host build (outputs and state) and against the cext kernel (outputs)."""
    machine.reset()
    host.reset()
    kern.reset()
    inw = kern.input_buffer.view("<u4")
    n_host = n_cext = n_any = 0
    first = None
    for k, words in enumerate(vecs):
        if reset_every and k % reset_every == 0:
            machine.reset()
            host.reset()
            kern.reset()
        a = machine.tick(words)
        bad_h = a != host.tick(words) or machine.state() != host.state()
        inw[:] = np.frombuffer(words, "<u4")
        kern.tick_packed(kern.input_buffer[:21])
        bad_c = a != kern.output_buffer.tobytes()
        n_host += bad_h
        n_cext += bad_c
        if bad_h or bad_c:
            n_any += 1
            first = k if first is None else first
    return {"vectors": len(vecs), "mismatches": n_any, "first_mismatch": first, "host_mismatches": n_host,
            "cext_mismatches": n_cext}


def bound(p: TickProfile, leaves: dict[str, dict[str, Any]]) -> int:
    """The tick's cycles with every outermost leaf call priced at that leaf's worst path."""
    return p.cycles + sum(max(0, leaves[n]["worst"] - (e - s)) for n, s, e in p.outermost(leaves))


def leaf_worst(machine: Machine, counter: Counter) -> dict[str, dict[str, Any]]:
    """Worst branch of each leaf, by direct calls (AAPCS-VFP: hard-float builds only)."""
    def cost(name, ints=(), floats=()):
        return _cost(machine, counter, name, ints, floats)
    grid = (0.0, 1e-6, -1e-6, 0.1, -0.3, 0.7, 1.0, -1.0, -2.5, 30.0, -1e4)
    res: dict[str, dict[str, Any]] = {
        "pfc_atan2f": {"worst": max(cost("pfc_atan2f", (), (y, x)) for y in grid for x in grid),
                       "per_branch": {"grid": len(grid) ** 2}}}
    xs = (0.0, 1e-6, -0.3, 0.5, -0.7071, 0.99, 1.0, -1.0, 1.5, -3.0)     # |x| > 1 clamps
    res["pfc_asinf"] = {"worst": max(cost("pfc_asinf", (), (x,)) for x in xs), "per_branch": {"grid": len(xs)}}
    s_addr = SCRATCH + 0x2000
    ang = (0.0, 0.3, -0.7, 1.2, 2.0, -2.9, 3.1415927, 4.5, -5.0, 100.0, -1000.0)
    res["pfc_sincosf"] = {"worst": max(cost("pfc_sincosf", (s_addr, s_addr + 4), (x,)) for x in ang),
                          "per_branch": {"quadrants": len(ang)}}
    res["pfc_wrap_pi"] = {"worst": max(cost("pfc_wrap_pi", (), (x,)) for x in (0.0, 3.5, -3.5, 3.1415927, -3.1416)),
                          "per_branch": {"three": 5}}
    res["pfc_alloc_saturate"] = saturate_worst(machine, counter)
    return res


def _profile(machine: Machine, counter: Counter, words: bytes) -> TickProfile:
    _, trace, stack = machine.traced_tick(words)
    return counter.profile(trace, stack)


def measure_one(target: Target, kind: str, n_vectors: int = 10_000, trace_ticks: int = 3000,
                n_profiled: int = 60, seed: int = 0) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """``{kind}_*`` figures of one baseline on one FPU target, and its bit-exactness entries."""
    kset = kernel_set(kind)
    build = cross_build(target, kset)
    fast = Machine(build)
    counting = Machine(build, counting=True)
    counter = Counter(build)
    host = vectors.HostTick(host_build(kset))
    kern, words = kernel_and_words(kind)
    if (host.words_in, host.words_out, host.state_bytes) != (fast.words_in, fast.words_out, fast.state_bytes):
        raise RuntimeError(f"{kind}: host and MCU layouts of the shim structs differ")
    if (fast.words_in, fast.words_out) != (vectors.N_IN, vectors.N_OUT):
        raise RuntimeError(f"{kind}: shim words {fast.words_in}/{fast.words_out}, expected {vectors.N_IN}/{vectors.N_OUT}")
    if fast.call("shim_info", 3) != len(words):
        raise RuntimeError(f"{kind}: params struct {fast.call('shim_info', 3)} B, the kernel's words {len(words)} B")
    for obj in (fast, counting, host):
        _write_params(obj, words)

    rng = np.random.Generator(np.random.PCG64(seed + 11))
    randoms = vectors.random_inputs(rng, n_vectors)
    traces = {"trace": vectors.record_closed_loop(host, trace_ticks, seed),
              "plant_trace": record_plant_loop(host, trace_ticks, seed)}
    extremes = extreme_inputs()
    exact = {f"{kind}_random": _compare(fast, host, kern, randoms, _RESET_EVERY)}
    for name, tr in traces.items():
        exact[f"{kind}_{name}"] = (_compare(fast, host, kern, tr, 0) if tr else
                                   {"vectors": 0, "mismatches": 0, "skipped": "not available (import failed)"})
    ext_seq = [w for w in extremes for _ in range(30)]
    exact[f"{kind}_extremes"] = _compare(fast, host, kern, ext_seq, 30)

    counting.reset()
    typical_in = vectors.hover_input()
    for _ in range(20):
        counting.tick(typical_in)
    typical = _profile(counting, counter, typical_in)
    profiles = [typical]
    trace_cycles = []
    for tr in traces.values():
        if not tr:
            continue
        counting.reset()
        step = max(1, len(tr) // n_profiled)
        for k, w in enumerate(tr):
            if k % step == 0:
                p = _profile(counting, counter, w)
                profiles.append(p)
                trace_cycles.append(p.cycles)
            else:
                counting.tick(w)
    extreme_cycles = []
    for w in extremes:
        counting.reset()
        for _ in range(29):
            counting.tick(w)
        p = _profile(counting, counter, w)
        profiles.append(p)
        extreme_cycles.append(p.cycles)
    for k, w in enumerate(randoms[:n_profiled]):
        if k % _RESET_EVERY == 0:
            counting.reset()
        profiles.append(_profile(counting, counter, w))
    leaves = leaf_worst(counting, counter)
    bounds = [bound(p, leaves) for p in profiles]
    worst = max(bounds)
    observed = max(p.cycles for p in profiles)

    symbols = B.symbol_check(build)
    called = sorted({n for p in profiles for n in p.functions})
    fp = B.footprint(build, set(kset.roots) - set(called))
    cov = counter.coverage([n for n in called if n != "shim_tick"])
    cov_done, cov_all = sum(d for d, _ in cov.values()), sum(n for _, n in cov.values())
    budget = target.budget_cycles
    fig = {
        f"{kind}_tick_function": kset.tick,
        f"{kind}_cycles_typical": typical.cycles,
        f"{kind}_cycles_worst": worst,
        f"{kind}_cycles_max_observed": observed,
        f"{kind}_cycles_closed_loop_median": int(np.median(trace_cycles)) if trace_cycles else typical.cycles,
        f"{kind}_cycles_closed_loop_max": max(trace_cycles) if trace_cycles else typical.cycles,
        f"{kind}_cycles_extremes_max": max(extreme_cycles),
        f"{kind}_budget_fraction": typical.cycles / budget,
        f"{kind}_budget_fraction_worst": worst / budget,
        f"{kind}_instructions_typical": typical.instructions,
        f"{kind}_ticks_profiled": len(profiles),
        f"{kind}_per_kernel": {name: {"cycles": fc.cycles, "self_cycles": fc.self_cycles, "calls": fc.calls}
                               for name, fc in sorted(typical.functions.items(), key=lambda kv: -kv[1].cycles)
                               if name != "shim_tick"},
        f"{kind}_leaf_worst": leaves,
        f"{kind}_functions_called": called,
        f"{kind}_called_outside_kernels": [f for f in called if f not in symbols.defined and f != "shim_tick"
                                           and not B.INTEGER_HELPERS.match(f)],
        f"{kind}_coverage_fraction": cov_done / cov_all if cov_all else 0.0,
        f"{kind}_coverage_uncovered": {k: n - d for k, (d, n) in sorted(cov.items()) if n > d},
        f"{kind}_instruction_classes": dict(sorted(typical.classes.items())),
        f"{kind}_bit_exact_vectors": sum(e["vectors"] for e in exact.values()),
        f"{kind}_bit_exact_mismatches": sum(e["mismatches"] for e in exact.values()),
        f"{kind}_flash_bytes": fp["flash_bytes"],
        f"{kind}_state_bytes": fast.state_bytes,
        f"{kind}_params_bytes": len(words),
        f"{kind}_stack_bytes": max(p.stack_bytes for p in profiles),
        f"{kind}_stack_usage_static": {k: v for k, v in sorted(build.stack_usage.items()) if v},
        f"{kind}_symbol_problems": symbols.forbidden,
        f"{kind}_unknown_mnemonics": {m: c for p in profiles for m, c in p.unknown_mnemonics.items()},
        f"{kind}_compiler_warnings": [w for w in build.warnings.splitlines() if "warning:" in w],
    }
    return fig, exact


def measure_baselines(target: Target | str, n_vectors: int = 10_000, trace_ticks: int = 3000,
                      seed: int = 0) -> dict[str, Any]:
    """The ``pid_*`` and ``lqr_*`` figures of ``prunefc mcu-budget`` (``baselines_included``,
    ``baselines_note``), their bit-exactness entries under ``baselines_bit_exact``."""
    if isinstance(target, str):
        target = load_target(target)
    if not target.has_fpu:
        out: dict[str, Any] = {"baselines_included": False, "baselines_note": NOT_BUILT, "baselines_bit_exact": {}}
        for kind in BASELINES:
            out.update({f"{kind}_cycles_typical": None, f"{kind}_cycles_worst": None})
        return out
    out = {"baselines_included": True, "baselines_note": "", "baselines_bit_exact": {}}
    for kind in BASELINES:
        fig, exact = measure_one(target, kind, n_vectors=n_vectors, trace_ticks=trace_ticks, seed=seed)
        out.update(fig)
        out["baselines_bit_exact"].update(exact)
    return out
