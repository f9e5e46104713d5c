"""Seed derivation: every random stream of a run comes from (run seed, keys) through splitmix64.

``derive_seeds(tag, *keys)`` chains ``h = splitmix64((h ^ k) + GOLDEN)`` over the tag and the
keys, broadcasting over arrays. Tags separate the streams (trials, the initial population, the
mutation masks), so results do not depend on thread count, evaluation order, or whether a run
was resumed: MODEL.md section 6.
"""

from __future__ import annotations

import numpy as np

TAG_TRIAL = 1  # keys: run seed, generation, individual, session, trial
TAG_POPULATION = 2  # keys: run seed
TAG_MUTATION = 3  # keys: run seed, generation
TAG_REEVALUATION = 4  # keys: run seed, repeat, individual, session, trial
TAG_MAP = 5  # keys: seed, cell
TAG_GRAPH_NULL = 6  # keys: run seed (random graphs of a champion's connection count)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_START = np.uint64(0x243F6A8885A308D3)


def _splitmix64(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def _as_u64(k) -> np.ndarray:
    a = np.asarray(k)
    if a.dtype.kind == "i" and np.any(a < 0):
        raise ValueError("seed keys must be non-negative")
    return a.astype(np.uint64)


def derive_seeds(tag: int, *keys) -> np.ndarray:
    """uint64 seeds for the broadcast of ``keys`` (ints or integer arrays)."""
    with np.errstate(over="ignore"):
        h = np.asarray(_splitmix64(_START ^ np.uint64(tag)))
        for k in keys:
            h = _splitmix64((h ^ _as_u64(k)) + _GOLDEN)
    return np.asarray(h, dtype=np.uint64)


def derive_seed(tag: int, *keys) -> int:
    """One derived seed as a Python int (``derive_seeds`` for scalar keys)."""
    return int(derive_seeds(tag, *keys))


def numpy_rng(tag: int, *keys) -> np.random.Generator:
    """A numpy Generator for the (tag, keys) stream (GA operators, initial population)."""
    return np.random.Generator(np.random.PCG64(derive_seed(tag, *keys)))
