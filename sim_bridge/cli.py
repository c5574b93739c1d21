"""``prunefc sim`` / ``python -m sim_bridge``: the plant simulator behind its HIL link.

Prints one ready line on stdout once it listens, which ``prunefc up`` and the
tests wait for::

    prunefc-sim ready hil=tcp:127.0.0.1:4560 control=udp:127.0.0.1:4561 mode=lockstep
"""
from __future__ import annotations

import argparse
import signal
import sys

from .world import ContactEvent, Gust, World, parse_floats, seq3


def build_parser() -> argparse.ArgumentParser:
    """The command-line options (documented in docs/gcs.md)."""
    ap = argparse.ArgumentParser(prog="prunefc sim", description="Run the plant simulator behind a PX4-style "
                                 "HIL link (TCP); the firmware connects to it.")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=4560, help="HIL TCP port (default 4560; 0 = any free port)")
    ap.add_argument("--control-port", type=int, default=4561,
                    help="UDP control port for runners: holds, release, plant truth (default 4561; "
                         "0 = any free port; -1 = none)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="one plant step per actuator message, as fast as possible (default)")
    mode.add_argument("--realtime", dest="lockstep", action="store_false",
                      help="step on the wall clock (see --speed), holding the latest commands")
    ap.add_argument("--speed", type=float, default=1.0, help="real-time factor in --realtime mode (default 1)")
    ap.add_argument("--pace", type=float, default=0.0, metavar="K",
                    help="in --lockstep mode, run at most K times real time (default 0: as fast as the firmware "
                         "answers); the trajectory is the same, an idle session spends less CPU")
    ap.add_argument("--airframe", default="paper", help="airframe name or TOML file (default paper)")
    ap.add_argument("--backend", choices=("c", "python"), default="c", help="plant backend (default c)")
    ap.add_argument("--seed", type=int, default=None, help="turbulence seed (default: world file's, else 0)")
    ap.add_argument("--sensor-noise-scale", type=float, default=None, metavar="K",
                    help="multiply every sensor noise by K (default: the world file's, else 1; 0 = ideal sensors)")
    ap.add_argument("--gnss", choices=("rtk", "standard"), default=None,
                    help="GNSS receiver class (default: the airframe's or world file's, else rtk)")
    ap.add_argument("--world", help="world or scenario TOML: start state, wind, gusts, contacts, hold points")
    ap.add_argument("--hold-at-events", action="store_true",
                    help="with --world: hold at every [[events]] time of a scenario file")
    ap.add_argument("--start", metavar="X,Y,Z", help="start position NED (m); on the ground unless --hover")
    ap.add_argument("--hover", action="store_true", help="start hovering (rotors at hover speed)")
    ap.add_argument("--wind", metavar="VN,VE,VD", help="steady wind NED (m/s)")
    ap.add_argument("--w20", type=float, help="Dryden turbulence intensity W20 (m/s); 0 = none")
    ap.add_argument("--gust", action="append", default=[], metavar="T,DUR,VN,VE,VD",
                    help="1-cosine gust starting at T s lasting DUR s peaking at (VN,VE,VD) m/s; repeatable")
    ap.add_argument("--contact", action="append", default=[], metavar="T0,T1,FX,FY,FZ[,PX,PY,PZ]",
                    help="pruning contact: body force (N) at body point (m) for T0 <= t < T1; repeatable")
    ap.add_argument("--hold-at", action="append", default=[], type=float, metavar="T",
                    help="hold the plant at T s until released on the control port; repeatable")
    ap.add_argument("--watchdog", type=float, default=2.0,
                    help="seconds of firmware silence (wall clock) before the watchdog reports (default 2)")
    ap.add_argument("--on-silence", choices=("hold", "freerun", "exit"), default="hold",
                    help="lockstep: what the plant does when the firmware is silent (default hold)")
    ap.add_argument("--duration", type=float, help="stop after this much plant time (s)")
    ap.add_argument("--tlog", help="record the HIL link to this .tlog file")
    ap.add_argument("--tlog-every", type=int, default=1, help="record every Nth tick only (default 1)")
    ap.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    ap.add_argument("--arrivals", help=argparse.SUPPRESS)   # benchmark: actuator arrival times -> .npy
    return ap


def world_from_args(args: argparse.Namespace) -> World:
    """The world file (if any) with the CLI options layered on top."""
    world = World.from_file(args.world, hold_at_events=args.hold_at_events) if args.world else World()
    if args.start:
        world.position_ned = seq3(parse_floats(args.start, 3, 3, "--start"))
    if args.hover:
        world.hover = True
    if args.wind:
        world.steady_ned = seq3(parse_floats(args.wind, 3, 3, "--wind"))
    if args.w20 is not None:
        if not args.w20 >= 0:
            raise ValueError("--w20 must be >= 0")
        world.w20 = args.w20
    for text in args.gust:
        v = parse_floats(text, 5, 5, "--gust")
        if v[1] <= 0:
            raise ValueError("--gust: duration must be positive")
        world.gusts.append(Gust(v[0], v[1], seq3(v[2:5])))
    for text in args.contact:
        v = parse_floats(text, 5, 8, "--contact")
        if len(v) not in (5, 8) or v[1] <= v[0]:
            raise ValueError("--contact: T0,T1,FX,FY,FZ[,PX,PY,PZ] with T1 > T0")
        world.contacts.append(ContactEvent(v[0], v[1], seq3(v[2:5]), seq3(v[5:8]) if len(v) == 8 else (0, 0, 0)))
    world.hold_at += [t for t in args.hold_at]
    if args.seed is not None:
        world.seed = args.seed
    return world


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse options, build plant and server, serve until stopped."""
    args = build_parser().parse_args(argv)
    try:
        world = world_from_args(args)
    except ValueError as exc:
        print(f"prunefc sim: {exc}", file=sys.stderr)
        return 2
    from .hil import HilConfig, HilServer, make_plant, make_sensors

    if not (args.pace >= 0 and args.pace < float("inf")):
        print(f"prunefc sim: --pace must be a finite number >= 0, got {args.pace}", file=sys.stderr)
        return 2
    cfg = HilConfig(host=args.host, port=args.port, lockstep=args.lockstep, speed=args.speed, pace=args.pace,
                    watchdog_s=args.watchdog, on_silence=args.on_silence,
                    control_port=None if args.control_port < 0 else args.control_port,
                    duration_s=args.duration, tlog=args.tlog, tlog_every=max(1, args.tlog_every),
                    quiet=args.quiet, arrivals=args.arrivals)
    try:
        plant = make_plant(args.airframe, args.backend, world.seed or 0)
        sensors = make_sensors(plant.airframe, world.sensors, world.seed or 0, args.sensor_noise_scale, args.gnss)
        server = HilServer(plant, world, cfg, sensors=sensors)
        hil_addr, ctrl_addr = server.bind()
    except (OSError, ValueError) as exc:
        print(f"prunefc sim: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        server.request_stop()

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    ctrl_text = f"udp:{ctrl_addr[0]}:{ctrl_addr[1]}" if ctrl_addr else "none"
    print(f"prunefc-sim ready hil=tcp:{hil_addr[0]}:{hil_addr[1]} control={ctrl_text} "
          f"mode={'lockstep' if cfg.lockstep else 'realtime'}", flush=True)
    code = server.run()
    s = server.stats
    if not args.quiet:
        rate = s.ticks / s.wall_s if s.wall_s > 0 else 0.0
        print(f"sim: stopped at t={plant.time_s:.3f} s after {s.ticks} steps in {s.wall_s:.1f} s "
              f"({rate:.0f} steps/s), {s.holds} holds, {s.silences} silences, {s.bad_frames} bad frames",
              file=sys.stderr, flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
