"""What a bag holds, as ``ros2 bag info`` shows it, without reading its messages.

A bag directory is described by its metadata.yaml (as rosbag2 does, any version 1 to 9); each
data file is checked too, so that a truncated file is reported instead of described. A single
``.mcap`` file, or a directory without metadata.yaml, is described by its MCAP summary
(statistics, channels, schemas; without statistics, by reading its records, as rosbag2 falls
back to) and its ``rosbag2`` metadata record (distribution, version) where it has one.
Service event topics are listed apart, as ``ros2 bag info`` lists services.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ddmr_formation_ros.bag.source import (
    ChannelInfo,
    FileScan,
    bag_files,
    is_service_event,
    scan_file,
    service_name,
)

__all__ = ["BagInfo", "FileInfo", "TopicInfo", "bag_info", "format_info", "format_size"]

_NS = 1_000_000_000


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
        message_count: number of messages (service events too).
        topics: every topic, in the order of the metadata (service events apart).
        services: the service event topics, as rosbag2 lists them apart.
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
    services: tuple[TopicInfo, ...] = ()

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
            "services": [
                {"name": name, "type": kind, "event_count": t.count,
                 "serialization_format": t.serialization_format}
                for t in self.services for name, kind in [service_name(t.name, t.type)]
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
    lines += _service_lines(info)
    return "\n".join(lines)


def _service_lines(info: BagInfo) -> list[str]:
    """``ros2 bag info``'s services: their number, then one line per service (none: none)."""
    if not info.services:
        return []
    lines = [f"{'Services:':<19}{len(info.services)}"]
    for i, t in enumerate(info.services):
        head = "Service information: " if i == 0 else " " * 21
        name, kind = service_name(t.name, t.type)
        lines.append(f"{head}Service: {name} | Type: {kind} | Event Count: {t.count} | "
                     f"Serialization Format: {t.serialization_format}")
    return lines


# ---------------------------------------------------------------------------------- reading


def _split(entries: list[TopicInfo]) -> tuple[tuple[TopicInfo, ...], tuple[TopicInfo, ...]]:
    """(topics, service event topics) of ``entries``, each in the given order."""
    services = tuple(t for t in entries if is_service_event(t.name, t.type))
    return tuple(t for t in entries if t not in services), services


def _scanned_topics(scans: list[FileScan]) -> list[TopicInfo]:
    """Topics with their counts over every file, in order of first appearance."""
    first: dict[str, ChannelInfo] = {}
    counts: dict[str, int] = {}
    for scan in scans:
        for channel in scan.channels.values():
            first.setdefault(channel.topic, channel)
            counts[channel.topic] = counts.get(channel.topic, 0) + channel.count
    return [TopicInfo(t, c.msgtype, counts[t], c.encoding) for t, c in first.items()]


def _directory_info(path: Path, files: list[Path], meta: dict[str, Any]) -> BagInfo:
    """A bag directory described by its metadata.yaml (its files are checked, not read)."""
    scans = [scan_file(f) for f in files]  # a truncated file is an error, not a description
    entries = []
    for entry in meta.get("topics_with_message_count") or []:
        topic = entry.get("topic_metadata") or {}
        entries.append(TopicInfo(str(topic.get("name", "")), str(topic.get("type", "")),
                                 int(entry.get("message_count", 0)),
                                 str(topic.get("serialization_format", ""))))
    if not entries:
        entries = _scanned_topics(scans)
    topics, services = _split(entries)

    def ns(key: str, field: str) -> int:
        value = meta.get(key)
        return int(value.get(field, 0)) if isinstance(value, dict) else 0

    return BagInfo(
        path=path,
        files=tuple(FileInfo(_relative(path, f), f.stat().st_size) for f in files),
        storage_identifier=str(meta["storage_identifier"]),
        ros_distro=str(meta.get("ros_distro") or ""),
        version=int(meta["version"]),
        start_ns=ns("starting_time", "nanoseconds_since_epoch"),
        duration_ns=ns("duration", "nanoseconds"),
        message_count=int(meta.get("message_count", sum(t.count for t in entries))),
        topics=topics,
        services=services,
    )


def _relative(bag: Path, file: Path) -> str:
    """A data file's name relative to the bag directory."""
    try:
        return str(file.relative_to(bag))
    except ValueError:
        return file.name


def _scanned_info(path: Path, files: list[Path]) -> BagInfo:
    """A ``.mcap`` file, or a directory without metadata.yaml, described by its files: their
    summaries where complete, else their records (as reindex reads them)."""
    scans = [scan_file(f) for f in files]
    record = next((s.metadata for s in reversed(scans) if s.metadata), {})
    version = record.get("version")
    starts = [s.start_ns for s in scans if s.start_ns is not None]
    ends = [s.end_ns for s in scans if s.end_ns is not None]
    topics, services = _split(_scanned_topics(scans))
    return BagInfo(
        path=path,
        files=tuple(FileInfo(_relative(path, f) if path.is_dir() else f.name,
                             f.stat().st_size) for f in files),
        storage_identifier="mcap",
        ros_distro=str(record.get("ros_distro") or ""),
        version=version if isinstance(version, int) else None,
        start_ns=min(starts) if starts else 0,
        duration_ns=max(ends) - min(starts) if starts else 0,
        message_count=sum(s.message_count for s in scans),
        topics=topics,
        services=services,
    )


def bag_info(path: str | Path) -> BagInfo:
    """Describe the bag directory or ``.mcap`` file at ``path`` without decoding messages.

    A directory with metadata.yaml is described by it, as rosbag2 does; a file, or a
    directory without metadata, by its MCAP summary (or, without statistics, its records).

    Raises:
        BagError: one line saying why ``path`` is not a readable bag (as :func:`open_bag`).
    """
    bag_path = Path(path)
    files, meta = bag_files(bag_path)
    if meta is not None:
        return _directory_info(bag_path, files, meta)
    return _scanned_info(bag_path, files)
