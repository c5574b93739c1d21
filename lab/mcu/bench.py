"""``prunefc bench`` provider: the MCU figures (deterministic cycle counts) and the
harness's own speed (emulated ticks per second of host time, measured in this run)."""
from __future__ import annotations

from prunefc.wallclock import SYSTEM, WallClock


def bench(quick: bool = False, wall: WallClock = SYSTEM) -> dict[str, float | int | str]:
    """Cycle budget on the F405 and emulator throughput; empty when the toolchain is absent."""
    from .build import BuildError, ToolchainMissing, cross_build, kernel_set
    from .deps import EmulatorMissing
    from .emulator import Counter, Machine
    from .targets import load_target
    from .vectors import hover_input
    try:
        target = load_target("stm32f405")
        build = cross_build(target, kernel_set(target.kernels))
        fast, counting = Machine(build), Machine(build, counting=True)
        counter = Counter(build)
    except (ToolchainMissing, EmulatorMissing, BuildError) as exc:
        return {"mcu_skipped": str(exc).splitlines()[0]}
    words = hover_input()
    n = 500 if quick else 3000
    t0 = wall.perf_counter()
    for _ in range(n):
        fast.tick(words)
    t1 = wall.perf_counter()
    m = n // 10
    cycles = 0
    for _ in range(m):
        _, trace, stack = counting.traced_tick(words)
        cycles = counter.profile(trace, stack).cycles
    t2 = wall.perf_counter()
    return {
        "mcu_f405_cycles_per_tick": cycles,
        "mcu_f405_budget_fraction": cycles / target.budget_cycles,
        "mcu_emulated_ticks_per_s": n / (t1 - t0),
        "mcu_counted_ticks_per_s": m / (t2 - t1),
    }
