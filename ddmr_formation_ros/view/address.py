"""The live view's listening address: ``[[HOST:]PORT]``, checked before anything starts.

No ROS here: the CLI checks ``--view`` before it starts a graph, so a bad address costs nothing.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

DEFAULT_HOST = "127.0.0.1"
"""Loopback only by default: the view serves every topic of the graph without authentication,
so another machine reaches it only when the user names a wider address (e.g. 0.0.0.0)."""

DEFAULT_PORT = 8765
"""The port Foxglove's and Lichtblick's WebSocket connection dialog propose."""


class AddressError(ValueError):
    """An address the view cannot listen on (the message names it)."""


@dataclass(frozen=True, slots=True)
class ViewAddress:
    """Where the view listens: a host (IP address or name) and a TCP port (0: any free one)."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{host}:{self.port}"

    def url(self, port: int | None = None) -> str:
        """The ``ws://`` URL a client opens (with the port actually bound, if given)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port if port is None else port}"


def parse_address(text: str | None) -> ViewAddress:
    """Parse ``PORT``, ``HOST:PORT`` or ``[IPV6]:PORT`` (None or '': the default address).

    Raises:
        AddressError: the port is not an integer in 0..65535, or the host does not resolve.
    """
    if not text:
        return ViewAddress()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, text
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise AddressError(f"{text!r}: write an IPv6 host in brackets, e.g. [::1]:8765")
    if not host:
        raise AddressError(f"{text!r}: empty host (expected HOST:PORT or PORT)")
    try:
        port = int(port_text, 10)
    except ValueError:
        raise AddressError(f"{text!r}: the port {port_text!r} is not an integer") from None
    if not 0 <= port <= 65535:
        raise AddressError(f"{text!r}: the port {port} is not in 0..65535")
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as err:
        raise AddressError(f"{text!r}: the host {host!r} does not resolve ({err})") from None
    return ViewAddress(host, port)
