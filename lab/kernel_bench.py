"""Host speed of the control tick: Cython/C (float32 and fixed point) against the float64 reference.

``bench(quick) -> dict`` is collected by ``prunefc bench``.  Each figure is a
median over repeated batches measured in this run; the speed-up is their ratio.
"""
from __future__ import annotations

import numpy as np

from prunefc.wallclock import SYSTEM, WallClock


def _median_us(fn, batch: int, repeats: int, wall: WallClock = SYSTEM) -> float:
    """Median over ``repeats`` batches of the mean time of one ``fn()`` call, microseconds."""
    samples = []
    for _ in range(repeats):
        t0 = wall.perf_counter()
        for _ in range(batch):
            fn()
        samples.append((wall.perf_counter() - t0) / batch * 1e6)
    return float(np.median(samples))


def _hover_args():
    z3 = np.zeros(3, np.float32)
    return (np.array([0.01, -0.02, -2.0], np.float32), z3, np.array([1.0, 0.0, 0.0, 0.0], np.float32), z3,
            np.full(4, 0.2, np.float32), np.array([0.1, 0.0, 0.0, 0.0], np.float32))


def bench(quick: bool = False, wall: WallClock = SYSTEM) -> dict[str, float | int | str]:
    """Median time of one control tick through Cython and of one float64 reference tick."""
    from cext import _kernels as K
    from lab import kernel_reference as R

    args = _hover_args()
    result: dict[str, float | int | str] = {}
    ctrl = K.AdrcController()
    ctrl.set_armed(True)
    ctrl.set_position_target(0.0, 0.0, -2.0, 0.0)
    for _ in range(1000):
        ctrl.tick(*args)
    batch, repeats = (2000, 15) if quick else (20000, 31)
    result["control_tick_us"] = _median_us(lambda: ctrl.tick(*args), batch, repeats, wall)
    packed = np.concatenate(args).astype(np.float32)
    result["control_tick_packed_us"] = _median_us(lambda: ctrl.tick_packed(packed), batch, repeats, wall)
    fx = K.AdrcController(kernels="fixed")
    fx.set_armed(True)
    fx.set_position_target(0.0, 0.0, -2.0, 0.0)
    for _ in range(1000):
        fx.tick(*args)
    result["control_tick_fixed_us"] = _median_us(lambda: fx.tick(*args), batch, repeats, wall)

    ref = R.ReferenceController(K.paper_params())
    a64 = [np.asarray(a, float) for a in args]
    sp = np.array([0.0, 0.0, -2.0, 0.0])
    rb, rr = (50, 7) if quick else (300, 9)
    result["reference_tick_us"] = _median_us(lambda: ref.tick(*a64, sp, 0, True), rb, rr, wall)
    result["control_tick_speedup"] = result["reference_tick_us"] / result["control_tick_us"]
    return result


if __name__ == "__main__":
    import json
    print(json.dumps(bench(quick=True), indent=2))
