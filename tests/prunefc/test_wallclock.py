"""One injectable wall clock: nothing else in the sources reads the host's time.

Oracle for the scan: the sources themselves (``ast``), so a new ``time.monotonic()``
anywhere but ``prunefc/wallclock.py`` fails here; for the clocks, their definitions.
"""
from __future__ import annotations

import ast
import threading
from pathlib import Path

import pytest

from prunefc.wallclock import SYSTEM, ManualClock

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("prunefc", "firmware_py", "sim_bridge", "gcs", "cext", "lab")
#: functions of ``time`` and ``datetime`` that read (or wait on) the host's clock
TIME_READS = {"monotonic", "monotonic_ns", "perf_counter", "perf_counter_ns", "time", "time_ns", "sleep",
              "process_time", "thread_time", "clock_gettime", "clock_gettime_ns"}
DATETIME_READS = {"now", "utcnow", "today"}
ALLOWED = {Path("prunefc/wallclock.py")}


def _clock_reads(path: Path) -> list[str]:
    """``time.X()`` / ``from time import X`` / ``datetime.now()`` in one source file."""
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == "time":
            found += [f"{path}:{node.lineno} from time import {a.name}" for a in node.names if a.name in TIME_READS]
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if node.value.id == "time" and node.attr in TIME_READS:
                found.append(f"{path}:{node.lineno} time.{node.attr}")
        elif isinstance(node, ast.Attribute) and node.attr in DATETIME_READS:
            base = node.value
            name = base.attr if isinstance(base, ast.Attribute) else getattr(base, "id", "")
            if name in ("datetime", "date"):
                found.append(f"{path}:{node.lineno} {name}.{node.attr}")
    return found


def test_no_source_reads_the_host_clock_except_through_the_wall_clock():
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py") if ".venv" not in p.parts]
    assert len(files) > 50
    found = [r for p in files if p.relative_to(ROOT) not in ALLOWED for r in _clock_reads(p.relative_to(ROOT))]
    assert found == []


def test_the_scan_finds_each_way_of_reading_the_clock(tmp_path):
    src = tmp_path / "bad.py"
    src.write_text("import time\nimport datetime\nfrom time import perf_counter\n"
                   "a = time.monotonic()\nb = datetime.datetime.now()\ntime.sleep(1)\n")
    assert len(_clock_reads(src)) == 4


def test_manual_clock_moves_only_when_told_and_all_readings_together():
    c = ManualClock(start_s=10.0, epoch_s=1_700_000_000.0)
    assert c.monotonic() == 10.0 and c.perf_counter() == 10.0 and c.time() == 1_700_000_000.0
    c.advance(0.25)
    assert c.monotonic_ns() == 10_250_000_000 and c.perf_counter_ns() == 10_250_000_000
    assert c.time_ns() == 1_700_000_000_250_000_000
    c.sleep(1.0)                                  # sleeping is advancing: nothing blocks
    assert c.monotonic() == pytest.approx(11.25, abs=1e-12)
    with pytest.raises(ValueError):
        c.advance(-1.0)


def test_manual_clock_is_safe_to_advance_from_several_threads():
    c = ManualClock(start_s=0.0)
    threads = [threading.Thread(target=lambda: [c.advance(1e-6) for _ in range(10_000)]) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert c.monotonic_ns() == 40_000 * 1000


def test_system_clock_is_monotonic():
    a = SYSTEM.monotonic_ns()
    b = SYSTEM.monotonic_ns()
    assert b >= a and SYSTEM.time() > 1.6e9
