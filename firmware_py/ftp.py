"""MAVLink-FTP, answered as a server without files: every request gets its NAK at once.

Clients try FTP first for some things (MAVProxy fetches the parameters as
``@PARAM/param.pck``, QGroundControl looks for component metadata files) and
fall back to the plain protocols when the server says no; a request nobody
answers costs them a timeout instead (MAVProxy waits about 12 s before its
``param fetch`` falls back).  This firmware has no file system to serve, so
the answer is immediate and says why:

- a request naming a file or directory (open, list, CRC, remove, rename,
  create...): ``FileNotFound``;
- a request on a session (read, burst read, write, terminate): ``InvalidSession``,
  since no open can have succeeded;
- ``ResetSessions``: ACK (there is nothing to reset);
- anything else: ``UnknownCommand``.

Payload layout (mavlink.io "File Transfer Protocol"): seq_number u16, session u8,
opcode u8, size u8, req_opcode u8, burst_complete u8, padding u8, offset u32,
data[239].  A reply carries the request's sequence number plus one, its session
and its opcode as ``req_opcode``; a NAK's data is the one-byte error code.
"""
from __future__ import annotations

import struct

_HEADER = struct.Struct("<HBBBBBBI")
PAYLOAD_LEN = 251

# opcodes
OP_TERMINATE_SESSION = 1
OP_RESET_SESSIONS = 2
OP_LIST_DIRECTORY = 3
OP_OPEN_FILE_RO = 4
OP_READ_FILE = 5
OP_CREATE_FILE = 6
OP_WRITE_FILE = 7
OP_REMOVE_FILE = 8
OP_CREATE_DIRECTORY = 9
OP_REMOVE_DIRECTORY = 10
OP_OPEN_FILE_WO = 11
OP_TRUNCATE_FILE = 12
OP_RENAME = 13
OP_CALC_FILE_CRC32 = 14
OP_BURST_READ_FILE = 15
OP_ACK = 128
OP_NAK = 129

# error codes (MAV_FTP_ERR)
ERR_INVALID_SESSION = 4
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10

_PATH_OPS = frozenset({OP_LIST_DIRECTORY, OP_OPEN_FILE_RO, OP_CREATE_FILE, OP_REMOVE_FILE, OP_CREATE_DIRECTORY,
                       OP_REMOVE_DIRECTORY, OP_OPEN_FILE_WO, OP_TRUNCATE_FILE, OP_RENAME, OP_CALC_FILE_CRC32})
_SESSION_OPS = frozenset({OP_TERMINATE_SESSION, OP_READ_FILE, OP_WRITE_FILE, OP_BURST_READ_FILE})


def reply(request: bytes | list[int]) -> list[int] | None:
    """The reply payload (251 bytes) to one FTP request payload; None for a reply (ACK/NAK) or a short payload."""
    data = bytes(request)
    if len(data) < _HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _pad, _offset = _HEADER.unpack_from(data)
    if opcode in (OP_ACK, OP_NAK):
        return None       # somebody's answer, not a request
    if opcode == OP_RESET_SESSIONS:
        return _payload(seq, session, OP_ACK, opcode, b"")
    if opcode in _PATH_OPS:
        error = ERR_FILE_NOT_FOUND
    elif opcode in _SESSION_OPS:
        error = ERR_INVALID_SESSION
    else:
        error = ERR_UNKNOWN_COMMAND
    return _payload(seq, session, OP_NAK, opcode, bytes([error]))


def _payload(seq: int, session: int, opcode: int, req_opcode: int, data: bytes) -> list[int]:
    head = _HEADER.pack((seq + 1) & 0xFFFF, session, opcode, len(data), req_opcode, 0, 0, 0)
    return list((head + data).ljust(PAYLOAD_LEN, b"\0"))
