"""The ground stations people use, as the interop tests drive them: MAVProxy headless, MAVSDK-Python.

Both come with the ``interop`` extra (``pip install -e '.[interop]'``, which
``make test`` does); a test that needs one skips with that instruction when it
is missing.  MAVProxy runs as its own process, typed to through its stdin as a
person would, its console read from its stdout; MAVSDK runs in the test (its
Python wrapper starts the bundled ``mavsdk_server``).  Every process is killed
on the way out, also when the test fails.
"""
from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from prunefc.wallclock import SYSTEM, WallClock

INSTALL_HINT = "install the interop extra: .venv/bin/pip install -e '.[interop]' (make test does)"


def needs(module: str, what: str):
    """A skip marker for tests that drive ``what`` (importable as ``module``)."""
    return pytest.mark.skipif(importlib.util.find_spec(module) is None, reason=f"{what} not installed: {INSTALL_HINT}")


needs_mavproxy = needs("MAVProxy", "MAVProxy")
needs_mavsdk = needs("mavsdk", "MAVSDK-Python")


class MavProxy:
    """``mavproxy.py`` headless: commands go to its stdin, every console line is kept with its arrival order.

    ``home`` is its HOME directory (so no ``~/.mavinit.scr`` of the machine's user runs).
    """

    def __init__(self, master: str, home: Path, wall: WallClock = SYSTEM) -> None:
        self.wall = wall
        self.lines: list[str] = []
        self._cond = threading.Condition()
        home.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1")
        # --no-state: no logs or aircraft directories; the console stays the plain text one
        self.proc = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", f"--master={master}", "--no-state"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1, cwd=home, env=env)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def __enter__(self) -> "MavProxy":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def mark(self) -> int:
        """Index to pass as ``since`` to look only at later lines."""
        with self._cond:
            return len(self.lines)

    def send(self, command: str) -> int:
        """Type one command; returns the mark from just before it."""
        since = self.mark()
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return since

    def wait(self, pattern: str, timeout: float, since: int = 0) -> re.Match | None:
        """The first console line after ``since`` matching ``pattern`` (a regex), or None at the deadline."""
        rx = re.compile(pattern)
        end = self.wall.monotonic() + timeout
        i = since
        with self._cond:
            while True:
                while i < len(self.lines):
                    found = rx.search(self.lines[i])
                    i += 1
                    if found:
                        return found
                left = end - self.wall.monotonic()
                if left <= 0 or self.proc.poll() is not None and i >= len(self.lines):
                    return None
                self._cond.wait(min(left, 0.5))

    def status(self, message: str, timeout: float) -> dict[str, str]:
        """``status MESSAGE``: the fields of the latest such message as MAVProxy prints them."""
        found = self.wait(rf"\d+: {message} \{{(.*)\}}", timeout, self.send(f"status {message}"))
        if found is None:
            return {}
        return dict(re.findall(r"(\w+) : ([^,]+(?:\[[^\]]*\])?)", found.group(1)))

    def close(self) -> None:
        """Stop MAVProxy: end its input, then kill it (it has nothing to save: --no-state)."""
        try:
            if self.proc.stdin:
                self.proc.stdin.close()
        except OSError:
            pass
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(30)
        self._reader.join(10)

    def tail(self, n: int = 60) -> str:
        """The last ``n`` console lines (for failure messages)."""
        with self._cond:
            return "\n".join(self.lines[-n:])
