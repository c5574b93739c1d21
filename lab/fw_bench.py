"""The firmware process's figures for ``prunefc bench``, with the kernels it calls timed alongside.

``firmware_py.tickbench`` runs the firmware on pre-packed states; between its batches a
:class:`lab.kernel_bench.KernelProbe` times the estimator and control kernels alone
(``fw_kernels_tick_us``, the median of those batches), so that ``fw_control_vs_kernels`` divides two
figures taken over the same seconds: on a shared machine a slow stretch then slows both sides
rather than one (the separate ``kernels_tick_us`` is measured a minute earlier).
"""
from __future__ import annotations

import numpy as np


def bench(quick: bool = False) -> dict[str, float]:
    """``fw_*`` figures of ``firmware_py.tickbench`` plus ``fw_kernels_tick_us``."""
    from firmware_py import tickbench

    from .kernel_bench import KernelProbe

    probe = KernelProbe(500 if quick else 1000)
    samples: list[float] = []
    result = tickbench.measure(2000 if quick else 20000, between=lambda: samples.append(probe.batch()),
                               chunks=20)
    result["fw_kernels_tick_us"] = float(np.median(samples))
    return result
