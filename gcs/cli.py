"""``prunefc gcs ...`` / ``python -m gcs``: ground-station commands over MAVLink.

Every command waits for the firmware's acknowledgement and exits non-zero with
a clear message on refusal or timeout (exit 1), or on bad usage (exit 2).
A mission file is a list of these same commands, one per line (docs/gcs.md).
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path

from .client import GcsError, Vehicle
from .paramfile import ParamFileError, read_params, write_params


def _add_commands(sub) -> None:
    p = sub.add_parser("arm", help="arm the motors")
    p = sub.add_parser("disarm", help="disarm the motors")
    p.add_argument("--force", action="store_true", help="also in the air (the robot falls)")
    p = sub.add_parser("takeoff", help="climb ALT metres above home and wait until the takeoff completes")
    p.add_argument("alt", type=float)
    p.add_argument("--no-wait", dest="wait", action="store_false")
    p = sub.add_parser("goto", help="fly to X Y Z (NED, m; 6 m up is Z = -6) and wait until there")
    p.add_argument("x", type=float)
    p.add_argument("y", type=float)
    p.add_argument("z", type=float)
    p.add_argument("--yaw", type=float, default=None, metavar="DEG", help="heading, degrees (default: keep)")
    p.add_argument("--tol", type=float, default=0.05, help="arrival tolerance, m (default 0.05)")
    p.add_argument("--no-wait", dest="wait", action="store_false")
    p = sub.add_parser("attitude", help="attitude mode: ROLL PITCH YAW in degrees, THRUST in [0, 1] (or 'hover')")
    for name in ("roll", "pitch", "yaw"):
        p.add_argument(name, type=float)
    p.add_argument("thrust", help="normalised thrust in [0, 1], or 'hover'")
    p.add_argument("--for", dest="duration", type=float, default=None, metavar="S",
                   help="stream the target for S s of vehicle time (the firmware holds position 0.5 s after "
                        "attitude targets stop)")
    p = sub.add_parser("deform", help="set ARM (1-4 or 'all') length and/or fold")
    p.add_argument("arm", help="1-4, or all")
    p.add_argument("--length", type=float, default=None, metavar="M", help="telescopic length, m (0.15-0.25)")
    p.add_argument("--fold", type=float, default=None, metavar="DEG", help="fold angle, degrees (-45..45)")
    p.add_argument("--wait", action="store_true", help="wait until the measured arm reaches the command")
    p = sub.add_parser("land", help="land and wait until on the ground and disarmed")
    p.add_argument("--no-wait", dest="wait", action="store_false")
    p = sub.add_parser("sleep", help="let SECONDS of vehicle time pass")
    p.add_argument("seconds", type=float)
    p = sub.add_parser("param", help="parameters: get NAME | set NAME VALUE | list | save FILE | load FILE")
    psub = p.add_subparsers(dest="param_cmd", required=True)
    q = psub.add_parser("get")
    q.add_argument("name")
    q = psub.add_parser("set")
    q.add_argument("name")
    q.add_argument("value", type=float)
    q = psub.add_parser("list")
    q.add_argument("--json", action="store_true")
    q = psub.add_parser("save")
    q.add_argument("file")
    q.add_argument("--qgc", action="store_true", help="QGroundControl's tab-separated format")
    q = psub.add_parser("load")
    q.add_argument("file")
    p = sub.add_parser("watch", help="print live telemetry")
    p.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    p.add_argument("--rate", type=float, default=2.0, help="lines per wall second (default 2)")
    p = sub.add_parser("status", help="print one telemetry line and exit")
    p = sub.add_parser("mission", help="FILE: run a file of these commands, one per line ('#' comments); "
                                       "upload FILE | download FILE | start [FILE]: the vehicle's mission as a "
                                       "QGC WPL 110 file (MAVProxy's wp load/save format) or a QGroundControl "
                                       ".plan (by the extension, or for upload by the content)")
    p.add_argument("words", nargs="+", metavar="[upload|download|start] FILE")


def build_parser() -> argparse.ArgumentParser:
    """The ``prunefc gcs`` options and commands."""
    ap = argparse.ArgumentParser(prog="prunefc gcs", description="Ground-station commands over MAVLink; each "
                                 "waits for its acknowledgement and fails with exit 1 on refusal or timeout.")
    ap.add_argument("--connect", default="udpin:127.0.0.1:14540",
                    help="pymavlink connection (default udpin:127.0.0.1:14540, where the firmware's API link "
                         "sends; udpout:HOST:PORT talks to a firmware port directly)")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for each acknowledgement")
    ap.add_argument("--tlog", default=None, help="record this GCS link to a .tlog")
    ap.add_argument("--signing-key", default=None, metavar="FILE",
                    help="MAVLink 2 signing with the firmware's key: FILE holds 64 hex digits or a passphrase "
                         "(SHA-256); unsigned or wrongly signed frames from the vehicle are ignored")
    ap.add_argument("--quiet", action="store_true", help="only errors")
    sub = ap.add_subparsers(dest="cmd", required=True)
    _add_commands(sub)
    return ap


def _mission_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mission line", add_help=False, exit_on_error=False)
    sub = ap.add_subparsers(dest="cmd", required=True)
    _add_commands(sub)
    return ap


class _Runner:
    def __init__(self, v: Vehicle, quiet: bool) -> None:
        self.v = v
        self.quiet = quiet

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, flush=True)

    def run(self, a: argparse.Namespace) -> None:
        getattr(self, "do_" + a.cmd)(a)

    def do_arm(self, a) -> None:
        self.v.arm()
        self.say("armed")

    def do_disarm(self, a) -> None:
        self.v.disarm(force=a.force)
        self.say("disarmed")

    def do_takeoff(self, a) -> None:
        self.v.takeoff(a.alt, wait=a.wait)
        self.say(f"takeoff to {a.alt:g} m " + ("complete" if a.wait else "accepted"))

    def do_goto(self, a) -> None:
        yaw = None if a.yaw is None else math.radians(a.yaw)
        self.v.goto(a.x, a.y, a.z, yaw, wait=a.wait, tolerance=a.tol)
        pos = self.v.position()
        where = "" if pos is None else f", at {pos[0]:.3f} {pos[1]:.3f} {pos[2]:.3f}"
        self.say(f"goto {a.x:g} {a.y:g} {a.z:g} " + ("reached" if a.wait else "accepted") + where)

    def do_attitude(self, a) -> None:
        thrust = None if a.thrust == "hover" else float(a.thrust)
        if thrust is not None and not 0.0 <= thrust <= 1.0:
            raise GcsError(f"attitude: thrust must be in [0, 1] or 'hover', got {a.thrust}")
        self.v.attitude(math.radians(a.roll), math.radians(a.pitch), math.radians(a.yaw), thrust,
                        duration=a.duration)
        self.say("attitude mode" + (f" for {a.duration:g} s" if a.duration else ""))

    def do_deform(self, a) -> None:
        arm = 0 if a.arm == "all" else int(a.arm)
        if a.length is None and a.fold is None:
            raise GcsError("deform: give --length and/or --fold")
        self.v.deform(arm, a.length, a.fold, wait=a.wait)
        self.say(f"deform arm {a.arm} " + ("reached" if a.wait else "accepted"))

    def do_land(self, a) -> None:
        self.v.land(wait=a.wait)
        self.say("landed and disarmed" if a.wait else "land accepted")

    def do_sleep(self, a) -> None:
        self.v.sleep(a.seconds)

    def do_status(self, a) -> None:
        self.v.wait_message("LOCAL_POSITION_NED", 5.0)
        print(self.v.status_line(), flush=True)

    def do_watch(self, a) -> None:
        try:
            self.v.watch(a.duration, a.rate)
        except KeyboardInterrupt:
            pass

    def do_param(self, a) -> None:
        v = self.v
        if a.param_cmd == "get":
            print(f"{a.name} {v.param_get(a.name):.9g}")
        elif a.param_cmd == "set":
            got = v.param_set(a.name, a.value)
            self.say(f"{a.name} = {got:.9g}")
        elif a.param_cmd == "list":
            params = v.param_list()
            if a.json:
                print(json.dumps(params, indent=1, sort_keys=True))
            else:
                for name, value in params.items():
                    print(f"{name:<16} {value:.9g}")
        elif a.param_cmd == "save":
            params = v.param_list()
            write_params(a.file, params, v.param_types(), style="qgc" if a.qgc else "mavproxy",
                         sysid=v.target_system, compid=v.target_component)
            self.say(f"saved {len(params)} parameters to {a.file}")
        elif a.param_cmd == "load":
            try:
                wanted = read_params(a.file)
            except (OSError, ParamFileError) as exc:
                raise GcsError(f"param load: {exc}") from None
            failed = []
            for name, value in wanted.items():
                try:
                    v.param_set(name, value)
                except GcsError as exc:
                    failed.append(str(exc))
            if failed:
                raise GcsError(f"param load: {len(failed)} of {len(wanted)} refused:\n  " + "\n  ".join(failed))
            self.say(f"loaded {len(wanted)} parameters from {a.file}")

    def do_mission(self, a) -> None:
        # a Namespace with only ``file`` (the command-file form, as callers built it before the verbs) still works
        action, file = _mission_words(getattr(a, "words", None) or [a.file])
        if action == "script":
            self._mission_script(file)
            return
        from .plan import read_mission_notes, write_mission
        if action == "download":
            items = self.v.mission_download()
            write_mission(file, items)
            self.say(f"downloaded {len(items)} mission items to {file}")
            return
        if file is not None:
            items, notes = read_mission_notes(file)
            for note in notes:
                self.say(f"{file}: {note}")
            self.v.mission_upload(items)
            self.say(f"uploaded {len(items)} mission items from {file}")
        if action == "start":
            self.v.mission_start()
            self.say("mission started")

    def _mission_script(self, file: str) -> None:
        a = argparse.Namespace(file=file)
        parser = _mission_parser()
        lines = Path(a.file).read_text().splitlines()
        steps = []
        for lineno, raw in enumerate(lines, 1):
            text = raw.split("#", 1)[0].strip()
            if not text:
                continue
            try:
                step = parser.parse_args(shlex.split(text))
            except (argparse.ArgumentError, SystemExit, ValueError) as exc:
                raise GcsError(f"{a.file}:{lineno}: cannot parse {text!r}: {exc}") from None
            if step.cmd == "mission":
                raise GcsError(f"{a.file}:{lineno}: missions do not nest")
            steps.append((lineno, text, step))
        for lineno, text, step in steps:
            self.say(f"[{lineno}] {text}")
            try:
                self.run(step)
            except GcsError as exc:
                raise GcsError(f"{a.file}:{lineno}: {text}: {exc}") from None
        self.say(f"mission {a.file}: {len(steps)} steps done")


def _mission_words(words: list[str]) -> tuple[str, str | None]:
    """``mission`` arguments -> (action, file): "script" FILE, "upload" FILE, "download" FILE, "start" [FILE]."""
    if len(words) == 1 and words[0] not in ("upload", "download", "start"):
        return "script", words[0]
    if words[0] in ("upload", "download") and len(words) == 2:
        return words[0], words[1]
    if words[0] == "start" and len(words) <= 2:
        return "start", words[1] if len(words) == 2 else None
    raise ValueError("mission: FILE, or upload FILE, download FILE, start [FILE]")


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns 0 on success, 1 on refusal/timeout, 2 on bad usage."""
    args = build_parser().parse_args(argv)
    if args.cmd == "mission":
        try:
            action, file = _mission_words(args.words)
        except ValueError as exc:
            print(f"prunefc gcs: {exc}", file=sys.stderr)
            return 2
        if action != "download" and file is not None and not Path(file).is_file():
            print(f"prunefc gcs: mission file {file} not found", file=sys.stderr)
            return 2
        if action in ("upload", "start") and file is not None:
            # a malformed file is bad usage: said before connecting, not after a vehicle was found
            from .plan import read_mission
            from .waypoints import WaypointFileError
            try:
                read_mission(file)
            except WaypointFileError as exc:
                print(f"prunefc gcs: {exc}", file=sys.stderr)
                return 2
    key = None
    if args.signing_key:
        from prunefc.signing import load_signing_key
        try:
            key = load_signing_key(args.signing_key)
        except (OSError, ValueError) as exc:
            print(f"prunefc gcs: --signing-key: {exc}", file=sys.stderr)     # names the file, never the key
            return 2
    try:
        v = Vehicle(args.connect, timeout=args.timeout, tlog=args.tlog,
                    log=None if args.quiet or args.cmd in ("watch", "status", "param") else
                    (lambda text: print(text, file=sys.stderr, flush=True)), signing_key=key)
    except OSError as exc:
        print(f"prunefc gcs: cannot open {args.connect}: {exc}", file=sys.stderr)
        return 2
    try:
        v.wait_heartbeat()
        _Runner(v, args.quiet).run(args)
        return 0
    except GcsError as exc:
        print(f"prunefc gcs: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        v.close()


if __name__ == "__main__":
    sys.exit(main())
