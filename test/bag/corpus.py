"""A corpus of bags written the way other people's tools write them, built in the test session.

Writers: the ``mcap`` library (chunked lz4/zstd or not, with or without statistics, summary,
repeated channels), rosbags' rosbag2 writer, metadata.yaml edited to versions 4 to 9 or
missing, service-event channels (``srv/..._Event`` types, ``ros2msg`` schemas), type names
of the older ``pkg/Type`` form, a type no installed package defines, and files cut at many
offsets (inside chunks too). Every item knows what the mcap library reads in it.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import serialize_dynamic

STRING = ("std_msgs/msg/String", "string data")
INT32 = ("std_msgs/msg/Int32", "int32 data")
UNKNOWN = ("corpus_pkg/msg/Unknown", "float64 x\nint32[] ys\nstring label\nuint8[] raw")
_SEP = "=" * 80
EVENT = (
    "example_interfaces/srv/AddTwoInts_Event",
    "\n".join([
        "service_msgs/ServiceEventInfo info",
        "AddTwoInts_Request[<=1] request",
        "AddTwoInts_Response[<=1] response",
        _SEP, "MSG: service_msgs/ServiceEventInfo",
        "uint8 REQUEST_SENT = 0", "uint8 REQUEST_RECEIVED = 1", "uint8 RESPONSE_SENT = 2",
        "uint8 RESPONSE_RECEIVED = 3", "uint8 event_type", "builtin_interfaces/Time stamp",
        "char[16] client_gid", "int64 sequence_number",
        _SEP, "MSG: builtin_interfaces/Time", "int32 sec", "uint32 nanosec",
        _SEP, "MSG: example_interfaces/AddTwoInts_Request", "int64 a", "int64 b",
        _SEP, "MSG: example_interfaces/AddTwoInts_Response", "int64 sum",
    ]),
)
SERVICE_TOPIC = "/add/_service_event"
MAGIC = b"\x89MCAP0\r\n"
COUNTS = {"/chatter": 60, "/num": 50, "/custom": 40}
"""The plain topics of most items and their message counts (150 in all)."""


def _payload(type_name: str, text: str, k: int) -> bytes:
    name, text = _plain_names(type_name), _plain_names(text)
    encode = serialize_dynamic(name, text)[name]
    values: dict[str, object]
    if type_name.endswith("String"):
        values = {"data": f"hello {k}"}
    elif type_name.endswith("Int32"):
        values = {"data": k}
    elif type_name.endswith("Unknown"):
        values = {"x": k * 0.5, "ys": list(range(k % 4)), "label": f"l{k}", "raw": bytes([k % 256])}
    else:
        values = {"info": {"event_type": k % 4, "stamp": {"sec": k, "nanosec": 0},
                           "client_gid": [0] * 16, "sequence_number": k // 4},
                  "request": [{"a": k, "b": 2}] if k % 4 < 2 else [],
                  "response": [{"sum": k + 2}] if k % 4 >= 2 else []}
    return encode(values)


def _plain_names(text: str) -> str:
    """Service type names without the underscore mcap_ros2's parser refuses (same CDR)."""
    return re.sub(r"_(Event|Request|Response)\b", r"\1", text)


def topics_of(service: bool = False, old_names: bool = False
              ) -> list[tuple[str, str, str, int]]:
    """(topic, type name, schema text, count) of an item."""
    string_name = "std_msgs/String" if old_names else STRING[0]
    out = [("/chatter", string_name, STRING[1], 60), ("/num", INT32[0], INT32[1], 50),
           ("/custom", UNKNOWN[0], UNKNOWN[1], 40)]
    if service:
        out.append((SERVICE_TOPIC, EVENT[0], EVENT[1], 10))
    return out


def write_mcap(path: Path, *, compression: str = "zstd", chunked: bool = True,
               statistics: bool = True, repeat_channels: bool = True, summary: bool = True,
               profile: str = "ros2", encoding: str = "cdr", service: bool = False,
               old_names: bool = False, chunk_size: int = 1500,
               schemaless: str = "") -> None:
    """Write one MCAP file with the mcap library's writer (interleaved topics, 1 ms apart).

    ``schemaless``: a topic written without a schema (schema id 0).
    """
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]
    topics = topics_of(service, old_names)
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=comp, use_chunking=chunked,
                   use_statistics=statistics, repeat_channels=repeat_channels,
                   repeat_schemas=repeat_channels)
        w.start(profile=profile, library="corpus")
        ids = {}
        for topic, type_name, text, _ in topics:
            sid = 0 if topic == schemaless else w.register_schema(type_name, "ros2msg",
                                                                  text.encode())
            ids[topic] = w.register_channel(topic, encoding, sid, {"offered_qos_profiles": ""})
        t = 1_000_000_000
        left = {topic: n for topic, _, _, n in topics}
        k = 0
        while any(left.values()):
            for topic, type_name, text, _ in topics:
                if left[topic]:
                    left[topic] -= 1
                    w.add_message(ids[topic], log_time=t, data=_payload(type_name, text, k),
                                  publish_time=t, sequence=k)
                    t += 1_000_000
                    k += 1
        w.finish()
    if not summary:
        strip_summary(path)


def strip_summary(path: Path) -> None:
    """Drop the summary section: a complete file whose footer points at no summary."""
    data = path.read_bytes()
    summary_start = int.from_bytes(data[-8 - 20:-8 - 12], "little")
    end = summary_start or len(data) - 8 - 29
    footer = bytes([0x02]) + (20).to_bytes(8, "little") + bytes(20)
    path.write_bytes(data[:end] + footer + MAGIC)


def write_metadata(bag: Path, version: int, *, layout: str = "relative",
                   message_count: int | None = None) -> None:
    """A rosbag2 metadata.yaml of ``version`` for the MCAP files in ``bag``.

    ``layout``: ``relative`` (relative_file_paths, plus files from version 5), ``prefixed``
    (relative paths with the bag directory's name in front, as early rosbag2 wrote them).
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    names = sorted(p.name for p in bag.glob("*.mcap"))
    counts: Counter[str] = Counter()
    types: dict[str, tuple[str, str]] = {}
    start, end = None, 0
    for name in names:
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        with (bag / name).open("rb") as f:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = record.topic
                    types[record.topic] = (schemas.get(record.schema_id, ""),
                                           record.message_encoding)
                elif isinstance(record, Message):
                    counts[channels[record.channel_id]] += 1
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = max(end, record.log_time)
    paths = [f"{bag.name}/{n}" for n in names] if layout == "prefixed" else names
    info: dict[str, object] = {
        "version": version, "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - (start or 0)},
        "starting_time": {"nanoseconds_since_epoch": start or 0},
        "message_count": sum(counts.values()) if message_count is None else message_count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t, "type": types[t][0],
                                "serialization_format": types[t][1],
                                "offered_qos_profiles": ""},
             "message_count": n} for t, n in counts.items()],
        "compression_format": "", "compression_mode": "", "relative_file_paths": paths,
    }
    if version >= 5:
        info["files"] = [{"path": n, "starting_time": {"nanoseconds_since_epoch": start or 0},
                          "duration": {"nanoseconds": end - (start or 0)},
                          "message_count": sum(counts.values())} for n in names]
    if version >= 6:
        info["custom_data"] = {"corpus": "yes"} if version % 2 else None
    if version >= 8:
        info["ros_distro"] = "rolling"
    (bag / "metadata.yaml").write_text(
        yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))


def mcap_counts(files: list[Path]) -> Counter[str]:
    """Messages per topic as the mcap library's stream reader reads the complete files."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    counts: Counter[str] = Counter()
    for path in files:
        topics: dict[int, str] = {}
        with path.open("rb") as f:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    counts[topics[record.channel_id]] += 1
    return counts


def whole_messages_before(path: Path, cut: int) -> int:
    """Messages of complete file ``path`` lying wholly before byte ``cut``: top-level ones,
    those of compressed chunks that end before it, those inside uncompressed chunks."""
    data = path.read_bytes()
    offset, count = 8, 0
    while offset + 9 <= len(data):
        op = data[offset]
        length = int.from_bytes(data[offset + 1:offset + 9], "little")
        end = offset + 9 + length
        if op == 0x05 and end <= cut:
            count += 1
        elif op == 0x06:
            p = offset + 9 + 8 + 8 + 8 + 4
            clen = int.from_bytes(data[p:p + 4], "little")
            compression = data[p + 4:p + 4 + clen]
            p += 4 + clen
            rlen = int.from_bytes(data[p:p + 8], "little")
            p += 8
            if compression:
                if end <= cut:
                    count += _messages_in(path, offset)
            else:
                q = p
                while q + 9 <= p + rlen:
                    inner = q + 9 + int.from_bytes(data[q + 1:q + 9], "little")
                    if data[q] == 0x05 and inner <= cut:
                        count += 1
                    q = inner
        offset = end
        if op == 0x02:
            break
    return count


def _messages_in(path: Path, chunk_offset: int) -> int:
    """Messages of the (complete) chunk record at ``chunk_offset`` of ``path``."""
    from io import BytesIO

    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    with path.open("rb") as f:
        f.seek(chunk_offset)
        head = f.read(9)
        body = f.read(int.from_bytes(head[1:], "little"))
    stream = BytesIO(MAGIC + head + body)
    chunk = next(r for r in StreamReader(stream, emit_chunks=True).records
                 if isinstance(r, Chunk))
    return sum(isinstance(r, Message) for r in breakup_chunk(chunk))


def sha256(path: Path) -> str:
    """Digest of a file, or of every file of a directory (names and bytes)."""
    h = hashlib.sha256()
    for p in sorted([path] if path.is_file() else path.rglob("*")):
        if p.is_file():
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


@dataclass
class Item:
    """One corpus bag: its path, the counts the mcap library reads, what is expected."""

    name: str
    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    services: dict[str, int] = field(default_factory=dict)
    readable: bool = True
    """The read tools succeed (exit 0) on it."""
    recoverable: int | None = None
    """Damaged: whole messages reindex must recover (None: not damaged)."""
    claims_more: bool = False
    """Its metadata says it holds more messages than its files do."""
    undecodable: tuple[str, ...] = ()
    """Topics that cannot be decoded (no schema, a type rosbags does not know)."""


def _dir(root: Path, name: str, make: Callable[[Path], None]) -> Path:
    bag = root / name
    bag.mkdir()
    make(bag)
    return bag


def build(root: Path) -> list[Item]:
    """Write the corpus under ``root``; return its items."""
    items: list[Item] = []

    def add(name: str, path: Path, **kw: object) -> None:
        files = [path] if path.is_file() else sorted(path.glob("*.mcap"))
        counts = mcap_counts(files) if kw.get("recoverable") is None else Counter()
        services = {t: n for t, n in counts.items() if t.endswith("/_service_event")}
        plain = {t: n for t, n in counts.items() if t not in services}
        items.append(Item(name, path, plain, services, **kw))  # type: ignore[arg-type]

    variants = {
        "mcap-zstd": {}, "mcap-lz4": {"compression": "lz4"},
        "mcap-unchunked": {"chunked": False}, "mcap-nostats": {"statistics": False},
        "mcap-nosummary": {"summary": False},
        "mcap-nosummary-unchunked": {"summary": False, "chunked": False},
        "mcap-norepeat": {"repeat_channels": False},
        "mcap-stats-no-channels": {"repeat_channels": False, "compression": "none"},
        "mcap-oldnames": {"old_names": True}, "mcap-services": {"service": True},
        "mcap-schemaless": {"schemaless": "/custom"},
    }
    for name, kw in variants.items():
        path = root / f"{name}.mcap"
        write_mcap(path, **kw)  # type: ignore[arg-type]
        add(name, path, undecodable=(kw["schemaless"],) if "schemaless" in kw else ())
    for version in range(4, 10):
        bag = _dir(root, f"meta-v{version}", lambda b: write_mcap(b / "bag_0.mcap", service=True))
        write_metadata(bag, version)
        add(f"meta-v{version}", bag)
    bag = _dir(root, "meta-prefixed", lambda b: write_mcap(b / "bag_0.mcap"))
    write_metadata(bag, 4, layout="prefixed")
    add("meta-prefixed", bag)
    bag = _dir(root, "meta-claims-more", lambda b: write_mcap(b / "bag_0.mcap"))
    write_metadata(bag, 9, message_count=200)
    add("meta-claims-more", bag, claims_more=True)
    bag = _dir(root, "no-metadata", lambda b: write_mcap(b / "bag_0.mcap", compression="lz4"))
    add("no-metadata", bag)
    bag = _dir(root, "dir-nosummary", lambda b: write_mcap(b / "bag_0.mcap", summary=False))
    add("dir-nosummary", bag)
    bag = _dir(root, "dir-stats-no-channels",
               lambda b: write_mcap(b / "bag_0.mcap", repeat_channels=False))
    add("dir-stats-no-channels", bag)
    bag = _dir(root, "two-files", lambda b: (write_mcap(b / "bag_0.mcap"),
                                             write_mcap(b / "bag_1.mcap", statistics=False)))
    write_metadata(bag, 9)
    add("two-files", bag)
    add("rosbags-writer", _rosbags_bag(root / "rosbags-writer"))
    other = root / "profile-other.mcap"
    write_mcap(other, profile="other", encoding="json")
    add("profile-other", other, readable=False)
    for base, kw in (("none", {"compression": "none"}), ("zstd", {})):
        full = root / f"full-{base}.mcap"
        write_mcap(full, chunk_size=4000, **kw)  # type: ignore[arg-type]
        size = full.stat().st_size
        for frac in (0.1, 0.35, 0.5, 0.8, 0.97):
            cut = int(size * frac)
            bag = root / f"cut-{base}-{int(frac * 100)}"
            bag.mkdir()
            (bag / "bag_0.mcap").write_bytes(full.read_bytes()[:cut])
            add(bag.name, bag, readable=False, recoverable=whole_messages_before(full, cut))
        full.unlink()
    return items


def _rosbags_bag(bag: Path) -> Path:
    """A bag written by rosbags' rosbag2 writer (version 8, mcap), two Jazzy types."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    Int32 = store.types["std_msgs/msg/Int32"]
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        a = w.add_connection("/chatter", String.__msgtype__, typestore=store)
        b = w.add_connection("/num", Int32.__msgtype__, typestore=store)
        for k in range(60):
            w.write(a, 1_000_000_000 + k * 1_000_000,
                    store.serialize_cdr(String(data=f"s{k}"), String.__msgtype__))
        for k in range(50):
            w.write(b, 1_000_500_000 + k * 1_000_000,
                    store.serialize_cdr(Int32(data=k), Int32.__msgtype__))
    return bag


def copy(item: Item, dest: Path) -> Path:
    """A copy of the item's bag under ``dest`` (for the tool that may write)."""
    target = dest / item.path.name
    if item.path.is_dir():
        shutil.copytree(item.path, target)
    else:
        shutil.copy2(item.path, target)
    return target


@dataclass
class Outcome:
    """What one command did: exit status, stdout, stderr, and a traceback if it raised."""

    rc: int
    out: str
    err: str
    traceback: str = ""

    def summary(self) -> str:
        """One short line: exit status and the first line of stderr (or of the traceback)."""
        if self.traceback:
            return f"traceback: {self.traceback.strip().splitlines()[-1][:90]}"
        first = self.err.strip().splitlines()[0] if self.err.strip() else ""
        return f"exit {self.rc}" + (f": {first[:110]}" if first else "")


def run_cli(args: list[str]) -> Outcome:
    """Run ``ddmr-formation ARGS`` in this process, capturing its output and any traceback."""
    import contextlib
    import io
    import traceback

    from ddmr_formation_ros.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(args)
        except SystemExit as exc:
            rc = int(exc.code or 0)
        except Exception:
            return Outcome(-1, out.getvalue(), err.getvalue(), traceback.format_exc())
    return Outcome(rc, out.getvalue(), err.getvalue())


TOOLS = ("info", "export", "export-topic", "metrics", "reindex")


def run_tool(item: Item, tool: str, scratch: Path) -> Outcome:
    """Run one tool on the item (reindex on a copy under ``scratch``)."""
    bag = str(item.path)
    if tool == "info":
        return run_cli(["info", bag])
    if tool == "export":
        return run_cli(["export", bag, "--csv", str(scratch / f"{item.name}-all")])
    if tool == "export-topic":
        return run_cli(["export", bag, "--csv", str(scratch / f"{item.name}-one"),
                        "--topics", "/num"])
    if tool == "metrics":
        return run_cli(["metrics", bag])
    target = scratch / f"reindex-{item.name}"
    target.mkdir()
    return run_cli(["reindex", str(copy(item, target))])
