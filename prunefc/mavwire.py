"""A lean MAVLink 2 framer and scanner for the 1 kHz HIL link.

pymavlink builds a message object per frame and spends ~20 us packing and
~20 us parsing each one; at 1 kHz with six frames per tick that is most of the
tick.  This module does the same wire format with one ``struct`` call and one
CRC call (``fastcrc``, as pymavlink itself uses when present) per frame, using
the generated dialect's own per-message ``struct`` layout and ``crc_extra``, so
the bytes are exactly pymavlink's (a test compares them frame for frame).

Unsigned MAVLink 2 only: the HIL link is loopback and stays unsigned
(docs/mavlink.md); signed or MAVLink 1 frames are skipped by the scanner and
counted, never misread.
"""
from __future__ import annotations

import operator
import struct
from typing import Any, Callable, Sequence

try:
    from fastcrc.crc16 import mcrf4xx as _crc
except ImportError:  # pragma: no cover - pymavlink's pure-Python fallback
    def _crc(data: bytes, crc: int = 0xFFFF) -> int:
        for b in data:
            tmp = b ^ (crc & 0xFF)
            tmp = (tmp ^ (tmp << 4)) & 0xFF
            crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
        return crc

_HDR = struct.Struct("<BBBBBBBHB")   # magic, len, incompat, compat, seq, sysid, compid, msgid lo16, msgid hi8
_HDR_NO_MAGIC = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")


class Framer:
    """Packs frames for one (system, component) with its own sequence counter."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.sysid = sysid
        self.compid = compid
        self.seq = 0

    def encoder(self, cls) -> Callable[..., bytes]:
        """A function taking the message's fields in declared order (arrays as sequences) -> frame bytes.

        ``cls`` is a generated pymavlink message class (e.g. ``MAVLink_hil_sensor_message``).
        The function is generated once per message (as ``collections.namedtuple``
        does): one ``struct`` call on the arguments in wire order, no per-field
        loop at call time, which is what a 1 kHz link pays for.
        """
        packer: struct.Struct = cls.unpacker
        declared = list(cls.fieldnames)
        is_char = {i for i, t in enumerate(cls.fieldtypes) if t == "char"}
        params = [f"a{i}" for i in range(len(declared))]
        wire = []
        for name, n in zip(cls.ordered_fieldnames, cls.array_lengths):
            i = declared.index(name)
            wire.append(f"*a{i}[:{n}]" if n and i not in is_char else f"a{i}")
        src = (f"def encode({', '.join(params)}):\n"
               f"    return frame(msgid, crc_extra, pack({', '.join(wire)}))\n")
        scope: dict[str, Any] = {"frame": self.frame, "msgid": cls.id, "crc_extra": bytes([cls.crc_extra]),
                                 "pack": packer.pack}
        exec(compile(src, f"<mavwire encoder {cls.msgname}>", "exec"), scope)   # noqa: S102 - generated above
        return scope["encode"]

    def pack_into(self, buf: bytearray, offset: int, layout: "Layout", values: Sequence[Any]) -> int:
        """Write one frame of ``layout`` at ``buf[offset:]``; returns the offset just after it.

        ``values`` are the message's fields in declared order with arrays spread
        out (:attr:`Layout.flat_names`).  The payload is packed in place, its
        trailing zeros dropped and the CRC written over them, so consecutive calls
        build a whole tick's frames in one preallocated buffer (``buf`` needs
        :attr:`Layout.max_frame` bytes free at ``offset``).  Same bytes as :meth:`encoder`.
        """
        st = layout.struct
        start = offset + 10
        st.pack_into(buf, start, *layout.to_wire(values))
        # MAVLink 2 drops trailing zero bytes of the payload (keeping at least one)
        plen = len(buf[start:start + st.size].rstrip(b"\0")) or 1
        msgid = layout.msgid
        _HDR.pack_into(buf, offset, 0xFD, plen, 0, 0, self.seq, self.sysid, self.compid, msgid & 0xFFFF, msgid >> 16)
        self.seq = (self.seq + 1) & 0xFF
        end = start + plen
        _CRC.pack_into(buf, end, _crc(layout.crc_extra, _crc(memoryview(buf)[offset + 1:end])))
        return end + 2

    def frame(self, msgid: int, crc_extra: bytes, payload: bytes) -> bytes:
        """Header + payload (trailing zeros stripped, as MAVLink 2 does, keeping one) + CRC."""
        out = frame_v2(self.seq, self.sysid, self.compid, msgid, crc_extra, payload)
        self.seq = (self.seq + 1) & 0xFF
        return out


def frame_v2_python(seq: int, sysid: int, compid: int, msgid: int, crc_extra: bytes, payload: bytes) -> bytes:
    """One unsigned MAVLink 2 frame: header, ``payload`` without its trailing zeros (one kept), CRC.

    The definition; :func:`frame_v2` is the C one when built (the same bytes, tested)."""
    payload = payload.rstrip(b"\0") or payload[:1]
    body = _HDR_NO_MAGIC.pack(len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16) + payload
    return b"\xfd" + body + _CRC.pack(_crc(crc_extra, _crc(body)))


def _payload_only(mav, crc_extra, payload, force_mavlink1=False):
    return payload


def payload_of(msg) -> bytes:
    """The payload pymavlink would pack for message object ``msg`` (its fields in wire order), unframed.

    A generated message's ``pack`` packs its fields and hands the payload to
    ``_pack``, which frames it in Python (~20 us a message, most of a telemetry
    task); shadowing ``_pack`` on the instance for one call keeps pymavlink's own
    field encoding (char arrays, extensions) and skips its framing, which
    :func:`frame_v2` does with a C CRC.  The bytes are pymavlink's
    (tests/prunefc/test_mavwire_framing.py checks every message of the dialect).
    """
    msg._pack = _payload_only
    try:
        return msg.pack(None)
    finally:
        del msg._pack


class Layout:
    """One message's wire layout, precomputed once, for :meth:`Framer.pack_into`.

    ``flat_names`` is the declared field order with arrays spread out
    (``controls[0]``, ``controls[1]``, ...); :attr:`to_wire` reorders such a flat
    sequence into MAVLink's wire order (fields sorted by type size) in one C call.
    """

    def __init__(self, cls) -> None:
        self.struct: struct.Struct = cls.unpacker
        self.msgid: int = cls.id
        self.crc_extra = bytes([cls.crc_extra])
        self.max_frame = 12 + self.struct.size
        declared = list(cls.fieldnames)
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        is_char = {cls.fieldnames[i] for i, t in enumerate(cls.fieldtypes) if t == "char"}
        self.flat_names: list[str] = []
        for name in declared:
            n = lengths[name]
            if n and name not in is_char:
                self.flat_names += [f"{name}[{i}]" for i in range(n)]
            else:
                self.flat_names.append(name)
        wire: list[str] = []
        for name in cls.ordered_fieldnames:
            n = lengths[name]
            if n and name not in is_char:
                wire += [f"{name}[{i}]" for i in range(n)]
            else:
                wire.append(name)
        index = {name: i for i, name in enumerate(self.flat_names)}
        perm = [index[name] for name in wire]
        if len(perm) == 1:
            k = perm[0]
            self.to_wire: Callable[[Sequence[Any]], tuple] = lambda v: (v[k],)
        else:
            self.to_wire = operator.itemgetter(*perm)


class PyScanner:
    """Whole, CRC-valid MAVLink 2 frames of known ids out of a byte stream; everything else counted.

    :meth:`feed` returns ``(msgid, sysid, compid, fields)`` tuples with ``fields``
    the wire-order values (the message's ``unpacker`` on the zero-extended
    payload), or None for known ids outside ``wanted`` (CRC-checked, not unpacked).

    Conservative on purpose: anything that is not a whole valid frame of a known
    id (junk, a damaged frame, an unknown id, a signed frame) costs one byte and
    a rescan from the next magic byte, so no valid frame can be swallowed by a
    bogus header whose length field happens to span it.  A header that claims
    more bytes than have arrived is waited for, unless a whole valid frame
    starts after it: a lockstep peer sends nothing more until it is answered,
    so a damaged length byte must not stall the link.  Counters: ``frames``
    (returned), ``bad`` (junk and damaged frames), ``ignored`` (well-formed
    looking frames of other ids or signed ones, stepped over byte by byte).
    """

    def __init__(self, classes: Sequence[Any], wanted=None) -> None:
        self._known = {c.id: (c.unpacker if wanted is None or c.id in wanted else None, c.crc_extra)
                       for c in classes}
        self._buf = bytearray()
        self.raw: list[bytes] = []   # the raw frames of the last feed(), in order (for tlogs)
        self.bad = 0
        self.ignored = 0
        self.frames = 0

    def _valid_at(self, buf: bytearray, i: int, n: int):
        """(msgid, sysid, compid, fields, end) of a whole valid known frame at ``i``, else None."""
        if n - i < 12 or buf[i] != 0xFD or buf[i + 2]:
            return None
        plen = buf[i + 1]
        end = i + 12 + plen
        if end > n:
            return None
        msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        known = self._known.get(msgid)
        if known is None:
            return None
        unpacker, crc_extra = known
        crc = _crc(bytes((crc_extra,)), _crc(bytes(buf[i + 1:i + 10 + plen])))
        if crc != (buf[end - 2] | (buf[end - 1] << 8)):
            return None
        if unpacker is None:
            return msgid, buf[i + 5], buf[i + 6], None, end
        payload = bytes(buf[i + 10:i + 10 + plen])
        if plen < unpacker.size:
            payload += bytes(unpacker.size - plen)
        return msgid, buf[i + 5], buf[i + 6], unpacker.unpack_from(payload), end

    def _valid_after(self, buf: bytearray, start: int, n: int) -> bool:
        j = buf.find(b"\xfd", start)
        while 0 <= j < n:
            if self._valid_at(buf, j, n) is not None:
                return True
            j = buf.find(b"\xfd", j + 1)
        return False

    def feed(self, data: bytes) -> list[tuple[int, int, int, tuple | None]]:
        """Append ``data``; return every whole valid known frame now in the buffer."""
        buf = self._buf
        buf += data
        out = []
        raw = self.raw = []
        i = 0
        n = len(buf)
        while True:
            j = buf.find(b"\xfd", i)
            if j < 0:
                if i < n:
                    self.bad += 1
                i = n
                break
            if j > i:
                self.bad += 1              # bytes between frames
            i = j
            if n - i < 12:
                break
            got = self._valid_at(buf, i, n)
            if got is not None:
                out.append(got[:4])
                raw.append(bytes(buf[i:got[4]]))
                self.frames += 1
                i = got[4]
                continue
            end = i + 12 + buf[i + 1] + (13 if buf[i + 2] & 1 else 0)
            if end > n and not self._valid_after(buf, i + 1, n):
                break                      # possibly a real frame still arriving
            msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
            if (msgid not in self._known or buf[i + 2]) and (end == n or (end < n and buf[end] in (0xFD, 0xFE))):
                self.ignored += 1          # looks like a frame of another id, or signed: not ours to check
            else:
                self.bad += 1
            i += 1
        del buf[:i]
        if len(buf) > 1 << 16:             # a stream that never frames: do not grow without bound
            self.bad += 1
            buf.clear()
        return out


try:
    # the same scanner and framer in C (prunefc/_mavscan.pyx): what both ends of the HIL link and the
    # telemetry use per frame
    from ._mavscan import CScanner as Scanner
    from ._mavscan import frame_v2
except ImportError:  # pragma: no cover - not built: the Python definitions
    Scanner = PyScanner  # type: ignore[misc]
    frame_v2 = frame_v2_python
