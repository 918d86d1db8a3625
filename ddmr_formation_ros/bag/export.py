"""Export a bag's topics to CSV files, one per topic, for pandas, MATLAB or a spreadsheet.

Each file (named after its topic: ``/robot1/ground_truth`` -> ``robot1__ground_truth.csv``)
has a header row, then one row per message in log-time order: ``time_s`` (the log time in s,
written exactly from the integer nanoseconds), then every field of the message flattened with
dotted names (``header.stamp.sec``, ``pose.pose.position.x``); arrays and sequences give one
column per element (``pose.covariance.0`` ... ``pose.covariance.35``, ``name.0``, ``name.1``).
Messages are decoded with the type definitions stored in the bag (mcap_ros2), so any topic
of any type exports; a topic that cannot be decoded is skipped and named. Service event
topics export as any topic. A sequence longer in a later message adds columns at the end;
earlier rows leave them empty. Booleans are written as 1 and 0, floats with the shortest text that
reads back as the same double.

The files are written into a temporary directory beside the target, which is renamed to the
target only when every file is complete: an error or Ctrl-C leaves nothing behind.
"""

from __future__ import annotations

import csv
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import open_bag

__all__ = ["ExportResult", "csv_name", "export_csv", "file_names", "flatten", "staged_directory",
           "time_text"]

_NS = 1_000_000_000


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_csv` wrote.

    Attributes:
        directory: the directory written.
        files: per topic, (file name, rows).
        skipped: topics that cannot be decoded -> why (no file written for them).
        short: topics of which fewer messages were found than the bag says it holds, as
            ``topic (found of expected)``; empty when the export is complete.
    """

    directory: Path
    files: dict[str, tuple[str, int]]
    skipped: dict[str, str] = field(default_factory=dict)
    short: list[str] = field(default_factory=list)


def csv_name(topic: str) -> str:
    """File name of a topic's CSV: the topic without its leading '/', '/' -> '__', '.csv'."""
    stem = topic.strip("/").replace("/", "__") or "_"
    return f"{stem}.csv"


def file_names(topics: Iterable[str]) -> dict[str, str]:
    """Each topic's CSV file name (:func:`csv_name`), made unique with ``_2``, ``_3``: '/a/b'
    and '/a__b' would otherwise share one. The names never hold a '/'."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for topic in topics:
        name, n = csv_name(topic), 1
        while name in used:
            n += 1
            name = f"{csv_name(topic)[:-4]}_{n}.csv"
        used.add(name)
        out[topic] = name
    return out


def time_text(ns: int) -> str:
    """Log time (int ns) as exact decimal seconds: 10000000 -> '0.010000000'."""
    sign = "-" if ns < 0 else ""
    whole, frac = divmod(abs(ns), _NS)
    return f"{sign}{whole}.{frac:09d}"


def flatten(msg: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """(dotted field name, value) of every primitive in a rosbags message, in field order.

    Nested messages join their names with '.', array and sequence elements get their index;
    booleans become 1 / 0, numpy scalars Python numbers.
    """
    out: list[tuple[str, Any]] = []
    _flatten_into(msg, prefix, out)
    return out


_PLAIN = (float, int, str)
"""Types of primitive values that go into a row as they are (bool, a subclass of int, does not
match: it becomes 1 / 0)."""

_FIELD_CACHE: dict[type, tuple[str, ...] | None] = {}


def _fields(value: Any) -> tuple[str, ...] | None:
    """The field names of a decoded message (rosbags dataclass or mcap_ros2 object), or None;
    looked up once per message class."""
    kind = type(value)
    try:
        return _FIELD_CACHE[kind]
    except KeyError:
        pass
    fields = getattr(kind, "__dataclass_fields__", None)
    if fields is None and hasattr(kind, "_full_text"):  # mcap_ros2's message classes
        fields = kind.__slots__
    names = None if fields is None else tuple(f for f in fields if not f.startswith("__"))
    _FIELD_CACHE[kind] = names
    return names


def _flatten_into(value: Any, name: str, out: list[tuple[str, Any]]) -> None:
    if type(value) in _PLAIN:
        out.append((name, value))
        return
    fields = _fields(value)
    if fields is not None:
        prefix = f"{name}." if name else ""
        for fname in fields:
            _flatten_into(getattr(value, fname), prefix + fname, out)
    elif isinstance(value, np.ndarray):
        items = value.tolist()
        if value.dtype == np.bool_:
            items = [int(v) for v in items]
        out.extend((f"{name}.{i}", v) for i, v in enumerate(items))
    elif isinstance(value, list | tuple | bytes | bytearray):
        if isinstance(value, bytes | bytearray) or (value and type(value[0]) in _PLAIN
                                                    and all(type(v) in _PLAIN for v in value)):
            out.extend((f"{name}.{i}", v) for i, v in enumerate(value))
        else:
            for i, item in enumerate(value):
                _flatten_into(item, f"{name}.{i}", out)
    elif isinstance(value, bool | np.bool_):
        out.append((name, int(value)))
    elif isinstance(value, np.generic):
        out.append((name, value.item()))
    else:
        out.append((name, value))


class _TopicCsv:
    """One topic's CSV being written: rows go to a body file, the header is added at the end
    (the columns are only known once every message has been seen)."""

    def __init__(self, directory: Path, name: str) -> None:
        self.path = directory / name
        self.body_path = directory / f".{name}.body"
        self._body: IO[str] = open(self.body_path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.writer(self._body, lineterminator="\n")
        self.columns: dict[str, int] = {"time_s": 0}
        self.rows = 0
        self._grown = False  # columns were added after the first row

    def write(self, log_time: int, msg: Any) -> None:
        flat = flatten(msg)
        for name, _ in flat:
            if name not in self.columns:
                self.columns[name] = len(self.columns)
                self._grown = self._grown or self.rows > 0
        row: list[Any] = [""] * len(self.columns)
        row[0] = time_text(log_time)
        for name, value in flat:
            row[self.columns[name]] = value
        self._writer.writerow(row)
        self.rows += 1

    def finish(self) -> None:
        """Write the final file (header, then the rows padded to the full width)."""
        self._body.close()
        width = len(self.columns)
        with open(self.path, "w", newline="", encoding="utf-8") as out:
            csv.writer(out, lineterminator="\n").writerow(list(self.columns))
            with open(self.body_path, newline="", encoding="utf-8") as body:
                if not self._grown:
                    shutil.copyfileobj(body, out)
                else:
                    writer = csv.writer(out, lineterminator="\n")
                    for row in csv.reader(body):
                        writer.writerow(row + [""] * (width - len(row)))
        self.body_path.unlink()

    def close(self) -> None:
        """Close the body file (after an error)."""
        self._body.close()

    def discard(self) -> None:
        """Close and remove the body file (a topic left out)."""
        self._body.close()
        self.body_path.unlink(missing_ok=True)


def _check_target(directory: Path, bag_path: Path) -> None:
    """Refuse a target that exists and is not an empty directory, or lies inside the bag.

    Raises:
        BagError: naming the directory and the reason.
    """
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise BagError(f"{directory}: exists and is not empty; choose a new directory")
    if not directory.parent.is_dir():
        raise BagError(f"{directory}: parent directory {directory.parent} does not exist")
    bag_dir = (bag_path if bag_path.is_dir() else bag_path.parent).resolve()
    target = directory.resolve()
    if bag_path.is_dir() and (target == bag_dir or bag_dir in target.parents):
        raise BagError(f"{directory}: inside the bag {bag_path}; the bag is never modified")


def _normalized(topics: Iterable[str]) -> list[str]:
    """Topics with a leading '/' (so 'robot1/odom' names '/robot1/odom'), duplicates dropped."""
    out: list[str] = []
    for t in topics:
        name = t if t.startswith("/") else f"/{t}"
        if name not in out:
            out.append(name)
    return out


@contextmanager
def staged_directory(target: Path, bag_path: Path) -> Iterator[Path]:
    """A new temporary directory beside ``target``, renamed to ``target`` when the block
    completes; removed, with what was written in it, when it raises (or on Ctrl-C).

    Raises:
        BagError: ``target`` is not a place to write to (see :func:`_check_target`), or it
            cannot be created or written (naming it and the reason).
    """
    _check_target(target, bag_path)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    except OSError as err:
        raise BagError(f"{target}: cannot create ({err.strerror or err})") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o777 & ~umask)  # as a plain mkdir would (mkdtemp makes it 0700)
        yield tmp
        os.replace(tmp, target)  # replaces an empty directory, atomically
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(exc, OSError):
            raise BagError(f"{target}: cannot write ({exc.strerror or exc})") from None
        raise


def export_csv(bag: str | os.PathLike[str], directory: str | os.PathLike[str],
               topics: Sequence[str] | None = None) -> ExportResult:
    """Write one CSV per topic of ``bag`` (all topics, or ``topics``) into new ``directory``.

    Raises:
        BagError: the bag cannot be read, a topic is not in it, or ``directory`` exists and is
            not empty (or its parent does not exist). Nothing is left behind on error.
    """
    bag_path, target = Path(bag), Path(directory)
    with open_bag(bag_path) as opened:
        present = sorted({**opened.topics, **opened.services})
        wanted = present if topics is None else _normalized(topics)
        missing = [t for t in wanted if t not in present]
        if missing:
            raise BagError(
                f"{bag_path}: no topic {', '.join(missing)} in the bag "
                f"(it has {', '.join(present) or 'none'})"
            )
        writers: dict[str, _TopicCsv] = {}
        try:
            with staged_directory(target, bag_path) as tmp:
                for topic, name in file_names(wanted).items():
                    writers[topic] = _TopicCsv(tmp, name)
                skipped: dict[str, str] = {}
                for topic, _, log_time, msg in opened.messages(wanted, skipped.__setitem__):
                    writers[topic].write(log_time, msg)
                for topic in skipped:
                    writers.pop(topic).discard()
                for w in writers.values():
                    w.finish()
        except BaseException:
            for w in writers.values():
                w.close()
            raise
    rows = {t: w.rows for t, w in writers.items()}
    short = opened.shortfall(rows)
    claimed = int((opened.metadata or {}).get("message_count") or 0)
    if topics is None and not skipped and sum(rows.values()) < claimed:
        short.append(f"all topics ({sum(rows.values())} of {claimed} in metadata.yaml)")
    return ExportResult(target, {t: (w.path.name, w.rows) for t, w in writers.items()},
                        skipped, short)
