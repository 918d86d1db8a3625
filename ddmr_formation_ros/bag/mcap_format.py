"""The MCAP container: opcodes, record layouts, and the writer of one data file.

Opcodes are the mcap library's :class:`mcap.opcode.Opcode`, and every record but the Message
is written by the library's :mod:`mcap.records` (each layout is written once, there). Declared
here, once, are only the fixed-size heads the hot paths pack or locate themselves:
:data:`MESSAGE_HEAD` (the writer packs one per message; :mod:`~.mcap_index` locates payloads
behind it with numpy), :data:`MESSAGE_INDEX_HEAD` and :data:`MESSAGE_INDEX_ENTRY` (the writer
packs a chunk's index in one call; the index reader views the entries as an array) and
:data:`CHUNK_HEAD` (the readers find a chunk's records and compression behind it). Every size
derives from these declarations.

:class:`McapFile` writes what rosbags 0.11 and ``ros2 bag record -s mcap`` write: profile
``ros2``, chunked (optionally zstd), chunks without CRC, message indexes after each chunk,
the ``rosbag2`` metadata record, then the summary (schemas, channels, chunk indexes, metadata
index, statistics, summary offsets) and the footer. Each closed chunk is flushed to the OS at
once, so a process killed at any moment leaves only complete chunks (``reindex`` recovers
them).
"""

from __future__ import annotations

import struct
import sys
from collections import defaultdict
from collections.abc import Mapping
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import FOOTER_SIZE
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC as MAGIC

if sys.version_info >= (3, 14):
    from compression import zstd
else:  # the zstd module rosbags uses (a dependency of rosbags)
    from backports import zstd

__all__ = [
    "CHUNK_HEAD", "FOOTER_SIZE", "MAGIC", "MESSAGE_HEAD",
    "MESSAGE_INDEX_ENTRY", "MESSAGE_INDEX_HEAD", "RECORD_HEAD", "McapFile", "Opcode",
    "chunk_records_start",
]

RECORD_HEAD = struct.Struct("<BQ")
"""What starts every record: opcode, length of the rest (bytes)."""

MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""A Message record before its data: record head, channel id, sequence, log time, publish time."""

MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
"""A MessageIndex record before its entries: record head, channel id, bytes of the entries."""

MESSAGE_INDEX_ENTRY = struct.Struct("<QQ")
"""One MessageIndex entry: log time, offset of the Message record in the chunk's records."""

CHUNK_HEAD = struct.Struct("<BQQQQII")
"""A Chunk record before its compression name: record head, message start and end time,
uncompressed size, uncompressed CRC, length of the compression name."""

_CHUNK_RECORDS_LENGTH = struct.Struct("<Q")
"""What follows a Chunk's compression name: the length of its (compressed) records."""

_MESSAGE_BODY = MESSAGE_HEAD.size - RECORD_HEAD.size
"""A Message record's length field counts everything after the record head."""

_INDEX_BODY = MESSAGE_INDEX_HEAD.size - RECORD_HEAD.size
"""A MessageIndex record's length without its entries."""

_OP_MESSAGE = int(Opcode.MESSAGE)
_OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
_NO_TIME = 2**63 - 1


def chunk_records_start(chunk_offset: int, compression: str) -> int:
    """File offset of the records of the Chunk record at ``chunk_offset`` (compressed as
    ``compression``: '' or a name)."""
    return chunk_offset + CHUNK_HEAD.size + len(compression.encode()) + _CHUNK_RECORDS_LENGTH.size


def _emit(bio: BinaryIO, *records: McapRecord) -> None:
    """Write records (serialized by the mcap library) to ``bio``."""
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    bio.write(builder.end())


class _PendingChunk:
    """The chunk being filled: its records, times and per-channel (log time, offset) lists."""

    __slots__ = ("bio", "end", "msgs", "start")

    def __init__(self) -> None:
        self.start = _NO_TIME
        self.end = 0
        self.bio = BytesIO()
        self.msgs: dict[int, list[int]] = defaultdict(list)
        """Channel id -> its messages' log times and offsets, interleaved (one flat list)."""


class McapFile:
    """One MCAP data file (profile ``ros2``, chunked, indexed, with summary), written record
    by record. Used by :class:`~.writer.BagWriter` and by ``reindex`` to rewrite a
    recovered file.

    Attributes:
        path: the file.
        schemas: the schemas added, in order (id = position + 1).
        channels: the channels added, in order.
        file_size: bytes written to the file so far (header and closed chunks), as rosbag2
            counts them for splitting.
    """

    def __init__(
        self,
        file: Path,
        compression: str,
        chunk_size: int,
        library: str | None = None,
    ) -> None:
        """Create ``file`` (must not exist) and write the MCAP magic and header.

        Args:
            file: the ``.mcap`` file to create.
            compression: ``none`` or ``zstd`` (per chunk).
            chunk_size: close a chunk once its uncompressed content holds this many bytes.
            library: the header's library string (default ``rosbags-<version>``, as rosbags
                writes it).

        Raises:
            OSError: the file exists or cannot be created.
        """
        if library is None:
            from importlib.metadata import version

            library = f"rosbags-{version('rosbags')}"
        self.path = file
        self.bio = file.open("xb")
        self.bio.write(MAGIC)
        _emit(self.bio, Header("ros2", library))
        self.bio.flush()  # a file killed before its first chunk still starts as MCAP
        self.schemas: list[Schema] = []
        self.channels: list[Channel] = []
        self._schema_ids: dict[str, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self.chunk = _PendingChunk()
        self.compression = "zstd" if compression == "zstd" else ""
        self.message_start_time = _NO_TIME
        self.message_end_time = 0
        self.channel_stats: dict[int, int] = {}
        self.chunk_size = chunk_size
        self.file_size = self.bio.tell()

    # ---------------------------------------------------------------- schemas and channels

    def add_schema(self, name: str, encoding: str, data: str) -> None:
        """Add a schema (id = its position + 1) into the pending chunk."""
        schema = Schema(len(self.schemas) + 1, data.encode(), encoding, name)
        self.schemas.append(schema)
        self._schema_ids.setdefault(name, schema.id)
        _emit(self.chunk.bio, schema)

    def add_channel(self, channel_id: int, schema_name: str, topic: str, encoding: str,
                    metadata: Mapping[str, str]) -> None:
        """Add a channel (its schema, by name, added before) into the pending chunk."""
        channel = Channel(channel_id, topic, encoding, dict(metadata),
                          self._schema_ids[schema_name])
        self.channels.append(channel)
        self.channel_stats[channel_id] = 0
        _emit(self.chunk.bio, channel)

    # ------------------------------------------------------------------------- messages

    def write_message(
        self,
        channel_id: int,
        log_time: int,
        publish_time: int,
        sequence: int,
        data: bytes | memoryview,
    ) -> None:
        """Append one Message record (times in int ns) to the pending chunk.

        One struct.pack of :data:`MESSAGE_HEAD` per message: this is the hot path of
        ``simulate`` and of the recorder.
        """
        chunk = self.chunk
        if log_time < chunk.start:
            chunk.start = log_time
        if log_time > chunk.end:
            chunk.end = log_time
        if log_time < self.message_start_time:
            self.message_start_time = log_time
        if log_time > self.message_end_time:
            self.message_end_time = log_time
        self.channel_stats[channel_id] += 1
        bio = chunk.bio
        offset = bio.tell()
        chunk.msgs[channel_id] += (log_time, offset)
        size = len(data)
        bio.write(MESSAGE_HEAD.pack(_OP_MESSAGE, _MESSAGE_BODY + size, channel_id, sequence,
                                    log_time, publish_time))
        bio.write(data)
        if offset + MESSAGE_HEAD.size + size >= self.chunk_size:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Write the pending chunk and its message indexes, then flush them to the OS."""
        chunk = self.chunk
        records = chunk.bio.getvalue()
        data = zstd.compress(records) if self.compression else records
        bio = self.bio
        chunk_start = bio.tell()
        _emit(bio, Chunk(compression=self.compression, data=data, message_end_time=chunk.end,
                         message_start_time=chunk.start, uncompressed_crc=0,
                         uncompressed_size=len(records)))
        chunk_end = bio.tell()
        offsets: dict[int, int] = {}
        for cid, flat in chunk.msgs.items():  # flat: log time, offset, log time, ...
            offsets[cid] = bio.tell()
            length = len(flat) // 2 * MESSAGE_INDEX_ENTRY.size
            bio.write(MESSAGE_INDEX_HEAD.pack(_OP_MESSAGE_INDEX, _INDEX_BODY + length, cid,
                                              length))
            bio.write(struct.pack(f"<{len(flat)}Q", *flat))
        self._chunk_indexes.append(ChunkIndex(
            chunk_length=chunk_end - chunk_start, chunk_start_offset=chunk_start,
            compression=self.compression, compressed_size=len(data),
            message_end_time=chunk.end, message_index_length=bio.tell() - chunk_end,
            message_index_offsets=offsets, message_start_time=chunk.start,
            uncompressed_size=len(records),
        ))
        self.chunk = _PendingChunk()
        bio.flush()
        self.file_size = bio.tell()

    def close(self, serialized_metadata: str) -> None:
        """Finish the file: pending chunk, the ``rosbag2`` metadata record (its text
        ``serialized_metadata``), the summary and the footer. An empty file gets start 0."""
        if not any(self.channel_stats.values()):
            self.message_start_time = 0
            self.chunk.start = 0
        if self.chunk.bio.tell():
            self.close_chunk()
        bio = self.bio
        metadata_start = bio.tell()
        _emit(bio, Metadata("rosbag2", {"serialized_metadata": serialized_metadata}))
        metadata_end = bio.tell()
        _emit(bio, DataEnd(0))
        schema_start = bio.tell()
        _emit(bio, *self.schemas)
        channel_start = bio.tell()
        _emit(bio, *self.channels)
        chunk_start = bio.tell()
        _emit(bio, *self._chunk_indexes)
        metadata_index_start = bio.tell()
        _emit(bio, MetadataIndex(metadata_start, metadata_end - metadata_start, "rosbag2"))
        statistics_start = bio.tell()
        _emit(bio, Statistics(
            attachment_count=0, channel_count=len(self.channels),
            channel_message_counts=dict(sorted(self.channel_stats.items())),
            chunk_count=len(self._chunk_indexes),
            message_count=sum(self.channel_stats.values()),
            message_end_time=self.message_end_time, message_start_time=self.message_start_time,
            metadata_count=1, schema_count=len(self.schemas),
        ))
        summary_offset_start = bio.tell()
        groups = [
            (Opcode.SCHEMA, schema_start, channel_start),
            (Opcode.CHANNEL, channel_start, chunk_start),
            (Opcode.CHUNK_INDEX, chunk_start, metadata_index_start),
        ]
        _emit(bio, *[SummaryOffset(op, start, end - start) for op, start, end in groups
                     if start != end])
        _emit(
            bio,
            SummaryOffset(Opcode.METADATA_INDEX, metadata_index_start,
                          statistics_start - metadata_index_start),
            SummaryOffset(Opcode.STATISTICS, statistics_start,
                          summary_offset_start - statistics_start),
            Footer(schema_start, summary_offset_start, 0),
        )
        bio.write(MAGIC)
        bio.close()

    def abort(self) -> None:
        """Close the file as it is (no summary, no footer)."""
        self.bio.close()
