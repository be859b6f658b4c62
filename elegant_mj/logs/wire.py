"""Fixed-layout protobuf payloads filled from numpy columns (hand-written, with `writer`).

Why. Building each message with the protobuf runtime costs 3-12 us, and a logged frame has
three messages against the about 33 us the closed loop spends on a 50 Hz frame, so the encoding
must cost well under a microsecond per message (docs/FOXGLOVE.md, Cost).

A `Template` lays out one frame's messages once, field by field against their descriptors (so
field numbers and types come from the schemas, not from this file), with every per-frame field
at a fixed byte offset and width; `fill` then writes a whole trial of frames as a few strided
numpy column writes. The bytes are ordinary protobuf (any decoder reads them);
`writer.message_rows` wraps each frame's three in MCAP message records, a trial at a time.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

import numpy as np
from google.protobuf.descriptor import Descriptor, FieldDescriptor

_WT_VARINT, _WT_I64, _WT_LEN, _WT_I32 = 0, 1, 2, 5
_VARINT_TYPES = (FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_INT32,
                 FieldDescriptor.TYPE_UINT32, FieldDescriptor.TYPE_UINT64,
                 FieldDescriptor.TYPE_ENUM)
_GROUPS = np.arange(0, 35, 7, dtype=np.uint64)
"""A padded varint's 7-bit groups, least significant first."""
_KIND_FORMAT = {"f8": "<f8", "i4": "<i4", "b1": "u1", "v5": ("u1", (5,))}


def varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if not v:
            out.append(b)
            return bytes(out)
        out.append(b | 0x80)


def padded_varint(values: np.ndarray) -> np.ndarray:
    """Each value (0 <= v < 2**35) as a 5-byte varint, (n, 5) uint8. Protobuf decoders accept
    over-long varints; a fixed width keeps every message of a type the same length."""
    v = np.asarray(values, dtype=np.uint64).reshape(-1, 1)
    out = ((v >> _GROUPS) & np.uint64(0x7F)).astype(np.uint8)  # one broadcast: 5x fewer calls
    out[:, :4] |= np.uint8(0x80)
    return out


def padded_varint_bytes(v: int) -> bytes:
    """One value as a 5-byte varint (pure Python: for single values numpy costs more). Each
    7-bit group moved to its own byte in one integer, then the four continuation bits."""
    x = ((v & 0x7F) | (v & 0x3F80) << 1 | (v & 0x1FC000) << 2 | (v & 0xFE00000) << 3
         | (v & 0x7F0000000) << 4 | 0x80808080)
    return x.to_bytes(5, "little")


class Wire:
    """Protobuf wire bytes of one message in a fixed layout, built against its descriptor.

    Fields named with `slot=` vary per frame; `slots` maps them to (byte offset, kind). They are
    written even at their default value, at a fixed width: doubles and sfixed32 as such, bools
    as one byte, varints padded to 5 bytes. Constant doubles at 0 are left out."""

    def __init__(self, descriptor: Descriptor) -> None:
        self.d = descriptor
        self.buf = bytearray()
        self.slots: dict[str, tuple[int, str]] = {}

    def _tag(self, name: str, wire: int, types: tuple[int, ...]) -> FieldDescriptor:
        f = self.d.fields_by_name[name]
        if f.type not in types:
            raise TypeError(f"{self.d.full_name}.{name} has type {f.type}, not {types}")
        self.buf += varint(f.number << 3 | wire)
        return f

    def _slot(self, slot: str | None, kind: str) -> None:
        if slot is not None:
            if slot in self.slots:
                raise ValueError(f"duplicate slot {slot}")
            self.slots[slot] = (len(self.buf), kind)

    def double(self, name: str, value: float = 0.0, slot: str | None = None) -> None:
        if slot is None and value == 0.0:
            return  # a constant default is left out, as protobuf itself would
        self._tag(name, _WT_I64, (FieldDescriptor.TYPE_DOUBLE,))
        self._slot(slot, "f8")
        self.buf += struct.pack("<d", value)

    def sfixed32(self, name: str, value: int = 0, slot: str | None = None) -> None:
        self._tag(name, _WT_I32, (FieldDescriptor.TYPE_SFIXED32,))
        self._slot(slot, "i4")
        self.buf += struct.pack("<i", value)

    def boolean(self, name: str, value: bool = False, slot: str | None = None) -> None:
        self._tag(name, _WT_VARINT, (FieldDescriptor.TYPE_BOOL,))
        self._slot(slot, "b1")
        self.buf.append(1 if value else 0)

    def varint(self, name: str, value: int = 0, slot: str | None = None) -> None:
        self._tag(name, _WT_VARINT, _VARINT_TYPES)
        self._slot(slot, "v5")
        self.buf += padded_varint(np.array([value]))[0].tobytes()

    def string(self, name: str, value: str) -> None:
        self._tag(name, _WT_LEN, (FieldDescriptor.TYPE_STRING,))
        data = value.encode()
        self.buf += varint(len(data)) + data

    def message(self, name: str, build: Callable[[Wire], None]) -> None:
        f = self._tag(name, _WT_LEN, (FieldDescriptor.TYPE_MESSAGE,))
        child = Wire(f.message_type)
        build(child)
        self.buf += varint(len(child.buf))
        base = len(self.buf)
        for key, (off, kind) in child.slots.items():
            if key in self.slots:
                raise ValueError(f"duplicate slot {key}")
            self.slots[key] = (base + off, kind)
        self.buf += child.buf


class Template:
    """One frame's messages side by side in one byte row: message j of `parts` (name, Wire)
    spans bytes `bounds[j]` of the row. Slots are named `name:slot`.

    `fill(n, values)` stamps out n rows and writes each slot as one strided column of a
    structured view: a whole trial costs a few numpy calls per slot, not a loop per message."""

    def __init__(self, parts: list[tuple[str, Wire]]) -> None:
        buf = bytearray()
        slots: dict[str, tuple[int, str]] = {}
        self.bounds: list[tuple[int, int]] = []
        for name, wire in parts:
            base = len(buf)
            for key, (off, kind) in wire.slots.items():
                slots[f"{name}:{key}"] = (base + off, kind)
            buf += wire.buf
            self.bounds.append((base, len(buf)))
        self.data = np.frombuffer(bytes(buf), np.uint8)
        self.names = list(slots)
        self.dtype = np.dtype({"names": self.names,
                               "formats": [_KIND_FORMAT[slots[k][1]] for k in self.names],
                               "offsets": [slots[k][0] for k in self.names],
                               "itemsize": len(self.data)})

    @property
    def width(self) -> int:
        return len(self.data)

    def fill(self, n: int, values: dict[str, Any]) -> np.ndarray:
        """(n, width) bytes with every slot set from `values` (arrays of n, or scalars; "v5"
        slots take (n, 5) bytes from `padded_varint`)."""
        rows = np.tile(self.data, (n, 1))
        fields = rows.view(self.dtype).reshape(n)
        for name in self.names:
            fields[name] = values[name]
        return rows
