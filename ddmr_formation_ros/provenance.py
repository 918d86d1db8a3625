"""What a bag says about the run that wrote it: metadata.yaml ``custom_data``.

rosbag2's ``custom_data`` is a map of strings to strings. Every bag ``simulate``, ``launch``
(the recorder) and ``reproduce`` write carries:

=================  =========================================================================
key                value
=================  =========================================================================
scenario.name      the scenario's name (``scenario.name``; plot titles use it)
noise.seed         the measurement noise's base seed
package.version    the package version (package.xml)
command            the command line that wrote it, as given (``reproduce``: with its output
                   directory written as ``<out>``, so that two runs write the same bytes)
parameters         the resolved parameter file (YAML text): every parameter as the run used
                   it, defaults and overrides included; pass it back with ``--config``
=================  =========================================================================

ROS-free, and light: the CLI imports it before anything else.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Iterable, Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .settings import Settings

SCENARIO_KEY = "scenario.name"
SEED_KEY = "noise.seed"
VERSION_KEY = "package.version"
COMMAND_KEY = "command"
PARAMETERS_KEY = "parameters"
KEYS: tuple[str, ...] = (SCENARIO_KEY, SEED_KEY, VERSION_KEY, COMMAND_KEY, PARAMETERS_KEY)
"""The keys the package writes, in the order ``info`` prints them."""

CLI_NAME = "ddmr-formation"


@cache
def package_version() -> str:
    """The version in package.xml ('unknown' if it cannot be read)."""
    import xml.etree.ElementTree as ET

    from .settings import config_dir

    try:
        root = ET.parse(config_dir().parent / "package.xml").getroot()
    except (OSError, ET.ParseError):
        return "unknown"
    version = root.findtext("version")
    return version.strip() if version else "unknown"


def command_line(argv: Sequence[str] | None = None, program: str = CLI_NAME) -> str:
    """The command as the user gave it: ``program`` and ``argv`` (default ``sys.argv[1:]``),
    shell-quoted."""
    args = sys.argv[1:] if argv is None else argv
    return shlex.join([program, *args])


# -------------------------------------------------------------------- parameter file text


def _value_text(value: Any) -> str:
    """A parameter value as YAML flow text that the parameter loader reads back unchanged."""
    import yaml

    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def _tree(names: Iterable[str]) -> dict[str, Any]:
    """Nested map of dotted names (leaves: the full name), in first-seen order."""
    root: dict[str, Any] = {}
    for name in names:
        node = root
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = name
    return root


def parameter_file_text(
    values: Mapping[str, Any],
    descriptions: Mapping[str, str] | None = None,
    header: Sequence[str] = (),
) -> str:
    """A ROS 2 parameter file (``/**: ros__parameters:``) holding ``values`` (flat names).

    With ``descriptions``, each parameter is preceded by its description as a comment;
    ``header`` lines are written first as comments. ``--config`` reads the text back to the
    same values (:func:`ddmr_formation_ros.settings.read_parameter_file`).
    """
    lines = [f"# {line}".rstrip() for line in header]
    lines += ["/**:", "  ros__parameters:"]

    def emit(node: Mapping[str, Any], depth: int) -> None:
        pad = "  " * depth
        for key, child in node.items():
            if isinstance(child, Mapping):
                lines.append(f"{pad}{key}:")
                emit(child, depth + 1)
                continue
            if descriptions and descriptions.get(child):
                lines.append(f"{pad}# {descriptions[child]}")
            lines.append(f"{pad}{key}: {_value_text(values[child])}")

    emit(_tree(values), 2)
    return "\n".join(lines) + "\n"


def resolved_parameters(settings: Settings) -> str:
    """The parameter file of a run: every parameter as ``settings`` resolved it."""
    return parameter_file_text(settings.values)


# ------------------------------------------------------------------------------ custom_data


def custom_data(settings: Settings, command: str) -> dict[str, str]:
    """The ``custom_data`` of a bag of a run with ``settings``, started by ``command``."""
    return {
        SCENARIO_KEY: settings.scenario.name,
        SEED_KEY: str(settings.values["noise.seed"]),
        VERSION_KEY: package_version(),
        COMMAND_KEY: command,
        PARAMETERS_KEY: resolved_parameters(settings),
    }


def check_custom_data(data: Mapping[Any, Any], what: str = "custom_data") -> dict[str, str]:
    """``data`` as a dict of strings; ValueError naming ``what`` if a key or value is not."""
    out = {}
    for key, value in data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise ValueError(f"{what}: keys and values must be strings, got {key!r}: {value!r}")
        out[key] = value
    return out


def custom_data_of(info: Mapping[str, Any] | None) -> dict[str, str]:
    """The ``custom_data`` of a bag's metadata (``rosbag2_bagfile_information``) as strings;
    {} when there is none."""
    custom = (info or {}).get("custom_data") if isinstance(info, Mapping) else None
    if not isinstance(custom, Mapping):
        return {}
    return {str(k): str(v) for k, v in custom.items() if v is not None}


def read_custom_data(path: str | Path) -> dict[str, str]:
    """The ``custom_data`` of the bag at ``path`` (its directory, or a file in it) as strings;
    {} when there is none or metadata.yaml cannot be read."""
    from .bag.metadata import previous_metadata

    path = Path(path)
    return custom_data_of(previous_metadata(path if path.is_dir() else path.parent))


def stored_parameters(custom: Mapping[str, str]) -> dict[str, Any]:
    """The run's resolved parameters (flat names, e.g. ``robot.wheel_radius``) from the
    parameter file custom_data stores under ``parameters``; {} when there is none or it does
    not read as a parameter file."""
    import yaml

    from .settings import _flatten, parse_yaml

    text = custom.get(PARAMETERS_KEY, "")
    try:
        doc = parse_yaml(text) if text.strip() else None
        out: dict[str, Any] = {}
        for section in (doc or {}).values():
            _flatten("", section["ros__parameters"], out, PARAMETERS_KEY)
    except (yaml.YAMLError, KeyError, TypeError, AttributeError, ValueError):
        return {}
    return out


def format_custom_data(custom: Mapping[str, str]) -> str:
    """The block ``info`` prints after its listing: one line per entry (ours first), the
    parameter file by its size ('' when there is no custom data)."""
    if not custom:
        return ""
    lines = ["Custom data:"]
    ordered = [k for k in KEYS if k in custom] + sorted(k for k in custom if k not in KEYS)
    width = max(len(k) for k in ordered)
    for key in ordered:
        value = custom[key]
        if "\n" in value.strip():
            count = len(value.strip().splitlines())
            value = f"({count} lines; info --json shows them)"
        lines.append(f"  {key + ':':<{width + 1}} {value}")
    return "\n".join(lines)
