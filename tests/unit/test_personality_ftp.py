"""MAVLink FTP: the emulator does not implement it, does not advertise it, and NAKs every
request at once so a client that tries it anyway falls back without a timeout (issue 13 item 5).
"""

from __future__ import annotations

import struct

import pytest
from personality_helpers import make_emulator, sent
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import Emulator


def _ftp(em: Emulator, opcode: int, seq: int = 7, session: int = 0, path: bytes = b"") -> bytes:
    """Send one FTP request; return the payload of the reply (sent before any time passed)."""
    t_before = em.personality.t_ns
    header = struct.pack("<HBBBBBBI", seq, session, opcode, len(path), 0, 0, 0, 0)
    payload = (header + path).ljust(251, b"\x00")
    em.inject(mav.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload)))
    assert em.personality.t_ns == t_before  # answered without the vehicle clock moving
    reply = sent(em, "FILE_TRANSFER_PROTOCOL")[-1]
    assert (reply.target_system, reply.target_component) == (255, 190)  # type: ignore[attr-defined]
    return bytes(reply.payload)  # type: ignore[attr-defined]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavproxy_param_ftp_open_is_refused_at_once_and_the_param_list_follows(
    autopilot: str,
) -> None:
    """MAVProxy's parameter download opens `@PARAM/param.pck?withdefaults=1` with OpenFileRO
    (opcode 4) and falls back to PARAM_REQUEST_LIST when that fails: the NAK (opcode 129,
    req_opcode 4, seq + 1, error FileNotFound 10, the mavlink.io FTP error for a missing path)
    comes back at once, and the parameter protocol then delivers the whole list."""
    em = make_emulator(autopilot)
    payload = _ftp(em, 4, seq=41, path=b"@PARAM/param.pck?withdefaults=1")
    seq, _session, opcode, size, req_opcode = struct.unpack_from("<HBBBB", payload)
    assert (seq, opcode, size, req_opcode, payload[12]) == (42, 129, 1, 4, 10)
    em.inject(mav.MAVLink_param_request_list_message(1, 1))
    values = sent(em, "PARAM_VALUE")
    assert values and len(values) == values[0].param_count  # type: ignore[attr-defined]


def test_every_other_ftp_request_gets_an_answer_too() -> None:
    """mavlink.io FTP: ReadFile on a session never opened -> NAK InvalidSession (4); an opcode
    the server does not know -> NAK UnknownCommand (7); ResetSessions -> ACK (128)."""
    em = make_emulator("px4")
    assert struct.unpack_from("<B", _ftp(em, 5, session=3), 3)[0] == 129
    assert _ftp(em, 5, session=3)[12] == 4
    assert _ftp(em, 99)[12] == 7
    assert _ftp(em, 2)[3] == 128
    assert not em.personality.capabilities() & mav.MAV_PROTOCOL_CAPABILITY_FTP
