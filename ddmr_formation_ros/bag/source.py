"""The MCAP files of a bag, read the way rosbag2 reads them, with the mcap library.

:func:`bag_files` finds a bag's data files (metadata.yaml of any version rosbag2 reads, its
``relative_file_paths`` or ``files``, or the directory's ``*.mcap`` files when there is no
metadata); :func:`scan_file` says what one file holds (channels, schemas, counts, times),
from its summary where that is complete, else by reading its records; :func:`file_messages`
yields its messages in log-time order; :func:`decoder_for` decodes a channel's messages with
the schema the file carries (mcap_ros2), so types the installed packages do not define, or
named the older ``pkg/Type`` way, decode too.

Service events (``<service>/_service_event`` topics of ``pkg/srv/<Service>_Event`` types) are
told apart from topics with :func:`is_service_event`, as rosbag2 does.
"""

from __future__ import annotations

import io
import re
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ddmr_formation_ros.bag.errors import BagError, first_line
from ddmr_formation_ros.bag.mcap_format import FOOTER_SIZE as _FOOTER
from ddmr_formation_ros.bag.mcap_format import MAGIC, Opcode
from ddmr_formation_ros.bag.metadata import load_metadata

__all__ = [
    "MAGIC", "REINDEX_HINT", "ChannelInfo", "FileScan", "bag_files", "decoder_for",
    "file_messages", "file_order", "is_complete", "is_service_event", "load_metadata", "scan_file",
    "service_name",
]

REINDEX_HINT = "`ddmr-formation reindex` may recover it"
_SERVICE_SUFFIX = "/_service_event"


def is_service_event(topic: str, msgtype: str) -> bool:
    """Whether a topic is a service's event topic (rosbag2's rule: name and type)."""
    return topic.endswith(_SERVICE_SUFFIX) and bool(re.fullmatch(r".+/srv/.+_Event", msgtype))


def service_name(topic: str, msgtype: str) -> tuple[str, str]:
    """(service, service type) of a service event topic: ``/add``, ``pkg/srv/AddTwoInts``."""
    return topic[: -len(_SERVICE_SUFFIX)], msgtype[: -len("_Event")]


# ------------------------------------------------------------------------------ metadata


def file_order(path: Path) -> tuple[int, int, str]:
    """Sort key: rosbag2's ``<name>_<index>.mcap`` by index, then any other name."""
    match = re.fullmatch(r".*_(\d+)\.mcap", path.name)
    return (0, int(match.group(1)), path.name) if match else (1, 0, path.name)


def _listed(info: dict[str, Any]) -> list[str]:
    """The data file names metadata lists: ``relative_file_paths``, else ``files[].path``."""
    names = [str(n) for n in info.get("relative_file_paths") or []]
    if not names:
        names = [str(f.get("path")) for f in info.get("files") or []
                 if isinstance(f, dict) and f.get("path")]
    return names


def _resolve(bag: Path, name: str) -> Path | None:
    """A listed file: relative to the bag, or (as early rosbag2 wrote it) with the bag's own
    directory name in front; None if neither exists."""
    for candidate in (bag / name, bag / Path(name).name):
        if candidate.is_file():
            return candidate
    return None


def bag_files(path: Path) -> tuple[list[Path], dict[str, Any] | None]:
    """The data files of a bag (a directory or a ``.mcap`` file) and its metadata (or None).

    Raises:
        BagError: no such bag, not a bag, bad metadata, a listed file missing, an empty file.
    """
    if not path.exists():
        raise BagError(f"{path}: no such bag (file or directory)")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"{path}: not a bag (expected a rosbag2 directory or .mcap file)")
        files, info = [path], None
    elif path.is_dir():
        info = load_metadata(path)
        names = _listed(info) if info is not None else []
        if names:
            files = []
            for name in names:
                found = _resolve(path, name)
                if found is None:
                    raise BagError(f"{path}: data file {name} listed in metadata.yaml is missing")
                files.append(found)
        else:
            files = sorted((p for p in path.glob("*.mcap") if p.is_file()), key=file_order)
            if not files:
                what = "metadata.yaml lists no data file" if info is not None else (
                    "no metadata.yaml and no .mcap file")
                raise BagError(f"{path}: not a rosbag2 bag ({what})")
    else:
        raise BagError(f"{path}: not a bag (expected a rosbag2 directory or .mcap file)")
    for file in files:
        if file.stat().st_size == 0:
            raise BagError(f"{file}: MCAP file is empty")
    return files, info


# ----------------------------------------------------------------------------------- files


@dataclass
class ChannelInfo:
    """One channel of one file: topic, type (schema name), serialization format, schema."""

    id: int
    topic: str
    msgtype: str
    encoding: str
    metadata: dict[str, str]
    schema: Any = None
    count: int = 0


@dataclass
class FileScan:
    """What one MCAP file holds.

    Attributes:
        indexed: its summary is complete (channels, statistics, chunk indexes): messages are
            read through the indexes; else record by record.
        metadata: the ``rosbag2`` metadata record's bag information ({} without one).
    """

    path: Path
    profile: str
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    indexed: bool = False
    metadata: dict[str, Any] = field(default_factory=dict)


def _rosbag2_info(serialized: str) -> dict[str, Any]:
    """The bag information of a ``rosbag2`` metadata record ({} if it does not parse)."""
    try:
        doc = yaml.safe_load(serialized)
    except yaml.YAMLError:
        return {}
    if not isinstance(doc, dict):
        return {}
    info = doc.get("rosbag2_bagfile_information", doc)
    return info if isinstance(info, dict) else {}


def is_complete(path: Path) -> bool:
    """Whether the file ends with a Footer record and the closing magic."""
    size = path.stat().st_size
    if size < 2 * len(MAGIC) + _FOOTER:
        return False
    with path.open("rb") as f:
        f.seek(-(len(MAGIC) + _FOOTER), io.SEEK_END)
        tail = f.read()
    return tail[0] == Opcode.FOOTER and tail[-len(MAGIC):] == MAGIC


def _check_head(path: Path) -> None:
    """Raises BagError if ``path`` does not start with the MCAP magic."""
    with path.open("rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise BagError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")


def _check_profile(path: Path, profile: str) -> None:
    """Raises BagError for a profile other than ros2 (or none)."""
    if profile not in ("", "ros2"):
        raise BagError(f"{path}: MCAP profile {profile!r}, not ros2: not a ROS 2 bag")


def scan_file(path: Path) -> FileScan:
    """What MCAP file ``path`` holds; its summary is used where complete, else its records.

    Raises:
        BagError: not MCAP, another profile, truncated (no footer) or damaged.
    """
    _check_head(path)
    if not is_complete(path):
        raise BagError(f"{path}: MCAP file truncated (no footer); {REINDEX_HINT}")
    scan = _scan_summary(path)
    return scan if scan is not None else _scan_records(path)


def _scan_summary(path: Path) -> FileScan | None:
    """:func:`scan_file` from the summary; None when it lacks statistics or a channel."""
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader

    try:
        with path.open("rb") as f:
            reader = SeekingReader(f)
            header = reader.get_header()
            _check_profile(path, header.profile)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            stats = summary.statistics
            counts = stats.channel_message_counts
            if any(cid not in summary.channels for cid, n in counts.items() if n):
                return None  # statistics without the channels: the records say
            metadata = next((_rosbag2_info(m.metadata.get("serialized_metadata", ""))
                             for m in reader.iter_metadata() if m.name == "rosbag2"), {})
    except BagError:
        raise
    except (McapError, struct.error, ValueError, EOFError, OSError, KeyError) as err:
        raise BagError(f"{path}: MCAP data damaged ({first_line(err)}); {REINDEX_HINT}"
                       ) from None
    scan = FileScan(path, header.profile, indexed=bool(summary.chunk_indexes),
                    metadata=metadata)
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        scan.channels[cid] = ChannelInfo(cid, ch.topic, schema.name if schema else "",
                                         ch.message_encoding, dict(ch.metadata), schema,
                                         int(counts.get(cid, 0)))
    scan.message_count = int(stats.message_count)
    if scan.message_count:
        scan.start_ns, scan.end_ns = int(stats.message_start_time), int(stats.message_end_time)
    return scan


def _stream(path: Path) -> Iterator[Any]:
    """Every record of a complete file, chunks broken up (the mcap library's stream reader).

    Raises:
        BagError: a record does not parse or a chunk does not decompress.
    """
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader

    with path.open("rb") as f:
        try:
            yield from StreamReader(f, record_size_limit=None).records
        except (McapError, struct.error, ValueError, EOFError, OSError) as err:
            raise BagError(f"{path}: MCAP data damaged ({first_line(err)}); {REINDEX_HINT}"
                           ) from None


def _scan_records(path: Path) -> FileScan:
    """:func:`scan_file` by reading every record (a file without a usable summary)."""
    from mcap.records import Channel, Header, Message, Metadata, Schema

    scan = FileScan(path, "")
    schemas: dict[int, Any] = {}
    for record in _stream(path):
        if isinstance(record, Message):
            channel = scan.channels.get(record.channel_id)
            if channel is None:
                raise BagError(f"{path}: a message of channel {record.channel_id} comes before "
                               f"the channel; {REINDEX_HINT}")
            channel.count += 1
            scan.message_count += 1
            t = record.log_time
            scan.start_ns = t if scan.start_ns is None else min(scan.start_ns, t)
            scan.end_ns = t if scan.end_ns is None else max(scan.end_ns, t)
        elif isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            if record.id not in scan.channels:
                schema = schemas.get(record.schema_id)
                scan.channels[record.id] = ChannelInfo(
                    record.id, record.topic, schema.name if schema else "",
                    record.message_encoding, dict(record.metadata), schema)
        elif isinstance(record, Header):
            scan.profile = record.profile
            _check_profile(path, record.profile)
        elif isinstance(record, Metadata) and record.name == "rosbag2":
            scan.metadata = _rosbag2_info(record.metadata.get("serialized_metadata", ""))
    return scan


def file_messages(scan: FileScan, channel_ids: set[int]) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, data) of the file's messages of ``channel_ids``, in log-time
    order (ties: file order).

    Raises:
        BagError: a record cannot be read.
    """
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader
    from mcap.records import Message

    if not channel_ids:
        return
    path = scan.path
    if scan.indexed:
        topics = sorted({scan.channels[c].topic for c in channel_ids})
        try:
            with path.open("rb") as f:
                for _, channel, message in SeekingReader(f).iter_messages(
                        topics=topics, log_time_order=True):
                    if channel.id in channel_ids:
                        yield channel.id, message.log_time, message.data
        except (McapError, struct.error, ValueError, EOFError, OSError, KeyError) as err:
            raise BagError(f"{path}: cannot read messages ({first_line(err)}); {REINDEX_HINT}"
                           ) from None
        return
    found = [(r.log_time, i, r.channel_id, r.data) for i, r in enumerate(_stream(path))
             if isinstance(r, Message) and r.channel_id in channel_ids]
    found.sort(key=lambda m: (m[0], m[1]))
    for log_time, _, cid, data in found:
        yield cid, log_time, data


# ------------------------------------------------------------------------------- decoding


def _plain_names(text: str) -> str:
    """Type names without the ``_Event``/``_Request``/``_Response`` underscore that the
    message parser of mcap_ros2 refuses (the CDR layout does not depend on names)."""
    return re.sub(r"_(Event|Request|Response)\b", r"\1", text)


def _msg_name(msgtype: str) -> str:
    """``pkg/msg/Type`` for the older ``pkg/Type`` (other names as they are)."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def decoder_for(channel: ChannelInfo) -> Callable[[bytes], Any]:
    """A function decoding one CDR message of ``channel`` into an object with its fields.

    The schema the file carries is used (mcap_ros2); without a ``ros2msg`` schema, the
    definitions of Jazzy known to rosbags.

    Raises:
        ValueError: the channel cannot be decoded (the message says why, in one line).
    """
    if channel.encoding != "cdr":
        raise ValueError(f"serialization format {channel.encoding!r}, not cdr")
    schema = channel.schema
    if schema is not None and schema.encoding == "ros2msg" and schema.data:
        from mcap_ros2._dynamic import generate_dynamic

        name = _plain_names(schema.name)
        try:
            return generate_dynamic(name, _plain_names(schema.data.decode()))[name]
        except Exception as err:  # the parser raises many types for a bad definition
            raise ValueError(f"its schema does not parse ({first_line(err)})") from None
    return _typestore_decoder(channel)


def _typestore_decoder(channel: ChannelInfo) -> Callable[[bytes], Any]:
    """Decode with rosbags' Jazzy definitions (a channel without a usable schema)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    name = _msg_name(channel.msgtype)
    if name not in store.fielddefs:
        what = "no schema" if channel.schema is None else f"a {channel.schema.encoding} schema"
        known = f"{channel.msgtype} is not a Jazzy type" if name else "no type name"
        raise ValueError(f"{what}, and {known}")
    from ddmr_formation_ros.bag.reader import _tolerant_deserializer

    deserialize = _tolerant_deserializer(store)
    return lambda raw: deserialize(raw, name)
