"""``ddmr-formation play BAG [options]``: replay a bag on ROS topics, like ``ros2 bag play``.

Runs ``bag_player_node`` in this process (see ddmr_formation_ros.nodes.bag_player_node): the
recorded bytes, timing (divided by ``--rate``) and QoS. Exit status 0 at the bag's end, 2 on bad
input (one line on stderr: not a bag, a --topics name not in it, a rate <= 0, a malformed
--remap, a bad --view address, ...), 130 when stopped with Ctrl-C. ``--view`` runs the live
view (view_node) in a process beside the player, from before the first message to the end.
"""

from __future__ import annotations

import argparse
import sys

from .common import add_command
from .errors import CliError
from .view import add_view_option, checked_address

_DEFAULT_CLOCK_HZ = 40.0  # as bag.player.DEFAULT_CLOCK_HZ, without importing it at start-up


def cmd_play(args: argparse.Namespace) -> int:
    """Run ``play``; return the exit status (BagError propagates: one line, exit 2)."""
    from ..bag.player import PlayOptions
    from ..nodes.bag_player_node import run_player

    options = PlayOptions(
        bag=args.bag,
        rate=args.rate,
        loop=args.loop,
        clock_hz=args.clock or 0.0,
        topics=tuple(args.topics),
        regex=args.regex,
        exclude_topics=tuple(args.exclude_topics),
        exclude_regex=args.exclude_regex,
        start_offset=args.start_offset,
        remap=tuple(args.remap),
        start_paused=args.start_paused,
        wait_for_subscribers=args.wait_for_subscribers,
    )
    options.check()  # before ROS starts: bad input costs nothing
    argv = [sys.argv[0] if sys.argv else "ddmr-formation"]
    if args.view is None:
        return run_player(options, args=argv)
    from ..view.address import AddressError
    from ..view.process import view_beside

    address = checked_address(args.view, "--view")
    try:
        with view_beside(str(address)):
            return run_player(options, args=argv)
    except AddressError as exc:
        raise CliError(f"--view {exc}") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``play`` subcommand to ``ddmr-formation``."""
    p = add_command(
        subparsers, "play", func=cmd_play,
        help="replay a bag on its topics (recorded bytes, timing and QoS), like ros2 bag play",
        description="Publish the messages of BAG unchanged, with their recorded timing divided "
        "by --rate and the QoS their publishers offered. Topic names are exact unless the "
        "option says regex. Put BAG first: --topics, --exclude-topics and --remap take "
        "several values. Each option sets the bag_player_node parameter of its name "
        "(docs/parameters.md).",
        examples=("runs/circle --rate 5 --clock",
                  "runs/circle --topics /robot1/odom /clock --loop --view"),
    )
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("-r", "--rate", type=float, default=1.0,
                   help="speed factor, > 0 (default 1.0; 5 plays five times as fast)")
    p.add_argument("-l", "--loop", action="store_true", help="play again and again")
    p.add_argument("--clock", type=float, nargs="?", const=_DEFAULT_CLOCK_HZ, default=None,
                   metavar="HZ",
                   help=f"publish /clock from the bag's log time at HZ (default "
                   f"{_DEFAULT_CLOCK_HZ:g} Hz); not when the bag's own /clock is played")
    p.add_argument("--topics", nargs="+", action="extend", default=[], metavar="TOPIC",
                   help="play only these topics (exact names; each must be in the bag)")
    p.add_argument("-e", "--regex", default="",
                   help="also play the topics matching this Python regular expression")
    p.add_argument("--exclude-topics", nargs="+", action="extend", default=[], metavar="TOPIC",
                   help="do not play these topics (exact names)")
    p.add_argument("-x", "--exclude-regex", default="",
                   help="do not play the topics matching this Python regular expression")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="start S seconds after the bag's first message")
    p.add_argument("-m", "--remap", nargs="+", action="extend", default=[],
                   metavar="OLD:=NEW", help="publish topic OLD as NEW (repeatable)")
    p.add_argument("--start-paused", action="store_true",
                   help="start paused: resume with the space key (in a terminal) or the "
                   "service /bag_player_node/resume (std_srvs/srv/Trigger)")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="before playing, wait up to S seconds until every topic has a "
                   "subscriber (default 0: do not wait, like ros2 bag play)")
    add_view_option(p)
