"""What the bag writer relies on from rosbags and the mcap library, and the constraints file.

The MCAP container is written with the mcap library's records (``bag/mcap_format.py``: their
fields, ``RecordBuilder``, ``Opcode``); rosbags is used only through ``bag/_rosbags.py``
(its type store). A release that changes what is used fails here, naming the package and the
name, instead of in a recording.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BAG = ROOT / "ddmr_formation_ros" / "bag"

WRITER_SIDE = ("writer.py", "reindex.py", "mcap_format.py", "qos.py", "metadata.py")
"""The writer and reindex's modules: none of them imports rosbags (``_rosbags.py`` does)."""

# mcap.records class -> the fields mcap_format.py fills (a dataclass's fields, in order)
RECORD_FIELDS = {
    "Header": ["profile", "library"],
    "Schema": ["id", "data", "encoding", "name"],
    "Channel": ["id", "topic", "message_encoding", "metadata", "schema_id"],
    "Chunk": ["compression", "data", "message_end_time", "message_start_time",
              "uncompressed_crc", "uncompressed_size"],
    "ChunkIndex": ["chunk_length", "chunk_start_offset", "compression", "compressed_size",
                   "message_end_time", "message_index_length", "message_index_offsets",
                   "message_start_time", "uncompressed_size"],
    "Metadata": ["name", "metadata"],
    "MetadataIndex": ["offset", "length", "name"],
    "DataEnd": ["data_section_crc"],
    "Statistics": ["attachment_count", "channel_count", "channel_message_counts",
                   "chunk_count", "message_count", "message_end_time", "message_start_time",
                   "metadata_count", "schema_count"],
    "SummaryOffset": ["group_opcode", "group_start", "group_length"],
    "Footer": ["summary_start", "summary_offset_start", "summary_crc"],
}


def _rosbags_imports(path: Path) -> list[str]:
    """The rosbags modules ``path`` imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    found += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    return [m for m in found if m.split(".")[0] == "rosbags"]


@pytest.mark.parametrize("name", WRITER_SIDE)
def test_the_writer_side_uses_rosbags_only_through_one_file(name: str) -> None:
    assert not _rosbags_imports(BAG / name), (
        f"bag/{name} imports {_rosbags_imports(BAG / name)}: use bag/_rosbags.py")


def test_rosbags_type_store_offers_what_the_writer_uses() -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    version = _version("rosbags")
    for method, params in (("generate_msgdef", ["typename", "ros_version"]),
                           ("hash_rihs01", ["typ"])):
        found = list(inspect.signature(getattr(store, method)).parameters)
        assert found[:len(params)] == params, (
            f"rosbags {version}: Typestore.{method}{inspect.signature(getattr(store, method))} "
            f"changed (bag/_rosbags.py passes {params})")


@pytest.mark.parametrize("name", sorted(RECORD_FIELDS))
def test_mcap_record_has_the_fields_used(name: str) -> None:
    from mcap import records

    version = _version("mcap")
    cls = getattr(records, name, None)
    assert cls is not None, f"mcap {version}: mcap.records.{name} is gone"
    fields = [f.name for f in dataclasses.fields(cls)]
    assert fields == RECORD_FIELDS[name], (
        f"mcap {version}: mcap.records.{name} fields {fields} changed "
        f"(bag/mcap_format.py fills {RECORD_FIELDS[name]})")
    assert callable(getattr(cls, "write", None)), f"mcap {version}: {name}.write is gone"


def test_mcap_builder_opcodes_and_sizes() -> None:
    from mcap.data_stream import RecordBuilder

    from ddmr_formation_ros.bag import mcap_format as m

    builder = RecordBuilder()
    builder.write_prefixed_string("ab")
    assert builder.end() == b"\x02\x00\x00\x00ab"
    assert m.MAGIC == b"\x89MCAP0\r\n" and m.FOOTER_SIZE == 1 + 8 + 8 + 8 + 4
    assert (m.Opcode.MESSAGE, m.Opcode.CHUNK, m.Opcode.MESSAGE_INDEX) == (0x05, 0x06, 0x07)
    assert (m.RECORD_HEAD.size, m.MESSAGE_HEAD.size, m.MESSAGE_INDEX_HEAD.size,
            m.MESSAGE_INDEX_ENTRY.size, m.CHUNK_HEAD.size) == (9, 31, 15, 16, 41)


def _version(name: str) -> str:
    from importlib.metadata import version

    return version(name)


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_constraints_pin_every_requirement_exactly() -> None:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints.txt: {line!r} is not name==version"
            pins[_canonical(name)] = version
    for req_file in ("requirements.txt", "requirements-dev.txt"):
        for line in (ROOT / req_file).read_text().splitlines():
            line = line.split("#")[0].strip()
            if line:
                name = _canonical(re.split(r"[\[=<>!~ ]", line, maxsplit=1)[0])
                assert name in pins, f"{req_file}: {name} has no exact version in constraints.txt"
    assert "-c constraints.txt" in (ROOT / "Makefile").read_text()
