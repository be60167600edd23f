"""Precompiled PDO layouts: mapped objects → one struct.Struct, packed and unpacked in one call.

The cyclic path runs 400 times a second on each side of the wire; canopen's generic PDO
machinery is built for flexibility, this for the one mapping we configure.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from canopen.objectdictionary import ODVariable

_CODES = {(8, True): "b", (8, False): "B", (16, True): "h", (16, False): "H",
          (32, True): "i", (32, False): "I"}


@dataclass(frozen=True)
class MappedObject:
    name: str
    index: int
    subindex: int
    bits: int
    signed: bool

    @property
    def mapping_word(self) -> int:
        """The 0x16xx / 0x1Axx entry: index << 16 | subindex << 8 | bit length."""
        return self.index << 16 | self.subindex << 8 | self.bits


class PdoLayout:
    def __init__(self, objects: tuple[MappedObject, ...]):
        self.objects = objects
        self.struct = struct.Struct("<" + "".join(_CODES[(o.bits, o.signed)] for o in objects))
        if self.struct.size > 8:
            raise ValueError(f"PDO of {self.struct.size} bytes exceeds 8: {[o.name for o in objects]}")
        self.size = self.struct.size
        self.pack = self.struct.pack
        self.unpack = self.struct.unpack

    def __eq__(self, other):
        return isinstance(other, PdoLayout) and self.objects == other.objects

    def __repr__(self):
        return f"PdoLayout({', '.join(o.name for o in self.objects)})"

    @classmethod
    def from_names(cls, od, names) -> "PdoLayout":
        """The layout of objects given by EDS name or as "0xINDEX[:SUB]" (KeyError: not in the EDS)."""
        return cls(tuple(_mapped(lookup(od, name)) for name in names))

    @classmethod
    def from_mapping_words(cls, od, words) -> "PdoLayout":
        """The layout a drive's mapping parameters describe (as written by any master)."""
        objects = []
        for word in words:
            index, subindex, bits = word >> 16, (word >> 8) & 0xFF, word & 0xFF
            obj = od[index] if subindex == 0 and isinstance(od[index], ODVariable) else od[index][subindex]
            mapped = _mapped(obj)
            if mapped.bits != bits:
                raise ValueError(f"mapping 0x{word:08X}: {obj.name} is {mapped.bits} bits, not {bits}")
            objects.append(mapped)
        return cls(tuple(objects))

    def mapping_words(self) -> list[int]:
        return [o.mapping_word for o in self.objects]


def lookup(od, ref: str) -> ODVariable:
    """An object by its EDS name, or as "0xINDEX" / "0xINDEX:SUB" (KeyError if the EDS lacks it)."""
    try:
        if not (isinstance(ref, str) and ref.lower().startswith("0x")):
            obj = od[ref]
        else:
            index, _, sub = ref.partition(":")
            obj = od[int(index, 16)]
            if not isinstance(obj, ODVariable):
                obj = obj[int(sub, 0) if sub else 0]
    except (KeyError, ValueError):
        raise KeyError(repr(ref)) from None
    if not isinstance(obj, ODVariable):
        raise KeyError(f"{ref!r} (a record or array: give the sub-index)")
    return obj


def _mapped(obj: ODVariable) -> MappedObject:
    bits = len(obj)
    signed = obj.data_type in (2, 3, 4)      # INTEGER8, INTEGER16, INTEGER32
    return MappedObject(obj.name, obj.index, obj.subindex, bits, signed)
