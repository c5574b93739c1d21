"""``prunefc up``: the plant simulator and the firmware as two OS processes, wired together.

:class:`Stack` is also what the demo, the process tests and the link benchmark
use: it starts ``python -m sim_bridge`` (HIL server) and ``python -m firmware_py``
(HIL client, GCS links on UDP) with the same interpreter, waits until both are
up, and stops both, always: on :meth:`Stack.stop`, on Ctrl-C, when either one
dies, and (Linux) when this process itself dies, through ``PR_SET_PDEATHSIG``.
"""
from __future__ import annotations

import argparse
import ctypes
import os
import re
import signal
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from prunefc.wallclock import SYSTEM, WallClock

_READY = re.compile(r"prunefc-sim ready hil=tcp:([\d.]+):(\d+) control=(?:udp:([\d.]+):(\d+)|none)")


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port the OS says is free now on 127.0.0.1 (UDP by default)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the parent dies, so nothing is orphaned."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except OSError:
        pass
    os.setpgrp()   # own process group: a terminal's Ctrl-C reaches us, and we stop the children in order


@dataclass
class StackConfig:
    """What to start (ports 0 = pick free ones)."""

    lockstep: bool = True
    speed: float = 1.0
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

    def __init__(self, config: StackConfig | None = None) -> None:
        self.cfg = config or StackConfig()
        self.sim: subprocess.Popen | None = None
        self.fw: subprocess.Popen | None = None
        self.hil_addr: tuple[str, int] | None = None
        self.control_addr: tuple[str, int] | None = None
        self.api_port = 0
        self.gcs_port = 0
        self._files: list[IO] = []
        self._pump: threading.Thread | None = None

    # -- lifecycle
    def __enter__(self) -> "Stack":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _out(self, name: str):
        if self.cfg.log_dir is None:
            return None
        Path(self.cfg.log_dir).mkdir(parents=True, exist_ok=True)
        fh = open(Path(self.cfg.log_dir) / f"{name}.log", "w")
        self._files.append(fh)
        return fh

    def sim_command(self) -> list[str]:
        """The simulator's command line."""
        c = self.cfg
        cmd = [sys.executable, "-m", "sim_bridge", "--port", str(c.hil_port), "--control-port", str(c.control_port)]
        cmd += ["--lockstep"] if c.lockstep else ["--realtime", "--speed", str(c.speed)]
        if c.sim_tlog:
            cmd += ["--tlog", c.sim_tlog, "--tlog-every", str(c.sim_tlog_every)]
        if c.quiet:
            cmd += ["--quiet"]
        return cmd + list(c.sim_args)

    def firmware_command(self) -> list[str]:
        """The firmware's command line (after the sim is up)."""
        c = self.cfg
        assert self.hil_addr is not None
        cmd = [sys.executable, "-m", "firmware_py", "--hil", f"{self.hil_addr[0]}:{self.hil_addr[1]}",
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

    def start(self, timeout: float = 30.0) -> None:
        """Start the sim, wait for its ready line, then start the firmware."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.sim = subprocess.Popen(self.sim_command(), stdout=subprocess.PIPE, stderr=self._out("sim"), text=True,
                                    env=env, preexec_fn=_die_with_parent)
        line = self._read_ready(timeout)
        m = _READY.search(line)
        assert m is not None
        self.hil_addr = (m.group(1), int(m.group(2)))
        self.control_addr = (m.group(3), int(m.group(4))) if m.group(3) else None
        sink = self._out("sim-stdout")
        self._pump = threading.Thread(target=self._forward, args=(self.sim.stdout, sink), daemon=True)
        self._pump.start()
        self.start_firmware()

    def start_firmware(self) -> None:
        """(Re)start only the firmware process (the sim keeps running; tests restart the firmware)."""
        self.gcs_port = self.cfg.gcs_port or free_port()
        self.api_port = self.cfg.api_port or free_port()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        out = self._out("firmware") if self.cfg.log_dir else None
        self.fw = subprocess.Popen(self.firmware_command(), stdout=out, stderr=out or None, env=env,
                                   preexec_fn=_die_with_parent)
        if self.cfg.lockstep and self.sim is not None:
            from .placement import colocate
            colocate([self.sim.pid, self.fw.pid])   # a lockstep pair never computes at once: one CPU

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
        """Stop the firmware, then the sim; SIGKILL whatever ignores SIGTERM for 5 s."""
        _stop(self.fw)
        _stop(self.sim)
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


def main(argv: list[str] | None = None, wall: WallClock = SYSTEM) -> int:
    """``prunefc up``: start both, print the endpoints, run until Ctrl-C or one of them exits."""
    ap = argparse.ArgumentParser(prog="prunefc up", description="Start the plant simulator and the firmware as "
                                 "separate processes; Ctrl-C stops both.")
    ap.add_argument("--lockstep", action="store_true", help="lockstep (scripted runs) instead of real time")
    ap.add_argument("--speed", type=float, default=1.0, help="real-time factor (default 1)")
    ap.add_argument("--hil-port", type=int, default=4560)
    ap.add_argument("--control-port", type=int, default=4561)
    ap.add_argument("--gcs-port", type=int, default=18570, help="firmware GCS link port (QGC/MAVProxy)")
    ap.add_argument("--gcs-remote", default="127.0.0.1:14550", help="where the GCS link sends (default QGC's port)")
    ap.add_argument("--api-port", type=int, default=14580, help="firmware API link port (gcs script)")
    ap.add_argument("--api-remote", default="127.0.0.1:14540", help="where the API link sends")
    ap.add_argument("--param-file", default=None, help="firmware parameter store (persisted)")
    ap.add_argument("--world", default=None, help="world or scenario file for the plant")
    ap.add_argument("--tlog-dir", default=None, help="write sim.tlog (HIL link) and firmware.tlog (GCS links) here")
    ap.add_argument("--sim-arg", action="append", default=[], help="extra option for the sim (repeatable)")
    ap.add_argument("--fw-arg", action="append", default=[], help="extra option for the firmware (repeatable)")
    args = ap.parse_args(argv)
    sim_args = list(args.sim_arg) + (["--world", args.world] if args.world else [])
    tdir = Path(args.tlog_dir) if args.tlog_dir else None
    if tdir:
        tdir.mkdir(parents=True, exist_ok=True)
    cfg = StackConfig(lockstep=args.lockstep, speed=args.speed, hil_port=args.hil_port,
                      control_port=args.control_port, gcs_port=args.gcs_port, gcs_remote=args.gcs_remote,
                      api_port=args.api_port, api_remote=args.api_remote, param_file=args.param_file,
                      sim_tlog=str(tdir / "sim.tlog") if tdir else None,
                      sim_tlog_every=1 if args.lockstep else 10,
                      fw_tlog=str(tdir / "firmware.tlog") if tdir else None,
                      sim_args=sim_args, fw_args=list(args.fw_arg))
    stack = Stack(cfg)
    stopping = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stopping.set())
    try:
        stack.start()
    except (StackError, OSError) as exc:
        print(f"prunefc up: {exc}", file=sys.stderr)
        return 1
    mode = "lockstep" if args.lockstep else f"real time x{args.speed:g}"
    print(f"prunefc up: sim pid {stack.sim.pid}, firmware pid {stack.fw.pid}, {mode}", flush=True)
    for name, where in stack.endpoints().items():
        print(f"  {name:<12} {where}", flush=True)
    print(f"  try: prunefc gcs --connect udpout:127.0.0.1:{stack.api_port} status   "
          f"| mavproxy.py --master udpin:{args.gcs_remote}", flush=True)
    print("Ctrl-C stops both.", flush=True)
    code = 0
    try:
        while not stopping.is_set():
            if not stack.alive():
                which = "simulator" if stack.sim.poll() is not None else "firmware"
                rc = (stack.sim if which == "simulator" else stack.fw).returncode
                print(f"prunefc up: the {which} exited (status {rc}); stopping the other", file=sys.stderr)
                code = 1
                break
            wall.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stack.stop()
    print("prunefc up: stopped", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
