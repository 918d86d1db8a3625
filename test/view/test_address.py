"""The live view's address: parsed and checked without ROS; bad ones are one line, exit 2."""

from __future__ import annotations

import pytest
from support import run_cli

from ddmr_formation_ros.view.address import AddressError, ViewAddress, parse_address


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (None, ViewAddress("127.0.0.1", 8765)),
        ("", ViewAddress("127.0.0.1", 8765)),
        ("9000", ViewAddress("127.0.0.1", 9000)),
        ("0.0.0.0:8766", ViewAddress("0.0.0.0", 8766)),
        ("localhost:0", ViewAddress("localhost", 0)),
        ("[::1]:8765", ViewAddress("::1", 8765)),
    ],
)
def test_good_addresses(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["x", "host:", ":80", "1:2:3", "65536", "-1",
                                  "no-such-host.invalid:80"])
def test_bad_addresses_name_themselves(text):
    with pytest.raises(AddressError, match=repr(text).replace("[", r"\[")):
        parse_address(text)


def test_url_brackets_ipv6():
    assert ViewAddress("::1", 1).url() == "ws://[::1]:1"
    assert ViewAddress().url(4242) == "ws://127.0.0.1:4242"


@pytest.mark.parametrize(
    "argv",
    [
        ("view", "abc"),
        ("view", "127.0.0.1:99999"),
        ("launch", "--scenario", "circle", "--no-bag", "--view", "nohost.invalid:1"),
        ("play", "no-bag-here", "--view", "1:2:3"),
    ],
)
def test_cli_bad_address_one_line_exit_2(argv):
    out = run_cli(*argv, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and argv[-1] in lines[0], out.stderr
