"""``prunefc bench`` provider: the processor in the loop's speed, and where its time goes.

``pil_ticks_per_s`` is closed-loop ticks per wall-clock second in process with
``kernels="mcu:stm32f405"``: the plant, the sensor models, the firmware's drivers
and vehicle logic in Python, and the estimator and ADRC tick executed in the
emulated Cortex-M4F with every tick's cycles counted (the target: >= 1,000, real
time at 1 kHz).  The same loop with the host float32 build runs beside it in the
same process, so the figures are comparable ratios, not stored wall-clock numbers.

Where the time goes (``pil_us_per_tick_*``, microseconds of host time per tick,
measured by timing the PIL's own calls during the run): the two ``shim_tick`` runs
in unicorn with the native block hook, the input words in, the output and state
structs back and the pricing of the block trace included, one C call each
(``emulator_estimator``, ``emulator_controller``), and everything else
(``host_loop_and_marshal``: the plant, sensor models, drivers and vehicle logic, plus
the numpy copies into the mirrors).  ``pil_us_per_tick_pricing`` is the part of the
two emulator figures the C pricing takes (the last traces priced again, alone).
``pil_hook_overhead`` is the controller's hover tick with the native hook over the
same tick without any hook, ``pil_python_hook_slowdown`` the Python block hook
(lab.mcu.emulator's counting machine, trace only) over the native one.
"""
from __future__ import annotations

from typing import Any

from prunefc.wallclock import SYSTEM, WallClock


class _Timed:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn, wall: WallClock) -> None:
        self.fn, self.wall, self.seconds = fn, wall, 0.0

    def __call__(self, *args):
        t0 = self.wall.perf_counter()
        try:
            return self.fn(*args)
        finally:
            self.seconds += self.wall.perf_counter() - t0


def _loop_rate(af, seconds: float, kernels: str, wall: WallClock, core=None) -> float:
    from lab import loop
    t0 = wall.perf_counter()
    loop.run(af, seconds, kernels=kernels, initial_position=(0, 0, -3), on_ground=False, record=False, core=core)
    return seconds * 1000.0 / (wall.perf_counter() - t0)


def _pricing_us(clock, n: int, wall: WallClock) -> float:
    """Host microseconds of one C pricing of the clock's last trace (a ctypes call included)."""
    price, args = clock._lib.pil_price, (clock.trace_address, clock.table_address, clock.result_address)
    t0 = wall.perf_counter()
    for _ in range(n):
        price(*args)
    return (wall.perf_counter() - t0) / n * 1e6


def _hook_figures(n: int, wall: WallClock) -> dict[str, float]:
    """Hover controller ticks per second: no hook, native hook + pricing, Python block hook."""
    from .build import cross_build, kernel_set
    from .emulator import Machine
    from .pil import Image
    from .targets import load_target
    from .vectors import hover_input
    build = cross_build(load_target("stm32f405"), kernel_set("float32"))
    words = hover_input()
    python = Machine(build, counting=True)
    image, bare = Image(build, verify=False), Image(build, verify=False)
    bare.clock.remove_hook()

    def rate(fn) -> float:
        for _ in range(20):
            fn()
        t0 = wall.perf_counter()
        for _ in range(n):
            fn()
        return n / (wall.perf_counter() - t0)

    import numpy as np
    w_in = np.frombuffer(words, dtype=np.uint32).copy()
    w_out = np.zeros(image.words_out, dtype=np.uint32)

    def counted() -> None:
        image.tick(w_in.ctypes.data, w_out.ctypes.data, 0)
    # interleaved rounds, best of each: the machine is shared with other work
    r_bare = r_native = r_python = 0.0
    for _ in range(3):
        r_bare = max(r_bare, rate(lambda: bare.run(w_in.ctypes.data, w_out.ctypes.data, 0)))
        r_native = max(r_native, rate(counted))
        r_python = max(r_python, rate(lambda: python.traced_tick(words)))
    return {"pil_hook_overhead": r_bare / r_native, "pil_python_hook_slowdown": r_native / r_python,
            "pil_controller_ticks_per_s": r_native}


def bench(quick: bool = False, wall: WallClock = SYSTEM) -> dict[str, Any]:
    """pil_ticks_per_s and its breakdown; ``pil_skipped`` when the toolchain or unicorn is absent."""
    from .build import BuildError, ToolchainMissing
    from .deps import EmulatorMissing
    try:
        from firmware_py.core import FlightCore
        from prunefc.airframe import load_airframe

        from . import pil  # noqa: F401 - registers mcu:TARGET
        af = load_airframe("paper")
        core = FlightCore(af, kernels="mcu:stm32f405")
    except (ToolchainMissing, EmulatorMissing, BuildError, ImportError) as exc:
        return {"pil_skipped": str(exc).splitlines()[0]}
    seconds = 2.0 if quick else 8.0
    proc = core.kernel_backend
    timers = {}
    for part, img in (("estimator", proc.estimator_image), ("controller", proc.controller_image)):
        timers[f"emulator_{part}"] = img.tick = _Timed(img.tick, wall)
    _loop_rate(af, 0.2, "mcu:stm32f405", wall, core=core)          # warm-up: the block tables fill here
    for t in timers.values():
        t.seconds = 0.0
    t0 = wall.perf_counter()
    _loop_rate(af, seconds, "mcu:stm32f405", wall, core=core)
    total = wall.perf_counter() - t0
    ticks = seconds * 1000.0
    host_rate = _loop_rate(af, seconds, "float32", wall)
    us = {k: v.seconds / ticks * 1e6 for k, v in timers.items()}
    emu_est, emu_ctrl = us["emulator_estimator"], us["emulator_controller"]
    pricing = sum(_pricing_us(img.clock, 2000, wall) for img in (proc.estimator_image, proc.controller_image))
    per_tick = total / ticks * 1e6
    stats = proc.stats()
    result = {
        "pil_ticks_per_s": ticks / total,
        "pil_realtime_factor": ticks / total / 1000.0,
        "pil_host_float32_ticks_per_s": host_rate,
        "pil_slowdown_vs_host": host_rate / (ticks / total),
        "pil_us_per_tick": per_tick,
        "pil_us_per_tick_emulator_estimator": emu_est,
        "pil_us_per_tick_emulator_controller": emu_ctrl,
        "pil_us_per_tick_pricing": pricing,
        "pil_us_per_tick_host_loop_and_marshal": per_tick - emu_est - emu_ctrl,
        "pil_f405_cycles_per_tick_max": stats["cycles_max"],
        "pil_f405_cycles_per_tick_mean": stats["cycles_mean"],
    }
    result.update(_hook_figures(300 if quick else 1000, wall))
    return result


if __name__ == "__main__":
    import json
    print(json.dumps(bench(quick=True), indent=2))
