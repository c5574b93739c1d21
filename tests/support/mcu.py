"""Shared helpers of the MCU tests: skip (never silently pass) without the toolchain."""
from __future__ import annotations

import fcntl
import functools
import hashlib
import os
import pickle
import shutil
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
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


def _sources_digest() -> str:
    """A hash of everything a budget depends on: the kernels' C and the harness (a stale cache is never used)."""
    h = hashlib.sha256()
    for path in sorted([*(ROOT / "cext").rglob("*.[ch]"), *(ROOT / "lab" / "mcu").rglob("*"),
                        *(ROOT / "lab" / "targets").glob("*.toml")]):
        if path.is_file() and "__pycache__" not in path.parts:
            h.update(str(path.relative_to(ROOT)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def budget(target: str, n_vectors: int = 10_000, trace_ticks: int = 3000) -> dict:
    """lab.mcu.budget.measure, once per target and vector count for the whole run.

    The pytest-xdist workers share one result through a file, under a lock: the first worker
    to need a target measures it (tens of seconds in the emulator), the other waits and reads.
    The folder is the run's own and the file's name carries a hash of the sources, so nothing
    measured by an earlier run or on other sources is ever reused.
    """
    from lab.mcu.budget import measure
    # one folder per test run (pytest-xdist gives its workers a shared run id): never a result of an earlier run
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID", f"pid{os.getpid()}")
    cache = Path(tempfile.gettempdir()) / f"prunefc-mcu-budget-{os.getuid()}" / run
    cache.mkdir(parents=True, exist_ok=True)
    stem = cache / f"{target}-{n_vectors}-{trace_ticks}-{_sources_digest()}"
    with open(stem.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = stem.with_suffix(".pickle")
        if done.exists():
            return pickle.loads(done.read_bytes())
        result = measure(target, n_vectors=n_vectors, trace_ticks=trace_ticks)
        tmp = stem.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(result))
        os.replace(tmp, done)
        return result
