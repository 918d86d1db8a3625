"""What a bag holds, as ``ros2 bag info`` shows it, without reading its messages.

A bag directory is described by its metadata.yaml (as rosbag2 does); each data file's MCAP
summary is opened too, so that a truncated file is reported instead of described. A single
``.mcap`` file is described by its MCAP summary (statistics, channels, schemas) and its
``rosbag2`` metadata record (distribution, version) where it has one.
"""

from __future__ import annotations

import datetime
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import check_path, read_metadata

__all__ = ["BagInfo", "FileInfo", "TopicInfo", "bag_info", "format_info", "format_size"]

_NS = 1_000_000_000
_REINDEX_HINT = "`ddmr-formation reindex` may recover it"


@dataclass(frozen=True)
class FileInfo:
    """One data file: name (relative to the bag directory) and size (bytes)."""

    name: str
    size: int


@dataclass(frozen=True)
class TopicInfo:
    """One topic: name, message type, number of messages, serialization format."""

    name: str
    type: str
    count: int
    serialization_format: str


@dataclass(frozen=True)
class BagInfo:
    """The description of a bag.

    Attributes:
        path: the bag directory or ``.mcap`` file.
        files: its data files.
        storage_identifier: ``mcap``.
        ros_distro: the distribution that wrote it ('' if unknown).
        version: rosbag2 metadata version (None if unknown).
        start_ns: log time of the first message (int ns since the epoch, or sim time).
        duration_ns: last minus first log time (int ns).
        message_count: number of messages.
        topics: every topic, in the order of the metadata.
    """

    path: Path
    files: tuple[FileInfo, ...]
    storage_identifier: str
    ros_distro: str
    version: int | None
    start_ns: int
    duration_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]

    @property
    def size(self) -> int:
        """Total size of the data files (bytes)."""
        return sum(f.size for f in self.files)

    @property
    def end_ns(self) -> int:
        """Log time of the last message (int ns)."""
        return self.start_ns + self.duration_ns

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict with the same content as :func:`format_info`."""

        def when(ns: int) -> dict[str, Any]:
            return {"ns": ns, "s": ns / _NS, "iso": _iso(ns)}

        return {
            "path": str(self.path),
            "files": [{"name": f.name, "size": f.size} for f in self.files],
            "size": self.size,
            "storage_identifier": self.storage_identifier,
            "ros_distro": self.ros_distro,
            "version": self.version,
            "duration": {"ns": self.duration_ns, "s": self.duration_ns / _NS},
            "start": when(self.start_ns),
            "end": when(self.end_ns),
            "message_count": self.message_count,
            "topics": [
                {"name": t.name, "type": t.type, "count": t.count,
                 "serialization_format": t.serialization_format}
                for t in self.topics
            ],
        }


def _seconds(ns: int) -> str:
    """Integer ns as exact decimal seconds, e.g. 188500000000 -> '188.500000000'."""
    sign = "-" if ns < 0 else ""
    whole, frac = divmod(abs(ns), _NS)
    return f"{sign}{whole}.{frac:09d}"


def _datetime(ns: int) -> datetime.datetime:
    """UTC date-time of ns since the epoch (to the microsecond)."""
    epoch = datetime.datetime(1970, 1, 1, tzinfo=datetime.UTC)
    return epoch + datetime.timedelta(microseconds=ns // 1000)


def _iso(ns: int) -> str:
    """ISO 8601 UTC with nanoseconds, e.g. '1970-01-01T00:03:08.500000000Z'."""
    try:
        return _datetime(ns).strftime("%Y-%m-%dT%H:%M:%S.") + f"{ns % _NS:09d}Z"
    except OverflowError:
        return ""


def _human(ns: int) -> str:
    """ros2 bag info's date-time, in UTC: 'Jan  1 1970 00:03:08.500000000 UTC'."""
    try:
        d = _datetime(ns)
    except OverflowError:
        return "(out of range)"
    return f"{d.strftime('%b')} {d.day:2d} {d.year} {d.strftime('%H:%M:%S')}.{ns % _NS:09d} UTC"


def format_size(size: int) -> str:
    """Bytes as ros2 bag info prints them: '135.4 MiB'."""
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024.0 or unit == "GiB":
            return f"{size} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024.0
    raise AssertionError("unreachable")


def format_info(info: BagInfo) -> str:
    """The ``ros2 bag info`` layout (one line per file and per topic), times in UTC."""
    pad = " " * 19
    lines = []
    for i, f in enumerate(info.files):
        lines.append(f"{'Files:' if i == 0 else '':<19}{f.name} ({format_size(f.size)})")
    lines += [
        f"{'Bag size:':<19}{format_size(info.size)}",
        f"{'Storage id:':<19}{info.storage_identifier}",
        f"{'ROS Distro:':<19}{info.ros_distro or 'unknown'}",
        f"{'Duration:':<19}{_seconds(info.duration_ns)}s",
        f"{'Start:':<19}{_human(info.start_ns)} ({_seconds(info.start_ns)})",
        f"{'End:':<19}{_human(info.end_ns)} ({_seconds(info.end_ns)})",
        f"{'Messages:':<19}{info.message_count}",
    ]
    for i, t in enumerate(info.topics):
        head = "Topic information: " if i == 0 else pad
        lines.append(f"{head}Topic: {t.name} | Type: {t.type} | Count: {t.count} | "
                     f"Serialization Format: {t.serialization_format}")
    if not info.topics:
        lines.append("Topic information: ")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- reading


def _summary(path: Path) -> Any:
    """The MCAP summary of ``path`` (None if the file has none).

    Raises:
        BagError: not an MCAP file, or truncated (no footer).
    """
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader

    try:
        with open(path, "rb") as f:
            return SeekingReader(f).get_summary()
    except (McapError, struct.error, ValueError, EOFError, OSError, StopIteration) as err:
        first = (str(err).splitlines() or [type(err).__name__])[0]
        raise BagError(f"{path}: MCAP data truncated or damaged ({first}); {_REINDEX_HINT}"
                       ) from None


def _rosbag2_record(path: Path) -> dict[str, Any]:
    """The ``rosbag2`` metadata record's bag information, {} if there is none."""
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader

    try:
        with open(path, "rb") as f:
            for record in SeekingReader(f).iter_metadata():
                if record.name == "rosbag2":
                    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
                    doc = yaml.load(record.metadata.get("serialized_metadata", ""), Loader=loader)
                    if not isinstance(doc, dict):
                        return {}
                    # rosbag2 stores the bag information itself, without metadata.yaml's key
                    info = doc.get("rosbag2_bagfile_information", doc)
                    return info if isinstance(info, dict) else {}
    except (McapError, struct.error, ValueError, EOFError, OSError, yaml.YAMLError):
        return {}
    return {}


def _directory_info(path: Path) -> BagInfo:
    meta = read_metadata(path)
    files = []
    for name in meta["relative_file_paths"]:
        data = path / Path(str(name)).name
        _summary(data)  # a truncated file is an error, not a description
        files.append(FileInfo(data.name, data.stat().st_size))
    topics = []
    for entry in meta.get("topics_with_message_count") or []:
        topic = entry.get("topic_metadata") or {}
        topics.append(TopicInfo(str(topic.get("name", "")), str(topic.get("type", "")),
                                int(entry.get("message_count", 0)),
                                str(topic.get("serialization_format", ""))))

    def ns(key: str, field: str) -> int:
        value = meta.get(key)
        return int(value.get(field, 0)) if isinstance(value, dict) else 0

    return BagInfo(
        path=path,
        files=tuple(files),
        storage_identifier=str(meta["storage_identifier"]),
        ros_distro=str(meta.get("ros_distro") or ""),
        version=int(meta["version"]),
        start_ns=ns("starting_time", "nanoseconds_since_epoch"),
        duration_ns=ns("duration", "nanoseconds"),
        message_count=int(meta.get("message_count", sum(t.count for t in topics))),
        topics=tuple(topics),
    )


def _file_info(path: Path) -> BagInfo:
    summary = _summary(path)
    if summary is None or summary.statistics is None:
        raise BagError(f"{path}: MCAP file has no summary statistics; {_REINDEX_HINT}")
    stats = summary.statistics
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    encodings: dict[str, str] = {}
    for cid, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        types.setdefault(channel.topic, schema.name if schema is not None else "")
        encodings.setdefault(channel.topic, channel.message_encoding)
        counts[channel.topic] = counts.get(channel.topic, 0) + stats.channel_message_counts.get(
            cid, 0)
    record = _rosbag2_record(path)
    version = record.get("version")
    empty = stats.message_count == 0
    return BagInfo(
        path=path,
        files=(FileInfo(path.name, path.stat().st_size),),
        storage_identifier="mcap",
        ros_distro=str(record.get("ros_distro") or ""),
        version=version if isinstance(version, int) else None,
        start_ns=0 if empty else stats.message_start_time,
        duration_ns=0 if empty else stats.message_end_time - stats.message_start_time,
        message_count=stats.message_count,
        topics=tuple(TopicInfo(t, types[t], counts[t], encodings[t]) for t in counts),
    )


def bag_info(path: str | Path) -> BagInfo:
    """Describe the bag directory or ``.mcap`` file at ``path`` without reading messages.

    Raises:
        BagError: one line saying why ``path`` is not a readable bag (as :func:`open_bag`).
    """
    bag_path = Path(path)
    check_path(bag_path)
    return _file_info(bag_path) if bag_path.is_file() else _directory_info(bag_path)
