"""Per-environment random streams usable from numba kernels.

Every environment copy owns one 64-bit state (splitmix64). The state of copy
``i`` is derived from the integer seed the caller gives for that copy, so a
batch seeded with ``[s, s+1, ...]`` draws, copy for copy, exactly what single
environments seeded ``s``, ``s+1``, ... draw. There is no global RNG anywhere:
a world's randomness comes only from the ``states`` array it is handed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np


def stream_seed(*parts: int) -> int:
    """A non-negative 63-bit seed derived from integer parts (e.g. the run seed and a stream key)."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint64)[0] >> np.uint64(1))


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53


def seed_states(seeds: Sequence[int] | np.ndarray) -> np.ndarray:
    """One stream state per seed (uint64); the same seed always gives the same stream."""
    seeds = np.asarray(seeds, dtype=np.int64)
    states = np.empty(seeds.shape, dtype=np.uint64)
    for i, s in enumerate(seeds.ravel()):
        # SeedSequence spreads nearby integer seeds over the whole state space.
        states.flat[i] = np.random.SeedSequence(int(s) & 0xFFFFFFFFFFFFFFFF).generate_state(1, np.uint64)[0]
    return states


def fresh_seeds(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` integer seeds drawn from a caller's generator (for unseeded resets)."""
    return rng.integers(0, 2**62, size=n, dtype=np.int64)


@nb.njit(cache=True, inline="always")
def next_u64(states: np.ndarray, i: int) -> np.uint64:
    """Advance stream ``i`` and return 64 random bits."""
    s = states[i] + _GOLDEN
    states[i] = s
    z = s
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always")
def next_float(states: np.ndarray, i: int) -> float:
    """Uniform float in [0, 1) from stream ``i``."""
    return float(next_u64(states, i) >> _S11) * _INV53


@nb.njit(cache=True, inline="always")
def next_int(states: np.ndarray, i: int, n: int) -> int:
    """Uniform integer in [0, n) from stream ``i``."""
    return int(next_float(states, i) * n)


@nb.njit(cache=True, inline="always")
def next_normal(states: np.ndarray, i: int) -> float:
    """Standard normal draw from stream ``i`` (Box-Muller)."""
    u1 = 1.0 - next_float(states, i)
    u2 = next_float(states, i)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@nb.njit(cache=True, inline="always")
def next_choice(states: np.ndarray, i: int, cumulative: np.ndarray) -> int:
    """Index drawn with probabilities given by a cumulative weight array (last = total)."""
    u = next_float(states, i) * cumulative[cumulative.shape[0] - 1]
    for k in range(cumulative.shape[0]):
        if u < cumulative[k]:
            return k
    return cumulative.shape[0] - 1
