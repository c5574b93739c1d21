"""The one process launcher: the plant simulator and the firmware as two OS processes, wired together.

:class:`Stack` is what ``prunefc up``, the scenario runner's MAVLink transport,
the demo, the link benchmark and the process tests use.  It starts
``python -m sim_bridge`` (HIL server) and ``python -m firmware_py`` (HIL
client, GCS links on UDP) with the same interpreter and

- waits until each is up: the simulator's ready line (it binds its own ports
  when given 0 and says which), then the firmware holding its two UDP ports;
- picks free ports for the firmware's links when none are given, and tries
  again with new ones when the firmware could not bind them (another process
  took one between the pick and the bind);
- captures both processes' output in ``log_dir`` (``sim.log``,
  ``sim-stdout.log``, ``firmware.log``) and gives its tail for error messages;
- puts a lockstep pair on one CPU (:func:`lab.placement.colocate`);
- stops both, always: on :meth:`Stack.stop`, on Ctrl-C, when either one dies,
  and (Linux) when this process itself dies, through ``PR_SET_PDEATHSIG``.
"""
from __future__ import annotations

import ctypes
import functools
import os
import re
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Self

from prunefc.ports import free_port
from prunefc.wallclock import SYSTEM, WallClock

from .placement import colocate

_READY = re.compile(r"prunefc-sim ready hil=tcp:([\d.]+):(\d+) control=(?:udp:([\d.]+):(\d+)|none)")

#: how often the firmware is started with freshly picked ports before giving up
PORT_ATTEMPTS = 3
#: wall-clock limit for each process to come up (s)
START_TIMEOUT_S = 30.0


@functools.cache
def _prctl():
    """libc's ``prctl``, looked up in the parent: a child forked from a threaded parent must not dlopen."""
    try:
        return ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the parent dies, so nothing is orphaned."""
    prctl = _prctl()
    if prctl is not None:
        prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    os.setpgrp()   # own process group: a terminal's Ctrl-C reaches us, and we stop the children in order


def _udp_ports_of(pid: int) -> set[int] | None:
    """The UDP ports process ``pid`` has bound (Linux procfs); None where that cannot be read here.

    A socket's inode in ``/proc/net/udp*`` is matched against the process's own
    descriptors, so a port some other process holds does not count.
    """
    fd_dir = Path(f"/proc/{pid}/fd")
    if not Path("/proc/net/udp").exists():
        return None
    inodes = set()
    try:
        fds = list(fd_dir.iterdir())
    except OSError:
        return set()          # the process has gone (or not yet exec'd): holds nothing
    for fd in fds:
        try:
            target = os.readlink(fd)
        except OSError:
            continue          # closed between the listing and the read
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) > 9 and cols[9] in inodes:
                ports.add(int(cols[1].rsplit(":", 1)[1], 16))
    return ports


@dataclass
class StackConfig:
    """What to start (ports 0 = pick free ones)."""

    lockstep: bool = True
    speed: float = 1.0
    pace: float = 0.0                # lockstep at most this many times real time (0: unpaced)
    hil_port: int = 0
    control_port: int = 0
    gcs_port: int = 0                      # firmware's GCS link (QGC / MAVProxy side)
    gcs_remote: str = "none"               # where that link sends first ("127.0.0.1:14550" for QGC)
    api_port: int = 0                      # firmware's API link (the gcs library talks here)
    api_remote: str = "none"
    param_file: str | None = None
    sim_tlog: str | None = None
    sim_tlog_every: int = 1
    fw_tlog: str | None = None
    sim_args: list[str] = field(default_factory=list)
    fw_args: list[str] = field(default_factory=list)
    log_dir: str | None = None             # children's stdout/stderr go to files here (None: inherit)
    quiet: bool = False


class StackError(RuntimeError):
    """A process did not come up, or died."""


class Stack:
    """Sim + firmware processes; use as a context manager or call :meth:`start` / :meth:`stop`."""

    def __init__(self, config: StackConfig | None = None, wall: WallClock = SYSTEM) -> None:
        self.cfg = config or StackConfig()
        self.wall = wall
        self.sim: subprocess.Popen | None = None
        self.fw: subprocess.Popen | None = None
        self.hil_addr: tuple[str, int] | None = None
        self.control_addr: tuple[str, int] | None = None
        self.api_port = 0
        self.gcs_port = 0
        self._files: list[IO] = []
        self._pump: threading.Thread | None = None

    # -- lifecycle
    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _out(self, name: str):
        if self.cfg.log_dir is None:
            return None
        Path(self.cfg.log_dir).mkdir(parents=True, exist_ok=True)
        fh = open(Path(self.cfg.log_dir) / f"{name}.log", "w")  # noqa: SIM115 - open while the child writes
        self._files.append(fh)
        return fh

    def log_tail(self, name: str, chars: int = 2000) -> str:
        """The last ``chars`` characters of ``<log_dir>/<name>.log`` ("" without a log directory or file)."""
        if self.cfg.log_dir is None:
            return ""
        path = Path(self.cfg.log_dir) / f"{name}.log"
        return path.read_text(errors="replace")[-chars:] if path.exists() else ""

    def sim_command(self) -> list[str]:
        """The simulator's command line."""
        c = self.cfg
        cmd = [sys.executable, "-m", "sim_bridge", "--port", str(c.hil_port), "--control-port", str(c.control_port)]
        cmd += (["--lockstep"] + (["--pace", str(c.pace)] if c.pace > 0 else [])) if c.lockstep \
            else ["--realtime", "--speed", str(c.speed)]
        if c.sim_tlog:
            cmd += ["--tlog", c.sim_tlog, "--tlog-every", str(c.sim_tlog_every)]
        if c.quiet:
            cmd += ["--quiet"]
        return cmd + list(c.sim_args)

    def firmware_command(self) -> list[str]:
        """The firmware's command line (after the sim is up)."""
        c = self.cfg
        assert self.hil_addr is not None
        # a kernels backend (mcu:TARGET) lives in the lab, which registers it: start through `prunefc firmware`
        entry = ["lab", "firmware"] if any(a.startswith("mcu:") for a in c.fw_args) else ["firmware_py"]
        cmd = [sys.executable, "-m", *entry, "--hil", f"{self.hil_addr[0]}:{self.hil_addr[1]}",
               "--gcs-port", str(self.gcs_port), "--gcs-remote", c.gcs_remote,
               "--api-port", str(self.api_port), "--api-remote", c.api_remote]
        cmd += ["--lockstep"] if c.lockstep else ["--realtime"]
        if c.param_file:
            cmd += ["--param-file", c.param_file]
        if c.fw_tlog:
            cmd += ["--tlog", c.fw_tlog, "--tlog-no-hil"]
        if c.quiet:
            cmd += ["--quiet"]
        return cmd + list(c.fw_args)

    @staticmethod
    def _spawn(cmd: list[str], **kw) -> subprocess.Popen:
        _prctl()   # resolved here, in the parent, before the fork
        # preexec_fn with threads running (a GCS reader, a log pump): the child only makes two system
        # calls through a function looked up beforehand, no import, no dlopen
        return subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                                preexec_fn=_die_with_parent, **kw)  # noqa: PLW1509

    def start(self, timeout: float = START_TIMEOUT_S) -> None:
        """Start the sim, wait for its ready line, then start the firmware and wait until it is up."""
        self.sim = self._spawn(self.sim_command(), stdout=subprocess.PIPE, stderr=self._out("sim"), text=True)
        line = self._read_ready(timeout)
        m = _READY.search(line)
        assert m is not None
        self.hil_addr = (m.group(1), int(m.group(2)))
        self.control_addr = (m.group(3), int(m.group(4))) if m.group(3) else None
        sink = self._out("sim-stdout")
        self._pump = threading.Thread(target=self._forward, args=(self.sim.stdout, sink), daemon=True)
        self._pump.start()
        try:
            self.start_firmware(timeout)
        except StackError:
            self.stop()
            raise

    def start_firmware(self, timeout: float = START_TIMEOUT_S) -> None:
        """(Re)start only the firmware process (the sim keeps running; tests restart the firmware).

        Returns once the firmware holds its two UDP ports.  Ports left at 0 in
        the configuration are picked here, and picked again (up to
        :data:`PORT_ATTEMPTS` times) when the firmware exits at start; fixed
        ports are tried once.
        """
        picked = not (self.cfg.gcs_port and self.cfg.api_port)
        attempts = PORT_ATTEMPTS if picked else 1
        for attempt in range(attempts):
            self.gcs_port = self.cfg.gcs_port or free_port()
            self.api_port = self.cfg.api_port or free_port()
            out = self._out("firmware") if self.cfg.log_dir else None
            self.fw = self._spawn(self.firmware_command(), stdout=out, stderr=out or None)
            if self.cfg.lockstep and self.sim is not None:
                colocate([self.sim.pid, self.fw.pid])   # a lockstep pair never computes at once: one CPU
            if self._wait_firmware(timeout):
                return
            if self.fw.poll() is None:
                _stop(self.fw)
                raise StackError(f"the firmware did not open its links within {timeout:g} s; "
                                 f"see {self.cfg.log_dir or 'its stderr'}")
        raise StackError(f"the firmware exited at start (status {self.fw.returncode}, ports "
                         f"{self.gcs_port}/{self.api_port}, {attempts} attempt(s)): "
                         f"{self.log_tail('firmware').strip() or 'see its stderr'}")

    def _wait_firmware(self, timeout: float) -> bool:
        """True once the firmware holds both UDP ports (at once where procfs cannot tell); False if it exited."""
        assert self.fw is not None
        want = {self.gcs_port, self.api_port}
        deadline = self.wall.monotonic() + timeout
        while self.wall.monotonic() < deadline:
            if self.fw.poll() is not None:
                return False
            held = _udp_ports_of(self.fw.pid)
            if held is None or want <= held:
                return True
            self.wall.sleep(0.02)
        return False

    def stop_firmware(self, kill: bool = False) -> None:
        """Stop the firmware (SIGTERM, or SIGKILL with ``kill``), leaving the sim running."""
        _stop(self.fw, kill=kill)

    def _read_ready(self, timeout: float) -> str:
        assert self.sim is not None and self.sim.stdout is not None
        result: list[str] = []
        t = threading.Thread(target=lambda: result.append(self.sim.stdout.readline()), daemon=True)
        t.start()
        t.join(timeout)
        line = result[0] if result else ""
        if not _READY.search(line):
            self.stop()
            raise StackError(f"the simulator did not come up within {timeout:g} s (said {line.strip()!r}); "
                             f"see {self.cfg.log_dir or 'its stderr'}")
        return line

    @staticmethod
    def _forward(src, sink) -> None:
        for line in src:
            (sink or sys.stdout).write(line)
            (sink or sys.stdout).flush()

    def alive(self) -> bool:
        """Both processes are still running."""
        return all(p is not None and p.poll() is None for p in (self.sim, self.fw))

    def stop(self) -> None:
        """Stop the firmware, then the sim; SIGKILL whatever ignores SIGTERM for 5 s; close the logs."""
        _stop(self.fw)
        _stop(self.sim)
        if self._pump is not None:
            self._pump.join(timeout=2.0)   # the sim's last stdout lines, before their file is closed
        for fh in self._files:
            try:
                fh.close()
            except OSError:
                pass
        self._files.clear()

    def endpoints(self) -> dict[str, str]:
        """Where to connect, for people and tools."""
        out = {}
        if self.hil_addr:
            out["hil"] = f"tcp:{self.hil_addr[0]}:{self.hil_addr[1]}"
        if self.control_addr:
            out["sim_control"] = f"udp:{self.control_addr[0]}:{self.control_addr[1]}"
        out["gcs_link"] = f"udp:127.0.0.1:{self.gcs_port}" + (
            f" (sends to {self.cfg.gcs_remote})" if self.cfg.gcs_remote != "none" else "")
        out["api_link"] = f"udp:127.0.0.1:{self.api_port}" + (
            f" (sends to {self.cfg.api_remote})" if self.cfg.api_remote != "none" else "")
        out["gcs_url"] = f"udpout:127.0.0.1:{self.api_port}"
        return out


def _stop(proc: subprocess.Popen | None, kill: bool = False, grace: float = 5.0) -> None:
    if proc is None or proc.poll() is not None:
        return
    try:
        proc.send_signal(signal.SIGKILL if kill else signal.SIGTERM)
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=grace)
    except ProcessLookupError:
        pass
