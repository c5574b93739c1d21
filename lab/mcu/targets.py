"""MCU target profiles, stored as data in ``lab/targets/*.toml``.

A profile names the core, its clock, the control rate, the compiler flags and a
cycle table keyed by instruction class (see :mod:`lab.mcu.isa`).  Every number
is cited in the TOML file and in docs/timing.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

TARGET_DIR = Path(__file__).resolve().parent.parent / "targets"

#: classes whose cost defaults to another class's when a profile omits them
_CYCLE_DEFAULTS = {"mla": "mul", "mac_long": "mul_long"}
_REQUIRED_CYCLES = ("alu", "it", "mul", "mul_long", "div", "load", "store", "load_pipelined",
                    "ldrd", "multiple_base", "branch", "refill", "table_branch", "other")
_FP_CYCLES = ("fp_alu", "fp_mac", "fp_div", "fp_sqrt", "fp_load", "fp_store",
              "fp_multiple_base", "fp_status", "fp_double")


class TargetError(ValueError):
    """A target profile is missing or malformed."""


@dataclass(frozen=True)
class Target:
    """One MCU profile: core, clock, rate, flags, memory map and cycle table."""

    name: str
    description: str
    core: str
    unicorn_cpu: str
    clock_hz: int
    tick_hz: int
    kernels: str                 # "float32" or "fixed": which kernel build it runs
    cflags: tuple[str, ...]
    flash_origin: int
    flash_bytes: int
    ram_origin: int
    ram_bytes: int
    fpu: str                     # "none", "sp" or "dp"
    cycles: dict[str, int] = field(default_factory=dict)

    @property
    def budget_cycles(self) -> int:
        """Cycles available per control tick."""
        return self.clock_hz // self.tick_hz

    @property
    def has_fpu(self) -> bool:
        return self.fpu != "none"


def _from_dict(data: dict[str, Any], origin: str) -> Target:
    try:
        cycles = {k: int(v) for k, v in data["cycles"].items()}
        for key, fallback in _CYCLE_DEFAULTS.items():
            cycles.setdefault(key, cycles[fallback])
        needed = _REQUIRED_CYCLES + (_FP_CYCLES if data["fpu"] != "none" else ())
        missing = [k for k in needed if k not in cycles]
        if missing:
            raise TargetError(f"{origin}: cycle table lacks {', '.join(missing)}")
        if data["kernels"] not in ("float32", "fixed"):
            raise TargetError(f"{origin}: kernels must be 'float32' or 'fixed'")
        return Target(
            name=str(data["name"]), description=str(data["description"]), core=str(data["core"]),
            unicorn_cpu=str(data["unicorn_cpu"]), clock_hz=int(data["clock_hz"]),
            tick_hz=int(data["tick_hz"]), kernels=str(data["kernels"]),
            cflags=tuple(data["cflags"]), flash_origin=int(data["flash_origin"]),
            flash_bytes=int(data["flash_bytes"]), ram_origin=int(data["ram_origin"]),
            ram_bytes=int(data["ram_bytes"]), fpu=str(data["fpu"]), cycles=cycles)
    except KeyError as exc:
        raise TargetError(f"{origin}: missing key {exc}") from None


def target_names() -> list[str]:
    """Names of the bundled profiles."""
    return sorted(p.stem for p in TARGET_DIR.glob("*.toml"))


def load_target(name_or_path: str) -> Target:
    """Load a bundled profile by name, or any profile TOML by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = TARGET_DIR / f"{name_or_path}.toml"
    if not path.exists():
        raise TargetError(f"unknown target '{name_or_path}' (known: {', '.join(target_names())})")
    with open(path, "rb") as fh:
        return _from_dict(tomllib.load(fh), str(path))
