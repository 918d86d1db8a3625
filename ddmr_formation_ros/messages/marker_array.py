"""visualization_msgs/MarkerArray, encoded marker by marker (its lists vary in length every
time, so it has no fixed layout; the per-step messages are declared in :mod:`.schema`)."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

from .cdr import ENCAPSULATION, NS, TIME, U32


class MarkerSpec(NamedTuple):
    """One visualization_msgs/Marker, action ADD, no lifetime, not frame locked, no texture or
    mesh: ``kind`` is the marker type (ARROW = 0 ...); pose (x, y, z, qx, qy, qz, qw) m; scale
    (m); colour and per-point colours RGBA in [0, 1]; points (x, y, z) m; text."""

    stamp: int
    frame: str
    ns: str
    marker_id: int
    kind: int
    pose: tuple[float, float, float, float, float, float, float]
    scale: tuple[float, float, float]
    colour: tuple[float, float, float, float]
    points: tuple[tuple[float, float, float], ...] = ()
    colours: tuple[tuple[float, float, float, float], ...] = ()
    text: str = ""


def encode_marker_array(markers: Sequence[MarkerSpec]) -> bytes:
    """visualization_msgs/MarkerArray of these markers, in this order (see MarkerSpec)."""
    out = [ENCAPSULATION, U32.pack(len(markers))]
    pos = 4  # offset after the encapsulation header
    for m in markers:
        pos = _marker(out, pos, m)
    out.append(b"\x00" * (-pos % 4))
    return b"".join(out)


def _pad(out: list[bytes], pos: int, n: int) -> int:
    pad = -pos % n
    if pad:
        out.append(b"\x00" * pad)
    return pos + pad


def _put_string(out: list[bytes], pos: int, text: str) -> int:
    raw = text.encode() + b"\x00"
    pos = _pad(out, pos, 4)
    out.append(U32.pack(len(raw)) + raw)
    return pos + 4 + len(raw)


def _marker(out: list[bytes], pos: int, m: MarkerSpec) -> int:
    """Append one marker's CDR at offset ``pos`` (from after the encapsulation); new offset."""
    pos = _pad(out, pos, 4)
    out.append(TIME.pack(*divmod(m.stamp, NS)))
    pos = _put_string(out, pos + 8, m.frame)
    pos = _put_string(out, pos, m.ns)
    pos = _pad(out, pos, 4)
    # id, type, action (12 bytes), then the doubles aligned to 8.
    out.append(_IDS.pack(m.marker_id, m.kind, 0))
    pos = _pad(out, pos + 12, 8)
    out.append(_POSE_SCALE_COLOUR.pack(*m.pose, *m.scale, *m.colour, 0, 0, False))
    pos += _POSE_SCALE_COLOUR.size
    pos = _pad(out, pos, 4)
    out.append(U32.pack(len(m.points)))
    pos += 4
    if m.points:
        pos = _pad(out, pos, 8)
        out.append(struct.pack(f"<{3 * len(m.points)}d", *(v for p in m.points for v in p)))
        pos += 24 * len(m.points)
    pos = _pad(out, pos, 4)
    out.append(U32.pack(len(m.colours)))
    pos += 4
    if m.colours:
        out.append(struct.pack(f"<{4 * len(m.colours)}f", *(v for c in m.colours for v in c)))
        pos += 16 * len(m.colours)
    pos = _put_string(out, pos, "")  # texture_resource
    pos = _pad(out, pos, 4)
    out.append(TIME.pack(0, 0))  # texture.header.stamp
    pos = _put_string(out, pos + 8, "")  # texture.header.frame_id
    pos = _put_string(out, pos, "")  # texture.format
    for _ in range(2):  # texture.data, uv_coordinates: empty
        pos = _pad(out, pos, 4)
        out.append(U32.pack(0))
        pos += 4
    pos = _put_string(out, pos, m.text)
    pos = _put_string(out, pos, "")  # mesh_resource
    pos = _put_string(out, pos, "")  # mesh_file.filename
    pos = _pad(out, pos, 4)
    out.append(U32.pack(0) + b"\x00")  # mesh_file.data empty, mesh_use_embedded_materials
    return pos + 5


_IDS = struct.Struct("<3i")  # id, type, action (ADD)
_POSE_SCALE_COLOUR = struct.Struct("<10d4fiI?")  # pose, scale, color, lifetime, frame_locked
