"""Decisions drawn from a byte string: the bridge between a fuzz engine and the generators.

Every generator in this package asks a `Choices` for its decisions (which message, which field
value, whether to sign, where to cut a chunk). The bytes come from the engine: libFuzzer's
mutated input under atheris (so coverage feedback steers the structure, not just raw bytes), or
seeded random bytes without it. An input that runs out yields zeros, which are the first option
of every decision, so a short input is still a valid, small test case and a given input always
produces the same frames (a crash file replays exactly).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import TypeVar

T = TypeVar("T")

_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_F32_BITS = struct.Struct("<I")
_F64_BITS = struct.Struct("<Q")


class Choices:
    """A cursor over `data`; each call consumes a few bytes and returns a decision."""

    __slots__ = ("_data", "_pos")

    def __init__(self, data: bytes) -> None:
        self._data = data
        self._pos = 0

    @property
    def exhausted(self) -> bool:
        return self._pos >= len(self._data)

    @property
    def consumed(self) -> int:
        return min(self._pos, len(self._data))

    def raw(self, n: int) -> bytes:
        """The next `n` bytes (zero-padded past the end of the input)."""
        chunk = self._data[self._pos : self._pos + n]
        self._pos += n
        return chunk + bytes(n - len(chunk)) if len(chunk) < n else chunk

    def uint(self, nbytes: int) -> int:
        return int.from_bytes(self.raw(nbytes), "little")

    def below(self, n: int) -> int:
        """An integer in [0, n) (n >= 1), using as few bytes as n needs."""
        if n <= 1:
            return 0
        nbytes = (max(n - 1, 1).bit_length() + 7) // 8
        return self.uint(nbytes) % n

    def between(self, lo: int, hi: int) -> int:
        """An integer in [lo, hi] inclusive."""
        return lo + self.below(hi - lo + 1)

    def pick(self, options: Sequence[T]) -> T:
        return options[self.below(len(options))]

    def chance(self, percent: int) -> bool:
        """True with about `percent` % probability for random input (False on zeros)."""
        return self.below(100) >= 100 - percent

    def f32_bits(self) -> float:
        """Any single-precision value, NaN payloads and infinities included."""
        (v,) = _F32.unpack(self.raw(4))
        return float(v)

    def f64_bits(self) -> float:
        (v,) = _F64.unpack(self.raw(8))
        return float(v)

    def unit_interval(self) -> float:
        """A float in [0, 1]."""
        return self.uint(4) / 0xFFFFFFFF


def f32_from_bits(bits: int) -> float:
    (v,) = _F32.unpack(_F32_BITS.pack(bits & 0xFFFFFFFF))
    return float(v)


def is_finite_f32(x: float) -> bool:
    """True if `x` is finite and representable as a finite float32 (|x| <= FLT_MAX)."""
    return math.isfinite(x) and abs(x) <= 3.4028234663852886e38
