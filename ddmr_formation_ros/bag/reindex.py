"""Rebuild a bag's metadata.yaml from its MCAP files, recovering files a crash left unfinished.

Like ``ros2 bag reindex`` (rosbag2_py Reindexer): every ``*.mcap`` file of the bag directory
is read and metadata.yaml is written anew from what the files hold: topics, types and
serialization formats from the channels and schemas, QoS from the channel metadata
``offered_qos_profiles`` and type hashes from ``topic_type_hash`` (where rosbag2's MCAP plugin
puts them), message counts per topic, start, duration and count per file.

Beyond ``ros2 bag reindex`` (and like ``mcap recover``), a file without a valid footer and
summary, as a recorder killed with SIGKILL leaves it, is recovered: its records are read in
order with the mcap library's :class:`~mcap.stream_reader.StreamReader` up to the first record
that is not complete (a partial chunk at the end, or one that does not decompress), and every
schema, channel and message read is written, in the same order and with the same ids, times,
sequence numbers and bytes, into a new complete MCAP file (same chunk compression; chunks,
message indexes, summary and the ``rosbag2`` metadata record as :class:`BagWriter` writes
them). The new file replaces the damaged one atomically; the original is kept beside it as
``<file>.orig`` unless ``backup=False``. Files that are complete are never modified.
"""

from __future__ import annotations

import io
import itertools
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.mcap_format import CHUNK_HEAD, MAGIC, RECORD_HEAD, McapFile, Opcode
from ddmr_formation_ros.bag.metadata import (
    NO_TIME,
    bag_information,
    dump_yaml,
    file_entry,
    previous_metadata,
    topic_entries,
    write_metadata,
)
from ddmr_formation_ros.bag.qos import parse_profiles, profile_entries
from ddmr_formation_ros.bag.source import file_order as _file_order
from ddmr_formation_ros.bag.source import is_complete as _is_complete
from ddmr_formation_ros.bag.source import scan_file
from ddmr_formation_ros.bag.writer import DEFAULT_CHUNK_SIZE

__all__ = ["FileResult", "ReindexResult", "reindex"]



@dataclass
class _Channel:
    """What metadata.yaml needs of one channel of one file."""

    topic: str
    msgtype: str
    encoding: str
    metadata: dict[str, str]
    count: int = 0


@dataclass
class FileResult:
    """What reindex found in (and did to) one data file.

    Attributes:
        name: file name in the bag directory.
        recovered: True if the file was incomplete and has been rewritten.
        message_count: messages in the file (after recovery: the messages kept).
        start_ns, end_ns: log times of its first and last message (int ns); None when empty.
        dropped_bytes: recovered files: bytes after the last complete record (not kept).
        problem: recovered files: why the original was not complete (one line).
        backup: recovered files: where the original was kept, or None.
    """

    name: str
    recovered: bool
    message_count: int
    start_ns: int | None
    end_ns: int | None
    dropped_bytes: int = 0
    problem: str = ""
    backup: Path | None = None
    channels: dict[int, _Channel] = field(default_factory=dict, repr=False)
    bag_metadata: str | None = field(default=None, repr=False)
    writer: McapFile | None = field(default=None, repr=False)

    def describe(self) -> str:
        """One line for the user."""
        if not self.recovered:
            return f"{self.name}: complete, {self.message_count} messages (not modified)"
        kept = f"kept {self.backup.name}" if self.backup is not None else "no backup"
        return (
            f"{self.name}: recovered {self.message_count} messages ({self.problem}; "
            f"{self.dropped_bytes} bytes after the last complete record dropped; {kept})"
        )


@dataclass
class ReindexResult:
    """The outcome of :func:`reindex`: one :class:`FileResult` per data file, the metadata."""

    path: Path
    files: list[FileResult]
    metadata: dict[str, object]

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return sum(f.message_count for f in self.files)

    def lines(self) -> list[str]:
        """What reindex did, for the user: a line per file, then the metadata written."""
        info = self.metadata
        topics = info["topics_with_message_count"]
        assert isinstance(topics, list)
        out = [f.describe() for f in self.files]
        out.append(
            f"wrote {self.path / 'metadata.yaml'}: {len(self.files)} file(s), "
            f"{self.message_count} messages on {len(topics)} topics"
        )
        return out


# ------------------------------------------------------------------------------- files


def _data_files(bag: Path) -> list[Path]:
    """The bag's MCAP files in rosbag2's order.

    Raises:
        BagError: ``bag`` is not a directory holding MCAP files, or one of them is empty or
            does not start as an MCAP file.
    """
    if not bag.exists():
        raise BagError(f"{bag}: no such bag directory")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory (reindex takes the directory of a bag)")
    files = sorted((p for p in bag.glob("*.mcap") if p.is_file()), key=_file_order)
    if not files:
        raise BagError(f"{bag}: not a bag (no .mcap file in the directory)")
    for path in files:
        size = path.stat().st_size
        if size == 0:
            raise BagError(f"{path}: MCAP file is empty (nothing to recover)")
        with path.open("rb") as f:
            head = f.read(len(MAGIC))
        if head != MAGIC:
            raise BagError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    return files


def _complete_summary(path: Path) -> FileResult | None:
    """What a complete file holds (from its summary, else its records); None when the file
    does not end with a footer and the closing magic (it is then recovered).

    Raises:
        BagError: the file is complete but cannot be read (it is not modified); another
            profile.
    """
    if not _is_complete(path):
        return None
    try:
        scan = scan_file(path)
    except BagError as err:
        raise BagError(f"{err} (a complete file: reindex does not modify it)") from None
    channels = {
        cid: _Channel(c.topic, c.msgtype, c.encoding, dict(c.metadata), c.count)
        for cid, c in scan.channels.items()
    }
    return FileResult(
        path.name,
        recovered=False,
        message_count=scan.message_count,
        start_ns=scan.start_ns,
        end_ns=scan.end_ns,
        channels=channels,
        bag_metadata=dump_yaml(scan.metadata) if scan.metadata else None,
    )


def _complete_prefix(f: io.BufferedReader, size: int) -> int:
    """Offset just past the last top-level record that lies wholly in the file (from 8)."""
    offset = len(MAGIC)
    while offset + RECORD_HEAD.size <= size:
        f.seek(offset)
        _, length = RECORD_HEAD.unpack(f.read(RECORD_HEAD.size))
        end = offset + RECORD_HEAD.size + length
        if end > size:
            break
        offset = end
    return offset


class _Prefix(io.RawIOBase):
    """The first ``end`` bytes of a file, as a readable stream."""

    def __init__(self, f: io.BufferedReader, end: int) -> None:
        self._f = f
        self._left = end
        f.seek(0)

    def readable(self) -> bool:
        """Yes."""
        return True

    def readinto(self, buffer: bytearray | memoryview) -> int:  # type: ignore[override]
        """Read at most what is left of the prefix."""
        n = min(len(buffer), self._left)
        if n <= 0:
            return 0
        got = self._f.readinto(memoryview(buffer)[:n]) or 0
        self._left -= got
        return got


def _records(f: io.BufferedReader, end: int) -> Iterator[object]:
    """Yield the records of the prefix, chunks broken up; stop at a chunk that does not read.

    Raises:
        _Damaged: a chunk that does not decompress or parse (the records before it were
            yielded).
    """
    reader = StreamReader(_Prefix(f, end), emit_chunks=True, record_size_limit=None)
    records = reader.records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except (McapError, EOFError):  # EndOfFile: the prefix ends without a footer
            return
        except Exception as err:  # a record that does not parse: keep what came before
            raise _Damaged(f"a record does not parse ({type(err).__name__})") from None
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record)
            except Exception as err:  # decompressors and the parser raise many types
                raise _Damaged(f"a chunk does not decompress or parse ({err})") from None
            yield from inner
        else:
            yield record


def _partial_chunk(f: io.BufferedReader, end: int, size: int) -> Iterator[object]:
    """The whole records of an uncompressed chunk cut short at the end of the file (the chunk
    being written when the recorder stopped), starting at offset ``end``; none otherwise."""
    f.seek(end)
    head = f.read(CHUNK_HEAD.size)
    if len(head) < CHUNK_HEAD.size:
        return
    opcode, *_, name_length = CHUNK_HEAD.unpack(head)
    if opcode != Opcode.CHUNK or name_length:  # compressed: a partial stream does not decode
        return
    records_length = f.read(8)
    if len(records_length) < 8:
        return
    data = f.read(min(int.from_bytes(records_length, "little"), size - end))
    whole = 0
    while whole + RECORD_HEAD.size <= len(data):
        record_end = whole + RECORD_HEAD.size + RECORD_HEAD.unpack_from(data, whole)[1]
        if record_end > len(data):
            break
        whole = record_end
    if whole:
        yield from breakup_chunk(Chunk(compression="", data=data[:whole], message_end_time=0,
                                       message_start_time=0, uncompressed_crc=0,
                                       uncompressed_size=whole))


class _Damaged(Exception):
    """A record in the middle of a file cannot be read; recovery stops before it."""


def _recover(path: Path, tmp: Path) -> FileResult:
    """Rewrite the readable records of the incomplete file ``path`` into ``tmp``.

    ``tmp`` is left open in the result's ``writer``: the caller closes it once the bag's
    metadata (written into its ``rosbag2`` record) is known.

    Raises:
        BagError: a channel refers to a schema the file does not hold.
    """
    size = path.stat().st_size
    library: str | None = None
    schemas: dict[int, Schema] = {}
    channels: dict[int, _Channel] = {}
    written_schemas: set[str] = set()
    count, start, stop = 0, NO_TIME, 0
    tmp.unlink(missing_ok=True)  # left by an interrupted reindex
    with path.open("rb") as f:
        end = _complete_prefix(f, size)
        problem = "no footer and summary" if end == size else "truncated record at the end"
        out: McapFile | None = None
        try:
            compression = _first_chunk_compression(f, end)
            for record in itertools.chain(_records(f, end), _partial_chunk(f, end, size)):
                if isinstance(record, Header):
                    library = record.library
                    continue
                if out is None:
                    out = McapFile(tmp, compression, DEFAULT_CHUNK_SIZE, library)
                if isinstance(record, Schema):
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    if record.id in channels:
                        continue  # repeated in a later chunk or the summary
                    schema = schemas.get(record.schema_id)
                    if schema is None:
                        raise BagError(
                            f"{path}: channel {record.topic} refers to schema "
                            f"{record.schema_id}, which the file does not hold"
                        )
                    if schema.name not in written_schemas:
                        written_schemas.add(schema.name)
                        out.add_schema(
                            schema.name, schema.encoding, schema.data.decode("utf-8", "replace")
                        )
                    metadata = dict(record.metadata)
                    channels[record.id] = _Channel(
                        record.topic, schema.name, record.message_encoding, metadata
                    )
                    out.add_channel(record.id, schema.name, record.topic, record.message_encoding,
                                    metadata)
                elif isinstance(record, Message) and record.channel_id in channels:
                    out.write_message(record.channel_id, record.log_time, record.publish_time,
                                      record.sequence, record.data)
                    channels[record.channel_id].count += 1
                    count += 1
                    start = min(start, record.log_time)
                    stop = max(stop, record.log_time)
        except _Damaged as err:
            problem = f"{problem}; stopped early: {err}"
        except BaseException:
            if out is not None:
                out.abort()
            tmp.unlink(missing_ok=True)
            raise
    if out is None:
        out = McapFile(tmp, "none", DEFAULT_CHUNK_SIZE, library)
    return FileResult(
        path.name,
        recovered=True,
        message_count=count,
        start_ns=start if count else None,
        end_ns=stop if count else None,
        dropped_bytes=size - end,
        problem=problem,
        channels=channels,
        writer=out,
    )


def _first_chunk_compression(f: io.BufferedReader, end: int) -> str:
    """``zstd`` if the file's first chunk is compressed, else ``none`` (lz4 becomes zstd)."""
    offset = len(MAGIC)
    while offset + RECORD_HEAD.size <= end:
        f.seek(offset)
        opcode, length = RECORD_HEAD.unpack(f.read(RECORD_HEAD.size))
        if opcode == Opcode.CHUNK:
            f.seek(offset)
            *_, name_length = CHUNK_HEAD.unpack(f.read(CHUNK_HEAD.size))
            name = f.read(name_length).decode("utf-8", "replace")
            return "zstd" if name else "none"
        offset += RECORD_HEAD.size + length
    return "none"


# ---------------------------------------------------------------------------- metadata


def _embedded_metadata(files: list[FileResult]) -> dict[str, object]:
    """The ``rosbag2`` metadata record of the last complete file that has one, or {}."""
    for result in reversed(files):
        if result.bag_metadata:
            try:
                loaded = yaml.safe_load(result.bag_metadata)
            except yaml.YAMLError:
                continue
            if isinstance(loaded, dict):
                return loaded
    return {}


def _topic_entries(files: list[FileResult], previous: dict[str, object] | None = None
                   ) -> list[dict[str, object]]:
    """``topics_with_message_count`` in order of first appearance, counts over every file.

    QoS and type hash come from the channel metadata; where a channel has none, from the
    previous metadata.yaml (what the bag recorded is kept, nothing is invented).
    """
    recorded = {e.name: e.metadata for e in topic_entries(previous)}
    topics: dict[str, dict[str, object]] = {}
    counts: dict[str, int] = {}
    for result in files:
        for channel in result.channels.values():
            counts[channel.topic] = counts.get(channel.topic, 0) + channel.count
            if channel.topic in topics:
                continue
            try:
                qos = profile_entries(
                    parse_profiles(channel.topic, channel.metadata.get("offered_qos_profiles"))
                )
            except BagError:
                qos = []
            before = recorded.get(channel.topic, {})
            topics[channel.topic] = {
                "name": channel.topic,
                "type": channel.msgtype,
                "serialization_format": channel.encoding,
                "offered_qos_profiles": qos
                if channel.metadata.get("offered_qos_profiles") or not before
                else before.get("offered_qos_profiles", qos),
                "type_description_hash": channel.metadata.get("topic_type_hash")
                or before.get("type_description_hash", ""),
            }
    return [{"topic_metadata": t, "message_count": counts[name]} for name, t in topics.items()]


def _bag_metadata(
    files: list[FileResult], previous: dict[str, object], embedded: dict[str, object]
) -> dict[str, object]:
    """metadata.yaml's ``rosbag2_bagfile_information`` as :class:`BagWriter` writes it."""
    count = sum(f.message_count for f in files)
    starts = [f.start_ns for f in files if f.start_ns is not None]
    ends = [f.end_ns for f in files if f.end_ns is not None]
    start = min(starts) if starts else NO_TIME
    duration = max(0, max(ends) - start) if starts and ends else 0
    custom = previous.get("custom_data", embedded.get("custom_data"))
    distro = previous.get("ros_distro") or embedded.get("ros_distro") or ""
    return bag_information(
        message_count=count, start_ns=start, duration_ns=duration,
        topics=_topic_entries(files, previous),
        files=[file_entry(f.name, f.message_count, f.start_ns, f.end_ns) for f in files],
        custom_data=custom if isinstance(custom, dict) else None, ros_distro=str(distro),
    )


def _tmp_name(path: Path) -> Path:
    """Where the recovered file is written before it replaces ``path``."""
    return path.with_name(path.name + ".reindex-tmp")


def _backup_name(path: Path) -> Path:
    """``<file>.orig``, or ``<file>.orig.N`` with the smallest free N."""
    candidate = path.with_name(path.name + ".orig")
    n = 1
    while candidate.exists():
        candidate = path.with_name(f"{path.name}.orig.{n}")
        n += 1
    return candidate


# ------------------------------------------------------------------------------ reindex


def reindex(bag: str | os.PathLike[str], backup: bool = True) -> ReindexResult:
    """Rebuild ``bag``'s metadata.yaml from its MCAP files, recovering incomplete ones.

    Args:
        bag: the bag directory.
        backup: keep every rewritten file's original as ``<file>.orig``.

    Returns:
        what was found and done, per file, and the metadata written.

    Raises:
        BagError: not a bag directory, no MCAP file, an empty or non-MCAP file (nothing is
            modified then), or the files cannot be written.
    """
    path = Path(bag)
    data_files = _data_files(path)
    results: list[FileResult] = []
    try:
        for data_file in data_files:
            result = _complete_summary(data_file)
            if result is None:
                result = _recover(data_file, _tmp_name(data_file))
            results.append(result)
        metadata = _bag_metadata(results, previous_metadata(path), _embedded_metadata(results))
        text = dump_yaml(metadata).rstrip("\n")
        for result in results:
            writer = result.writer
            if writer is None:
                continue
            data_file = path / result.name
            writer.close(text)
            result.writer = None
            if backup:
                result.backup = _backup_name(data_file)
                os.link(data_file, result.backup)
            os.replace(_tmp_name(data_file), data_file)  # atomic: old or new, never half
        write_metadata(path, metadata, "metadata.yaml.reindex-tmp")
    except OSError as err:
        raise BagError(f"{path}: cannot write the reindexed bag: {err}") from None
    finally:
        for result in results:
            if result.writer is not None:  # not finished: leave the original as it was
                result.writer.abort()
                _tmp_name(path / result.name).unlink(missing_ok=True)
    return ReindexResult(path, results, metadata)
