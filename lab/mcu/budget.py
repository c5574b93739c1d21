"""The cycle budget of the firmware tick on one target: build, check, run, count.

``measure(target)`` returns the figures ``prunefc mcu-budget`` prints.  Method
(docs/timing.md): the real tick runs in unicorn; *typical* is a hover tick after
warm-up; *worst* is a bound: the most expensive tick observed over a sample
(closed-loop trace, random and extreme inputs), with every call of a branchy leaf
kernel (fhan, fal, saturation) replaced by that kernel's most expensive path,
found by calling it directly with arguments that force each of its branches.

The firmware's tick is the onboard estimator (``pfc_est_step``, lab.mcu.estimator)
then the controller tick; the ``cycles_per_tick*``, ``budget_fraction*`` and
``tick_us*`` figures are their sums (docs/kernels.md), ``controller_*`` and
``estimator_*`` the parts.  The comparison's baselines (PID, LQR: float32 kernels the
firmware flies instead of the ADRC tick) are counted alongside (lab.mcu.baselines,
``pid_*`` and ``lqr_*``), on the FPU targets.
"""
from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from .build import cross_build, host_build, kernel_set
from .emulator import Counter, Machine, TickProfile
from .targets import Target, load_target
from .vectors import HostTick
from .workloads import workload

from .symbols import (  # noqa: F401 - budget's public names since before the estimator shared them
    ALLOWED_UNDEFINED,
    INTEGER_HELPERS,
    SOFT_DOUBLE,
    SOFT_FLOAT,
    SOFT_FLOAT_LIBM,
    SymbolReport,
    footprint,
    symbol_check,
)


def bit_exact(machine: Machine, host: HostTick, vectors: list[bytes], reset_every: int,
              compare_state: bool = True) -> dict[str, Any]:
    """Run the same inputs through the MCU build and the host build; compare bits.

    The state is reset every ``reset_every`` vectors (0: never), so random inputs
    cannot drive the observers to infinity; outputs and the whole state struct are
    compared after every tick."""
    mismatches = 0
    first = None
    machine.reset()
    host.reset()
    for k, words in enumerate(vectors):
        if reset_every and k % reset_every == 0:
            machine.reset()
            host.reset()
        a, b = machine.tick(words), host.tick(words)
        same = a == b and (not compare_state or machine.state() == host.state())
        if not same:
            mismatches += 1
            if first is None:
                first = k
    return {"vectors": len(vectors), "mismatches": mismatches, "first_mismatch": first}


def _profile_tick(machine: Machine, counter: Counter, words: bytes) -> TickProfile:
    _, trace, stack = machine.traced_tick(words)
    return counter.profile(trace, stack)


def worst_bound(profile: TickProfile, leaves: dict[str, dict[str, Any]]) -> int:
    """The tick's cycles with every leaf-kernel call priced at that kernel's worst branch."""
    extra = 0
    for name, cycles in profile.calls:
        if name in leaves:
            extra += max(0, leaves[name]["worst"] - cycles)
    return profile.cycles + extra


def composed_bound(profiles: list[TickProfile], leaves: dict[str, dict[str, Any]]) -> int:
    """A more conservative bound than :func:`worst_bound`: every direct callee of the tick
    priced at the most expensive call of that function seen anywhere in the sample (with
    its nested leaf-kernel calls at their worst), on each sampled control path, plus the
    tick's own largest self cost; the maximum over paths."""
    def bounded_children(p: TickProfile):
        leaf_extra = [(s, max(0, leaves[n]["worst"] - (e - s))) for n, s, e, _ in p.spans if n in leaves]
        out = []
        for name, start, end, depth in p.spans:
            if depth == p.count_depth + 1:
                if name in leaves:
                    out.append((name, max(end - start, leaves[name]["worst"])))
                else:
                    out.append((name, end - start + sum(x for s, x in leaf_extra if start <= s < end)))
        return out
    per_fn: dict[str, int] = {}
    children = []
    self_max = 0
    for p in profiles:
        kids = bounded_children(p)
        children.append(kids)
        for name, c in kids:
            per_fn[name] = max(per_fn.get(name, 0), c)
        self_max = max(self_max, _self_cycles(p))
    return self_max + max(sum(per_fn[n] for n, _ in kids) for kids in children)


def _self_cycles(p: TickProfile) -> int:
    """Cycles of the tick outside its direct callees."""
    return p.cycles - sum(e - s for _, s, e, d in p.spans if d == p.count_depth + 1)


def measure(target: Target | str, n_vectors: int = 10_000, trace_ticks: int = 3000,
            n_profiled: int = 60, seed: int = 0, kernels: str | None = None,
            estimator: bool | None = None, estimator_ticks: int = 3000,
            estimator_sim_ticks: int = 1000, baselines: bool | None = None) -> dict[str, Any]:
    """All the figures of ``prunefc mcu-budget`` for one target.

    ``kernels`` overrides the profile's kernel set (e.g. ``selftest_q``).  ``estimator``:
    measure the onboard estimator too (lab.mcu.estimator) and make the tick figures the
    whole firmware tick, estimator + controller; default: for the cext kernel sets
    (float32, fixed), not for the harness's own stand-ins.  ``estimator_ticks`` and
    ``estimator_sim_ticks``: the lengths of its synthetic and simulator sensor traces.
    ``baselines``: count the PID and LQR baselines' ticks too (lab.mcu.baselines: the
    ``pid_*``, ``lqr_*`` keys, their bit-exactness entries counted into ``bit_exact_*``);
    default: with the cext kernel sets (on the F103 they are reported as not built)."""
    if isinstance(target, str):
        target = load_target(target)
    kset = kernel_set(kernels or target.kernels)
    load = workload(kset.name)
    build = cross_build(target, kset)
    fast = Machine(build)
    counting = Machine(build, counting=True)
    counter = Counter(build)
    host = HostTick(host_build(kset))
    load.bind(host)
    if (host.words_in, host.words_out, host.state_bytes) != (fast.words_in, fast.words_out, fast.state_bytes):
        raise RuntimeError("host and MCU layouts of the shim structs differ")
    rng = np.random.Generator(np.random.PCG64(seed))
    randoms = load.randoms(rng, n_vectors)
    exact = {"random": bit_exact(fast, host, randoms, reset_every=load.reset_every)}
    traces = load.traces(host, trace_ticks, seed)
    for name, tr in traces.items():
        exact[name] = (bit_exact(fast, host, tr, reset_every=0) if tr
                       else {"vectors": 0, "mismatches": 0, "skipped": "not available (import failed)"})

    # typical: the workload's typical input, after warm-up
    counting.reset()
    typical_in = load.typical()
    for _ in range(20):
        counting.tick(typical_in)
    typical = _profile_tick(counting, counter, typical_in)

    # observed sample: first closed-loop trace (sub-sampled, state carried), extremes, randoms
    profiles = []
    trace = next((t for t in traces.values() if t), [])
    counting.reset()
    step = max(1, len(trace) // n_profiled)
    for k, words in enumerate(trace):
        if k % step == 0:
            profiles.append(_profile_tick(counting, counter, words))
        else:
            counting.tick(words)
    trace_cycles = [p.cycles for p in profiles] or [typical.cycles]
    for words in load.extremes():
        counting.reset()
        for _ in range(30):
            counting.tick(words)
        profiles.append(_profile_tick(counting, counter, words))
    for k, words in enumerate(randoms[:n_profiled]):
        if k % load.reset_every == 0:
            counting.reset()
        profiles.append(_profile_tick(counting, counter, words))
    profiles.append(typical)
    leaves = load.leaf_worst(counting, counter)
    worst_profile = max(profiles, key=lambda p: worst_bound(p, leaves))
    worst = worst_bound(worst_profile, leaves)
    composed = composed_bound(profiles, leaves)
    observed_max = max(p.cycles for p in profiles)

    symbols = symbol_check(build)
    budget = target.budget_cycles
    called = sorted({n for p in profiles for n in p.functions})
    fp = footprint(build, set(kset.roots) - set(called))
    cov = counter.coverage([n for n in called if n != "shim_tick"])
    cov_done, cov_all = sum(d for d, _ in cov.values()), sum(n for _, n in cov.values())
    per_kernel = {name: {"cycles": fc.cycles, "self_cycles": fc.self_cycles, "calls": fc.calls,
                         "instructions": fc.instructions}
                  for name, fc in sorted(typical.functions.items(), key=lambda kv: -kv[1].cycles)
                  if name not in ("shim_tick",)}
    if estimator is None:
        estimator = kset.name in ("float32", "fixed")
    est: dict[str, Any] = {}
    if estimator:
        from .estimator import measure_estimator
        est = measure_estimator(target, n_ticks=estimator_ticks, sim_ticks=estimator_sim_ticks, seed=seed)
        exact.update(est["estimator_bit_exact"])
    if baselines is None:
        baselines = kset.name in ("float32", "fixed")
    base: dict[str, Any] = {}
    if baselines:
        from .baselines import measure_baselines
        base = measure_baselines(target, n_vectors=n_vectors, trace_ticks=trace_ticks, seed=seed)
        exact.update(base.pop("baselines_bit_exact"))

    # the firmware's 1 ms tick: pfc_est_step, then the controller tick (docs/kernels.md)
    def whole(ctrl: int, est_key: str) -> int:
        return ctrl + (est[est_key] if est else 0)
    tick_typical = whole(typical.cycles, "estimator_cycles_typical")
    tick_worst = whole(worst, "estimator_cycles_worst")
    return {
        "target": target.name,
        "description": target.description,
        "core": target.core,
        "kernels": kset.name,
        "tick_function": kset.tick,
        "tick_functions": ([est["estimator_tick_function"]] if est else []) + [kset.tick],
        "clock_hz": target.clock_hz,
        "tick_hz": target.tick_hz,
        "budget_cycles": budget,
        "cycles_per_tick": tick_typical,
        "instructions_per_tick": whole(typical.instructions, "estimator_instructions_typical"),
        "taken_branches_per_tick": whole(typical.taken_branches, "estimator_taken_branches_typical"),
        "refill_cycles": target.cycles["refill"],
        "cycles_per_tick_worst": tick_worst,
        "cycles_per_tick_max_observed": whole(observed_max, "estimator_cycles_max_observed"),
        "cycles_per_tick_worst_composed": whole(composed, "estimator_cycles_worst"),
        "cycles_closed_loop_median": int(statistics.median(trace_cycles)),
        "cycles_closed_loop_max": max(trace_cycles),
        "budget_fraction": tick_typical / budget,
        "budget_fraction_worst": tick_worst / budget,
        "tick_us": tick_typical / target.clock_hz * 1e6,
        "tick_us_worst": tick_worst / target.clock_hz * 1e6,
        "tick_fits_budget_worst": tick_worst <= budget,
        "estimator_included": bool(est),
        # the controller tick alone (what the tick figures were before the estimator)
        "controller_cycles_per_tick": typical.cycles,
        "controller_instructions_per_tick": typical.instructions,
        "controller_cycles_worst": worst,
        "controller_cycles_max_observed": observed_max,
        "controller_cycles_worst_composed": composed,
        "controller_budget_fraction": typical.cycles / budget,
        "controller_budget_fraction_worst": worst / budget,
        "per_kernel": per_kernel,
        "instruction_classes": dict(sorted(typical.classes.items())),
        "leaf_worst": leaves,
        "functions_called": called,
        # functions the tick entered that are neither kernels nor integer helpers (must be empty)
        "called_outside_kernels": [f for f in called if f not in symbols.defined and f != "shim_tick"
                                   and not INTEGER_HELPERS.match(f)],
        "coverage_fraction": cov_done / cov_all if cov_all else 0.0,
        "coverage_uncovered": {k: n - d for k, (d, n) in sorted(cov.items()) if n > d},
        "bit_exact_vectors": sum(e["vectors"] for e in exact.values()),
        "bit_exact_mismatches": sum(e["mismatches"] for e in exact.values()),
        **{f"bit_exact_{name}": e for name, e in exact.items()},
        "flash_bytes": fp["flash_bytes"],
        "kernel_static_ram_bytes": fp["kernel_static_ram_bytes"],
        "state_bytes": fast.state_bytes,
        "params_bytes": fast.call("shim_info", 3),     # 0 when the kernel set has no params struct
        "stack_bytes": max(p.stack_bytes for p in profiles),
        "stack_usage_static": {k: v for k, v in sorted(build.stack_usage.items()) if v},
        "symbol_problems": symbols.forbidden,
        "undefined_symbols": symbols.undefined,
        "unknown_mnemonics": typical.unknown_mnemonics,
        "compiler_warnings": [w for w in build.warnings.splitlines() if "warning:" in w],
        "cflags": list(target.cflags),
        **{k: v for k, v in est.items() if k != "estimator_bit_exact"},
        **base,
    }
