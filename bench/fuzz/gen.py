"""Random hostile values and byte mutations (seeded ``random.Random``; no globals)."""

from __future__ import annotations

import math
import random
import struct

ABSURD = (math.nan, math.inf, -math.inf, 1e38, -1e38, 3.4e38, -3.4e38, 1e-45, -0.0, 0.0, 1.0,
          -1.0, 4.0, 25.0, 2.0**24 + 1, 1e9)


def absurd_float(rng: random.Random) -> float:
    """An absurd value half of the time, else any float32 bit pattern."""
    if rng.random() < 0.5:
        return rng.choice(ABSURD)
    return float(struct.unpack("<f", rng.randbytes(4))[0])


def int_in(rng: random.Random, lo: int, hi: int) -> int:
    """An edge (lo, hi, 0, 1) a third of the time, else uniform in [lo, hi]."""
    if rng.random() < 0.33:
        return max(lo, min(hi, rng.choice((lo, hi, 0, 1))))
    return rng.randint(lo, hi)


def mutate(rng: random.Random, data: bytes) -> bytes:
    """``data`` with bit flips, a truncation, a splice with noise, a duplication or a changed
    last byte (a checksum)."""
    if not data:
        return rng.randbytes(rng.randint(0, 16))
    out = bytearray(data)
    kind = rng.randrange(6)
    if kind in (0, 5):
        for _ in range(rng.randint(1, 6)):
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
    if kind in (1, 5):
        out = out[: rng.randrange(len(out))]
    elif kind == 2:
        out = out[: rng.randint(0, len(out))] + rng.randbytes(rng.randint(0, 64))
    elif kind == 3:
        out = out + out
    elif kind == 4:
        out[-1] ^= 1 + rng.randrange(255)
    return bytes(out)


def random_bytes(rng: random.Random, max_size: int = 600) -> bytes:
    """Noise, or runs of a protocol's start bytes."""
    kind = rng.randrange(4)
    if kind == 0:
        return bytes([rng.choice((0xFD, 0xFE, 0xFA, 0x24))]) * rng.randint(1, 300)
    return rng.randbytes(rng.randint(1, max_size))
