"""The survey session's random numbers: one small 32-bit generator, the same in survey.js.

A web session and its Python twin must draw the same trials from the same seed, so
both use this exact integer recipe (every step is modulo 2**32):

* state: one unsigned 32-bit integer, set to the session seed;
* next value: ``state += 0x9E3779B9``, then hash a copy ``z`` of the state:
  ``z = (z ^ z >> 16) * 0x21F0AAAD``; ``z = (z ^ z >> 15) * 0x735A2D97``; ``z ^= z >> 15``
  (a Weyl counter through a 32-bit integer hash: every seed, 0 included, is fine);
* ``below(k)``: ``(next * k) >> 32``, an integer in ``0..k-1`` (exact in JavaScript's
  doubles while ``k < 2**21``);
* ``shuffle(seq)``: Fisher–Yates from the end: for ``i = len - 1 .. 1`` swap ``i`` with
  ``below(i + 1)``;
* ``draw(seq, k)``: the first ``k`` steps of Fisher–Yates from the front: for
  ``j = 0 .. k - 1`` swap ``j`` with ``j + below(len - j)``; the first ``k`` items.

Not for anything that needs unpredictability; NumPy's generators serve the rest of
vaserender.
"""

from __future__ import annotations

from typing import Sequence, TypeVar

T = TypeVar("T")

MASK = 0xFFFFFFFF
STEP = 0x9E3779B9
MULTIPLIERS = (0x21F0AAAD, 0x735A2D97)
#: Largest ``k`` for which ``below(k)`` is exact in JavaScript's doubles.
MAX_BELOW = 2**21


class SessionRandom:
    """The generator above, seeded with an unsigned 32-bit ``seed``."""

    def __init__(self, seed: int) -> None:
        if not 0 <= seed <= MASK:
            raise ValueError(f"a session seed is an unsigned 32-bit integer, got {seed}")
        self.state = int(seed)

    def next_u32(self) -> int:
        """The next value, ``0 .. 2**32 - 1``."""
        self.state = (self.state + STEP) & MASK
        z = self.state
        z = ((z ^ (z >> 16)) * MULTIPLIERS[0]) & MASK
        z = ((z ^ (z >> 15)) * MULTIPLIERS[1]) & MASK
        return z ^ (z >> 15)

    def below(self, k: int) -> int:
        """An integer in ``0 .. k - 1``."""
        if not 1 <= k <= MAX_BELOW:
            raise ValueError(f"below(k) needs 1 <= k <= {MAX_BELOW}, got {k}")
        return (self.next_u32() * k) >> 32

    def shuffle(self, seq: Sequence[T]) -> list[T]:
        """A shuffled copy of ``seq`` (Fisher–Yates from the end)."""
        out = list(seq)
        for i in range(len(out) - 1, 0, -1):
            j = self.below(i + 1)
            out[i], out[j] = out[j], out[i]
        return out

    def draw(self, seq: Sequence[T], k: int) -> list[T]:
        """``k`` distinct members of ``seq`` in draw order (partial Fisher–Yates from the front)."""
        out = list(seq)
        if not 0 <= k <= len(out):
            raise ValueError(f"cannot draw {k} of {len(out)}")
        for j in range(k):
            r = j + self.below(len(out) - j)
            out[j], out[r] = out[r], out[j]
        return out[:k]
