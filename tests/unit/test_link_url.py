"""`--connect` URL validation: every malformed URL is a one-line UserError naming it."""

from __future__ import annotations

import pytest

from gcs.errors import UserError
from gcs.link.transport import LinkError
from gcs.link.url import ConnectUrl, parse_connect_url


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udpin:0.0.0.0:14540", ConnectUrl("udpin", "0.0.0.0", 14540)),
        ("udpout:127.0.0.1:14580", ConnectUrl("udpout", "127.0.0.1", 14580)),
        ("udp:localhost:14550", ConnectUrl("udp", "localhost", 14550)),
        ("tcp:127.0.0.1:5760", ConnectUrl("tcp", "127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5760", ConnectUrl("tcpin", "0.0.0.0", 5760)),
        ("/dev/ttyUSB0", ConnectUrl("serial", device="/dev/ttyUSB0", baud=57600)),
        ("/dev/ttyACM0,921600", ConnectUrl("serial", device="/dev/ttyACM0", baud=921600)),
        ("COM3,115200", ConnectUrl("serial", device="COM3", baud=115200)),
    ],
)
def test_accepted_urls(url: str, expected: ConnectUrl) -> None:
    assert parse_connect_url(url) == expected


def test_pymavlink_url_round_trips() -> None:
    assert parse_connect_url("udpin:0.0.0.0:14540").pymavlink_url == "udpin:0.0.0.0:14540"
    assert parse_connect_url("/dev/ttyUSB0,57600").pymavlink_url == "/dev/ttyUSB0"


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("bogus:xyz", "unknown kind of endpoint"),
        ("tcp:127.0.0.1", "expected tcp:HOST:PORT"),
        ("tcp:127.0.0.1:xyz", "port 'xyz'"),
        ("udpin:0.0.0.0:0", "port '0'"),
        ("udpout:127.0.0.1:70000", "port '70000'"),
        ("udpin::14540", "expected udpin:HOST:PORT"),
        ("udp:bad host:14550", "not a host name"),
        ("/dev/ttyUSB0,fast", "baud rate 'fast'"),
        ("/dev/ttyUSB0:57600", "after a comma"),
        ("", "unknown kind of endpoint"),
    ],
)
def test_malformed_urls_are_one_line_user_errors(url: str, why: str) -> None:
    with pytest.raises(UserError) as info:
        parse_connect_url(url)
    assert not isinstance(info.value, LinkError)  # bad input: exit 2, not a link failure
    assert info.value.exit_code == 2
    text = str(info.value)
    assert why in text and repr(url) in text and "\n" not in text
