"""The genome: one table, and encode / decode over it (paper section 2.1, MODEL.md section 4).

Fields in order: tau (N), theta (N), w (the topology's allowed (i, j) pairs, row-major: the
receiving neuron i outer), ws (5 x 8: receiving neuron outer, sensor inner), tn0 (12 x 2:
session outer, TN1 then TN2). Each parameter is 5 bits, plain binary, most significant first,
value = lo + (hi - lo) * k / 31. Bottleneck: 167 parameters = 835 bits; full: 163 = 815.
A masked network (MODEL.md section 10) has one more field right after ``w``: ``enable``, one
bit per connection of ``w`` in the same order (1: on); an off connection decodes to weight 0.

``genome_table(kind)`` is the single description that encoding, decoding and genome-file
validation read. Its ``tn0`` field's range is also the lab's range of TN initial states
(``engine.live.tn0_range``): the app's request schemas check against it and the page's TN
sliders take it from ``/api/state``'s ``limits``. The lesion groups (upper, lower and bottleneck
neurons) do not come from this table but from the topology (``engine.network``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .constants import (
    BITS_PER_PARAM,
    N_MOTOR_INPUT_NEURONS,
    N_SENSORS,
    N_SESSIONS,
    TAU_RANGE,
    THETA_RANGE,
    TN0_RANGE,
    WEIGHT_RANGE,
)
from .network import NetworkParams, topology

LEVELS = (1 << BITS_PER_PARAM) - 1  # 31
#: The fields that the ``weight_grid`` condition applies to (MODEL.md section 9).
WEIGHT_FIELDS = ("w", "ws")
WEIGHT_GRIDS = ("endpoints", "zero")
#: The masked network's field of enable bits (MODEL.md section 10).
ENABLE_FIELD = "enable"


@dataclass(frozen=True)
class GenomeField:
    """One field of the genome table: name, shape, range, role, first parameter's index."""
    name: str
    shape: tuple[int, ...]
    lo: float
    hi: float
    role: str  # what the field means
    offset: int  # index of the field's first parameter
    bits: int = BITS_PER_PARAM  # bits per parameter (an enable bit: 1)
    bit_offset: int = 0  # index of the field's first bit

    @property
    def levels(self) -> int:
        """The highest level of a parameter: 2^bits - 1 (31 for 5 bits)."""
        return (1 << self.bits) - 1

    @property
    def count(self) -> int:
        """Number of parameters in the field."""
        return int(np.prod(self.shape))

    @property
    def is_weight(self) -> bool:
        """A synaptic or sensor weight (the genes that ``weight_grid`` applies to)."""
        return self.name in WEIGHT_FIELDS

    def denominator(self, weight_grid: str = "endpoints") -> int:
        """Level k means lo + (hi - lo) k / denominator: 31, or 32 for a weight on the
        ``zero`` grid (which then holds 0 and stops one step short of hi); 1 for a bit."""
        if self.bits != BITS_PER_PARAM:
            return self.levels
        return LEVELS + 1 if (weight_grid == "zero" and self.is_weight) else LEVELS

    def values(self, weight_grid: str = "endpoints") -> np.ndarray:
        """The values a parameter of this field can take (32 for 5 bits)."""
        return self.lo + (self.hi - self.lo) * np.arange(self.levels + 1) / self.denominator(
            weight_grid)


@dataclass(frozen=True)
class GenomeTable:
    """The genome layout of one network kind: its fields in order (MODEL.md section 4)."""
    kind: str
    fields: tuple[GenomeField, ...]

    @property
    def n_params(self) -> int:
        """Number of parameters in the genome."""
        return sum(f.count for f in self.fields)

    @property
    def n_bits(self) -> int:
        """Number of bits in the genome (5 per parameter, 1 per enable bit)."""
        return sum(f.count * f.bits for f in self.fields)

    @property
    def uniform(self) -> bool:
        """True when every parameter has 5 bits (every kind but masked)."""
        return all(f.bits == BITS_PER_PARAM for f in self.fields)

    def bits_to_levels(self, bits: np.ndarray) -> np.ndarray:
        """(..., n_bits) 0/1 -> (..., n_params) integer levels, field by field."""
        bits = np.asarray(bits)
        if self.uniform:
            return bits_to_levels(bits)
        parts = []
        for f in self.fields:
            b = bits[..., f.bit_offset:f.bit_offset + f.count * f.bits]
            b = b.reshape(*b.shape[:-1], f.count, f.bits).astype(np.int64)
            parts.append((b << np.arange(f.bits - 1, -1, -1)).sum(-1))
        return np.concatenate(parts, axis=-1)

    def levels_to_bits(self, levels: np.ndarray) -> np.ndarray:
        """(..., n_params) levels -> (..., n_bits) uint8 bits, most significant first."""
        levels = np.asarray(levels, dtype=np.int64)
        if self.uniform:
            return levels_to_bits(levels)
        parts = []
        for f in self.fields:
            k = levels[..., f.offset:f.offset + f.count]
            b = (k[..., None] >> np.arange(f.bits - 1, -1, -1)) & 1
            parts.append(b.reshape(*k.shape[:-1], -1))
        return np.concatenate(parts, axis=-1).astype(np.uint8)

    @property
    def max_levels(self) -> np.ndarray:
        """(n_params,) the highest level of each parameter, in table order."""
        return np.concatenate([np.full(f.count, f.levels) for f in self.fields])

    def field(self, name: str) -> GenomeField:
        """The field called ``name`` (KeyError if there is none)."""
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)

    @property
    def lo(self) -> np.ndarray:
        """(n_params,) lower end of each parameter's range, in table order."""
        return np.concatenate([np.full(f.count, f.lo) for f in self.fields])

    @property
    def hi(self) -> np.ndarray:
        """(n_params,) upper end of each parameter's range, in table order."""
        return np.concatenate([np.full(f.count, f.hi) for f in self.fields])

    def denominators(self, weight_grid: str = "endpoints") -> np.ndarray:
        """(n_params,) the denominator of each parameter's grid (see ``GenomeField``)."""
        if weight_grid not in WEIGHT_GRIDS:
            raise ValueError(f"unknown weight grid {weight_grid!r}; one of {WEIGHT_GRIDS}")
        return np.concatenate([np.full(f.count, float(f.denominator(weight_grid)))
                               for f in self.fields])


@lru_cache(maxsize=None)
def genome_table(kind: str) -> GenomeTable:
    """The genome table of network ``kind`` (cached)."""
    top = topology(kind)
    n = top.n_neurons
    spec = [
        ("tau", (n,), TAU_RANGE, "time constant of each neuron, in control steps"),
        ("theta", (n,), THETA_RANGE, "bias of each neuron"),
        ("w", (len(top.allowed),), WEIGHT_RANGE, "synaptic weight w_ij of each allowed pair"),
        ("ws", (N_MOTOR_INPUT_NEURONS, N_SENSORS), WEIGHT_RANGE,
         "weight of IR sensor k into neuron i (neurons 0-4)"),
        ("tn0", (N_SESSIONS, 2), TN0_RANGE, "initial gamma of TN1, TN2 for each session"),
    ]
    if top.masked:
        spec.insert(3, (ENABLE_FIELD, (len(top.allowed),), (0.0, 1.0),
                        "1 if the connection w_ij of the same place in w is on, 0 if off "
                        "(its weight is then 0)", 1))
    fields, offset, bit_offset = [], 0, 0
    for name, shape, (lo, hi), role, *bits in spec:
        f = GenomeField(name, shape, lo, hi, role, offset, *(bits or [BITS_PER_PARAM]),
                        bit_offset)
        fields.append(f)
        offset += f.count
        bit_offset += f.count * f.bits
    return GenomeTable(kind, tuple(fields))


def n_bits(kind: str) -> int:
    """Number of bits in a genome of network ``kind``."""
    return genome_table(kind).n_bits


_WEIGHTS = (1 << np.arange(BITS_PER_PARAM - 1, -1, -1)).astype(np.int64)  # MSB first


def bits_to_levels(bits: np.ndarray) -> np.ndarray:
    """(..., n_bits) 0/1 -> (..., n_params) integer levels 0..31."""
    bits = np.asarray(bits)
    return (bits.reshape(*bits.shape[:-1], -1, BITS_PER_PARAM).astype(np.int64) * _WEIGHTS).sum(-1)


def levels_to_bits(levels: np.ndarray) -> np.ndarray:
    """(..., n_params) levels 0..31 -> (..., n_bits) uint8 bits, most significant first."""
    levels = np.asarray(levels, dtype=np.int64)
    b = (levels[..., None] >> np.arange(BITS_PER_PARAM - 1, -1, -1)) & 1
    return b.reshape(*levels.shape[:-1], -1).astype(np.uint8)


def decode_flat(kind: str, bits: np.ndarray, weight_grid: str = "endpoints") -> np.ndarray:
    """(..., n_bits) -> (..., n_params) parameter values in table order (an enable bit: 0/1)."""
    t = genome_table(kind)
    bits = np.asarray(bits)
    if bits.shape[-1] != t.n_bits:
        raise ValueError(f"a {kind} genome has {t.n_bits} bits, got {bits.shape[-1]}")
    k = t.bits_to_levels(bits)
    if weight_grid == "endpoints" and t.uniform:  # today's reading: the historical expression
        return t.lo + (t.hi - t.lo) * k / LEVELS
    return t.lo + (t.hi - t.lo) * k / t.denominators(weight_grid)


def decode_population(kind: str, bits: np.ndarray,
                      weight_grid: str = "endpoints") -> dict[str, np.ndarray]:
    """(P, n_bits) -> dict of tau (P,N), theta (P,N), w (P,N,N), ws (P,5,8), tn0 (P,12,2);
    for a masked kind also ``enable`` (P, pairs) 0/1 and ``enabled`` (P,N,N) bool, with the
    weights of off connections 0 in ``w``."""
    t = genome_table(kind)
    top = topology(kind)
    bits = np.atleast_2d(bits)
    vals = decode_flat(kind, bits, weight_grid)
    p = vals.shape[0]
    out = {}
    for f in t.fields:
        v = vals[:, f.offset:f.offset + f.count]
        out[f.name] = v.reshape(p, *f.shape)
    n = top.n_neurons
    w = np.zeros((p, n, n))
    ii, jj = np.array(top.allowed).T
    if top.masked:
        on = out[ENABLE_FIELD] > 0.5
        w[:, ii, jj] = np.where(on, out["w"], 0.0)
        enabled = np.zeros((p, n, n), dtype=np.bool_)
        enabled[:, ii, jj] = on
        out["enabled"] = enabled
    else:
        w[:, ii, jj] = out["w"]
    out["w"] = w
    return out


def decode(kind: str, bits: np.ndarray, weight_grid: str = "endpoints") -> NetworkParams:
    """One genome's bits -> its ``NetworkParams`` (on the given weight grid)."""
    d = decode_population(kind, np.asarray(bits)[None, :], weight_grid)
    enabled = d["enabled"][0] if "enabled" in d else None
    return NetworkParams(kind, d["tau"][0], d["theta"][0], d["w"][0], d["ws"][0], d["tn0"][0],
                         enabled)


def encode(params: NetworkParams, weight_grid: str = "endpoints") -> np.ndarray:
    """Parameters -> bits, each value rounded to its nearest grid level (clipped to range).

    A masked network's enable bits are its ``connections``; the weight gene of an off
    connection is not in the parameters (its weight is 0) and is written as the level nearest
    0, so ``decode(encode(p))`` is ``p`` while ``encode(decode(bits))`` keeps every bit but the
    weight genes of off connections.
    """
    t = genome_table(params.kind)
    top = topology(params.kind)
    ii, jj = np.array(top.allowed).T
    values = {"tau": params.tau, "theta": params.theta, "w": params.w[ii, jj],
              ENABLE_FIELD: params.connections[ii, jj].astype(np.float64),
              "ws": params.ws.ravel(), "tn0": params.tn0.ravel()}
    flat = np.concatenate([values[f.name] for f in t.fields])
    if flat.size != t.n_params:
        raise ValueError(f"expected {t.n_params} parameters, got {flat.size}")
    if t.uniform:  # every kind but masked: the historical expression
        k = np.clip(np.rint((flat - t.lo) / (t.hi - t.lo) * t.denominators(weight_grid)), 0,
                    LEVELS).astype(np.int64)
        return levels_to_bits(k)
    k = np.clip(np.rint((flat - t.lo) / (t.hi - t.lo) * t.denominators(weight_grid)), 0,
                t.max_levels).astype(np.int64)
    return t.levels_to_bits(k)


def connection_counts(kind: str, bits: np.ndarray) -> np.ndarray:
    """(P, n_bits) or (n_bits,) -> (P,) int64 enabled connections of each genome: a masked
    genome's enable bits that are 1, else the kind's fixed weight count."""
    t = genome_table(kind)
    bits = np.atleast_2d(np.asarray(bits))
    if bits.shape[-1] != t.n_bits:
        raise ValueError(f"a {kind} genome has {t.n_bits} bits, got {bits.shape[-1]}")
    if not topology(kind).masked:
        return np.full(bits.shape[0], len(topology(kind).allowed), dtype=np.int64)
    f = t.field(ENABLE_FIELD)
    return bits[:, f.bit_offset:f.bit_offset + f.count].astype(np.int64).sum(axis=1)


def bits_from_string(text: str, kind: str) -> np.ndarray:
    """A genome's bits from a string of 0 and 1; ValueError on other characters or length."""
    text = "".join(text.split())
    bad = set(text) - {"0", "1"}
    if bad:
        raise ValueError(f"a bit string holds only 0 and 1, found {''.join(sorted(bad))[:10]!r}")
    expected = n_bits(kind)
    if len(text) != expected:
        raise ValueError(f"a {kind} genome has {expected} bits, got {len(text)}")
    return (np.frombuffer(text.encode(), dtype=np.uint8) - ord("0")).astype(np.uint8)


def bits_to_string(bits: np.ndarray) -> str:
    """The bits as a string of 0 and 1."""
    return "".join("1" if b else "0" for b in np.asarray(bits).ravel())


def random_population(kind: str, size: int, rng: np.random.Generator) -> np.ndarray:
    """(size, n_bits) uint8 uniformly random bits drawn from ``rng``."""
    return rng.integers(0, 2, size=(size, n_bits(kind)), dtype=np.uint8)
