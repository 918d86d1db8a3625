"""Message declarations and what is derived from them: encoder, decoder, vectorized decoder.

A :class:`Message` lists a message type's CDR fields in order. Strings, string lists and
sequence counts fix its *shape* (one per frame name, joint name or array length); times and
doubles are its *values*. From the declaration and a shape, :meth:`Message.layout` compiles
once a :class:`Layout`: one ``struct.Struct`` whose constant parts (the encapsulation header,
strings, counts) are baked in, so encoding is one ``pack`` of the values; and the offset of
every group of doubles, which the vectorized decoder (:meth:`Message.read_rows`) reads with
numpy from every payload of that shape. :meth:`Message.read` walks a payload field by field
(the scalar decoder), checking its structure as it reads and then its values.

Layout rules (little-endian XCDR1, what rmw_fastrtps puts on the wire and rosbag2 stores): a
4-byte encapsulation header ``00 01 00 00``; offsets count from after it; primitives align to
their size; strings are a uint32 length (with the NUL) then the bytes; sequences a uint32
count then the aligned elements. The payload is padded with zeros to a multiple of 4 bytes,
as the DDS payload is (so a recorder receives the same bytes).

Errors (:class:`WireError`) are one line: ``"<what>: field '<name>' ..."``. The structure
(length, counts, names) is checked as it is read; then the values, structure by structure:
the declared doubles must be finite (in declaration order), then each declared quaternion
must be a unit one (its yaw is what the decoders return).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from ..bag.mcap_index import ChannelPayloads

ENCAPSULATION = b"\x00\x01\x00\x00"
NS = 1_000_000_000
TIME = struct.Struct("<iI")
U32 = struct.Struct("<I")
STAMP_END = 12
"""Payload bytes up to the end of a leading header.stamp: encapsulation, sec, nanosec."""
LIMIT = 64
"""Most entries a decoder accepts in a list of names or of doubles."""
QUATERNION_TOLERANCE = 1e-3
"""A quaternion whose squared norm differs from 1 by more than this is rejected (tf2 warns
about such "denormalized" quaternions; the yaw formula assumes a unit one)."""


class WireError(ValueError):
    """A serialized message that cannot be read: one line naming the field."""


# ----------------------------------------------------------------------------------- fields
@dataclass(frozen=True)
class Time:
    """A builtin_interfaces/Time (or Duration): int32 sec, uint32 nanosec < 1e9; value: ns."""

    name: str


@dataclass(frozen=True)
class Text:
    """A string, fixed by the shape."""

    name: str


@dataclass(frozen=True)
class Texts:
    """A sequence of strings, fixed by the shape.

    ``limit``: more entries are rejected before they are read. ``exactly``: the contract's
    number of entries, checked after reading (at most LIMIT of) them. ``check(names, what)``:
    a read-time check of the names (raises WireError).
    """

    name: str
    limit: int = LIMIT
    exactly: int | None = None
    item: str = "entry"
    check: Callable[[list[str], str], None] | None = None


@dataclass(frozen=True)
class Count:
    """The count of a sequence of structures that the contract fixes to ``exactly`` (its
    elements follow as the next fields): a constant, checked as it is read."""

    name: str
    exactly: int = 1


@dataclass(frozen=True)
class Doubles:
    """``len(leaves)`` consecutive float64 values (a struct of doubles, or a fixed array).

    ``leaves``: each value's name (in errors); ``check``: which of them must be finite;
    ``quaternion``: (name, index of its x) of a unit quaternion (x, y, z, w) among them.
    """

    name: str
    leaves: tuple[str, ...]
    check: tuple[str, ...] = ()
    quaternion: tuple[str, int] | None = None


@dataclass(frozen=True)
class DoubleSeq:
    """A sequence of float64 (its length fixed by the shape); more than ``limit`` rejected."""

    name: str
    limit: int = LIMIT


@dataclass(frozen=True)
class Repeat:
    """A sequence of structures of ``fields`` (count and each element's shape in the shape:
    a tuple of element shapes); more than ``limit`` rejected. Values are checked per element,
    its field names prefixed ``name[i].``."""

    name: str
    fields: tuple[Field, ...]
    limit: int = 4096


Field = Time | Text | Texts | Count | Doubles | DoubleSeq | Repeat


def numbered(prefix: str, n: int) -> tuple[str, ...]:
    """Leaf names prefix[0] .. prefix[n-1] (an array of doubles, e.g. a covariance)."""
    return tuple(f"{prefix}[{i}]" for i in range(n))


# ----------------------------------------------------------------------------------- layout
class Group(NamedTuple):
    """Where a group of doubles of a layout is: absolute payload offset and count."""

    offset: int
    count: int


@dataclass(frozen=True)
class Layout:
    """One shape of a message, compiled.

    Attributes:
        format: the whole payload's format (constants included).
        pack: ``pack(*values)`` -> the payload bytes, values (Time: sec, nanosec; doubles) in
            declaration order.
        groups: each Doubles / DoubleSeq field (by name, ``name[i].field`` inside a Repeat).
        constant: (offset, length) of the bytes between the leading stamp and the last value
            that every payload of this shape repeats (strings, counts, padding).
        end: payload bytes up to the end of the last field.
    """

    format: struct.Struct
    pack: Callable[..., bytes]
    groups: dict[str, Group]
    constant: tuple[tuple[int, int], ...]
    end: int


class _Builder:
    """Walks the fields with a shape: the struct format, its constants, the value groups."""

    def __init__(self) -> None:
        self.parts: list[str] = ["<"]
        self.args: list[str] = []  # pack's arguments in order: "c<i>" constants, "v<i>" values
        self.constants: list[bytes] = []
        self.pending = bytearray(ENCAPSULATION)  # constant bytes not yet in the format
        self.pos = 0  # offset from after the encapsulation header
        self.values = 0
        self.groups: dict[str, Group] = {}
        self.gaps: list[tuple[int, int]] = []  # constant bytes after the leading stamp
        self.gap_start = STAMP_END

    def align(self, n: int) -> None:
        pad = (-self.pos) % n
        self.pending += b"\x00" * pad
        self.pos += pad

    def constant(self, raw: bytes, align: int = 4) -> None:
        self.align(align)
        self.pending += raw
        self.pos += len(raw)

    def string(self, text: str) -> None:
        raw = text.encode() + b"\x00"
        self.constant(U32.pack(len(raw)) + raw)

    def value(self, code: str, size: int, count: int, name: str | None = None) -> None:
        """``count`` values of struct code ``code`` (each ``size`` bytes, aligned to it)."""
        if name is not None:
            self.groups[name] = Group(4 + self.pos + (-self.pos) % size, count)
        if not count:
            return
        pad = (-self.pos) % size
        self._flush()
        if pad:  # padding before a value: pad bytes of the format, zero
            self.parts.append(f"{pad}x")
            self.pos += pad
        if 4 + self.pos > self.gap_start:
            self.gaps.append((self.gap_start, 4 + self.pos - self.gap_start))
        self.parts.append(f"{count}{code}")
        self.args += [f"v{self.values + i}" for i in range(count)]
        self.values += count
        self.pos += size * count
        self.gap_start = max(4 + self.pos, STAMP_END)

    def _flush(self) -> None:
        if self.pending:
            self.parts.append(f"{len(self.pending)}s")
            self.args.append(f"c{len(self.constants)}")
            self.constants.append(bytes(self.pending))
            self.pending = bytearray()

    def compile(self) -> Layout:
        end = 4 + self.pos
        constant = tuple(self.gaps)
        if self.gap_start < end:
            constant += ((self.gap_start, end - self.gap_start),)
        self.align(4)  # the DDS payload is padded to a multiple of 4 bytes
        self._flush()
        st = struct.Struct("".join(self.parts))
        env: dict[str, Any] = {"_pack": st.pack}
        env.update({f"c{i}": c for i, c in enumerate(self.constants)})
        params = ", ".join(f"v{i}" for i in range(self.values))
        # One generated function per layout: the constants in place, one pack of everything.
        exec(f"def pack({params}):\n    return _pack({', '.join(self.args)})", env)
        return Layout(st, env["pack"], self.groups, constant, end)


def _build(b: _Builder, fields: Sequence[Field], shape: Sequence[Any], prefix: str = "") -> None:
    params = iter(shape)
    for f in fields:
        if isinstance(f, Time):
            b.value("i", 4, 1)  # sec
            b.value("I", 4, 1)  # nanosec
        elif isinstance(f, Text):
            b.string(next(params))
        elif isinstance(f, Texts):
            names = next(params)
            b.constant(U32.pack(len(names)))
            for name in names:
                b.string(name)
        elif isinstance(f, Count):
            b.constant(U32.pack(f.exactly))
        elif isinstance(f, Doubles):
            b.value("d", 8, len(f.leaves), prefix + f.name)
        elif isinstance(f, DoubleSeq):
            n = next(params)
            b.constant(U32.pack(n))
            b.value("d", 8, n, prefix + f.name)
        else:  # Repeat
            items = next(params)
            b.constant(U32.pack(len(items)))
            for i, item in enumerate(items):
                _build(b, f.fields, item, f"{prefix}{f.name}[{i}].")


# ---------------------------------------------------------------------------------- reading
class Record(NamedTuple):
    """A decoded message: its shape (as :meth:`Message.layout` takes it), the values of its
    Time fields (ns) and Doubles / DoubleSeq fields (tuples) by name, and the yaw (rad) of
    each declared quaternion by name (inside a Repeat: ``name[i].field``)."""

    shape: tuple[Any, ...]
    times: dict[str, int]
    doubles: dict[str, tuple[float, ...]]
    yaws: dict[str, float]


@lru_cache(maxsize=64)
def _doubles(n: int) -> struct.Struct:
    return struct.Struct(f"<{n}d")


class _Reader:
    __slots__ = ("data", "doubles", "pos", "times", "what", "yaws")

    def __init__(self, data: bytes, what: str) -> None:
        if len(data) < 4 or data[1] != 1:
            raise WireError(f"{what}: not a little-endian CDR message")
        self.data = data
        self.pos = 0
        self.what = what
        self.times: dict[str, int] = {}
        self.doubles: dict[str, tuple[float, ...]] = {}
        self.yaws: dict[str, float] = {}

    def unpack(self, st: struct.Struct, size: int) -> tuple:
        self.pos += (-self.pos) % size
        try:
            out = st.unpack_from(self.data, 4 + self.pos)
        except struct.error:
            raise WireError(f"{self.what}: message is truncated") from None
        self.pos += st.size
        return out

    def u32(self) -> int:
        return self.unpack(U32, 4)[0]

    def string(self) -> str:
        n = self.u32()
        start = 4 + self.pos
        raw = self.data[start:start + n]
        if len(raw) != n or n == 0:
            raise WireError(f"{self.what}: message is truncated")
        self.pos += n
        return raw[:-1].decode()

    def walk(self, fields: Sequence[Field], prefix: str, checks: dict[str, Callable]
             ) -> tuple[Any, ...]:
        """Read the fields, checking the structure; their shape."""
        shape: list[Any] = []
        what = self.what
        for f in fields:
            if isinstance(f, Time):
                sec, nsec = self.unpack(TIME, 4)
                if nsec >= NS:
                    raise WireError(f"{what}: field '{prefix}{f.name}.nanosec' is {nsec}, "
                                    "must be < 1e9")
                self.times[prefix + f.name] = sec * NS + nsec
            elif isinstance(f, Text):
                shape.append(self.string())
            elif isinstance(f, Texts):
                n = self.u32()
                if n > f.limit:
                    raise WireError(f"{what}: field '{f.name}' has {n} entries")
                names = [self.string() for _ in range(min(n, LIMIT))]
                if f.exactly is not None and n != f.exactly:
                    raise WireError(f"{what}: field '{f.name}' must hold one {f.item}, "
                                    f"got {names}")
                for check in (f.check, checks.get(f.name)):
                    if check is not None:
                        check(names, what)
                shape.append(tuple(names))
            elif isinstance(f, Count):
                n = self.u32()
                if n != f.exactly:
                    raise WireError(f"{what}: field '{f.name}' must hold exactly {f.exactly} "
                                    f"element, got {n}")
            elif isinstance(f, Doubles):
                self.doubles[prefix + f.name] = self.unpack(_doubles(len(f.leaves)), 8)
            elif isinstance(f, DoubleSeq):
                n = self.u32()
                if n > f.limit:
                    raise WireError(f"{what}: field '{f.name}' has {n} values")
                self.doubles[prefix + f.name] = self.unpack(_doubles(n), 8) if n else ()
                shape.append(n)
            else:  # Repeat
                n = self.u32()
                if n > f.limit:
                    raise WireError(f"{what}: field '{f.name}' has {n} entries")
                items = []
                for i in range(n):
                    inner = f"{prefix}{f.name}[{i}]."
                    items.append(self.walk(f.fields, inner, checks))
                    self.yaws.update(check_values(what, f.fields, self.doubles, inner))
                shape.append(tuple(items))
        return tuple(shape)


class _ValueCheck(NamedTuple):
    name: str  # the Doubles field
    finite: tuple[tuple[int, str], ...]  # (index, leaf name) of each value to check
    quaternion: tuple[str, int] | None


@lru_cache(maxsize=64)
def _value_checks(fields: tuple[Field, ...]) -> tuple[_ValueCheck, ...]:
    return tuple(
        _ValueCheck(f.name, tuple((f.leaves.index(n), n) for n in f.check), f.quaternion)
        for f in fields if isinstance(f, Doubles) and (f.check or f.quaternion)
    )


def check_values(what: str, fields: tuple[Field, ...], doubles: dict[str, tuple[float, ...]],
                 prefix: str = "") -> dict[str, float]:
    """The value checks of one structure (its Doubles by field name): the declared values
    finite, then the declared quaternions unit ones; their yaws (rad) by name."""
    checks = _value_checks(fields)
    for c in checks:
        values = doubles[prefix + c.name]
        for i, leaf in c.finite:
            if not math.isfinite(values[i]):
                raise WireError(f"{what}: field '{prefix}{leaf}' is not finite ({values[i]})")
    yaws = {}
    for c in checks:
        if c.quaternion is not None:
            name, at = c.quaternion
            yaws[prefix + name] = yaw_of(*doubles[prefix + c.name][at:at + 4], what,
                                         prefix + name)
    return yaws


def yaw_of(x: float, y: float, z: float, w: float, what: str, name: str) -> float:
    """Yaw (rad) of a unit quaternion; WireError naming the field if it is not one."""
    norm2 = x * x + y * y + z * z + w * w
    if abs(norm2 - 1.0) > QUATERNION_TOLERANCE:
        kind = ("a zero quaternion" if norm2 == 0.0
                else f"not a unit quaternion (norm {math.sqrt(norm2):.6g})")
        raise WireError(f"{what}: field '{name}' is {kind}")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_quaternion(yaw: float) -> tuple[float, float]:
    """(z, w) of the unit quaternion of a rotation by yaw (rad) about z (x = y = 0)."""
    half = 0.5 * yaw
    return math.sin(half), math.cos(half)


def read_stamp(data: bytes) -> int:
    """header.stamp (ns) of any message that starts with a Header or a Time."""
    sec, nsec = TIME.unpack_from(data, 4)
    return sec * NS + nsec


# ---------------------------------------------------------------------------------- message
@dataclass(frozen=True)
class Message:
    """One message type's declaration: its type name, the name errors give it (``what``) and
    its CDR fields in order."""

    type: str
    what: str
    fields: tuple[Field, ...]
    _layouts: dict = field(default_factory=dict, compare=False, repr=False)

    def layout(self, shape: tuple[Any, ...]) -> Layout:
        """The compiled layout of this shape (built once, then cached)."""
        lay = self._layouts.get(shape)
        if lay is None:
            b = _Builder()
            _build(b, self.fields, shape)
            lay = self._layouts[shape] = b.compile()
        return lay

    def read(self, data: bytes, what: str | None = None,
             checks: dict[str, Callable[[list[str], str], None]] | None = None) -> Record:
        """Decode a payload; WireError naming the field. ``checks``: extra read-time checks
        of Texts fields (``check(names, what)``), by field name."""
        r = _Reader(data, what or self.what)
        shape = r.walk(self.fields, "", checks or {})
        r.yaws.update(check_values(r.what, self.fields, r.doubles))
        return Record(shape, r.times, r.doubles, r.yaws)

    def read_rows(
        self, p: ChannelPayloads, rows: NDArray[np.int64], lay: Layout
    ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]],
               NDArray[np.bool_]]:
        """The vectorized decoder: the doubles (by field name, shape (len(rows), count)) and
        the yaws of the payloads ``rows``, all of layout ``lay`` (see :func:`same_layout`),
        and which pass the value checks (as :meth:`read`'s, to the last bit)."""
        import numpy as np

        from ..bag.mcap_index import gather

        doubles = {name: gather(p, g.offset, "<f8", g.count, rows)
                   for name, g in lay.groups.items() if g.count}
        yaws = {}
        good = np.ones(rows.size, dtype=bool)
        for c in _value_checks(self.fields):
            values = doubles[c.name]
            for i, _ in c.finite:
                good &= np.isfinite(values[:, i])
            if c.quaternion is not None:
                name, at = c.quaternion
                yaws[name], unit = _yaws(values[:, at:at + 4])
                good &= unit
        return doubles, yaws, good


def _yaws(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Yaw of quaternion rows (x, y, z, w) as :func:`yaw_of`, and which are unit ones."""
    import numpy as np

    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    unit = np.abs(x * x + y * y + z * z + w * w - 1.0) <= QUATERNION_TOLERANCE
    num, den = 2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)
    # math.atan2 (libm), as yaw_of: numpy's own arctan2 differs from it in the last bit at times.
    yaw = np.fromiter(map(math.atan2, num.tolist(), den.tolist()), np.float64, count=num.size)
    return yaw, unit


def same_layout(p: ChannelPayloads, rows: NDArray[np.int64], lay: Layout, template: bytes
                ) -> NDArray[np.bool_]:
    """Which payloads of ``rows`` have the layout of ``template`` (a payload of layout
    ``lay``): long enough, little-endian, and repeating its constant bytes."""
    from ..bag.mcap_index import gather, same_bytes

    ok = p.size[rows] >= lay.end
    cand = rows[ok]
    match = gather(p, 1, "u1", 1, cand)[:, 0] == 1  # little-endian, as the reader requires
    for at, n in lay.constant:
        match &= same_bytes(p, at, template[at:at + n], cand)
    ok[ok] = match
    return ok
