"""The raw UDP datagram layout of commercial real-time simulators: the user's layout file and
the codec of one datagram (no sockets here).

RTDS's GTNET-SKT card exchanges signals as one UDP datagram per sample, a fixed sequence of
4-byte values (int32 or IEEE-754 float32) in network byte order (big-endian), with no header;
the order and types are whatever both ends are configured with. Our emulator and controller
speak it on request, so the user declares the layout in a TOML file:

    [to_controller]                       # emulator -> controller
    values = [{ name = "sample", type = "int" }, { name = "y", type = "float" }]
    [to_plant]                            # controller -> emulator
    values = [{ name = "sample", type = "int" }, { name = "u", type = "float" }]

Hand-written because a fixed big-endian layout is one ``struct`` format (">" then "i" or "f"
per value), compiled once when the file is read; no library is needed.

Both directions are checked like the wire contract's frames (``bridge.wire``): a datagram of
the wrong size or carrying a NaN or infinite float is rejected with its reason
(``DatagramError.reason``, one of ``REJECT_REASONS``), and ``pack`` refuses to send a value
the other end would have to reject.
"""

import math
import struct
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bridge.documents import read_document
from bridge.wire import MAX_VALUES

TYPES = {"int": "i", "float": "f"}
"""A value's type in the layout file, and its ``struct`` code (always big-endian, 4 bytes)."""
DIRECTIONS = ("to_controller", "to_plant")
"""The layout file's tables: emulator -> controller, controller -> emulator."""
REJECT_REASONS = ("size", "nonfinite")
"""``DatagramError.reason``: for a receiver's rejection counters (as ``bridge.wire``'s)."""
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
FLOAT32_MAX = struct.unpack(">f", bytes.fromhex("7f7fffff"))[0]
"""The largest finite float32: a float beyond it cannot be sent (it would arrive infinite)."""
_ENTRY_KEYS = {"name", "type"}


class LayoutError(ValueError):
    """A layout file that cannot be read, or does not declare a usable layout."""


class DatagramError(ValueError):
    """A received datagram that does not fit its layout, with the reason to count it by."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Layout:
    """One direction's datagram: ``names[i]`` is the i-th 4-byte value, of type ``types[i]``.

    ``pack`` takes its values by name from a mapping that may hold more (the emulator's whole
    measurement); ``unpack`` returns ints for "int" values and floats for "float" values.
    Both run once a sample on the paced loop, so everything that does not depend on the
    values (the struct, the positions of ints and floats) is worked out here, once."""

    names: tuple[str, ...]
    types: tuple[str, ...]
    direction: str = ""
    """The file's table (for error messages)."""
    codec: struct.Struct = field(init=False, repr=False, compare=False)
    """The precompiled big-endian format, ">" + "i"/"f" per value."""
    size: int = field(init=False, compare=False)
    """Bytes in one datagram (4 per value)."""
    _ints: tuple[int, ...] = field(init=False, repr=False, compare=False)
    _floats: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        where = self._where()
        if len(self.names) != len(self.types):
            raise ValueError(f"{where}: {len(self.names)} names but {len(self.types)} types")
        if not 0 < len(self.names) <= MAX_VALUES:
            raise ValueError(f"{where}: {len(self.names)} values, expected 1 to {MAX_VALUES}")
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"{where}: duplicate names in {self.names}")
        unknown = set(self.types) - set(TYPES)
        if unknown:
            raise ValueError(f"{where}: unknown types {sorted(unknown)}, expected "
                             f"{' or '.join(TYPES)}")
        codec = struct.Struct(">" + "".join(TYPES[t] for t in self.types))
        object.__setattr__(self, "codec", codec)
        object.__setattr__(self, "size", codec.size)
        object.__setattr__(self, "_ints",
                           tuple(i for i, t in enumerate(self.types) if t == "int"))
        object.__setattr__(self, "_floats",
                           tuple(i for i, t in enumerate(self.types) if t == "float"))

    def pack(self, values: Mapping[str, float]) -> bytes:
        """The datagram of ``values[name]`` for each name of the layout (other keys are
        ignored). Ints are rounded (half to even) and must fit int32; floats must be finite
        and within float32's range; anything else is a ValueError naming the field."""
        try:
            args: list[Any] = [values[name] for name in self.names]
        except KeyError as exc:
            raise ValueError(f"{self._where()}: no value for {exc.args[0]!r}") from None
        for i in self._ints:
            v = args[i]
            try:
                n = round(v)
            except (ValueError, OverflowError):  # NaN, infinite
                raise ValueError(f"{self._where()}: int field {self.names[i]!r} is {v}") from None
            if not INT32_MIN <= n <= INT32_MAX:
                raise ValueError(f"{self._where()}: int field {self.names[i]!r} = {v} does "
                                 f"not fit int32 [{INT32_MIN}, {INT32_MAX}]")
            args[i] = n
        for i in self._floats:
            v = args[i]
            if not abs(v) <= FLOAT32_MAX:  # also False for NaN
                what = "is" if v != v or abs(v) == math.inf else "is beyond float32's range:"
                raise ValueError(f"{self._where()}: float field {self.names[i]!r} {what} {v}")
        return self.codec.pack(*args)

    def unpack(self, data: bytes) -> dict[str, float]:
        """The values of one datagram by name, or DatagramError ("size": not exactly
        ``size`` bytes; "nonfinite": a float is NaN or infinite)."""
        if len(data) != self.size:
            raise DatagramError("size", f"{len(data)} bytes, the {self._where()} takes "
                                        f"{self.size} ({len(self.names)} values)")
        values = self.codec.unpack(data)
        # one check for all: ints are at most 2**31 and finite float32s at most 3.4e38, so
        # their sum (64 values at most) is finite unless one of them is NaN or infinite
        if not math.isfinite(sum(values)):
            bad = next(i for i in self._floats if not math.isfinite(values[i]))
            raise DatagramError("nonfinite", f"{self._where()}: {self.names[bad]!r} is "
                                             f"{values[bad]}")
        return dict(zip(self.names, values, strict=True))

    def _where(self) -> str:
        return f"layout {self.direction}" if self.direction else "layout"


@dataclass(frozen=True)
class UdpLayout:
    """Both directions of a layout file, and the file they came from."""

    to_controller: Layout
    to_plant: Layout
    source: str


def load_layout(path: Path | str, to_controller_names: Collection[str] | None,
                to_plant_names: Collection[str] | None,
                required_to_controller: Collection[str] = ("y",),
                required_to_plant: Collection[str] = ("u",)) -> UdpLayout:
    """The layout file at ``path`` (TOML, tables ``[to_controller]`` and ``[to_plant]``, each
    ``values = [{ name, type }, ...]``), each name among the caller's (the signals that side
    can send; None: any, for a side that takes the names it knows and skips the rest), each
    required name present; any other file is a LayoutError naming the file
    and the table or entry."""
    path = Path(path)
    doc = read_document(path, "UDP layout", LayoutError, "toml")
    unknown = sorted(set(doc) - set(DIRECTIONS))
    if unknown:
        raise LayoutError(f"UDP layout {path}: unknown table {', '.join(unknown)}; expected "
                          f"[{'] and ['.join(DIRECTIONS)}]")
    to_controller = _direction(path, doc, "to_controller", to_controller_names,
                               required_to_controller)
    to_plant = _direction(path, doc, "to_plant", to_plant_names, required_to_plant)
    return UdpLayout(to_controller, to_plant, str(path))


def _direction(path: Path, doc: dict[str, Any], direction: str,
               allowed: Collection[str] | None,
               required: Collection[str]) -> Layout:
    where = f"UDP layout {path} [{direction}]"
    table = doc.get(direction)
    if not isinstance(table, dict):
        raise LayoutError(f"UDP layout {path}: no [{direction}] table" if table is None
                          else f"{where} is not a table")
    extra = sorted(set(table) - {"values"})
    if extra:
        raise LayoutError(f"{where}: unknown key {', '.join(extra)}; expected only values")
    if "values" not in table:
        raise LayoutError(f"{where}: missing values = [{{ name = ..., type = ... }}, ...]")
    entries = table["values"]
    if not isinstance(entries, list) or not entries:
        raise LayoutError(f"{where}: values must be a non-empty list of "
                          f"{{ name = ..., type = ... }}")
    if len(entries) > MAX_VALUES:
        raise LayoutError(f"{where}: {len(entries)} values, at most {MAX_VALUES} a datagram")
    names: list[str] = []
    types: list[str] = []
    for k, entry in enumerate(entries, 1):
        at = f"{where} entry {k}"
        if not isinstance(entry, dict):
            raise LayoutError(f"{at}: expected {{ name = ..., type = ... }}, got {entry!r}")
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise LayoutError(f"{at}: no name (a string)")
        at = f"{at} ({name!r})"
        extra = sorted(set(entry) - _ENTRY_KEYS)
        if extra:
            raise LayoutError(f"{at}: unknown key {', '.join(extra)}; expected name and type")
        kind = entry.get("type")
        if kind not in TYPES:
            raise LayoutError(f"{at}: type {kind!r}, expected " +
                              " or ".join(f'"{t}"' for t in TYPES))
        if allowed is not None and name not in allowed:
            raise LayoutError(f"{at}: {name!r} is not a signal {direction} can carry; allowed: "
                              f"{', '.join(sorted(allowed))}")
        if name in names:
            raise LayoutError(f"{at}: {name!r} is already entry {names.index(name) + 1}")
        names.append(name)
        types.append(kind)
    missing = [name for name in required if name not in names]
    if missing:
        raise LayoutError(f"{where}: missing required {', '.join(map(repr, missing))}")
    return Layout(tuple(names), tuple(types), direction)
