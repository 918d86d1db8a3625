"""``ddmr-formation view [[HOST:]PORT]``: serve the domain's topics to Foxglove clients.

Joins whatever graph runs on ``ROS_DOMAIN_ID`` (like ``foxglove_bridge``) and runs until Ctrl-C.
Also the ``--view`` option of ``launch`` and ``play``, which start the same view beside them.
A bad address ends with one line naming it and exit status 2.
"""

from __future__ import annotations

import argparse

from ..view.address import DEFAULT_HOST, DEFAULT_PORT, AddressError, ViewAddress, parse_address
from .common import add_command
from .errors import CliError

_DEFAULT = f"{DEFAULT_HOST}:{DEFAULT_PORT}"


def checked_address(text: str | None, label: str) -> ViewAddress:
    """The parsed address; a CliError (one line, exit 2) naming ``label`` if it is bad."""

    try:
        return parse_address(text)
    except AddressError as exc:
        raise CliError(f"{label} {exc}") from None


def add_view_option(p: argparse.ArgumentParser) -> None:
    """Add ``--view [[HOST:]PORT]`` (default address when given without a value)."""
    p.add_argument("--view", nargs="?", const=_DEFAULT, default=None, metavar="[HOST:]PORT",
                   help="also serve every topic live to Foxglove/Lichtblick (Foxglove "
                   f"WebSocket, subprotocol foxglove.sdk.v1) on HOST:PORT (default {_DEFAULT}, "
                   "loopback only); see docs/live-view.md")


def cmd_view(args: argparse.Namespace) -> int:
    """Run ``view``; return the exit status (a bad or busy address: CliError, exit 2)."""
    from ..view.node import run_view

    address = checked_address(args.address, "address")
    try:
        return run_view(address, args=["ddmr-formation"])
    except AddressError as exc:
        raise CliError(str(exc)) from None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``view`` subcommand to ``ddmr-formation``."""
    p = add_command(
        subparsers, "view", func=cmd_view, examples=("", "0.0.0.0:8765"),
        help="serve every topic of the ROS domain live to Foxglove clients (like foxglove_bridge)",
        description="Join the graph on ROS_DOMAIN_ID and forward every topic's serialized "
        "messages (CDR, ros2msg schemas) to the Foxglove/Lichtblick clients connected over "
        "WebSocket, until Ctrl-C. Topics that appear later are added.",
    )
    p.add_argument("address", nargs="?", default=None, metavar="[HOST:]PORT",
                   help=f"where to listen (default {_DEFAULT}; a PORT alone listens on "
                   f"{DEFAULT_HOST})")
