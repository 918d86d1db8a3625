"""What the bag writer relies on from rosbags internals, and the constraints file.

``bag/writer.py`` builds on names rosbags' MCAP storage does not export publicly
(``PendingChunk``, ``write_record``, ``McapWriter``'s attributes ...). A rosbags release that
changes them fails here, naming the package and the name, instead of in a recording.
"""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
WRITER = ROOT / "ddmr_formation_ros" / "bag" / "writer.py"

# name in rosbags.rosbag2.storage_mcap -> the parameters the writer passes (in order)
SIGNATURES = {
    "PendingChunk": ["message_start_time", "message_end_time", "bio", "msgs"],
    "write_record": ["bio", "op_", "record"],
    "write_string": ["bio", "string"],
    "write_channel": ["bio", "channel", "schemas"],
    "write_schema": ["bio", "schema"],
    "Channel": ["id", "schema", "topic", "message_encoding", "metadata"],
    "Schema": ["id", "name", "encoding", "data"],
    "McapWriter": ["path", "compression"],
}
MCAP_WRITER_METHODS = ("close", "close_chunk", "write", "add_connection")
MCAP_WRITER_ATTRIBUTES = ("bio", "chunk", "chunks", "schemas", "channels", "compression",
                          "compressor", "message_start_time", "message_end_time",
                          "channel_stats")


def _imported_from_storage() -> set[str]:
    """The names writer.py imports from rosbags.rosbag2.storage_mcap."""
    tree = ast.parse(WRITER.read_text(encoding="utf-8"))
    return {alias.name for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module == "rosbags.rosbag2.storage_mcap"
            for alias in node.names}


def test_every_internal_name_the_writer_imports_is_checked() -> None:
    assert _imported_from_storage() <= set(SIGNATURES), (
        "bag/writer.py imports rosbags internals this test does not check: "
        f"{sorted(_imported_from_storage() - set(SIGNATURES))}")


@pytest.mark.parametrize("name", sorted(SIGNATURES))
def test_rosbags_internal_exists_with_the_signature_used(name: str) -> None:
    import rosbags
    from rosbags.rosbag2 import storage_mcap

    version = getattr(rosbags, "__version__", "") or _version("rosbags")
    obj = getattr(storage_mcap, name, None)
    assert obj is not None, f"rosbags {version}: rosbags.rosbag2.storage_mcap.{name} is gone"
    params = [p for p in inspect.signature(obj).parameters if p != "self"]
    assert params == SIGNATURES[name], (
        f"rosbags {version}: rosbags.rosbag2.storage_mcap.{name}{inspect.signature(obj)} "
        f"changed (bag/writer.py passes {SIGNATURES[name]})")


def test_rosbags_mcap_writer_members_used() -> None:
    from rosbags.rosbag2.storage_mcap import McapWriter

    missing = [m for m in MCAP_WRITER_METHODS if not callable(getattr(McapWriter, m, None))]
    assert not missing, f"rosbags: McapWriter lost {missing}, which bag/writer.py overrides"
    source = inspect.getsource(McapWriter.__init__)
    gone = [a for a in MCAP_WRITER_ATTRIBUTES if f"self.{a}" not in source]
    assert not gone, f"rosbags: McapWriter.__init__ no longer sets {gone} (bag/writer.py uses)"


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
