"""``prunefc profile``: where a lockstep tick's time goes, in each of the two processes.

Starts the sim and the firmware in lockstep (as ``prunefc bench`` does), hovers,
and samples both processes with py-spy for a few seconds, counting only the
samples that hold the GIL: the Python-side work of the process, with its C
calls, without the time it sleeps waiting for the other one. Each sample is
put in the first category (innermost frame first) whose function it names;
the shares, times each process's CPU per tick (from ``/proc``) over the same
window, give microseconds per tick. docs/performance.md shows the picture
before and after the host-speed work.

py-spy is a tool, not a dependency: ``pip install py-spy``. It reads the other
processes' memory, which needs ptrace rights (root, or
``kernel.yama.ptrace_scope`` 0).
"""
from __future__ import annotations

import argparse
import collections
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from prunefc.wallclock import SYSTEM, WallClock

#: (category, substrings of a sampled frame); a sample goes to the first category matching its innermost
#: frame that matches any
FIRMWARE_CATEGORIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("telemetry", ("_telemetry_task", "Telemetry.", "heartbeat")),
    ("control task", ("_control_task", "_control_step", "FlightCore", "OnboardEstimator", "Vehicle.observe",
                      "_publish_tick")),
    ("HIL receive: scan, decode, drivers", ("HilLink.poll", "_poll_hil", "Scanner", "SensorInput",
                                            "_on_hil_messages")),
    ("HIL send", ("_flush_hil_tx", "HilLink.send")),
    ("GCS links in", ("_service_gcs", "GcsLink.poll")),
    ("main loop, waits, scheduler", ("_run_lockstep", "_wait_readable", "Scheduler", "_handle_input",
                                     "_service")),
)
SIM_CATEGORIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sensor models", ("SensorSuite", "sensor_models")),
    ("sensor frames", ("SensorEncoder", "_sensor_bytes")),
    ("state frames", ("StateEncoder", "_send_state")),
    ("plant step", ("Plant.step", "HilServer._step")),
    ("actuator receive: scan, decode", ("_on_firmware_data", "_on_actuators", "_on_arm_controls", "Scanner")),
    ("main loop, control port", ("_lockstep_burst", "ControlPort", "HilServer")),
)


def categorize(raw_lines, categories) -> dict[str, float]:
    """Shares (0..1) of py-spy ``raw`` samples (``frame;frame;... COUNT`` lines) per category, plus ``other``."""
    counts: collections.Counter = collections.Counter()
    total = 0
    for line in raw_lines:
        stack, _, n = line.rstrip().rpartition(" ")
        if not stack or not n.isdigit():
            continue
        total += int(n)
        for frame in reversed(stack.split(";")):
            hit = next((name for name, keys in categories if any(k in frame for k in keys)), None)
            if hit is not None:
                counts[hit] += int(n)
                break
        else:
            counts["other"] += int(n)
    return {name: c / total for name, c in counts.most_common()} if total else {}


def profile(seconds: float = 8.0, out_dir: str | None = None, wall: WallClock = SYSTEM) -> dict:
    """Sample a hovering lockstep pair for ``seconds``; per process: CPU per tick and its shares by category."""
    from gcs import Vehicle
    from gcs.sim import SimControl

    from .launcher import Stack, StackConfig
    from .link_bench import _cpu_s, _plant_time_usec

    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(spy).exists():
        raise RuntimeError("py-spy is not installed: pip install py-spy")
    out = Path(out_dir or tempfile.mkdtemp(prefix="prunefc-profile-"))
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        with Stack(StackConfig(lockstep=True, quiet=True, log_dir=tmp)) as st, \
                SimControl(*st.control_addr) as sim, Vehicle(st.endpoints()["gcs_url"]) as v:
            v.wait_heartbeat()
            v.wait_until(lambda: v.position() is not None, 60.0, "the plant's first state")
            v.arm()
            v.takeoff(1.0)
            procs = {"sim": st.sim, "firmware": st.fw}
            t_a, cpu_a = _plant_time_usec(sim), {k: _cpu_s(p.pid) for k, p in procs.items()}
            # --nonblocking: sample without stopping the process, so the pair runs at its own pace
            spies = {k: subprocess.Popen([spy, "record", "--gil", "--nonblocking", "-r", "500", "-d", str(max(1, round(seconds))), "-f", "raw",
                                          "-o", str(out / f"{k}.txt"), "-p", str(p.pid)],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
                     for k, p in procs.items()}
            errors = {k: s.communicate(timeout=seconds + 60)[1] for k, s in spies.items()}
            t_b, cpu_b = _plant_time_usec(sim), {k: _cpu_s(p.pid) for k, p in procs.items()}
    ticks = (t_b - t_a) / 1000.0
    result: dict = {"ticks": ticks, "seconds": seconds, "raw_dir": str(out)}
    for k, cats in (("sim", SIM_CATEGORIES), ("firmware", FIRMWARE_CATEGORIES)):
        raw = out / f"{k}.txt"
        if not raw.exists():
            raise RuntimeError(f"py-spy recorded nothing for the {k}: {errors[k].decode(errors='replace')[-300:]}")
        cpu_us = (cpu_b[k] - cpu_a[k]) * 1e6 / ticks if ticks > 0 else float("nan")
        shares = categorize(raw.read_text().splitlines(), cats)
        result[k] = {"cpu_us_per_tick": cpu_us, "shares": shares,
                     "us_per_tick": {name: share * cpu_us for name, share in shares.items()}}
    return result


def main(argv: list[str] | None = None) -> int:
    """``prunefc profile [--seconds S] [--out DIR] [--json]``."""
    ap = argparse.ArgumentParser(prog="prunefc profile", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="sampling window (default 8 s)")
    ap.add_argument("--out", default=None, help="directory for py-spy's raw samples (default: a temporary one)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args(argv)
    try:
        result = profile(args.seconds, args.out)
    except RuntimeError as exc:
        print(f"prunefc profile: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{result['ticks']:.0f} lockstep ticks sampled; raw samples in {result['raw_dir']}")
    for k in ("sim", "firmware"):
        r = result[k]
        print(f"\n{k}: {r['cpu_us_per_tick']:.0f} us of CPU per tick (user + system)")
        for name, us in r["us_per_tick"].items():
            print(f"  {100 * r['shares'][name]:5.1f} %  {us:6.1f} us  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
