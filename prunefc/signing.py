"""MAVLink 2 signing pieces that both ends use: the timestamp clock, key files, a hardened check.

The firmware's GCS links and the ``gcs`` library sign with the same key and
judge each other's timestamps against the same clock; both import this module,
so neither imports the other. The firmware's reservation of timestamps across
restarts (``firmware_py.links.SigningTimestampStore``) is the firmware's own.
"""
from __future__ import annotations

import hashlib
from typing import Any

from .wallclock import SYSTEM, WallClock

#: MAVLink 2 signing timestamps count 10 us since 2015-01-01T00:00:00Z
_SIGNING_EPOCH_S = 1420070400


def signing_timestamp_now(wall: WallClock = SYSTEM) -> int:
    """The signing timestamp of the wall clock now (monotonic across restarts as long as the clock is)."""
    return int((wall.time() - _SIGNING_EPOCH_S) * 1e5)


def harden_signature_check(mav: Any) -> None:
    """Make a pymavlink parser record a stream's timestamp only for correctly signed frames.

    pymavlink's ``check_signature`` stores the timestamp of a (link id, system,
    component) stream *before* it compares the signature, so a frame with a
    forged signature, a spoofed stream id and a huge timestamp would make every
    later genuine frame of that stream look like a replay: anyone on the
    network could lock the ground station out.  Restoring the stream's entry
    whenever the check fails closes that (and bounds the table to streams that
    hold the key).
    """
    original = mav.check_signature

    def checked(msgbuf, src_system, src_component):
        streams = mav.signing.stream_timestamps
        key = (msgbuf[-13], src_system, src_component)
        had = key in streams
        old = streams.get(key)
        ok = original(msgbuf, src_system, src_component)
        if not ok:
            if had:
                streams[key] = old
            else:
                streams.pop(key, None)
        return ok

    mav.check_signature = checked


def load_signing_key(path: str) -> bytes:
    """A 32-byte signing key from a file: 64 hex digits, or else the SHA-256 of its text (a passphrase).

    The key itself is never printed or logged by the firmware.
    """
    raw = open(path, "rb").read()
    text = raw.strip()
    try:
        if len(text) == 64:
            return bytes.fromhex(text.decode("ascii"))
    except (ValueError, UnicodeDecodeError):
        pass
    if len(raw) == 32:
        return raw
    if not text:
        raise ValueError(f"signing key file {path} is empty")
    return hashlib.sha256(text).digest()
