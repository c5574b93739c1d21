"""Shared helpers for the process tests: start sim + firmware as OS processes, always clean up."""
from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import pytest

from lab.launcher import Stack, StackConfig

from .deadlines import DEADLINE_S


@contextlib.contextmanager
def running_stack(tmp_path: Path, **kw):
    """A started :class:`Stack` (lockstep, free ports, logs in ``tmp_path/logs``), stopped on exit even on failure."""
    kw.setdefault("log_dir", str(tmp_path / "logs"))
    kw.setdefault("quiet", False)
    stack = Stack(StackConfig(**kw))
    try:
        stack.start(timeout=DEADLINE_S)
        yield stack
    except BaseException:
        _dump_logs(tmp_path / "logs")
        raise
    finally:
        stack.stop()
        for p in (stack.sim, stack.fw):
            assert p is None or p.poll() is not None, "a child process outlived its test"


def _dump_logs(log_dir: Path) -> None:
    for f in sorted(log_dir.glob("*.log")) if log_dir.exists() else []:
        text = f.read_text()[-3000:]
        sys.stderr.write(f"\n----- {f.name} (tail) -----\n{text}\n")


def firmware_available() -> bool:
    """The firmware process and its ADRC kernels are importable."""
    try:
        import firmware_py.app  # noqa: F401
        return True
    except ImportError:
        return False


needs_firmware = pytest.mark.skipif(not firmware_available(), reason="firmware_py.app not importable")
