"""rosbag2's ``offered_qos_profiles``, read and written in this one place, as QosSpec.

:class:`QosSpec` is the package's one form of a QoS profile (the graph's topics in
:mod:`ddmr_formation_ros.protocol`, what a bag records, what the player offers); it is
defined here, beside its YAML, so that reading a bag does not import the graph's numerics.

A bag holds each topic's offered profiles twice: in its MCAP channel's metadata as a YAML
string, and in metadata.yaml as a YAML sequence (version 9; older versions wrote a string,
with policies as numbers). Both are read into :class:`QosSpec`
(:func:`parse_profiles`) and written from it (:func:`profiles_text`,
:func:`profile_entries`), keys in rosbag2's order, policies by name (``keep_last``,
``reliable``, ...), durations as {sec, nsec}. A profile read from a bag is written back as it
was; :func:`qos_yaml` is what a publisher offers, as the graph reports it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import yaml

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.metadata import dump_yaml

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

__all__ = [
    "INFINITE", "QosDuration", "QosSpec", "offered", "parse_profiles", "profile_entries",
    "profiles_text", "qos_yaml",
]


class QosDuration(NamedTuple):
    """A QoS duration as rosbag2 writes it: whole seconds and nanoseconds."""

    sec: int
    nsec: int


INFINITE = QosDuration(9223372036, 854775807)
"""RMW_DURATION_INFINITE as rosbag2 writes it (also what an unspecified duration reports)."""


@dataclass(frozen=True, slots=True)
class QosSpec:
    """A QoS profile without rclpy, the one form of QoS in the package: the policies by
    rosbag2's lower-case names (``keep_last``, ``reliable``, ``transient_local``, ...).

    Defaults as ``rclpy.qos.QoSProfile(depth=...)``: keep last, reliable, volatile,
    liveliness the system's, durations unspecified (:data:`INFINITE`). The graph's topics
    (``protocol.LOCKSTEP``, ...), the profiles a bag records (read and written here) and what
    the player offers are all QosSpec; :func:`ddmr_formation_ros.protocol.ros_profile` turns
    one into an rclpy ``QoSProfile`` for the nodes.

    Attributes:
        depth: queue depth for keep_last (messages).
        deadline, lifespan, liveliness_lease_duration: {sec, nsec}; :data:`INFINITE` when
            unspecified.
    """

    depth: int
    history: str = "keep_last"
    reliability: str = "reliable"
    durability: str = "volatile"
    liveliness: str = "system_default"
    deadline: QosDuration = INFINITE
    lifespan: QosDuration = INFINITE
    liveliness_lease_duration: QosDuration = INFINITE
    avoid_ros_namespace_conventions: bool = False


_NAMES = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown",
                   "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_node", "manual_by_topic",
                   "unknown", "best_available"),
}
"""Each policy's names by rmw's number (what rosbag2 before version 9 wrote)."""

_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")

_SYSTEM_DEFAULTS = {
    "history": "keep_last",
    "reliability": "reliable",
    "durability": "volatile",
    "liveliness": "automatic",
}
"""What a DDS writer uses, and the graph reports, for a ``system_default`` policy."""


# ------------------------------------------------------------------------------ reading


def _policy(item: Mapping[str, Any], key: str) -> str:
    """A policy of a recorded profile by name (a number or a name); ``unknown`` if neither."""
    names = _NAMES[key]
    if key not in item:
        return "unknown"
    value = item[key]
    if isinstance(value, int):
        return names[value] if 0 <= value < len(names) else "unknown"
    if not isinstance(value, str):
        raise TypeError(f"{key} is {value!r}, not a name")
    return value.lower() if value.lower() in names else "unknown"


def _profile(item: object) -> QosSpec:
    """One recorded profile (KeyError, TypeError when it is not one)."""
    if not isinstance(item, Mapping):
        raise TypeError(f"a profile is {item!r}, not a map")
    durations = {k: QosDuration(item[k]["sec"], item[k]["nsec"]) for k in _DURATIONS}
    return QosSpec(
        depth=item["depth"],
        history=_policy(item, "history"),
        reliability=_policy(item, "reliability"),
        durability=_policy(item, "durability"),
        liveliness=_policy(item, "liveliness"),
        avoid_ros_namespace_conventions=item["avoid_ros_namespace_conventions"],
        **durations,
    )


def parse_profiles(topic: str, value: str | Sequence[object] | None) -> list[QosSpec]:
    """The profiles of ``offered_qos_profiles``: a YAML string (the channel's, metadata.yaml
    before version 9) or a sequence (metadata.yaml version 9); None or blank for none.

    Raises:
        BagError: it is not a list of QoS profiles (one line naming ``topic``).
    """
    try:
        if value is None or isinstance(value, str):
            if value is None or not value.strip():
                return []
            value = yaml.safe_load(value)
            if value is None:
                return []
        if not isinstance(value, list):
            raise TypeError("not a YAML list")
        return [_profile(item) for item in value]
    except Exception as err:  # a malformed profile raises KeyError, TypeError, YAMLError, ...
        raise BagError(
            f"{topic}: offered_qos_profiles is not a list of QoS profiles "
            f"({type(err).__name__}: {err})"
        ) from None


# ------------------------------------------------------------------------------ writing


def profile_entries(profiles: Sequence[QosSpec]) -> list[dict[str, object]]:
    """The profiles as metadata.yaml (version 9) lists them, keys in rosbag2's order."""
    return [
        {
            "history": p.history,
            "depth": p.depth,
            "reliability": p.reliability,
            "durability": p.durability,
            "deadline": {"sec": p.deadline.sec, "nsec": p.deadline.nsec},
            "lifespan": {"sec": p.lifespan.sec, "nsec": p.lifespan.nsec},
            "liveliness": p.liveliness,
            "liveliness_lease_duration": {
                "sec": p.liveliness_lease_duration.sec,
                "nsec": p.liveliness_lease_duration.nsec,
            },
            "avoid_ros_namespace_conventions": p.avoid_ros_namespace_conventions,
        }
        for p in profiles
    ]


def profiles_text(profiles: Sequence[QosSpec]) -> str:
    """The channel's ``offered_qos_profiles`` string (rosbag2's serialize_rclcpp_qos_vector);
    ``'[]'`` for none."""
    return dump_yaml(profile_entries(profiles)).strip()


def _offered_duration(value: Any) -> QosDuration:
    """A duration (rclpy's Duration, or a QosDuration) as offered: unspecified (0) and
    beyond RMW's infinity are reported infinite."""
    if isinstance(value, QosDuration):
        ns = value.sec * 1_000_000_000 + value.nsec
    else:
        ns = int(value.nanoseconds)
    if ns <= 0 or ns >= 9223372036854775807:
        return INFINITE
    return QosDuration(ns // 1_000_000_000, ns % 1_000_000_000)


def _offered_policy(kind: str, policy: Any) -> str:
    """A policy (rclpy's enum, or a name) by rosbag2's name; system_default as reported."""
    name = str(getattr(policy, "name", policy)).lower()
    return _SYSTEM_DEFAULTS[kind] if name == "system_default" else name


def offered(profile: QosSpec | QoSProfile) -> QosSpec:
    """What a publisher with ``profile`` (a QosSpec or an rclpy ``QoSProfile``) offers, as
    the graph reports it: ``system_default`` policies as keep_last, reliable, volatile,
    automatic; unspecified (zero) durations infinite."""
    return QosSpec(
        depth=int(profile.depth),
        history=_offered_policy("history", profile.history),
        reliability=_offered_policy("reliability", profile.reliability),
        durability=_offered_policy("durability", profile.durability),
        liveliness=_offered_policy("liveliness", profile.liveliness),
        deadline=_offered_duration(profile.deadline),
        lifespan=_offered_duration(profile.lifespan),
        liveliness_lease_duration=_offered_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def qos_yaml(*profiles: QosSpec | QoSProfile) -> str:
    """The ``offered_qos_profiles`` string of publishers with ``profiles`` (QosSpec or rclpy
    profiles), as Jazzy's recorder writes it (see :func:`offered`). Without profiles:
    ``'[]'``."""
    return profiles_text([offered(p) for p in profiles])
