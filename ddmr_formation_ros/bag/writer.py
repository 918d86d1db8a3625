"""Write rosbag2 MCAP bags as ``ros2 bag record -s mcap`` does on ROS 2 Jazzy.

The MCAP container is written as rosbags 0.11 writes it (version 9, MCAP storage), by
:class:`~.mcap_format.McapFile` with the mcap library's records. What rosbags 0.11 writes
differently from Jazzy's rosbag2 is fixed here:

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

Data safety and options, as ``ros2 bag record -s mcap`` (rosbag2_cpp SequentialWriter and
rosbag2_storage_mcap on Jazzy):

* Chunks: a chunk is closed once its uncompressed content reaches ``chunk_size`` bytes
  (default 768 KiB, the mcap C++ writer's ``DefaultChunkSize`` that rosbag2 uses; rosbags
  itself closes at > 1 MiB) and written to the file at once, then the file is flushed. A
  process killed at any moment therefore leaves every closed chunk complete in the file and
  loses only the chunk being filled (``ddmr-formation reindex`` recovers the rest).
* Splitting (``max_bag_size`` bytes, ``max_bag_duration`` s; 0 = no split): checked before
  each message as rosbag2 does: a new file is started when the current one already holds
  ``max_bag_size`` bytes (closed chunks; so a file exceeds the limit by at most one chunk and
  its summary) or the message is more than ``max_bag_duration`` later than the file's first
  message. Files are ``<dirname>_0.mcap``, ``<dirname>_1.mcap``, ...; each one is a complete
  MCAP with every schema and channel repeated; metadata.yaml lists them all with each file's
  start, duration and message count.
* Compression ``zstd``: per-chunk MCAP compression, what rosbag2 does for MCAP with the
  storage option ``compression: Zstd`` (e.g. ``--storage-preset-profile zstd_fast``);
  metadata.yaml then says ``compression_format: ''`` and ``compression_mode: ''`` (rosbag2's
  own file/message compression is not used: its MCAP plugin rejects message mode and
  recommends chunk compression).
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from functools import cache
from pathlib import Path
from types import TracebackType

from ddmr_formation_ros.bag import _rosbags
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.mcap_format import McapFile
from ddmr_formation_ros.bag.metadata import (
    BAG_VERSION,
    NO_TIME,
    bag_information,
    dump_metadata,
    dump_yaml,
    file_entry,
    write_metadata,
)
from ddmr_formation_ros.bag.qos import (
    QosSpec,
    parse_profiles,
    profile_entries,
    profiles_text,
    qos_yaml,
)
from ddmr_formation_ros.params import COMPRESSIONS, default

ROS_DISTRO = "jazzy"
"""Distribution recorded in the bag metadata."""

"""rosbag2 metadata version written by Jazzy."""

DEFAULT_CHUNK_SIZE: int = default("bag.chunk_size")
"""Default chunk size (bytes, uncompressed): mcap's ``DefaultChunkSize``, rosbag2's default."""

MIN_SPLIT_SIZE = 1024
"""Smallest ``max_bag_size`` (bytes): rosbag2_storage_mcap's ``get_minimum_split_file_size``."""

# COMPRESSIONS (from the schema, params.py): ``none`` or ``zstd`` (per-chunk MCAP compression).

__all__ = [
    "BAG_VERSION",
    "COMPRESSIONS",
    "DEFAULT_CHUNK_SIZE",
    "MIN_SPLIT_SIZE",
    "ROS_DISTRO",
    "BagWriter",
    "McapFile",
    "check_options",
    "dump_metadata",
    "message_definition",
    "qos_yaml",
    "type_hash",
]


# ----------------------------------------------------------------------- types and definitions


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
        text = _rosbags.msgdef_text(msgtype)
    except Exception as err:  # rosbags raises several types (its own, KeyError) for one
        raise BagError(f"unknown message type {msgtype!r}: {err}") from None
    return text


@cache
def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type description hash of ``msgtype`` (as Jazzy computes it).

    Raises:
        BagError: ``msgtype`` is unknown.
    """
    try:
        return _rosbags.rihs01(msgtype)
    except Exception as err:  # rosbags raises several types (its own, KeyError) for one
        raise BagError(f"unknown message type {msgtype!r}: {err}") from None


# -------------------------------------------------------------------------------- options


def check_options(
    max_bag_size: int,
    max_bag_duration: float,
    chunk_size: int,
    compression: str,
    label: Callable[[str], str] = str,
) -> None:
    """Validate the recording options (see :class:`BagWriter`).

    Args:
        label: how the message names an option, e.g. ``lambda n: f"--{n}"``.

    Raises:
        BagError: a value is out of range; one line naming the option.
    """

    def is_int(value: object) -> bool:
        return isinstance(value, int) and not isinstance(value, bool)

    if not is_int(max_bag_size) or max_bag_size < 0:
        raise BagError(f"{label('max_bag_size')} must be an integer >= 0 (bytes), "
                       f"got {max_bag_size!r}")
    if 0 < max_bag_size < MIN_SPLIT_SIZE:
        raise BagError(f"{label('max_bag_size')} must be 0 (no split) or at least "
                       f"{MIN_SPLIT_SIZE} bytes, got {max_bag_size}")
    if (
        isinstance(max_bag_duration, bool)
        or not isinstance(max_bag_duration, (int, float))
        or not 0 <= max_bag_duration < float("inf")
    ):
        raise BagError(f"{label('max_bag_duration')} must be a finite number >= 0 (s), "
                       f"got {max_bag_duration!r}")
    if not is_int(chunk_size) or chunk_size < 1:
        raise BagError(f"{label('chunk_size')} must be an integer >= 1 (bytes), "
                       f"got {chunk_size!r}")
    if compression not in COMPRESSIONS:
        raise BagError(f"{label('compression')} must be one of {', '.join(COMPRESSIONS)}, "
                       f"got {compression!r}")


# --------------------------------------------------------------------- the files of a bag


def _file_name(path: Path, index: int) -> Path:
    """Data file ``index`` of bag directory ``path``: ``<path>/<name>_<index>.mcap``."""
    return path / f"{path.name}_{index}.mcap"


class _FileInfo:
    """Start, end and message count of one data file (log times in int ns)."""

    __slots__ = ("count", "end", "name", "start")

    def __init__(self, name: str) -> None:
        self.name = name
        self.start = NO_TIME
        self.end = 0
        self.count = 0

    def entry(self) -> dict[str, object]:
        """The file's entry in metadata.yaml ``files``, as rosbag2 writes it."""
        return file_entry(self.name, self.count, self.start, self.end)


class _Topic:
    """A topic of the bag: its channel id (position + 1), type, hash and offered QoS."""

    __slots__ = ("digest", "id", "msgdef", "msgtype", "qos", "topic")

    def __init__(self, cid: int, topic: str, msgtype: str, msgdef: str, digest: str,
                 qos: list[QosSpec]) -> None:
        self.id, self.topic, self.msgtype = cid, topic, msgtype
        self.msgdef, self.digest, self.qos = msgdef, digest, qos


class _Bag:
    """The data files and metadata of a bag as Jazzy writes them, split as rosbag2 splits."""

    def __init__(
        self,
        path: Path,
        max_bag_size: int,
        max_bag_duration_ns: int,
        chunk_size: int,
        compression: str,
        exists: bool = False,
    ) -> None:
        """Prepare the bag ``path`` (created by :meth:`open` unless ``exists``: an empty
        directory that BagWriter checked); options as :class:`BagWriter`."""
        self.path, self.exists = path, exists
        self.max_bag_size = max_bag_size
        self.max_bag_duration_ns = max_bag_duration_ns
        self.chunk_size = chunk_size
        self.chunk_compression = compression
        self._split_check = bool(max_bag_size or max_bag_duration_ns)
        self.files: list[_FileInfo] = []
        self.topics: list[_Topic] = []
        self.counts: dict[int, int] = {}
        self.custom_data: dict[str, str] = {}
        self.min_timestamp = NO_TIME
        self.max_timestamp = -(2**63)
        self.storage: McapFile | None = None

    def open(self) -> None:
        """Create the directory (unless it was found empty) and the first data file
        ``<dir>/<dir>_0.mcap``.

        Raises:
            OSError: the directory exists (and was not found empty before), or it cannot be
                created.
        """
        try:
            self.path.mkdir(mode=0o755, parents=True, exist_ok=self.exists)
        except FileExistsError:
            raise FileExistsError(f"{self.path} exists already, not overwriting.") from None
        self.storage = McapFile(_file_name(self.path, 0), self.chunk_compression,
                                self.chunk_size)
        self.files = [_FileInfo(self.storage.path.name)]

    def add_topic(self, topic: str, msgtype: str, msgdef: str, digest: str,
                  qos: list[QosSpec]) -> int:
        """Add ``topic`` (its schema first, unless its type has one); return its channel id."""
        storage = self.storage
        assert storage is not None
        entry = _Topic(len(self.topics) + 1, topic, msgtype, msgdef, digest, qos)
        if all(t.msgtype != msgtype for t in self.topics):
            self._add_schema(storage, entry)
        self.topics.append(entry)
        self.counts[entry.id] = 0
        self._add_channel(storage, entry)
        return entry.id

    @staticmethod
    def _add_schema(storage: McapFile, topic: _Topic) -> None:
        """The schema of ``topic``'s type (``ros2idl`` for an IDL text, else ``ros2msg``)."""
        idl = topic.msgdef.startswith("=" * 80 + "\nIDL: ")
        storage.add_schema(topic.msgtype, "ros2idl" if idl else "ros2msg", topic.msgdef)

    @staticmethod
    def _add_channel(storage: McapFile, topic: _Topic) -> None:
        """The channel of ``topic``, with Jazzy's ``offered_qos_profiles`` and
        ``topic_type_hash`` metadata."""
        storage.add_channel(topic.id, topic.msgtype, topic.topic, "cdr", {
            "offered_qos_profiles": profiles_text(topic.qos),
            "topic_type_hash": topic.digest,
        })

    def write(self, cid: int, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message on channel ``cid`` (the caller guarantees it is this bag's),
        with sequence 0 and publish time = log time, as rosbags writes it."""
        info = self.files[-1]
        if self._split_check and info.count and self._should_split(info, timestamp):
            info = self._split()
        storage = self.storage
        assert storage is not None
        storage.write_message(cid, timestamp, timestamp, 0, data)
        self.counts[cid] += 1
        info.count += 1
        if timestamp < info.start:
            info.start = timestamp
        if timestamp > info.end:
            info.end = timestamp
        if timestamp < self.min_timestamp:
            self.min_timestamp = timestamp
        if timestamp > self.max_timestamp:
            self.max_timestamp = timestamp

    def _should_split(self, info: _FileInfo, timestamp: int) -> bool:
        """rosbag2's should_split_bagfile: size reached, or duration exceeded."""
        storage = self.storage
        assert storage is not None
        if self.max_bag_size and storage.file_size >= self.max_bag_size:
            return True
        return bool(self.max_bag_duration_ns) and timestamp - info.start > self.max_bag_duration_ns

    def _split(self) -> _FileInfo:
        """Finish the current file and continue in the next, with every schema and channel."""
        storage = self.storage
        assert storage is not None
        storage.close(self._serialized_metadata())
        nxt = McapFile(
            _file_name(self.path, len(self.files)), self.chunk_compression, self.chunk_size
        )
        seen: set[str] = set()
        for topic in self.topics:
            if topic.msgtype not in seen:
                seen.add(topic.msgtype)
                self._add_schema(nxt, topic)
        for topic in self.topics:
            self._add_channel(nxt, topic)
        self.storage = nxt
        info = _FileInfo(nxt.path.name)
        self.files.append(info)
        return info

    @property
    def file_paths(self) -> list[Path]:
        """The data files written so far, in order."""
        return [self.path / f.name for f in self.files]

    def _metadata(self) -> dict[str, object]:
        """The bag metadata as rosbag2's YAML encoder orders it (BagMetadata)."""
        count = sum(self.counts.values())
        start = self.min_timestamp if count else NO_TIME
        duration = max(0, self.max_timestamp - self.min_timestamp) if count else 0
        return bag_information(
            message_count=count, start_ns=start, duration_ns=duration,
            topics=[
                {
                    "topic_metadata": {
                        "name": t.topic,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": profile_entries(t.qos),
                        "type_description_hash": t.digest,
                    },
                    "message_count": self.counts[t.id],
                }
                for t in self.topics
            ],
            files=[f.entry() for f in self.files],
            custom_data=self.custom_data, ros_distro=ROS_DISTRO,
        )

    def _serialized_metadata(self) -> str:
        """The text of every file's ``rosbag2`` metadata record (rosbag2's serialized
        metadata: the bag information without its root key)."""
        return dump_yaml(self._metadata()).rstrip("\n")

    def close(self) -> None:
        """Finish the MCAP file and write metadata.yaml (atomically) as Jazzy does."""
        storage = self.storage
        assert storage is not None
        metadata = self._metadata()
        storage.close(dump_yaml(metadata).rstrip("\n"))
        self.storage = None
        write_metadata(self.path, metadata, "metadata.yaml.tmp")


# ------------------------------------------------------------------------------- BagWriter


LOG_DIR_NAME = "logs"
"""The one entry a bag directory may hold before the bag is written: the launcher puts every
node's log into ``<bag>/logs/`` (so a run writes nothing outside the directory the user named)
and starts the recorder after creating it. Readers only open the files metadata.yaml lists."""


def bag_directory(path: str | os.PathLike[str]) -> Path:
    """The bag directory ``path`` as the system will create it: absolute, with its parent
    resolved (``..`` and symbolic links in the parent, as the kernel follows them) and the last
    component kept, so that :func:`check_target` sees a symbolic link there.

    Creating ``a/x/../bag`` with a missing ``x`` would otherwise make ``a/x`` on the way.

    Raises:
        BagError: the path does not end in a directory name (``/``, ``..``).
    """
    given = Path(path)
    if given.name in ("", ".", ".."):
        raise BagError(f"{path}: a bag path must end in the name of the directory to create")
    return Path(os.path.abspath(given.parent)).resolve() / given.name


def check_target(path: Path) -> bool:
    """Refuse a symbolic link, an existing file or a non-empty directory (creating nothing).

    A directory that holds nothing but the launcher's :data:`LOG_DIR_NAME` directory counts as
    empty. Returns True when ``path`` is an existing (empty) directory, to be used as is.

    Raises:
        BagError: ``path`` is a symbolic link, or exists and is not an empty directory.
    """
    if path.is_symlink():
        raise BagError(f"{path}: is a symbolic link; give the bag directory itself")
    if path.is_dir():
        entries = list(path.iterdir())
        if all(e.name == LOG_DIR_NAME and e.is_dir() and not e.is_symlink() for e in entries):
            return True
        raise BagError(f"{path}: directory exists and is not empty; choose a new bag path")
    if path.exists():
        raise BagError(f"{path}: exists and is not a directory; choose a new bag path")
    return False


def _check_custom_data(data: Mapping[str, str]) -> dict[str, str]:
    """``custom_data`` checked: strings to strings, else BagError."""
    from ..provenance import check_custom_data

    try:
        return check_custom_data(data)
    except ValueError as exc:
        raise BagError(str(exc)) from None


class BagWriter:
    """A rosbag2 bag (metadata.yaml + ``<name>_0.mcap`` ...) as Jazzy's ``ros2 bag record``.

    Usage::

        with BagWriter("runs/circle", max_bag_duration=30.0, compression="zstd") as bag:
            odom = bag.add_topic("/robot1/odom", "nav_msgs/msg/Odometry", qos)
            bag.write(odom, stamp_ns, serialize_message(msg))

    The bag is opened on construction. ``close()`` (also run when the ``with`` block raises)
    finishes the MCAP summary and writes metadata.yaml, so the bag stays readable. A process
    killed before ``close()`` leaves every closed chunk on disk (see the module docstring;
    ``ddmr-formation reindex`` recovers such a bag). Not thread-safe: call it from one thread.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "none",
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        """Create the bag directory ``path`` and its first MCAP file.

        Args:
            path: the bag directory to create (must not exist, or be an empty directory).
            max_bag_size: start a new file once the current one holds this many bytes
                (``ros2 bag record --max-bag-size``); 0 = no split, else >= 1024.
            max_bag_duration: start a new file for a message more than this many seconds
                (log time) after the current file's first message (``--max-bag-duration``);
                0 = no split.
            chunk_size: bytes of uncompressed content at which a chunk is closed and written.
            compression: ``none`` or ``zstd`` (per-chunk MCAP compression).
            custom_data: metadata ``custom_data`` (strings to strings), written into
                metadata.yaml and every file's embedded metadata
                (:mod:`ddmr_formation_ros.provenance`).

        Raises:
            BagError: an option is out of range, ``custom_data`` is not strings to strings,
                ``path`` exists and is not an empty directory
                (nothing is created), or it cannot be created.
        """
        check_options(max_bag_size, max_bag_duration, chunk_size, compression)
        custom = _check_custom_data(custom_data or {})
        self.path = bag_directory(path)
        exists = check_target(self.path)
        self._writer = _Bag(
            self.path,
            max_bag_size,
            round(max_bag_duration * 1e9),
            chunk_size,
            compression,
            exists,
        )
        self._writer.custom_data.update(custom)
        try:
            self._writer.open()
        except OSError as err:
            raise BagError(f"{self.path}: cannot create bag: {err}") from None
        self._ids: list[int] = []
        """Handle -> channel id."""
        self._handles: dict[str, int] = {}
        self._write = self._writer.write
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        """Path of the first MCAP data file, ``<path>/<name>_0.mcap``."""
        return _file_name(self.path, 0)

    @property
    def mcap_paths(self) -> list[Path]:
        """Paths of every MCAP data file written so far, in order."""
        return self._writer.file_paths

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of every added topic, in order of addition."""
        return {t.topic: t.msgtype for t in self._writer.topics}

    @property
    def message_count(self) -> int:
        """Number of messages written so far."""
        return sum(self._writer.counts.values())

    def add_topic(self, topic: str, msgtype: str,
                  qos: str | Sequence[QosSpec] | None = None) -> int:
        """Register ``topic`` of ``msgtype`` (e.g. ``'nav_msgs/msg/Odometry'``); return a handle.

        Args:
            topic: absolute topic name, e.g. ``/robot1/odom``.
            msgtype: ROS 2 type name ``pkg/msg/Name``.
            qos: the publisher's offered profiles: as recorded (QosSpec, written as they
                are), or an ``offered_qos_profiles`` YAML string (see :func:`qos_yaml`);
                None or empty for none.

        Raises:
            BagError: the bag is closed, the topic exists already, the type is unknown or the
                QoS text is not a list of profiles.
        """
        if self._closed:
            raise BagError(f"{self.path}: bag is closed")
        if topic in self._handles:
            raise BagError(f"{self.path}: topic {topic} added twice")
        profiles = (parse_profiles(topic, qos) if qos is None or isinstance(qos, str)
                    else list(qos))
        definition = message_definition(msgtype)
        digest = type_hash(msgtype)
        handle = len(self._ids)
        self._ids.append(self._writer.add_topic(topic, msgtype, definition, digest, profiles))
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
            cid = self._ids[handle]
        except (IndexError, TypeError):
            raise BagError(f"{self.path}: unknown topic handle {handle!r}") from None
        if self._closed:
            raise BagError(f"{self.path}: bag is closed")
        self._write(cid, log_time_ns, data)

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
        except OSError as err:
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
