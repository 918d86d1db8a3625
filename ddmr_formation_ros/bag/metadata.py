"""metadata.yaml, the rosbag2 bag directory's description: read and written here only.

:func:`load_metadata` reads it strictly, as rosbag2 does (versions 1 to 9, MCAP storage),
for opening a bag; :func:`previous_metadata` reads it leniently ({} when missing or broken)
for what a rebuild keeps; :func:`topic_entries` lists its topics. :func:`write_metadata`
writes it as Jazzy's recorder does (rosbag2's key order, yaml-cpp's layout, atomically);
:func:`dump_yaml` is that layout, also used for the YAML embedded in the MCAP files.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ddmr_formation_ros.bag.errors import BagError, first_line

__all__ = [
    "METADATA_FILE", "SUPPORTED_VERSIONS", "TopicEntry", "dump_metadata", "dump_yaml",
    "load_metadata", "previous_metadata", "topic_entries", "write_metadata",
]

METADATA_FILE = "metadata.yaml"
"""The metadata file's name in a bag directory."""

SUPPORTED_VERSIONS = range(1, 10)
"""rosbag2 metadata versions read here (Jazzy reads 1 to 9)."""

_ROOT = "rosbag2_bagfile_information"


# ------------------------------------------------------------------------------ reading


def load_metadata(path: Path) -> dict[str, Any] | None:
    """``rosbag2_bagfile_information`` of bag directory ``path``; None without metadata.yaml.

    Raises:
        BagError: unreadable metadata, an unsupported version, storage other than MCAP.
    """
    meta_path = path / METADATA_FILE
    if not meta_path.is_file():
        return None
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        document = yaml.load(meta_path.read_text(encoding="utf-8"), Loader=loader)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise BagError(f"{meta_path}: unreadable metadata ({first_line(err)})") from None
    info = document.get(_ROOT) if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{meta_path}: not rosbag2 metadata (no {_ROOT})")
    version = info.get("version")
    if not isinstance(version, int) or version not in SUPPORTED_VERSIONS:
        raise BagError(
            f"{meta_path}: unsupported rosbag2 metadata version {version!r} "
            f"(supported {SUPPORTED_VERSIONS.start}..{SUPPORTED_VERSIONS.stop - 1})"
        )
    storage = info.get("storage_identifier")
    if storage != "mcap":
        raise BagError(f"{meta_path}: storage {storage!r} is not mcap (only MCAP bags are read)")
    return info


def previous_metadata(path: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of bag directory ``path``, or {} when metadata.yaml is
    missing or unreadable (nothing is checked)."""
    try:
        document = yaml.safe_load((path / METADATA_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return {}
    info = document.get(_ROOT) if isinstance(document, dict) else None
    return info if isinstance(info, dict) else {}


@dataclass(frozen=True)
class TopicEntry:
    """One entry of ``topics_with_message_count``.

    Attributes:
        name: the topic.
        metadata: its ``topic_metadata`` as the file holds it (type, serialization format,
            offered_qos_profiles, type_description_hash, ...).
        message_count: the count the file lists, or None when it lists none (or no integer).
    """

    name: str
    metadata: dict[str, Any]
    message_count: int | None


def topic_entries(info: Mapping[str, Any] | None) -> list[TopicEntry]:
    """The topics metadata ``info`` lists, in its order; malformed entries are skipped."""
    out: list[TopicEntry] = []
    entries = (info or {}).get("topics_with_message_count")
    for entry in entries if isinstance(entries, list) else []:
        topic = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if not isinstance(topic, dict) or not isinstance(topic.get("name"), str):
            continue
        count = entry.get("message_count")
        out.append(TopicEntry(topic["name"], topic,
                              count if isinstance(count, int) and not isinstance(count, bool)
                              else None))
    return out


# ------------------------------------------------------------------------------ writing


class _RosbagDumper(yaml.SafeDumper):
    """PyYAML dumper that looks like yaml-cpp: indented sequences, ``~`` for null."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        """Indent block sequences under their key, as yaml-cpp does."""
        super().increase_indent(flow, False)


_RosbagDumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~")
)


BAG_VERSION = 9
"""metadata.yaml's version as rosbag2 on Jazzy writes it."""
NO_TIME = 2**63 - 1
"""The starting time rosbag2 writes for a bag or file without messages (ns)."""


def file_entry(name: str, message_count: int, start_ns: int | None, end_ns: int | None
               ) -> dict[str, object]:
    """One data file's entry in ``files``, as rosbag2 writes it (times in ns)."""
    empty = not message_count or start_ns is None
    return {
        "path": name,
        "starting_time": {"nanoseconds_since_epoch": NO_TIME if empty else start_ns},
        "duration": {"nanoseconds": 0 if empty else max(0, (end_ns or 0) - start_ns)},
        "message_count": message_count,
    }


def bag_information(*, message_count: int, start_ns: int, duration_ns: int,
                    topics: list[dict[str, object]], files: list[dict[str, object]],
                    custom_data: Mapping[str, str] | None, ros_distro: str) -> dict[str, object]:
    """metadata.yaml's ``rosbag2_bagfile_information``, keys in the order rosbag2's YAML
    encoder writes them (BagMetadata); ``files`` are :func:`file_entry` dicts."""
    return {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration_ns},
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "message_count": message_count,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": files,
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def dump_yaml(data: object) -> str:
    """Dump ``data`` in insertion order, block style, yaml-cpp-like."""
    return yaml.dump(
        data,
        Dumper=_RosbagDumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
        width=1 << 20,
    )


def dump_metadata(info: Mapping[str, object]) -> str:
    """The text of metadata.yaml for the ``rosbag2_bagfile_information`` map ``info``."""
    return dump_yaml({_ROOT: dict(info)})


def write_metadata(path: Path, info: Mapping[str, object], tmp_name: str) -> None:
    """Write metadata.yaml into bag directory ``path`` atomically (through ``tmp_name`` in
    the same directory: a reader sees the old file or the new one, never half).

    Raises:
        OSError: it cannot be written.
    """
    tmp = path / tmp_name
    tmp.write_text(dump_metadata(info), encoding="utf-8")
    tmp.replace(path / METADATA_FILE)
