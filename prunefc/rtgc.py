"""Garbage collection in the 1 kHz processes: collect once after start-up, then keep the old heap out of it.

A full collection of the firmware's heap as it stands after start-up (~45,000 objects: the
generated dialect, numpy, the parameter and message tables) stops the process for 10-25 ms
on the development machine: at 1 kHz, as many missed deadlines in a row, the largest gaps
the real-time jitter figures showed. Those objects live as long as the process; frozen
(:func:`gc.freeze`), the collector never scans them again, and a full collection looks only
at what the flight allocated since, which is little and short-lived.
"""
from __future__ import annotations

import gc


def settle() -> int:
    """Collect the start-up garbage, then freeze every object alive now; returns how many are frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
