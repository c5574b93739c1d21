"""``prunefc firmware`` / ``python -m firmware_py``: run the flight-controller firmware process."""
from __future__ import annotations

import argparse
import signal
import sys


def _hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad port in {text!r}") from None


def _kernels(text: str) -> str:
    from .kernel_backends import is_backend_name
    if text in ("float32", "fixed") or is_backend_name(text):
        return text
    raise argparse.ArgumentTypeError(f"expected float32, fixed or PREFIX:ARG (mcu:stm32f405), got {text!r}")


def _remote(text: str) -> tuple[str, int] | None:
    if text.lower() in ("none", "off", ""):
        return None
    return _hostport(text)


def build_parser() -> argparse.ArgumentParser:
    """The firmware's command-line options."""
    ap = argparse.ArgumentParser(
        prog="prunefc firmware",
        description="Run the prunefc flight-controller firmware: FlightCore in a 1 kHz scheduler, a HIL link "
                    "to the plant (TCP client) and PX4-style MAVLink GCS links on UDP.")
    ap.add_argument("--hil", type=_hostport, default=("127.0.0.1", 4560), metavar="HOST:PORT",
                    help="plant HIL server to connect to (default 127.0.0.1:4560)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="clock = plant time, one control tick per plant state (default)")
    mode.add_argument("--realtime", dest="lockstep", action="store_false",
                      help="clock = monotonic wall clock, control at 1 kHz on the latest state")
    ap.add_argument("--gcs-port", type=int, default=18570, help="local UDP port of the GCS link (default 18570)")
    ap.add_argument("--gcs-remote", type=_remote, default=("127.0.0.1", 14550), metavar="HOST:PORT",
                    help="where the GCS link sends before anyone talks to it (default 127.0.0.1:14550; 'none')")
    ap.add_argument("--api-port", type=int, default=14580, help="local UDP port of the API link (default 14580)")
    ap.add_argument("--api-remote", type=_remote, default=("127.0.0.1", 14540), metavar="HOST:PORT",
                    help="where the API link sends before anyone talks to it (default 127.0.0.1:14540; 'none')")
    ap.add_argument("--bind", default="127.0.0.1", help="address the UDP links bind to (default 127.0.0.1)")
    ap.add_argument("--param-file", default=None, metavar="FILE",
                    help="parameter store, loaded at start and written atomically on every change")
    ap.add_argument("--airframe", default="paper", help="airframe name or .toml path (default paper)")
    ap.add_argument("--controller", choices=("adrc", "pid", "lqr"), default=None,
                    help="control law (default: FC_CONTROLLER of the parameter store, adrc if none)")
    ap.add_argument("--kernels", type=_kernels, default=None, metavar="KERNELS",
                    help="ADRC kernel arithmetic, float32 or fixed (default: FC_KERNELS of the store, float32 "
                         "if none), or a kernel backend's name: mcu:TARGET flies the cross-built image in the "
                         "emulated microcontroller (docs/pil.md; start the firmware through `prunefc firmware`, "
                         "which registers that backend)")
    ap.add_argument("--state-source", choices=("estimated", "truth"), default="estimated",
                    help="fly on the onboard estimate from the sensors (default) or on the plant's true state "
                         "(the comparison mode)")
    ap.add_argument("--tlog", default=None, metavar="FILE", help="record every frame of every link to FILE")
    ap.add_argument("--tlog-no-hil", action="store_true", help="leave the 1 kHz HIL link out of the tlog")
    ap.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    ap.add_argument("--signing-key", default=None, metavar="FILE",
                    help="MAVLink 2 signing on the GCS links: FILE holds 64 hex digits or a passphrase "
                         "(SHA-256); only correctly signed frames are acted on")
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help="exit after S seconds of wall time (tests, scripted runs)")
    ap.add_argument("--spin-us", type=int, default=200,
                    help="real time: busy-wait the last N us before a release for less jitter (default 200)")
    ap.add_argument("--quiet", action="store_true", help="no status lines on stderr")
    ap.add_argument("--param-table", action="store_true",
                    help="print the parameter table as Markdown (for docs/mavlink.md) and exit")
    return ap


def param_table_markdown() -> str:
    """Every parameter the firmware serves, as the Markdown table of docs/mavlink.md."""
    from .params import PARAMS
    from .vehicle import FIRMWARE_PARAMS

    lines = ["| name | default | range | unit | type | description |", "|---|---|---|---|---|---|"]
    for name, p in list(PARAMS.items()) + list(FIRMWARE_PARAMS.items()):
        lines.append(f"| `{name}` | {p.default:.6g} | [{p.min:g}, {p.max:g}] | {p.unit} | "
                     f"{'INT32' if p.integer else 'REAL32'} | {p.description} |")
    return "\n".join(lines)


def config_from_args(args: argparse.Namespace):
    """Map parsed options onto :class:`firmware_py.app.FirmwareConfig`."""
    from .app import FirmwareConfig

    if not 1 <= args.sysid <= 255:
        raise SystemExit("prunefc firmware: --sysid must be 1..255")
    key = None
    if args.signing_key:
        from .links import load_signing_key
        try:
            key = load_signing_key(args.signing_key)
        except (OSError, ValueError) as exc:
            raise SystemExit(f"prunefc firmware: --signing-key: {exc}") from None
    return FirmwareConfig(hil_host=args.hil[0], hil_port=args.hil[1], lockstep=args.lockstep,
                          gcs_port=args.gcs_port, gcs_remote=args.gcs_remote, api_port=args.api_port,
                          api_remote=args.api_remote, bind_host=args.bind, param_file=args.param_file,
                          airframe=args.airframe, controller=args.controller,
                          # a backend's kernels are the core's construction option, not FC_KERNELS (main)
                          kernels=None if _backend_kernels(args) else args.kernels,
                          tlog=args.tlog, tlog_hil=not args.tlog_no_hil, sysid=args.sysid,
                          spin_us=args.spin_us, quiet=args.quiet, signing_key=key,
                          state_source=args.state_source,
                          # the signing timestamp is reserved next to the param store, or else next to the key
                          signing_ts_file=None if args.param_file or not key else args.signing_key + ".sigts")


def _backend_kernels(args: argparse.Namespace) -> bool:
    from .kernel_backends import is_backend_name
    return bool(args.kernels) and is_backend_name(args.kernels)


def _backend_core(args: argparse.Namespace, cfg) -> dict:
    """``core`` and ``airframe`` for :class:`Firmware` when ``--kernels`` names a backend (the core
    is built with it; FC_KERNELS then means the backend's arithmetic), else nothing."""
    if not _backend_kernels(args):
        return {}
    from prunefc.airframe import load_airframe

    from .core import FlightCore
    airframe = load_airframe(cfg.airframe)
    return {"airframe": airframe,
            "core": FlightCore(airframe, controller=args.controller or "adrc", kernels=args.kernels)}


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse options, start the firmware, run until Ctrl-C / SIGTERM / --duration."""
    args = build_parser().parse_args(argv)
    if args.param_table:
        print(param_table_markdown())
        return 0
    cfg = config_from_args(args)
    from prunefc.airframe import AirframeError

    from .app import Firmware
    try:
        backend = _backend_core(args, cfg)
    except AirframeError as exc:
        print(f"prunefc firmware: {exc}", file=sys.stderr)
        return 2
    except (ImportError, ValueError) as exc:     # a backend nobody registered, its tools missing, a bad target
        print(f"prunefc firmware: --kernels {args.kernels}: {exc}", file=sys.stderr)
        return 3
    try:
        fw = Firmware(cfg, **backend)
    except AirframeError as exc:
        print(f"prunefc firmware: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"prunefc firmware: cannot open a link: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: fw.stop())
    if not cfg.quiet:
        mode = "lockstep" if cfg.lockstep else "real time"
        print(f"[firmware] {mode}, controller {fw.core.controller}/{fw.core.kernels} on the "
              f"{cfg.state_source} state, HIL {cfg.hil_host}:{cfg.hil_port}, "
              f"GCS udp:{fw.gcs_links[0].port} -> {cfg.gcs_remote}, API udp:{fw.gcs_links[1].port} -> {cfg.api_remote}",
              file=sys.stderr, flush=True)
    return fw.run(args.duration)


if __name__ == "__main__":
    sys.exit(main())
