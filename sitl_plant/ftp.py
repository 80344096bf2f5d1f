"""MAVLink FTP (FILE_TRANSFER_PROTOCOL), vehicle side: refused at once, never left unanswered.

Both autopilots implement MAVLink FTP (PX4 `src/modules/mavlink/mavlink_ftp.cpp`, ArduPilot
`libraries/GCS_MAVLink/GCS_FTP.cpp`) and advertise MAV_PROTOCOL_CAPABILITY_FTP; ground stations
use it for parameters (`@PARAM/param.pck`, MAVProxy and QGC on ArduPilot), logs and component
metadata. The emulator has no file system, so it does **not** advertise FTP, and because some
clients try FTP without looking at the capability bit (MAVProxy's parameter download) it
answers every request at once with the NAK a real FTP server gives for what it does not have
(https://mavlink.io/en/services/ftp.html): FileNotFound for a path, InvalidSession for a
session it never opened, UnknownCommand for any other opcode; TerminateSession and
ResetSessions succeed (there is nothing to close). A client then falls back (PARAM_REQUEST_LIST)
instead of waiting for its FTP timeout. Pure: no clock, no socket.
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import common as mav

# Opcodes (mavlink.io FTP "Opcodes" table).
OP_TERMINATE_SESSION, OP_RESET_SESSIONS, OP_LIST_DIRECTORY, OP_OPEN_FILE_RO = 1, 2, 3, 4
OP_READ_FILE, OP_CREATE_FILE, OP_WRITE_FILE, OP_REMOVE_FILE = 5, 6, 7, 8
OP_CREATE_DIRECTORY, OP_REMOVE_DIRECTORY, OP_OPEN_FILE_WO, OP_TRUNCATE_FILE = 9, 10, 11, 12
OP_RENAME, OP_CALC_FILE_CRC32, OP_BURST_READ_FILE = 13, 14, 15
OP_ACK, OP_NAK = 128, 129
# NAK error codes (mavlink.io FTP "NAK error information").
ERR_INVALID_SESSION, ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 4, 7, 10

_PATH_OPS = frozenset(
    {
        OP_LIST_DIRECTORY, OP_OPEN_FILE_RO, OP_CREATE_FILE, OP_REMOVE_FILE, OP_CREATE_DIRECTORY,
        OP_REMOVE_DIRECTORY, OP_OPEN_FILE_WO, OP_TRUNCATE_FILE, OP_RENAME, OP_CALC_FILE_CRC32,
    }
)  # fmt: skip
_SESSION_OPS = frozenset({OP_READ_FILE, OP_WRITE_FILE, OP_BURST_READ_FILE})
_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, offset


def ftp_reply(msg: Any, sysid: int, compid: int) -> Any | None:
    """The FILE_TRANSFER_PROTOCOL answer to one request addressed to (sysid, compid), or None
    (not for us, or a response rather than a request)."""
    if msg.target_system not in (0, sysid) or msg.target_component not in (0, compid):
        return None
    payload = bytes(msg.payload)
    if len(payload) < _HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _pad, _offset = _HEADER.unpack_from(payload)
    if opcode >= OP_ACK:
        return None
    if opcode in (OP_TERMINATE_SESSION, OP_RESET_SESSIONS):
        reply_op, data = OP_ACK, b""
    elif opcode in _PATH_OPS:
        reply_op, data = OP_NAK, bytes([ERR_FILE_NOT_FOUND])
    elif opcode in _SESSION_OPS:
        reply_op, data = OP_NAK, bytes([ERR_INVALID_SESSION])
    else:
        reply_op, data = OP_NAK, bytes([ERR_UNKNOWN_COMMAND])
    header = _HEADER.pack((seq + 1) & 0xFFFF, session, reply_op, len(data), opcode, 0, 0, 0)
    body = (header + data).ljust(251, b"\x00")
    return mav.MAVLink_file_transfer_protocol_message(
        0, msg.get_srcSystem(), msg.get_srcComponent(), list(body)
    )
