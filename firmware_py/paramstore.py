"""The firmware's parameter store: one ordered table, validation, and atomic persistence.

Parameters belong to their owners (the flight core's gains in
:mod:`firmware_py.params`, the firmware's own settings in
:mod:`firmware_py.vehicle`); the store only knows, per name, the table row,
how to read the live value and how to apply a new one.  It gives the MAVLink
parameter protocol a stable index order and a type per parameter
(``MAV_PARAM_TYPE_INT32`` for integer rows, ``REAL32`` otherwise).

File format (``--param-file``), one ``NAME<TAB>VALUE`` line per parameter,
values printed with ``repr`` so they read back exactly, closed by a CRC-32 line::

    # prunefc parameter store v1
    ADRC_X_TDR\t0.6
    ...
    # crc32 1a2b3c4d

Writes are atomic: the text goes to a temporary file in the same directory,
which is flushed, ``fsync``-ed and renamed over the old file, and the directory
is ``fsync``-ed, so a crash at any instant leaves either the old or the new
store, never a mixture (temporary files a crash left behind are deleted at
the next load).  A store that is unreadable, fails its CRC or does not parse
loads defaults and reports why (the caller turns it into a ``STATUSTEXT``); it
never stops the firmware, and a corrupt file is moved aside to
``FILE.corrupt`` rather than overwritten by the next save.
"""
from __future__ import annotations

import math
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

from firmware_py.atomicfile import atomic_write
from firmware_py.params import Param

HEADER = "# prunefc parameter store v1"

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass
class Entry:
    """One parameter: its table row and how to read and apply it."""

    param: Param
    get: Callable[[], float]
    set: Callable[[float], bool]


class ParamStore:
    """Ordered parameters with validated sets and an optional persistent file."""

    def __init__(self, path: str | os.PathLike | None = None) -> None:
        self.path = Path(path) if path else None
        self._entries: dict[str, Entry] = {}
        self._order: list[str] = []
        self.saves = 0

    # --- table -----------------------------------------------------------------------------
    def add(self, param: Param, get: Callable[[], float], set: Callable[[float], bool]) -> None:  # noqa: A002
        """Register a parameter (order of registration is the protocol's index order)."""
        if param.name in self._entries:
            raise ValueError(f"parameter {param.name} registered twice")
        self._entries[param.name] = Entry(param, get, set)
        self._order.append(param.name)

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def names(self) -> list[str]:
        """Parameter names in index order."""
        return list(self._order)

    def name_at(self, index: int) -> str | None:
        """Name at protocol index ``index`` (None if out of range)."""
        return self._order[index] if 0 <= index < len(self._order) else None

    def index(self, name: str) -> int:
        """Protocol index of ``name`` (ValueError if unknown)."""
        return self._order.index(name)

    def row(self, name: str) -> Param:
        """The table row of ``name``."""
        return self._entries[name].param

    def mav_type(self, name: str) -> int:
        """``MAV_PARAM_TYPE`` of ``name``."""
        return MAV_PARAM_TYPE_INT32 if self._entries[name].param.integer else MAV_PARAM_TYPE_REAL32

    def get(self, name: str) -> float:
        """Live value of ``name``."""
        return float(self._entries[name].get())

    def values(self) -> dict[str, float]:
        """Every live value, in index order."""
        return {n: self.get(n) for n in self._order}

    # --- setting ---------------------------------------------------------------------------
    def set(self, name: str, value: float, persist: bool = True) -> tuple[bool, str]:
        """Validate and apply one value; on success persist the store. Returns (ok, reason)."""
        entry = self._entries.get(name)
        if entry is None:
            return False, f"unknown parameter {name}"
        p = entry.param
        try:
            v = float(value)
        except (TypeError, ValueError):
            return False, f"{name}: not a number"
        if not math.isfinite(v):
            return False, f"{name}: {v} is not finite"
        if p.integer:
            if v != round(v):
                return False, f"{name}: {v:g} is not an integer"
            v = float(round(v))
        if not (p.min <= v <= p.max):
            return False, f"{name}: {v:g} outside [{p.min:g}, {p.max:g}]"
        if not entry.set(v):
            return False, f"{name}: {v:g} refused by the flight core"
        if persist:
            err = self.save()
            if err:
                return True, err
        return True, ""

    # --- persistence -----------------------------------------------------------------------
    def render(self) -> str:
        """The store's file text (with its CRC line)."""
        return render_store(self.values())

    def save(self) -> str:
        """Write the store atomically; returns '' or the reason it could not be written."""
        if self.path is None:
            return ""
        text = self.render().encode()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(self.path, text)
        except OSError as exc:
            return f"param store not saved: {exc.strerror or exc}"
        self.saves += 1
        return ""

    def load(self) -> list[str]:
        """Apply the file's values (missing file: nothing to do). Returns messages for STATUSTEXT.

        A corrupt or unreadable file applies nothing (every parameter keeps its
        default); single unknown names or refused values are skipped one by one.
        """
        if self.path is None:
            return []
        self._remove_stale_temporaries()
        if not self.path.exists():
            return []
        try:
            values = parse_store(self.path.read_bytes())
        except (OSError, ValueError) as exc:
            kept = self._keep_corrupt()
            return [f"param store corrupt, defaults loaded: {exc}{kept}"]
        msgs = []
        for name, value in values.items():
            if name not in self._entries:
                msgs.append(f"param store: unknown {name} ignored")
                continue
            ok, reason = self.set(name, value, persist=False)
            if not ok:
                msgs.append(f"param store: {reason}")
        return msgs


    def _remove_stale_temporaries(self) -> None:
        """Delete temporary files of writes that a crash interrupted (they never replaced the store)."""
        directory = self.path.parent if str(self.path.parent) else Path(".")
        try:
            for tmp in directory.glob(self.path.name + ".*.tmp"):
                try:
                    tmp.unlink()
                except OSError:
                    pass
        except OSError:
            pass

    def _keep_corrupt(self) -> str:
        """Move a corrupt store aside (FILE.corrupt) so the next save does not destroy what it still holds."""
        if not self.path.is_file():
            return ""
        aside = self.path.with_name(self.path.name + ".corrupt")
        try:
            os.replace(self.path, aside)
        except OSError:
            return ""
        return f" (kept as {aside.name})"


def render_store(values: Mapping[str, float]) -> str:
    """The file text of ``values`` (in their order), closed by its CRC line: what :func:`parse_store` reads."""
    body = HEADER + "\n" + "".join(f"{n}\t{float(v)!r}\n" for n, v in values.items())
    return body + f"# crc32 {zlib.crc32(body.encode()):08x}\n"


def parse_store(data: bytes) -> dict[str, float]:
    """Parse a store file's bytes; raises ValueError naming what is wrong."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError("not UTF-8 text") from None
    lines = text.splitlines(keepends=True)
    if not lines or lines[0].rstrip("\n") != HEADER:
        raise ValueError("missing header")
    last = lines[-1].strip()
    if not last.startswith("# crc32 "):
        raise ValueError("missing CRC line (truncated?)")
    body = "".join(lines[:-1])
    try:
        want = int(last[len("# crc32 "):], 16)
    except ValueError:
        raise ValueError("unreadable CRC line") from None
    if zlib.crc32(body.encode()) != want:
        raise ValueError("CRC mismatch")
    values: dict[str, float] = {}
    for n, line in enumerate(lines[1:-1], start=2):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split("\t")
        if len(parts) != 2:
            raise ValueError(f"line {n}: expected NAME<TAB>VALUE")
        try:
            values[parts[0]] = float(parts[1])
        except ValueError:
            raise ValueError(f"line {n}: value {parts[1]!r} is not a number") from None
    return values
