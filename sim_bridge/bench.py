"""Plant speed figures for ``prunefc bench``: full-model steps per second of each backend.

The workload is a demanding flight's: 1 kHz steps with Dryden turbulence, steady wind
(so rotor-wind and drag are active), all four arms moving continuously
(telescoping and folding, so the mass properties are recomputed every step),
varying rotor commands and a contact event, through the public ``Plant.step``.
"""
from __future__ import annotations

import numpy as np

from prunefc.airframe import load_airframe
from prunefc.wallclock import SYSTEM, WallClock

from .plant import Plant


def _workload(plant: Plant, n_steps: int, wall: WallClock = SYSTEM) -> float:
    """Run ``n_steps`` of the benchmark manoeuvre; returns the wall time in seconds."""
    af = plant.airframe
    plant.reset(position_ned=(0.0, 0.0, -6.0), on_ground=False)
    plant.set_wind(steady_ned=(-3.0, 3.0, 0.0), w20=6.0)
    plant.add_contact(0.2, 0.4, (15.0, 0.0, 0.0), (0.8, 0.0, 0.1))
    hover = af.hover_speed
    # precomputed commands so the loop measures the plant, not the command generation
    k = np.arange(n_steps)
    rotor = hover * (1.0 + 0.02 * np.sin(2e-3 * k[:, None] + np.arange(4)[None, :]))
    # arms always slewing: targets alternate between the range ends every 0.5 s
    flip = (k // 500) % 2 == 0
    lengths = np.where(flip[:, None], af.arm_length_max, af.arm_length_min) * np.ones((1, 4))
    folds = np.where(flip[:, None], 0.5, -0.5) * np.array([[1.0, -1.0, 1.0, -1.0]])
    t0 = wall.perf_counter()
    for i in range(n_steps):
        plant.step(rotor[i], lengths[i], folds[i])
    return wall.perf_counter() - t0


def steps_per_second(backend: str, n_steps: int, repeats: int = 3) -> float:
    """Best-of-``repeats`` full-model steps per second of one backend."""
    plant = Plant(load_airframe("paper"), dt=0.001, seed=0, backend=backend)
    _workload(plant, min(n_steps, 200))        # warm-up
    return max(n_steps / _workload(plant, n_steps) for _ in range(repeats))


def bench(quick: bool = False) -> dict[str, float]:
    """``plant_steps_per_s`` (C backend) and ``plant_reference_steps_per_s`` (Python float64 reference)."""
    result = {"plant_reference_steps_per_s": steps_per_second("python", 300 if quick else 2000, 1 if quick else 2)}
    try:
        result["plant_steps_per_s"] = steps_per_second("c", 20000 if quick else 200000)
    except ImportError:
        result["plant_steps_per_s"] = result["plant_reference_steps_per_s"]
        result["plant_backend"] = "python (C backend not built)"
    result["plant_speedup"] = result["plant_steps_per_s"] / result["plant_reference_steps_per_s"]
    return result


if __name__ == "__main__":
    import json

    print(json.dumps(bench(quick=False), indent=2))
