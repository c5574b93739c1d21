"""The ``prunefc`` command: one front end, each subcommand in the package that owns it.

Subcommands are imported only when run, so ``prunefc sim`` never imports the
firmware and ``prunefc firmware`` never imports the plant.  Each target module
exposes ``main(argv: list[str]) -> int`` with its own ``--help``.
"""
from __future__ import annotations

import importlib
import sys

#: subcommand -> (module, one-line description)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("lab.demo", "run the demonstration mission end to end"),
    "up": ("lab.up", "start sim and firmware as separate processes"),
    "firmware": ("firmware_py.cli", "run the flight-controller firmware process"),
    "sim": ("sim_bridge.cli", "run the plant simulator behind its HIL link"),
    "gcs": ("gcs.cli", "ground-station commands over MAVLink"),
    "scenario": ("lab.scenario_cli", "run one scenario and report its metrics"),
    "reproduce": ("lab.reproduce", "rerun the paper's experiments, figures and report"),
    "sweep": ("lab.sweep_cli", "Monte Carlo sweep of scenarios x controllers x seeds on Dask"),
    "tune": ("lab.tune_cli", "tune a controller on training seeds, judge it on held-out seeds"),
    "study": ("lab.study", "the statistical comparison: conditions x controllers x seeds, 95 % CIs, figures"),
    "bench": ("lab.bench", "host speed figures of every part"),
    "profile": ("lab.profiling", "where a lockstep tick's time goes, per process (py-spy)"),
    "mcu-budget": ("lab.mcu.cli", "cycle budget of the control tick on MCU targets"),
}


def _usage() -> str:
    width = max(len(c) for c in COMMANDS)
    lines = ["usage: prunefc COMMAND [options]   (prunefc COMMAND --help for each)", "", "commands:"]
    lines += [f"  {name:<{width}}  {desc}" for name, (_, desc) in COMMANDS.items()]
    return "\n".join(lines)


def _option_value(args: list[str], option: str) -> str | None:
    """The value of ``option`` in ``args`` (``--opt V`` or ``--opt=V``), None if absent."""
    for i, a in enumerate(args):
        if a == option and i + 1 < len(args):
            return args[i + 1]
        if a.startswith(option + "="):
            return a.split("=", 1)[1]
    return None


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``prunefc COMMAND ...`` to the owning module's ``main``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if args[0] in ("-V", "--version"):
        from prunefc import __version__
        print(f"prunefc {__version__}")
        return 0
    name = args[0]
    if name not in COMMANDS:
        print(f"prunefc: unknown command '{name}'\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name = COMMANDS[name][0]
    if name == "firmware":
        # the firmware package cannot import the lab's kernel backends (layers): register them here
        from .loop import load_kernel_backend
        load_kernel_backend(_option_value(args, "--kernels"))
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"prunefc {name}: not built yet in this version ({module_name} is missing)", file=sys.stderr)
            return 3
        raise
    return int(module.main(args[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
