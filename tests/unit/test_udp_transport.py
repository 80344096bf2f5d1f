"""The plain-socket UDP transport keeps pymavlink mavudp's behaviour on 127.0.0.1."""

from __future__ import annotations

import re
import socket

import pytest

from gcs.link import LinkError, UdpTransport, open_transport


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_udpin_answers_the_peer_it_heard_and_udpout_reaches_it() -> None:
    port = _free_port()
    server = open_transport(f"udpin:127.0.0.1:{port}", 1.0)
    client = open_transport(f"udpout:127.0.0.1:{port}", 1.0)
    assert isinstance(server, UdpTransport) and isinstance(client, UdpTransport)
    try:
        server.write(b"dropped: no peer yet")  # nobody heard from: nothing sent, no error
        client.write(b"hello")
        assert server.read(1.0) == b"hello"
        server.write(b"answer")
        assert client.read(1.0) == b"answer"
        assert client.read(0.0) == b""  # nothing queued: no data, no error
    finally:
        server.close()
        client.close()


def test_an_address_that_cannot_be_bound_is_a_link_error_naming_the_url() -> None:
    # 192.0.2.1 (TEST-NET-1) is no local address: bind fails without any traffic
    with pytest.raises(LinkError, match=re.escape("cannot open udpin:192.0.2.1:14550")):
        UdpTransport("udpin", "192.0.2.1", 14550)
