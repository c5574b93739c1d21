"""Speed figures of the flight core for ``prunefc bench``: the in-process closed loop rate.

``inprocess_ticks_per_s`` is closed-loop ticks (FlightCore.tick + the HIL codec
+ one plant step) per wall-clock second, hovering with the ADRC float32 kernels
and the C plant; the target is at least 20,000 (20x real time at 1 kHz), so studies run far faster than real time.
``core_tick_us`` is FlightCore.tick alone (median of batches), for attribution;
``plant_hover_step_us`` one C plant step of that loop's own hover (``plant_steps_per_s`` times a
demanding manoeuvre, about twice as costly a step).
"""
from __future__ import annotations

import numpy as np

from prunefc.wallclock import SYSTEM, WallClock


def _closed_loop_rate(seconds: float, controller: str = "adrc", wall: WallClock = SYSTEM) -> float:
    from lab import loop
    from prunefc.airframe import load_airframe

    af = load_airframe("paper")
    loop.run(af, 0.2, controller=controller, initial_position=(0, 0, -3), on_ground=False, record=False)  # warm-up
    t0 = wall.perf_counter()
    loop.run(af, seconds, controller=controller, initial_position=(0, 0, -3), on_ground=False, record=False)
    return seconds * 1000.0 / (wall.perf_counter() - t0)


def _core_tick_us(n: int, controller: str = "adrc", wall: WallClock = SYSTEM) -> float:
    from firmware_py.core import FlightCore
    from prunefc.airframe import load_airframe

    af = load_airframe("paper")
    core = FlightCore(af, controller=controller)
    core.set_position_target(0.0, 0.0, -3.0, 0.0)
    core.arm()
    f = np.float32
    pos = np.array([0, 0, -3], f)
    vel = np.zeros(3, f)
    quat = np.array([1, 0, 0, 0], f)
    om = np.zeros(3, f)
    lens = np.full(4, 0.2, f)
    folds = np.zeros(4, f)
    batches = []
    for _ in range(7):
        t0 = wall.perf_counter()
        for k in range(n):
            core.tick(k * 1000, pos, vel, quat, om, lens, folds)
        batches.append((wall.perf_counter() - t0) / n * 1e6)
    return float(np.median(batches))


def _plant_hover_step_us(n: int, wall: WallClock = SYSTEM) -> float:
    """One C plant step of the in-process loop's own flight (hovering in still air, arms still), median of
    batches: the plant part of that loop's tick, where ``plant_steps_per_s`` times a demanding manoeuvre
    (turbulence, arms slewing, a contact)."""
    from prunefc.airframe import load_airframe
    from sim_bridge.plant import Plant

    af = load_airframe("paper")
    plant = Plant(af, dt=0.001, seed=0, backend="c")
    plant.reset(position_ned=(0.0, 0.0, -3.0), on_ground=False)
    rotor = np.full(4, af.hover_speed)
    lengths = np.full(4, np.float32(af.arm_length_nominal))
    folds = np.zeros(4, dtype=np.float32)
    batches = []
    for _ in range(7):
        t0 = wall.perf_counter()
        for _ in range(n):
            plant.step(rotor, lengths, folds)
        batches.append((wall.perf_counter() - t0) / n * 1e6)
    return float(np.median(batches))


def bench(quick: bool = False) -> dict[str, float]:
    """In-process closed-loop rate and FlightCore tick cost (ADRC float32; PID/LQR for comparison)."""
    seconds = 2.0 if quick else 10.0
    result = {
        "inprocess_ticks_per_s": _closed_loop_rate(seconds),
        "core_tick_us": _core_tick_us(2000 if quick else 10000),
        "plant_hover_step_us": _plant_hover_step_us(1000 if quick else 5000),
    }
    for c in ("pid", "lqr"):
        result[f"inprocess_ticks_per_s_{c}"] = _closed_loop_rate(seconds / 2, controller=c)
    return result


if __name__ == "__main__":
    import json
    print(json.dumps(bench(quick=True), indent=2))
