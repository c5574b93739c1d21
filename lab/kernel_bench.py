"""Host speed of the control tick: Cython/C (float32 and fixed point) against the float64 reference;
the onboard estimator's tick on a hover's sensor stream (``estimator_tick_us``) and the two together
(``kernels_tick_us``: the C work of one firmware control task on its sensors).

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


def _sensor_trace(ticks: int) -> tuple[list, list]:
    """``ticks`` ticks of a hover's sensor readings as the firmware's drivers deliver them to the estimator:
    (packed float32 input vectors, updated bits), one per tick, from the sensor models of the sim."""
    from firmware_py.estimator import OnboardEstimator
    from firmware_py.sensing import SensorInput
    from prunefc.airframe import load_airframe
    from prunefc.dialect import mavlink
    from sim_bridge.encoders import SensorEncoder
    from sim_bridge.hil import make_plant, make_sensors

    af = load_airframe("paper")
    plant = make_plant("paper", "c", 0)
    plant.reset(position_ned=(0.0, 0.0, -2.0), on_ground=False)
    suite = make_sensors(af, None, 0, None)
    suite.reset(plant)
    fields = SensorEncoder(mavlink()).wire_fields
    sens = SensorInput()
    sample = OnboardEstimator().sens
    sens.bind(sample)
    rows, bits = [], []
    for _ in range(ticks):
        for msgid, f in fields(suite.sample(plant)):
            sens.feed(msgid, f)
        rows.append(np.array(sample._buf[:-1], dtype=np.float32))
        bits.append(sens.updated)
        sens.consumed()
        plant.step([af.hover_speed] * 4, [af.arm_length_nominal] * 4, [0.0] * 4)
    return rows, bits


def _estimator_tick_us(ticks: int, repeats: int, wall: WallClock = SYSTEM) -> float:
    """Mean time of one estimator tick through Cython over a hover's sensor stream (IMU every tick, the
    magnetometer, barometer and GNSS updates at their rates), median of ``repeats`` passes."""
    probe = KernelProbe(ticks, wall)
    return float(np.median([probe.estimator_pass() for _ in range(repeats)]))


class KernelProbe:
    """The two kernels of a firmware control task on sensors, timed on demand: one pass of a hover's sensor
    stream through a fresh estimator (``step_packed``) and as many ADRC hover ticks (``tick``), as
    ``estimator_tick_us`` + ``control_tick_us`` measure them. For a ratio whose two sides must see the
    same machine: :meth:`batch` runs between the firmware's own batches (``lab.fw_bench``)."""

    def __init__(self, ticks: int = 1000, wall: WallClock = SYSTEM) -> None:
        from cext import _kernels as K
        from firmware_py.estimator import OnboardEstimator

        self._rows, self._bits = _sensor_trace(ticks)
        self._new_estimator = lambda: OnboardEstimator().kernel
        self._args = _hover_args()
        self._ctrl = K.AdrcController()
        self._ctrl.set_armed(True)
        self._ctrl.set_position_target(0.0, 0.0, -2.0, 0.0)
        self._wall = wall
        self.batch()                                  # warm-up

    def estimator_pass(self) -> float:
        """Microseconds of one estimator tick, the mean over one pass of the stream through a fresh estimator."""
        rows, bits = self._rows, self._bits
        step, clock = self._new_estimator().step_packed, self._wall.perf_counter
        n = len(rows)
        t0 = clock()
        for k in range(n):
            step(1000 * k, rows[k], bits[k])
        return (clock() - t0) / n * 1e6

    def batch(self) -> float:
        """Microseconds of one estimator tick plus one control tick: an estimator pass, then as many ticks."""
        args, tick, clock = self._args, self._ctrl.tick, self._wall.perf_counter
        n = len(self._rows)
        est_us = self.estimator_pass()
        t0 = clock()
        for _ in range(n):
            tick(*args)
        return est_us + (clock() - t0) / n * 1e6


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
    result["estimator_tick_us"] = _estimator_tick_us(1000 if quick else 3000, 5 if quick else 9, wall)
    # what the firmware's control task calls per tick on its sensors: the estimator, then the controller
    result["kernels_tick_us"] = result["estimator_tick_us"] + result["control_tick_us"]
    return result


if __name__ == "__main__":
    import json
    print(json.dumps(bench(quick=True), indent=2))
