"""Shared helpers of the MCU tests: skip (never silently pass) without the toolchain."""
from __future__ import annotations

import functools
import shutil

import pytest

INSTALL = ("needs the Arm toolchain, unicorn, capstone and pyelftools: `apt-get install gcc-arm-none-eabi "
           "libnewlib-arm-none-eabi` and `pip install -e '.[mcu]'`")


def require_mcu_tools() -> None:
    """Skip the calling test, with install instructions, when a tool is missing."""
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-objdump") is None:
        pytest.skip("arm-none-eabi-gcc not found; " + INSTALL)
    for module in ("unicorn", "capstone", "elftools"):
        try:
            __import__(module)
        except ImportError:
            pytest.skip(f"{module} not installed; " + INSTALL)


@functools.lru_cache(maxsize=None)
def budget(target: str, n_vectors: int = 10_000, trace_ticks: int = 3000) -> dict:
    """lab.mcu.budget.measure, once per test session, target and vector count."""
    from lab.mcu.budget import measure
    return measure(target, n_vectors=n_vectors, trace_ticks=trace_ticks)
