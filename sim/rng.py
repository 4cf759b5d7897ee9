"""One explicitly implemented random generator (SplitMix64), the same in compiled code
and in the interpreter, so that the compiled and the pure-Python paths draw the
same numbers from the same seed, bit for bit.

The compiled side keeps its state in a one-element ``uint64`` array; the Python
side in a :class:`SplitMix64` object.
"""

from __future__ import annotations

import numpy as np

from .compiled import njit

_GOLDEN = 0x9E3779B97F4A7C15
_MIX1 = 0xBF58476D1CE4E5B9
_MIX2 = 0x94D049BB133111EB
_MASK = (1 << 64) - 1
_TO_UNIT = 1.0 / (1 << 53)


def seed_state(seed: int) -> np.ndarray:
    """A fresh compiled-side generator state for an integer seed."""
    return np.array([seed & _MASK], dtype=np.uint64)


def derive_seed(*parts: int) -> int:
    """A seed for one stream of a run, e.g. ``derive_seed(seed, session, STREAM_STARTS)``.
    Mixing each part through SplitMix64 keeps nearby seeds far apart."""
    state = 0
    for part in parts:
        gen = SplitMix64((state ^ (part & _MASK)) & _MASK)
        state = gen.next_u64()
    return state


@njit(cache=True, nogil=True)
def next_u64(state):
    z = state[0] + np.uint64(_GOLDEN)
    state[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_MIX1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_MIX2)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def uniform(state):
    """A float in [0, 1) with 53 random bits."""
    return float(next_u64(state) >> np.uint64(11)) * _TO_UNIT


@njit(cache=True, nogil=True)
def below(state, n):
    """An int in [0, n)."""
    return int(uniform(state) * n)


class SplitMix64:
    """The interpreter's twin of the compiled functions above."""

    def __init__(self, seed: int):
        self.state = seed & _MASK

    @classmethod
    def from_state(cls, state: np.ndarray) -> SplitMix64:
        return cls(int(state[0]))

    def next_u64(self) -> int:
        self.state = (self.state + _GOLDEN) & _MASK
        z = self.state
        z = ((z ^ (z >> 30)) * _MIX1) & _MASK
        z = ((z ^ (z >> 27)) * _MIX2) & _MASK
        return z ^ (z >> 31)

    def uniform(self) -> float:
        return float(self.next_u64() >> 11) * _TO_UNIT

    def below(self, n: int) -> int:
        return int(self.uniform() * n)
