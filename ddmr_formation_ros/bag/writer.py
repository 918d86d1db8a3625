"""Write rosbag2 MCAP bags as ``ros2 bag record -s mcap`` does on ROS 2 Jazzy.

The MCAP container is written by rosbags (``rosbags.rosbag2.Writer``, version 9, MCAP
storage). What rosbags 0.11 writes differently from Jazzy's rosbag2 is fixed here:

=========================  =================================  ==================================
item                       rosbags 0.11                       Jazzy rosbag2 (what we write)
=========================  =================================  ==================================
data file                  ``<dir>/<dir>.mcap``               ``<dir>/<dir>_0.mcap``
``ros_distro``             ``rosbags``                        ``jazzy``
channel metadata           ``offered_qos_profiles``           + ``topic_type_hash`` (RIHS01)
schema text                rosbags' normalized definitions    the installed ``.msg`` files with
                                                              comments, dependencies in Jazzy's
                                                              order (rosbags' text as fallback)
YAML key order             sorted                             rosbag2's order
statistics of empty bag    start 2**63-1 > end 0              start = end = 0
=========================  =================================  ==================================

Unchanged because they already agree with Jazzy: MCAP profile ``ros2``, schema encoding
``ros2msg``, message encoding ``cdr``, uncompressed chunks without CRC, the ``rosbag2``
metadata record with ``serialized_metadata``, statistics, chunk and summary indexes, v9 QoS
(names such as ``keep_last``; a YAML string in the channel, a YAML sequence in
metadata.yaml), and the RIHS01 hashes (checked equal to the installed ``.json`` type
descriptions).
"""

from __future__ import annotations

import os
import re
import struct
import sys
from collections.abc import Mapping
from contextlib import suppress
from functools import cache
from io import BytesIO
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar, Protocol

import yaml
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from ddmr_formation_ros.bag.errors import BagError

ROS_DISTRO = "jazzy"
"""Distribution recorded in the bag metadata."""

BAG_VERSION = 9
"""rosbag2 metadata version written by Jazzy."""

__all__ = [
    "BAG_VERSION",
    "ROS_DISTRO",
    "BagWriter",
    "message_definition",
    "qos_yaml",
    "type_hash",
]


# ----------------------------------------------------------------------- types and definitions


@cache
def _typestore() -> Typestore:
    """Return the rosbags type store of ROS 2 Jazzy (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
"""rosbag2's regex for the field types of a .msg file (local_message_definition_source.cpp)."""

_PRIMITIVES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16"}
    | {"int32", "uint32", "int64", "uint64", "string"}
)
_DELIMITER = "=" * 80 + "\n"


def _share_dir(package: str) -> Path | None:
    """Return the share directory of ``package`` (ament index, then this prefix), or None."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # not found, or no ament index on this system
        candidate = Path(sys.prefix) / "share" / package
        return candidate if candidate.is_dir() else None


def _msg_file(type_name: str) -> tuple[str, str]:
    """Return the text of the .msg file of ``type_name`` and its package.

    ``type_name`` is ``pkg/Name`` or ``pkg/msg/Name``.

    Raises:
        FileNotFoundError: the file is not installed.
    """
    parts = type_name.split("/")
    if len(parts) == 2:
        package, namespace, name = parts[0], "msg", parts[1]
    elif len(parts) == 3:
        package, namespace, name = parts
    else:
        raise FileNotFoundError(type_name)
    share = _share_dir(package)
    if share is None:
        raise FileNotFoundError(type_name)
    return (share / namespace / f"{name}.msg").read_text(encoding="utf-8"), package


def _dependencies(text: str, package: str) -> list[str]:
    """Return the non-primitive field types of a .msg text, sorted as rosbag2's std::set."""
    found: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


def _jazzy_definition(msgtype: str) -> str:
    """Concatenate the installed .msg files as rosbag2's LocalMessageDefinitionSource does.

    Raises:
        FileNotFoundError: a definition is not installed.
    """
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise FileNotFoundError(f"recursion too deep resolving {msgtype}")
        text, package = _msg_file(type_name)
        result = text
        for dependency in _dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                result += f"\n{_DELIMITER}MSG: {dependency}\n" + append(dependency, depth - 1)
        return result

    return append(msgtype, 50)


@cache
def message_definition(msgtype: str) -> str:
    """Return the full ``ros2msg`` definition of ``msgtype`` with every dependency.

    The text Jazzy's recorder stores (the installed .msg files, ``MSG:`` sections); when the
    .msg files are not installed, rosbags' equivalent text for Jazzy.

    Raises:
        BagError: ``msgtype`` is unknown.
    """
    try:
        return _jazzy_definition(msgtype)
    except (FileNotFoundError, OSError):
        pass
    try:
        text, _ = _typestore().generate_msgdef(msgtype, ros_version=2)
    except Exception as err:
        raise BagError(f"unknown message type {msgtype!r}: {err}") from None
    return text


@cache
def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type description hash of ``msgtype`` (as Jazzy computes it).

    Raises:
        BagError: ``msgtype`` is unknown.
    """
    try:
        return _typestore().hash_rihs01(msgtype)
    except Exception as err:
        raise BagError(f"unknown message type {msgtype!r}: {err}") from None


# ------------------------------------------------------------------------------------- QoS


class _Duration(Protocol):
    """What rclpy's Duration offers."""

    nanoseconds: int


class QoSLike(Protocol):
    """The part of ``rclpy.qos.QoSProfile`` that :func:`qos_yaml` reads."""

    history: Any
    depth: int
    reliability: Any
    durability: Any
    deadline: _Duration
    lifespan: _Duration
    liveliness: Any
    liveliness_lease_duration: _Duration
    avoid_ros_namespace_conventions: bool


_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE as rosbag2 writes it

_SYSTEM_DEFAULTS = {
    "history": "keep_last",
    "reliability": "reliable",
    "durability": "volatile",
    "liveliness": "automatic",
}
"""What a DDS writer uses, and the graph reports, for a ``system_default`` policy."""


def _duration(value: _Duration) -> dict[str, int]:
    """Return a QoS duration as rosbag2's {sec, nsec}; unspecified (0) is reported infinite."""
    ns = int(value.nanoseconds)
    if ns <= 0 or ns >= 9223372036854775807:
        return dict(_INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _policy(kind: str, policy: Any) -> str:
    """Return rosbag2's lower-case name of an rclpy QoS policy (``keep_last``, ``reliable``)."""
    name = str(getattr(policy, "name", policy)).lower()
    return _SYSTEM_DEFAULTS[kind] if name == "system_default" else name


def qos_yaml(*profiles: QoSLike) -> str:
    """Return the ``offered_qos_profiles`` YAML string of rclpy QoS profiles, as Jazzy writes it.

    Policies by name (``keep_last``, ``reliable``, ``volatile``, ``automatic``, ...), durations
    as {sec, nsec}, keys in rosbag2's order. ``system_default`` policies and unspecified (zero)
    durations are written as the graph reports the publisher: keep_last, reliable, volatile,
    automatic, infinite. Without profiles: ``'[]'``.
    """
    items = [
        {
            "history": _policy("history", p.history),
            "depth": int(p.depth),
            "reliability": _policy("reliability", p.reliability),
            "durability": _policy("durability", p.durability),
            "deadline": _duration(p.deadline),
            "lifespan": _duration(p.lifespan),
            "liveliness": _policy("liveliness", p.liveliness),
            "liveliness_lease_duration": _duration(p.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(p.avoid_ros_namespace_conventions),
        }
        for p in profiles
    ]
    return _dump_yaml(items).strip()


def _parse_qos(topic: str, text: str | None) -> list[Qos]:
    """Parse an ``offered_qos_profiles`` YAML string (v8 numbers or v9 names) into Qos.

    Raises:
        BagError: the string is not a list of QoS profiles.
    """
    if text is None or not text.strip():
        return []
    try:
        loaded = yaml.safe_load(text)
        if loaded is None:
            return []
        if not isinstance(loaded, list):
            raise TypeError("not a YAML list")
        return parse_qos(loaded)
    except Exception as err:
        raise BagError(
            f"{topic}: offered_qos_profiles is not a list of QoS profiles "
            f"({type(err).__name__}: {err})"
        ) from None


def _qos_text(qos: list[Qos]) -> str:
    """Return the channel's ``offered_qos_profiles`` string (serialize_rclcpp_qos_vector)."""
    return _dump_yaml(dump_qos_v9(qos)).strip()


# ------------------------------------------------------------------------------------- YAML


class _RosbagDumper(yaml.SafeDumper):
    """PyYAML dumper that looks like yaml-cpp: indented sequences, ``~`` for null."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        """Indent block sequences under their key, as yaml-cpp does."""
        super().increase_indent(flow, False)


_RosbagDumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~")
)


def _dump_yaml(data: object) -> str:
    """Dump ``data`` in insertion order, block style, yaml-cpp-like."""
    return yaml.dump(
        data,
        Dumper=_RosbagDumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
        width=1 << 20,
    )


# -------------------------------------------------------------------- rosbags, Jazzy-adjusted


_MESSAGE_RECORD = struct.Struct("<BQHIQQ").pack
"""MCAP Message record head: opcode, length, channel id, sequence, log time, publish time."""

_CHUNK_SIZE = 1 << 20
"""Close a chunk once it holds more than this many bytes (rosbags' threshold)."""


class _JazzyMcapStorage(McapWriter):
    """rosbags' MCAP storage writer with Jazzy's file name, channel metadata and statistics."""

    serialized_metadata: str | None = None
    """Set by :class:`_JazzyWriter` before close: the ``rosbag2`` metadata record's text."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        """Open ``<path>/<name>_0.mcap`` (rosbags opens ``<name>.mcap``; its fd follows)."""
        super().__init__(path, compression)
        final = path / f"{path.name}_0.mcap"
        self.path.rename(final)
        self.path = final

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Add the channel with ``offered_qos_profiles`` and ``topic_type_hash`` metadata."""
        del offered_qos_profiles  # rosbags' text has sorted keys; write rosbag2's order
        ext = connection.ext
        qos = list(getattr(ext, "offered_qos_profiles", []))
        metadata = BytesIO()
        write_string(metadata, "offered_qos_profiles")
        write_string(metadata, _qos_text(qos))
        write_string(metadata, "topic_type_hash")
        write_string(metadata, connection.digest)
        channel = Channel(
            connection.id,
            connection.msgtype,
            connection.topic,
            getattr(ext, "serialization_format", "cdr"),
            metadata.getvalue(),
        )
        self.channels.append(channel)
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, channel, self.schemas)

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Append one Message record to the pending chunk; the same bytes as rosbags writes.

        rosbags builds each record through a BytesIO and five int.to_bytes calls; one
        struct.pack does the same in a fraction of the time. Sequence 0, publish time = log
        time, as rosbags writes them.
        """
        chunk = self.chunk
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        if timestamp < self.message_start_time:
            self.message_start_time = timestamp
        if timestamp > self.message_end_time:
            self.message_end_time = timestamp
        channel_id = connection.id
        self.channel_stats[channel_id] += 1
        bio = chunk.bio
        offset = bio.tell()
        chunk.msgs[channel_id].append((timestamp, offset))
        bio.write(_MESSAGE_RECORD(0x05, 22 + len(data), channel_id, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > _CHUNK_SIZE:
            self.close_chunk()

    def close(self, version: int, metadata: str) -> None:
        """Finish the file; the metadata record gets Jazzy's text; empty bags get start 0."""
        if not any(self.channel_stats.values()):
            self.message_start_time = 0
            self.chunk.message_start_time = 0
        text = self.serialized_metadata if self.serialized_metadata is not None else metadata
        super().close(version, text)


class _JazzyWriter(Writer):
    """rosbags' rosbag2 writer using :class:`_JazzyMcapStorage` and Jazzy's metadata.yaml."""

    STORAGE_PLUGINS: ClassVar[Mapping[StoragePlugin, type[Any]]] = {
        **Writer.STORAGE_PLUGINS,
        StoragePlugin.MCAP: _JazzyMcapStorage,
    }

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message; the caller (BagWriter) guarantees ``connection`` is this bag's.

        rosbags' version also looks the connection up in a list on every call.
        """
        storage = self.storage
        assert storage is not None
        storage.write(connection, timestamp, data)
        self.counts[connection.id] += 1
        if timestamp < self.min_timestamp:
            self.min_timestamp = timestamp
        if timestamp > self.max_timestamp:
            self.max_timestamp = timestamp

    def _metadata(self, file_name: str) -> dict[str, object]:
        """Return the bag metadata as rosbag2's YAML encoder orders it (BagMetadata)."""
        count = sum(self.counts.values())
        start = self.min_timestamp if count else 2**63 - 1
        duration = max(0, self.max_timestamp - self.min_timestamp) if count else 0
        return {
            "version": self.version,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": c.topic,
                        "type": c.msgtype,
                        "serialization_format": getattr(c.ext, "serialization_format", "cdr"),
                        "offered_qos_profiles": dump_qos_v9(
                            list(getattr(c.ext, "offered_qos_profiles", []))
                        ),
                        "type_description_hash": c.digest,
                    },
                    "message_count": self.counts[c.id],
                }
                for c in self.connections
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Finish the MCAP file and write metadata.yaml (atomically) as Jazzy does."""
        storage = self.storage
        assert isinstance(storage, _JazzyMcapStorage)
        metadata = self._metadata(storage.path.name)
        storage.serialized_metadata = _dump_yaml(metadata).rstrip("\n")
        super().close()  # writes rosbags' metadata.yaml, replaced right below
        tmp = self.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(_dump_yaml({"rosbag2_bagfile_information": metadata}), "utf-8")
        tmp.replace(self.metapath)


# ------------------------------------------------------------------------------- BagWriter


def _check_target(path: Path) -> None:
    """Refuse an existing file or non-empty directory; remove an empty one (creating nothing).

    Raises:
        BagError: ``path`` exists and is not an empty directory.
    """
    if path.is_dir():
        try:
            next(path.iterdir())
        except StopIteration:
            path.rmdir()  # rosbags creates the directory itself
            return
        raise BagError(f"{path}: directory exists and is not empty; choose a new bag path")
    if path.exists() or path.is_symlink():
        raise BagError(f"{path}: exists and is not a directory; choose a new bag path")


class BagWriter:
    """A rosbag2 bag (metadata.yaml + ``<name>_0.mcap``) as Jazzy's ``ros2 bag record`` writes.

    Usage::

        with BagWriter("runs/circle") as bag:
            odom = bag.add_topic("/robot1/odom", "nav_msgs/msg/Odometry", qos)
            bag.write(odom, stamp_ns, serialize_message(msg))

    The bag is opened on construction. ``close()`` (also run when the ``with`` block raises)
    finishes the MCAP summary and writes metadata.yaml, so the bag stays readable. Not
    thread-safe: call it from one thread.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        """Create the bag directory ``path`` and its MCAP file.

        Raises:
            BagError: ``path`` exists and is not an empty directory (nothing is created), or
                it cannot be created.
        """
        self.path = Path(path)
        _check_target(self.path)
        self._writer = _JazzyWriter(
            self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP
        )
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f"{self.path}: cannot create bag: {err}") from None
        self._connections: list[Connection] = []
        self._handles: dict[str, int] = {}
        self._write = self._writer.write
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        """Path of the MCAP data file, ``<path>/<name>_0.mcap``."""
        return self.path / f"{self.path.name}_0.mcap"

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of every added topic, in order of addition."""
        return {c.topic: c.msgtype for c in self._connections}

    @property
    def message_count(self) -> int:
        """Number of messages written so far."""
        return sum(self._writer.counts.values())

    def add_topic(self, topic: str, msgtype: str, qos: str | None = None) -> int:
        """Register ``topic`` of ``msgtype`` (e.g. ``'nav_msgs/msg/Odometry'``); return a handle.

        Args:
            topic: absolute topic name, e.g. ``/robot1/odom``.
            msgtype: ROS 2 type name ``pkg/msg/Name``.
            qos: the publisher's ``offered_qos_profiles`` as a YAML string (see
                :func:`qos_yaml`); None or empty for none.

        Raises:
            BagError: the bag is closed, the topic exists already, the type is unknown or the
                QoS text is not a list of profiles.
        """
        if self._closed:
            raise BagError(f"{self.path}: bag is closed")
        if topic in self._handles:
            raise BagError(f"{self.path}: topic {topic} added twice")
        profiles = _parse_qos(topic, qos)
        definition = message_definition(msgtype)
        digest = type_hash(msgtype)
        try:
            connection = self._writer.add_connection(
                topic, msgtype, msgdef=definition, rihs01=digest, offered_qos_profiles=profiles
            )
        except WriterError as err:
            raise BagError(f"{self.path}: cannot add {topic}: {err}") from None
        handle = len(self._connections)
        self._connections.append(connection)
        self._handles[topic] = handle
        return handle

    def handle(self, topic: str) -> int:
        """Return the handle of an added topic.

        Raises:
            BagError: the topic was not added.
        """
        try:
            return self._handles[topic]
        except KeyError:
            raise BagError(f"{self.path}: topic {topic} was not added") from None

    def write(self, handle: int, log_time_ns: int, data: bytes) -> None:
        """Write one serialized CDR message, unchanged, with log time ``log_time_ns`` (int ns).

        Raises:
            BagError: unknown handle or the bag is closed.
        """
        try:
            connection = self._connections[handle]
        except (IndexError, TypeError):
            raise BagError(f"{self.path}: unknown topic handle {handle!r}") from None
        if self._closed:
            raise BagError(f"{self.path}: bag is closed")
        self._write(connection, log_time_ns, data)

    def close(self) -> None:
        """Finish the MCAP file and write metadata.yaml; later calls do nothing.

        Raises:
            BagError: the files cannot be written.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except (WriterError, OSError) as err:
            raise BagError(f"{self.path}: cannot finish bag: {err}") from None

    def __enter__(self) -> BagWriter:
        """Return the open writer."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the bag, also when the block raised (the exception then propagates)."""
        if exc_type is None:
            self.close()
            return
        with suppress(BagError):  # the block's own exception is the one to report
            self.close()
