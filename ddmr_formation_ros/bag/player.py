"""The ROS-free half of bag playback: options, topic selection, remapping, QoS and the schedule.

``bag_player_node`` (and ``ddmr-formation play``, which runs it) do only the ROS part:
publishers, services, the executor. Everything that decides *what* is published, *under which
name and QoS* and *when* lives here, so it can be checked without DDS.

Timing: playback runs on a bag clock. While playing, bag time advances ``rate`` times as fast
as the monotonic wall clock; paused, it stands still. A message with log time ``t`` (ns) is due
when the bag clock reaches ``t``, so two messages logged ``dt`` apart are published ``dt / rate``
apart. Playback starts at the bag's first log time plus the start offset.

Topic selection (as ``ros2 bag play`` on Jazzy): ``topics`` and ``exclude_topics`` are exact
topic names; ``regex`` and ``exclude_regex`` are Python regular expressions searched in the
name (``re.search``). A topic is played when it is selected (no ``topics`` and no ``regex``
selects every topic; otherwise it must be in ``topics`` or match ``regex``) and not excluded.
Remapping (``OLD:=NEW``) renames a played topic; both names are absolute (a relative NEW gets a
leading ``/``).
"""

from __future__ import annotations

import re
import select
import sys
from collections.abc import Iterator, Mapping
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import yaml

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import Bag
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.params import PLAYER_PARAMETERS, STRINGS, check_value, default

__all__ = [
    "DEFAULT_CLOCK_HZ",
    "FALLBACK_QOS",
    "Keyboard",
    "PlayOptions",
    "PlayPlan",
    "PlaybackClock",
    "PlayedTopic",
    "QosSpec",
    "choose_qos",
    "make_plan",
    "offered_qos_profiles",
    "options_from_parameters",
    "parse_remaps",
]

CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
DEFAULT_CLOCK_HZ = 40.0
"""Rate of the /clock published with ``--clock`` and no value (Hz), as ``ros2 bag play``."""

_NAME = re.compile(r"^/([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*$")
"""An absolute ROS topic name (no ``~``, no substitutions, no trailing slash)."""


# ------------------------------------------------------------------------------------ options


@dataclass(frozen=True)
class PlayOptions:
    """What to play and how; the CLI flags and the node's parameters map one to one.

    Attributes:
        bag: bag directory or ``.mcap`` file.
        rate: playback speed factor (> 0): 2.0 plays twice as fast as recorded.
        loop: start again from the start offset at the end.
        clock_hz: publish /clock (the bag clock) at this rate (Hz); 0 = do not. Ignored when a
            played topic is /clock (the bag's own clock is then played, never a second one).
        topics: exact names of the topics to play (empty: all, unless ``regex``).
        regex: play the topics whose name matches this regular expression ('' = none).
        exclude_topics: exact names of topics not to play.
        exclude_regex: do not play topics matching this regular expression ('' = none).
        start_offset: start this long after the bag's first message (s, >= 0).
        remap: ``OLD:=NEW`` topic renames.
        start_paused: start paused; resume by the ``~/resume`` service or a space key press.
        wait_for_subscribers: before the first message, wait up to this long (s) for every
            publisher to have at least one matched subscriber; 0 = do not wait, inf = forever.
    """

    bag: str = default("bag.path")
    rate: float = default("play.rate")
    loop: bool = default("play.loop")
    clock_hz: float = default("play.clock")
    topics: tuple[str, ...] = default("play.topics")
    regex: str = default("play.regex")
    exclude_topics: tuple[str, ...] = default("play.exclude_topics")
    exclude_regex: str = default("play.exclude_regex")
    start_offset: float = default("play.start_offset")
    remap: tuple[str, ...] = default("play.remap")
    start_paused: bool = default("play.start_paused")
    wait_for_subscribers: float = default("play.wait_for_subscribers")

    def check(self) -> None:
        """Raise ParameterError (one line naming the parameter) when an option is of the
        wrong type, out of range or malformed (the schema's checks: params.PLAYER_PARAMETERS)."""
        options_from_parameters(self.parameters())

    def parameters(self) -> dict[str, Any]:
        """The node parameters (name -> value) that select these options.

        Empty lists are given as '' (a parameter override cannot carry an empty typed array).
        """
        return {
            "bag.path": self.bag,
            "play.rate": _float(self.rate),
            "play.loop": self.loop,
            "play.clock": _float(self.clock_hz),
            "play.topics": list(self.topics) or "",
            "play.regex": self.regex,
            "play.exclude_topics": list(self.exclude_topics) or "",
            "play.exclude_regex": self.exclude_regex,
            "play.start_offset": _float(self.start_offset),
            "play.remap": list(self.remap) or "",
            "play.start_paused": self.start_paused,
            "play.wait_for_subscribers": _float(self.wait_for_subscribers),
        }


def _float(value: Any) -> Any:
    """An int as a float (a double parameter); anything else unchanged, for the check."""
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def _strings(value: Any) -> Any:
    """A string-array parameter as a list: one string is a list of one ('' none), an empty
    array of any type is []; anything else unchanged, for the schema's check to refuse."""
    if isinstance(value, str):
        return [value] if value else []
    if hasattr(value, "__len__") and not isinstance(value, Mapping) and len(value) == 0:
        return []
    return list(value) if isinstance(value, list | tuple) else value


def options_from_parameters(values: Mapping[str, Any]) -> PlayOptions:
    """Validated PlayOptions from node parameter values (params.PLAYER_PARAMETERS; a value
    not given takes the schema's default).

    Raises:
        ParameterError: a value of the wrong type or out of range (one line naming it).
        BagError: a malformed remap.
    """
    v = {}
    for spec in PLAYER_PARAMETERS:
        value = values.get(spec.name, spec.default)
        v[spec.name] = check_value(spec, _strings(value) if spec.type == STRINGS else value)
    if not v["bag.path"]:
        raise ParameterError("bag.path", "is required: the bag to play")
    for name in ("play.regex", "play.exclude_regex"):
        _compile(name, v[name])
    options = PlayOptions(
        bag=v["bag.path"],
        rate=v["play.rate"],
        loop=v["play.loop"],
        clock_hz=v["play.clock"],
        topics=tuple(t for t in v["play.topics"] if t),
        regex=v["play.regex"],
        exclude_topics=tuple(t for t in v["play.exclude_topics"] if t),
        exclude_regex=v["play.exclude_regex"],
        start_offset=v["play.start_offset"],
        remap=tuple(r for r in v["play.remap"] if r),
        start_paused=v["play.start_paused"],
        wait_for_subscribers=v["play.wait_for_subscribers"],
    )
    parse_remaps(options.remap)
    return options


def _compile(name: str, pattern: str) -> re.Pattern[str] | None:
    """The compiled regular expression of parameter ``name`` (None for ''), or
    ParameterError naming it."""
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ParameterError(name, f"{pattern!r} is not a regular expression: {exc}") from None


def _absolute(name: str, what: str) -> str:
    full = name if name.startswith("/") else f"/{name}"
    if not _NAME.match(full):
        raise BagError(f"{what} {name!r} is not a valid topic name")
    return full


def parse_remaps(items: tuple[str, ...] | list[str]) -> dict[str, str]:
    """``OLD:=NEW`` items as {old: new} with absolute names.

    Raises:
        BagError: an item without ``:=``, an empty or invalid name, or one topic remapped twice.
    """
    out: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep or not old or not new:
            raise BagError(f"remap {item!r}: expected OLD:=NEW, e.g. /robot1/odom:=/r1/odom")
        old = _absolute(old, f"remap {item!r}: topic")
        new = _absolute(new, f"remap {item!r}: topic")
        if old in out and out[old] != new:
            raise BagError(f"remap {item!r}: {old} is already remapped to {out[old]}")
        out[old] = new
    return out


# ----------------------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class QosSpec:
    """The QoS a player's publisher offers, by rosbag2's policy names.

    Attributes:
        reliability: ``reliable`` or ``best_effort``.
        durability: ``volatile`` or ``transient_local``.
        history: ``keep_last`` or ``keep_all``.
        depth: queue depth for keep_last (messages).
    """

    reliability: str = "reliable"
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 1000


FALLBACK_QOS = QosSpec()
"""When the bag records no usable offered profile: reliable, volatile, keep last 1000."""

_RELIABILITY = {"reliable", "best_effort"}
_DURABILITY = {"volatile", "transient_local"}


def _policy(profile: Mapping[str, Any], key: str) -> str:
    value = profile.get(key)
    if isinstance(value, int) and not isinstance(value, bool):  # rosbag2 < v9 wrote enums
        names = {
            "reliability": {1: "reliable", 2: "best_effort"},
            "durability": {1: "transient_local", 2: "volatile"},
            "history": {1: "keep_last", 2: "keep_all"},
        }[key]
        return names.get(value, "")
    return str(value or "").lower()


def choose_qos(profiles: list[Mapping[str, Any]]) -> QosSpec:
    """The QoS to publish a topic with, from the profiles its recorded publishers offered.

    Reliability and durability are taken when every profile agrees on a known value
    (``system_default`` and mixed offers fall back); keep_all when any publisher kept all,
    else keep_last with the largest recorded depth (1000 when none is positive).
    """
    profiles = [p for p in profiles if isinstance(p, Mapping)]
    if not profiles:
        return FALLBACK_QOS
    rel = {_policy(p, "reliability") for p in profiles}
    dur = {_policy(p, "durability") for p in profiles}
    hist = {_policy(p, "history") for p in profiles}
    depths = [d for p in profiles if isinstance(d := p.get("depth"), int) and d > 0]
    return QosSpec(
        reliability=rel.pop() if len(rel) == 1 and rel <= _RELIABILITY else "reliable",
        durability=dur.pop() if len(dur) == 1 and dur <= _DURABILITY else "volatile",
        history="keep_all" if "keep_all" in hist else "keep_last",
        depth=max(depths) if depths else FALLBACK_QOS.depth,
    )


def _profile_list(value: Any) -> list[Mapping[str, Any]]:
    """offered_qos_profiles as a list: v9 writes a YAML sequence, older versions a string."""
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value) if value.strip() else []
        except yaml.YAMLError:
            return []
    return [p for p in value if isinstance(p, Mapping)] if isinstance(value, list) else []


def offered_qos_profiles(path: str | Path) -> dict[str, list[Mapping[str, Any]]]:
    """topic -> offered QoS profiles recorded in the bag ({} when it records none).

    A bag directory: metadata.yaml's ``offered_qos_profiles``; a single ``.mcap`` file: the
    channels' ``offered_qos_profiles`` metadata. Unreadable records give no profiles (the
    player then falls back, see FALLBACK_QOS); :func:`open_bag` reports broken bags.
    """
    path = Path(path)
    out: dict[str, list[Mapping[str, Any]]] = {}
    with suppress(Exception):  # any unreadable record (YAML, MCAP, keys): no profiles
        if path.is_dir():
            doc = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
            info = doc["rosbag2_bagfile_information"]
            for entry in info.get("topics_with_message_count") or []:
                meta = entry["topic_metadata"]
                out[meta["name"]] = _profile_list(meta.get("offered_qos_profiles"))
        else:
            from mcap.reader import make_reader

            with path.open("rb") as stream:
                summary = make_reader(stream).get_summary()
            for channel in summary.channels.values() if summary else ():
                profiles = _profile_list(channel.metadata.get("offered_qos_profiles", ""))
                out.setdefault(channel.topic, []).extend(profiles)
    return out


# ---------------------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class PlayedTopic:
    """One topic of the bag that is played.

    Attributes:
        source: its name in the bag.
        target: the name it is published under (after remapping).
        msgtype: message type, e.g. ``nav_msgs/msg/Odometry``.
        qos: the QoS it is published with.
        count: messages in the bag (all of them, before the start offset).
    """

    source: str
    target: str
    msgtype: str
    qos: QosSpec
    count: int


@dataclass(frozen=True)
class PlayPlan:
    """What a player publishes, decided from the bag and the options before anything starts.

    Attributes:
        options: the validated options.
        topics: the played topics, in the bag's (sorted) topic order.
        start_ns: bag time at which playback starts: first log time + start offset (ns).
        end_ns: last log time of the bag (ns).
        clock_hz: rate of the player's own /clock (Hz); 0 when none is published, also when
            the bag's /clock is played.
        warnings: one-line notes for the user (excluded topics that do not exist, ...).
    """

    options: PlayOptions
    topics: tuple[PlayedTopic, ...]
    start_ns: int
    end_ns: int
    clock_hz: float
    warnings: tuple[str, ...] = field(default=())

    def sources(self) -> dict[str, PlayedTopic]:
        """Source topic name -> its PlayedTopic."""
        return {t.source: t for t in self.topics}

    def messages(self, bag: Bag) -> Iterator[tuple[PlayedTopic, int, bytes]]:
        """Yield (topic, log time ns, serialized bytes) of every played message from start_ns.

        Raises:
            BagError: a record cannot be read.
        """
        played = self.sources()
        for topic, _, log_time, raw in bag.raw_messages(played):
            if log_time >= self.start_ns:
                yield played[topic], log_time, raw


def make_plan(bag: Bag, options: PlayOptions) -> PlayPlan:
    """Decide the played topics, names, QoS and start time.

    Raises:
        BagError: invalid options, a topic of ``topics`` or a remap source not in the bag,
            two played topics of different types under one name, a start offset past the
            bag's end, or nothing left to play.
    """
    options.check()
    remaps = parse_remaps(options.remap)
    # Service events are played only when named in ``topics`` (as ros2 bag play does).
    asked = {t: m for t, m in bag.services.items() if t in options.topics}
    available = dict(sorted({**bag.topics, **asked}.items()))
    missing = [t for t in options.topics if t not in available]
    if missing:
        raise BagError(
            f"{bag.path}: no topic {', '.join(missing)} in the bag "
            f"(it has {', '.join([*bag.topics, *bag.services]) or 'none'})"
        )
    warnings = [f"excluded topic {t} is not in the bag" for t in options.exclude_topics
                if t not in bag.topics]
    regex = _compile("play.regex", options.regex)
    exclude_regex = _compile("play.exclude_regex", options.exclude_regex)
    selected = set(options.topics)
    everything = not options.topics and regex is None
    profiles = offered_qos_profiles(bag.path)
    played: list[PlayedTopic] = []
    unasked = [t for t in bag.services if t not in asked]
    if unasked and not options.topics:
        warnings.append(f"service events not played (name them in topics to play them): "
                        f"{', '.join(unasked)}")
    for topic, msgtype in available.items():
        matched = regex is not None and bool(regex.search(topic))
        chosen = everything or topic in selected or matched
        excluded = topic in options.exclude_topics or (
            exclude_regex is not None and bool(exclude_regex.search(topic))
        )
        if chosen and not excluded:
            played.append(PlayedTopic(topic, remaps.get(topic, topic), msgtype,
                                      choose_qos(profiles.get(topic, [])),
                                      bag.message_counts.get(topic, 0)))
    unknown = [old for old in remaps if old not in available]
    if unknown:
        raise BagError(f"{bag.path}: remapped topic {', '.join(unknown)} is not in the bag")
    targets: dict[str, PlayedTopic] = {}
    for t in played:
        other = targets.setdefault(t.target, t)
        if other is not t and other.msgtype != t.msgtype:
            raise BagError(
                f"{t.source} ({t.msgtype}) and {other.source} ({other.msgtype}) would both be "
                f"published as {t.target}"
            )
    if bag.start_ns is None or bag.end_ns is None or not any(t.count for t in played):
        raise BagError(f"{bag.path}: no message to play (the bag or the selection is empty)")
    start_ns = bag.start_ns + round(options.start_offset * 1e9)
    if start_ns > bag.end_ns:
        length = (bag.end_ns - bag.start_ns) * 1e-9
        raise BagError(
            f"start offset {options.start_offset:g} s is past the bag's end ({length:g} s long)"
        )
    clock_hz = options.clock_hz
    if clock_hz > 0 and CLOCK_TOPIC in targets:
        warnings.append("the bag's own /clock is played; no second /clock is published")
        clock_hz = 0.0
    return PlayPlan(options, tuple(played), start_ns, bag.end_ns, clock_hz, tuple(warnings))


# -------------------------------------------------------------------------------------- clock


class PlaybackClock:
    """Bag time as a function of monotonic wall time, with pause, resume and seek.

    While running, ``bag_ns(wall) = anchor_bag + (wall - anchor_wall) * 1e9 * rate``; paused, it
    stays at the bag time of the pause. Wall times in s (``time.monotonic()``), bag times in
    int ns.
    """

    def __init__(self, rate: float, start_ns: int, wall: float, paused: bool = False) -> None:
        """Start at bag time ``start_ns`` at wall time ``wall`` (paused or running)."""
        if not rate > 0:
            raise ValueError("rate must be > 0")
        self.rate = rate
        self._anchor_bag = start_ns
        self._anchor_wall = wall
        self.paused = paused

    def bag_ns(self, wall: float) -> int:
        """The bag time (ns) at wall time ``wall`` (s)."""
        if self.paused:
            return self._anchor_bag
        return self._anchor_bag + round((wall - self._anchor_wall) * 1e9 * self.rate)

    def wall_at(self, bag_ns: int) -> float | None:
        """The wall time (s) at which the bag clock reaches ``bag_ns``; None while paused."""
        if self.paused:
            return None
        return self._anchor_wall + (bag_ns - self._anchor_bag) * 1e-9 / self.rate

    def pause(self, wall: float) -> bool:
        """Stop the bag clock at wall time ``wall``; False if it was already paused."""
        if self.paused:
            return False
        self._anchor_bag = self.bag_ns(wall)
        self._anchor_wall = wall
        self.paused = True
        return True

    def resume(self, wall: float) -> bool:
        """Run the bag clock again from where it stopped; False if it was running."""
        if not self.paused:
            return False
        self._anchor_wall = wall
        self.paused = False
        return True

    def seek(self, bag_ns: int, wall: float) -> None:
        """Jump to bag time ``bag_ns`` at wall time ``wall`` (keeps paused or running)."""
        self._anchor_bag = bag_ns
        self._anchor_wall = wall


# ----------------------------------------------------------------------------------- keyboard


class Keyboard:
    """Single key presses from a terminal on stdin (cbreak mode, restored on exit).

    Inactive (``read`` returns '') when stdin is not a terminal. Ctrl-C still sends SIGINT.
    """

    def __init__(self) -> None:
        self.active = False
        self._saved: Any = None
        self._fd = -1

    def __enter__(self) -> Keyboard:
        """Switch the terminal on stdin to cbreak mode, if stdin is one."""
        with suppress(Exception):  # stdin may be anything (closed, replaced): no keyboard
            if sys.stdin is not None and sys.stdin.isatty():
                import termios
                import tty

                self._fd = sys.stdin.fileno()
                self._saved = termios.tcgetattr(self._fd)
                tty.setcbreak(self._fd)
                self.active = True
        return self

    def read(self) -> str:
        """The keys pressed since the last call ('' when none), without blocking."""
        if not self.active:
            return ""
        import os

        keys = b""
        while select.select([self._fd], [], [], 0)[0]:
            chunk = os.read(self._fd, 64)
            if not chunk:
                self.active = False
                break
            keys += chunk
        return keys.decode(errors="replace")

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Restore the terminal."""
        if self._saved is not None:
            import termios

            with suppress(Exception):  # the terminal may be gone: nothing to restore
                termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None
        self.active = False
