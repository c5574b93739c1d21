"""``prunefc up``: the plant simulator and the firmware as two OS processes, wired together.

The processes are started, watched and stopped by :class:`lab.launcher.Stack`
(the one launcher; the demo, the scenario runner, the link benchmark and the
process tests use it too); this module is the command around it: options,
the endpoints printed for people and tools, and running until Ctrl-C or until
either process exits.  ``Stack``, ``StackConfig``, ``StackError`` and
``free_port`` stay importable from here.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from prunefc.ports import free_port
from prunefc.wallclock import SYSTEM, WallClock

from .launcher import Stack, StackConfig, StackError

__all__ = ["Stack", "StackConfig", "StackError", "free_port", "main"]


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
    ap.add_argument("--kernels", default=None, metavar="KERNELS",
                    help="the firmware's kernels: float32, fixed, or mcu:TARGET "
                         "(the processor in the loop, docs/pil.md)")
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
                      sim_args=sim_args,
                      fw_args=list(args.fw_arg) + (["--kernels", args.kernels] if args.kernels else []))
    stack = Stack(cfg)
    stopping = threading.Event()
    # Ctrl-C and SIGTERM only set the event: a KeyboardInterrupt raised at an arbitrary point (inside
    # the start, a print or a child poll) could skip the teardown or leave it half done
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.set())
    try:
        stack.start()
    except (StackError, OSError) as exc:
        stack.stop()
        print(f"prunefc up: {exc}", file=sys.stderr)
        return 1
    code = 0
    try:
        mode = "lockstep" if args.lockstep else f"real time x{args.speed:g}"
        print(f"prunefc up: sim pid {stack.sim.pid}, firmware pid {stack.fw.pid}, {mode}", flush=True)
        for name, where in stack.endpoints().items():
            print(f"  {name:<12} {where}", flush=True)
        print(f"  try: prunefc gcs --connect udpout:127.0.0.1:{stack.api_port} status   "
              f"| mavproxy.py --master udpin:{args.gcs_remote}", flush=True)
        print("Ctrl-C stops both.", flush=True)
        while not stopping.is_set():
            if not stack.alive():
                which = "simulator" if stack.sim.poll() is not None else "firmware"
                rc = (stack.sim if which == "simulator" else stack.fw).returncode
                print(f"prunefc up: the {which} exited (status {rc}); stopping the other", file=sys.stderr)
                code = 1
                break
            wall.sleep(0.2)
    finally:
        stack.stop()
    print("prunefc up: stopped", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
