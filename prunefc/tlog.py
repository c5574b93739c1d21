"""Telemetry logs (``.tlog``): the format MAVProxy writes and ``mavlogdump.py`` / MAVExplorer read.

A tlog is a flat sequence of records, each an 8-byte big-endian unsigned
timestamp in microseconds followed by one raw MAVLink frame exactly as it went
over the wire (v1 or v2, signed or not).  There is no header and no index, so a
file cut short by a crash stays readable up to its last whole record.

Which clock the timestamps use is the writer's choice: wall-clock Unix time by
default (what MAVProxy records), or the plant's HIL time plus a fixed epoch for
lockstep runs, so that plots of a lockstep run have simulated time on the axis
(:data:`LOCKSTEP_EPOCH_USEC`).

Reading back::

    for t_usec, msg in read_tlog("run.tlog"):
        ...
"""
from __future__ import annotations

import os
import struct
import threading
from pathlib import Path
from typing import BinaryIO, Iterator

from .wallclock import SYSTEM, WallClock

_STAMP = struct.Struct(">Q")

#: lockstep logs stamp records with this epoch + HIL time, so the dates are
#: recognisably synthetic (2020-01-01T00:00:00Z) yet positive for every tool
LOCKSTEP_EPOCH_USEC = 1_577_836_800_000_000


def wall_usec(wall: WallClock = SYSTEM) -> int:
    """Wall-clock Unix time in microseconds (MAVProxy's tlog clock)."""
    return wall.time_ns() // 1000


class TlogWriter:
    """Append MAVLink frames to a ``.tlog`` file; safe to share between threads.

    Each record is written with a single ``write`` call on a buffered file
    that is flushed at most every ``flush_every_s`` seconds and on
    :meth:`close`, so logging at 1 kHz costs a memcpy per frame, and a crash
    loses at most the last fraction of a second, never the older records.
    """

    def __init__(self, path: str | os.PathLike, flush_every_s: float = 0.5, wall: WallClock = SYSTEM):
        self._wall = wall
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: BinaryIO | None = open(self.path, "wb", buffering=1 << 16)
        self._lock = threading.Lock()
        self._flush_every = flush_every_s
        self._last_flush = wall.monotonic()
        self.records = 0

    def write(self, frame: bytes, time_usec: int | None = None) -> None:
        """Record one raw frame, stamped ``time_usec`` (default: wall clock now)."""
        stamp = wall_usec(self._wall) if time_usec is None else int(time_usec)
        with self._lock:
            if self._fh is None:
                return
            self._fh.write(_STAMP.pack(stamp) + bytes(frame))
            self.records += 1
            now = self._wall.monotonic()
            if now - self._last_flush >= self._flush_every:
                self._fh.flush()
                self._last_flush = now

    def write_many(self, frames: bytes, time_usec: int | None = None) -> None:
        """Record a concatenation of whole frames (as sent in one socket write), each stamped alike."""
        for frame in split_frames(frames):
            self.write(frame, time_usec)

    def flush(self) -> None:
        """Push buffered records to the OS."""
        with self._lock:
            if self._fh is not None:
                self._fh.flush()

    def close(self) -> None:
        """Flush and close; further writes are ignored."""
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def frame_length(buf: bytes | bytearray | memoryview, start: int = 0) -> int | None:
    """Length of the MAVLink frame starting at ``buf[start]``, or None if it is not a frame start.

    MAVLink 2: magic 0xFD, 10 header bytes + payload + 2 CRC (+13 signature if
    incompat flag bit 0 is set).  MAVLink 1: magic 0xFE, 6 + payload + 2.
    """
    if start + 3 > len(buf):
        return None
    magic = buf[start]
    if magic == 0xFD:
        return 12 + buf[start + 1] + (13 if buf[start + 2] & 0x01 else 0)
    if magic == 0xFE:
        return 8 + buf[start + 1]
    return None


def split_frames(data: bytes) -> Iterator[bytes]:
    """Split a buffer of back-to-back whole frames (a stream we produced) into frames."""
    i = 0
    n = len(data)
    while i < n:
        length = frame_length(data, i)
        if length is None or i + length > n:
            return
        yield data[i:i + length]
        i += length


def read_records(path: str | os.PathLike) -> Iterator[tuple[int, bytes]]:
    """Yield ``(time_usec, raw_frame)`` for every whole record in a tlog."""
    data = Path(path).read_bytes()
    i = 0
    n = len(data)
    while i + 8 < n:
        (stamp,) = _STAMP.unpack_from(data, i)
        length = frame_length(data, i + 8)
        if length is None or i + 8 + length > n:
            return  # corrupt or truncated tail: stop at the last whole record
        yield stamp, data[i + 8:i + 8 + length]
        i += 8 + length


def read_tlog(path: str | os.PathLike, types: set[str] | None = None) -> Iterator[tuple[int, object]]:
    """Yield ``(time_usec, message)`` decoded with the prunefc dialect; frames that fail CRC are skipped."""
    from prunefc.dialect import mavlink

    mod = mavlink()
    parser = mod.MAVLink(None)
    parser.robust_parsing = True
    for stamp, frame in read_records(path):
        try:
            msgs = parser.parse_buffer(frame) or []
        except mod.MAVError:
            continue
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            if types is None or msg.get_type() in types:
                yield stamp, msg


def main(argv: list[str] | None = None) -> int:
    """``python -m prunefc.tlog FILE [--types A,B] [--limit N]``: print a tlog decoded with the prunefc dialect."""
    import argparse
    import datetime

    ap = argparse.ArgumentParser(prog="python -m prunefc.tlog", description=main.__doc__)
    ap.add_argument("file")
    ap.add_argument("--types", default=None, help="comma-separated message types to show")
    ap.add_argument("--limit", type=int, default=None, help="stop after N messages")
    args = ap.parse_args(argv)
    types = set(args.types.split(",")) if args.types else None
    for n, (stamp, msg) in enumerate(read_tlog(args.file, types)):
        if args.limit is not None and n >= args.limit:
            break
        when = datetime.datetime.fromtimestamp(stamp / 1e6, datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")
        print(f"{when}: {msg}")
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
