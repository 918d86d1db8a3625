"""Indexed, vectorized access to the messages of chosen channels of an MCAP file.

The mcap library reads the summary (channels, schemas, statistics, chunk indexes); the
message index records that follow each chunk then give every wanted message's offset inside
its chunk, so the payloads of one channel are located with numpy, without parsing the other
records in Python. :func:`read_channels` returns, per topic, where each payload lies in one
byte buffer (the file mapped into memory, or the decompressed chunks); :func:`gather` cuts
the same byte range out of every payload at once, for decoders of fixed-layout messages.

Anything unexpected (no summary, no message index, an offset that does not point at a
Message record of the channel, counts that disagree with the statistics) raises
:class:`IndexUnusable`; the caller then falls back to reading the file record by record.
"""

from __future__ import annotations

import mmap
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ddmr_formation_ros.bag.mcap_format import (
    MESSAGE_HEAD,
    MESSAGE_INDEX_ENTRY,
    MESSAGE_INDEX_HEAD,
    RECORD_HEAD,
    Opcode,
    chunk_records_start,
)

if TYPE_CHECKING:
    from mcap.summary import Summary

__all__ = [
    "ChannelPayloads", "IndexUnusable", "gather", "read_at", "read_channels", "same_bytes",
]

_MESSAGE_HEAD = MESSAGE_HEAD.size
_INDEX_HEAD = MESSAGE_INDEX_HEAD.size
_ENTRY = MESSAGE_INDEX_ENTRY.size
_LENGTH_AT = struct.calcsize("<B")
"""Offset of a record's length after its start (the opcode comes first)."""
_RECORD_HEAD = RECORD_HEAD.size
_CHANNEL_AT = _RECORD_HEAD
"""Offset of the channel id in a Message or MessageIndex record."""


class IndexUnusable(Exception):
    """The file cannot be read through its indexes (the message says why)."""


@dataclass(frozen=True)
class ChannelPayloads:
    """Where the messages of one topic lie, in log-time order (ties: file order).

    Attributes:
        topic: the channel's topic.
        log_time: log times (int ns), shape (N,).
        start: offset of each payload (the CDR bytes) in ``buffer``, shape (N,).
        size: payload sizes (bytes), shape (N,).
        buffer: the bytes the offsets point into.
    """

    topic: str
    log_time: NDArray[np.int64]
    start: NDArray[np.int64]
    size: NDArray[np.int64]
    buffer: NDArray[np.uint8]

    def payload(self, i: int) -> bytes:
        """The serialized message i."""
        s = int(self.start[i])
        return self.buffer[s:s + int(self.size[i])].tobytes()


def _sliding(buf: NDArray[np.uint8], itemsize: int) -> NDArray[np.void]:
    """A view of ``buf`` whose item i is the bytes [i, i + itemsize): one item per byte offset.

    Indexing it with byte offsets copies whole unaligned values in one numpy operation.
    """
    count = buf.size - itemsize + 1
    if count <= 0:
        return np.zeros(0, dtype=np.dtype((np.void, itemsize)))
    return np.ndarray(shape=(count,), dtype=np.dtype((np.void, itemsize)), buffer=buf,
                      offset=0, strides=(1,))


def read_at(buf: NDArray[np.uint8], at: NDArray[np.int64], dtype: str, n: int = 1
            ) -> NDArray[Any]:
    """n consecutive little-endian values of ``dtype`` at each byte offset of ``at``, shape
    (len(at), n).

    Raises:
        IndexError: a value does not lie inside ``buf``.
    """
    dt = np.dtype(dtype)
    items = _sliding(buf, dt.itemsize * n)[at]
    return items.view(dt).reshape(at.size, n)


def gather(p: ChannelPayloads, offset: int, dtype: str, n: int,
           rows: NDArray[np.int64] | None = None) -> NDArray[Any]:
    """n values of ``dtype`` at byte ``offset`` of every payload (or of the payloads ``rows``),
    shape (N, n). The caller makes sure the payloads are long enough."""
    start = p.start if rows is None else p.start[rows]
    return read_at(p.buffer, start + offset, dtype, n)


def same_bytes(p: ChannelPayloads, offset: int, expected: bytes, rows: NDArray[np.int64]
               ) -> NDArray[np.bool_]:
    """Whether bytes [offset, offset + len(expected)) of each payload of ``rows`` are
    ``expected``. The caller makes sure the payloads are long enough."""
    if not expected:
        return np.ones(rows.size, dtype=bool)
    items = _sliding(p.buffer, len(expected))[p.start[rows] + offset]
    return items == np.frombuffer(expected, dtype=items.dtype)[0]


def _buffer_of(path: Path) -> NDArray[np.uint8]:
    """The file's bytes, memory-mapped read only (unmapped when the last array goes)."""
    with open(path, "rb") as f:
        if os.fstat(f.fileno()).st_size == 0:
            raise IndexUnusable(f"{path}: empty")
        return np.frombuffer(mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ), dtype=np.uint8)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """One chunk's records, uncompressed."""
    if compression == "zstd":
        import zstandard

        return zstandard.decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise IndexUnusable(f"unsupported chunk compression {compression!r}")


def read_channels(path: Path, select: Callable[[str], bool]) -> dict[str, ChannelPayloads]:
    """Locate every message of the topics ``select`` accepts in MCAP file ``path`` by its indexes.

    Every selected topic of the file is in the result, also one without messages.

    Raises:
        IndexUnusable: the file has no usable summary or message indexes.
        OSError: the file cannot be read.
    """
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader

    with open(path, "rb") as f:
        try:
            summary = SeekingReader(f).get_summary()
        except (McapError, struct.error, ValueError, EOFError, OSError) as err:
            raise IndexUnusable(f"{path}: no readable summary ({err})") from None
    if summary is None or not summary.chunk_indexes:
        raise IndexUnusable(f"{path}: no summary or no chunk index")
    channels = {cid: ch.topic for cid, ch in summary.channels.items() if select(ch.topic)}
    if not channels:
        return {}
    # The map stays open as long as a result's buffer refers to it (it closes with them).
    return _locate(path, summary, channels, _buffer_of(path))


def _locate(path: Path, summary: Summary, channels: dict[int, str], file_buf: NDArray[np.uint8]
            ) -> dict[str, ChannelPayloads]:
    """Body of :func:`read_channels` with the file mapped."""
    chunks = sorted(
        (c for c in summary.chunk_indexes
         if any(cid in c.message_index_offsets for cid in channels)),
        key=lambda c: c.chunk_start_offset,
    )
    total = file_buf.size
    compressed = any(c.compression for c in chunks)
    pieces: list[NDArray[np.uint8]] = []  # the chunks' records, when they are decompressed
    base = 0  # offset of the current chunk's records in the buffer of the result
    # per channel: (index log times, message record offsets in the buffer, end of its chunk)
    found: dict[int, list[tuple[NDArray[np.uint64], NDArray[np.int64], int]]] = {
        cid: [] for cid in channels
    }
    for chunk in chunks:
        head = chunk.chunk_start_offset
        records_start = chunk_records_start(head, chunk.compression)
        records_end = records_start + chunk.compressed_size
        if records_end > total or file_buf[head] != Opcode.CHUNK:
            raise IndexUnusable(f"{path}: chunk at {head} is not where the index says")
        if compressed:
            raw = file_buf[records_start:records_end]
            if chunk.compression:
                raw = np.frombuffer(
                    _decompress(chunk.compression, raw.tobytes(), chunk.uncompressed_size),
                    dtype=np.uint8,
                )
            if raw.size != chunk.uncompressed_size:
                raise IndexUnusable(f"{path}: chunk at {head} has the wrong size")
            pieces.append(raw)
        else:
            if chunk.compressed_size != chunk.uncompressed_size:
                raise IndexUnusable(f"{path}: chunk at {head} has the wrong size")
            base = records_start
        end = base + chunk.uncompressed_size
        for cid in channels:
            at = chunk.message_index_offsets.get(cid)
            if at is None:
                continue
            if at + _INDEX_HEAD > total or file_buf[at] != Opcode.MESSAGE_INDEX:
                raise IndexUnusable(f"{path}: message index at {at} is missing")
            _, _, _, length = MESSAGE_INDEX_HEAD.unpack_from(file_buf, at)
            if at + _INDEX_HEAD + length > total or length % _ENTRY:
                raise IndexUnusable(f"{path}: message index at {at} is truncated")
            entries = file_buf[at + _INDEX_HEAD:at + _INDEX_HEAD + length].view("<u8")
            entries = entries.reshape(-1, 2)
            found[cid].append((entries[:, 0], entries[:, 1].astype(np.int64) + base, end))
        if compressed:
            base += chunk.uncompressed_size
    buffer = np.concatenate(pieces) if compressed else file_buf
    stats = summary.statistics
    by_topic: dict[str, list[tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]]] = {}
    for cid, topic in channels.items():
        segs = found[cid]
        log_time = np.concatenate([s[0] for s in segs]).astype(np.int64) if segs else _EMPTY
        at = np.concatenate([s[1] for s in segs]) if segs else _EMPTY
        ends = np.concatenate([np.full(s[1].size, s[2]) for s in segs]) if segs else _EMPTY
        if stats is not None and stats.channel_message_counts.get(cid, at.size) != at.size:
            raise IndexUnusable(f"{path}: index of {topic} disagrees with the statistics")
        if at.size:
            if at.min() < 0 or (at + _MESSAGE_HEAD > ends).any():
                raise IndexUnusable(f"{path}: message offset outside its chunk")
            ops = buffer[at]
            lengths = read_at(buffer, at + _LENGTH_AT, "<u8")[:, 0].astype(np.int64)
            ids = read_at(buffer, at + _CHANNEL_AT, "<u2")[:, 0]
            if (ops != Opcode.MESSAGE).any() or (ids != cid).any() or (
                lengths < _MESSAGE_HEAD - _RECORD_HEAD
            ).any() or (at + _RECORD_HEAD + lengths > ends).any():
                raise IndexUnusable(f"{path}: message index of {topic} is wrong")
            size = lengths - (_MESSAGE_HEAD - _RECORD_HEAD)
        else:
            size = _EMPTY
        by_topic.setdefault(topic, []).append((log_time, at + _MESSAGE_HEAD, size))
    out: dict[str, ChannelPayloads] = {}
    for topic, segs in by_topic.items():
        log_time = np.concatenate([s[0] for s in segs])
        start = np.concatenate([s[1] for s in segs])
        size = np.concatenate([s[2] for s in segs])
        order = np.argsort(log_time, kind="stable")
        out[topic] = ChannelPayloads(topic, log_time[order], start[order], size[order], buffer)
    return out


_EMPTY = np.zeros(0, dtype=np.int64)
