"""Versioned genome files (MODEL.md section 4).

A genome file is JSON::

    {"format": "ctrnn-lab-genome", "format_version": 1,
     "model_version": "paine-tani-2005/spec-1", "network": "bottleneck",
     "n_bits": 835, "bits": "0110...", "conditions": {...},
     "parameters": {"tau": [...], ...},           # decoded, for people (checked on load)
     "origin": {"source": "evolve", "seed": 3, "generation": 199, ...},
     "result": {...}}                               # optional: re-evaluation figures

The bits and the conditions are what a replay uses. Loading checks every field and names the
problem: malformed JSON, another format or model version, a network kind that is unknown or not
the one expected, a wrong bit count, parameters that disagree with the bits, bad conditions.
Writes are atomic (temporary file, fsync, rename): an interrupted write leaves the old file.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .conditions import ConditionError, Conditions
from .constants import MODEL_VERSION
from .genome import bits_from_string, bits_to_string, decode, genome_table
from .network import NETWORK_KINDS, NetworkParams

FORMAT = "ctrnn-lab-genome"
FORMAT_VERSION = 1
MAX_FILE_BYTES = 5_000_000


class GenomeFileError(ValueError):
    """A genome file that cannot be used; the message names the problem."""


@dataclass
class Genome:
    """A genome: network kind, bits, the conditions it belongs to, origin and result."""
    network: str
    bits: np.ndarray  # (n_bits,) uint8
    conditions: Conditions = field(default_factory=Conditions)
    origin: dict = field(default_factory=dict)
    result: dict = field(default_factory=dict)
    name: str = ""

    @property
    def params(self) -> NetworkParams:
        """The decoded parameters."""
        return decode(self.network, self.bits, self.conditions.weight_grid)

    def to_dict(self) -> dict:
        """The genome file's JSON object, decoded parameters included."""
        p = self.params
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "model_version": MODEL_VERSION,
            "network": self.network, "n_bits": int(self.bits.size),
            "bits": bits_to_string(self.bits), "conditions": self.conditions.to_dict(),
            "parameters": {"tau": _r(p.tau), "theta": _r(p.theta), "w": _r(p.w),
                           "ws": _r(p.ws), "tn0": _r(p.tn0)},
            "origin": self.origin, "result": self.result,
        }


def _r(a: np.ndarray):
    return np.round(a, 6).tolist()


def save_genome(genome: Genome, path: str | os.PathLike) -> Path:
    """Write ``genome`` to ``path`` as a genome file, atomically; returns the path."""
    path = Path(path)
    text = json.dumps(genome.to_dict(), indent=1, sort_keys=False, default=_json_default) + "\n"
    atomic_write_text(path, text)
    return path


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` via a temporary file, fsync and rename: a cut write leaves the old file."""
    path = Path(path)
    if not path.parent.exists():
        raise OSError(f"folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def genome_from_dict(d, expect_network: str | None = None, where: str = "genome") -> Genome:
    """A Genome from a genome file's JSON object, every field checked (GenomeFileError)."""
    if not isinstance(d, dict):
        raise GenomeFileError(f"{where}: a genome file is a JSON object")
    if d.get("format") != FORMAT:
        raise GenomeFileError(f"{where}: not a ctrnn-lab genome file (format is "
                              f"{d.get('format')!r}, expected {FORMAT!r})")
    if d.get("format_version") != FORMAT_VERSION:
        raise GenomeFileError(f"{where}: format version {d.get('format_version')!r} is not "
                              f"supported (this lab reads version {FORMAT_VERSION})")
    if d.get("model_version") != MODEL_VERSION:
        raise GenomeFileError(
            f"{where}: model version {d.get('model_version')!r} differs from this lab's "
            f"{MODEL_VERSION!r}; replaying it would use other physics")
    kind = d.get("network")
    if kind not in NETWORK_KINDS:
        raise GenomeFileError(f"{where}: unknown network kind {kind!r} (expected one of "
                              f"{', '.join(NETWORK_KINDS)})")
    if expect_network is not None and kind != expect_network:
        raise GenomeFileError(f"{where}: holds a {kind} network, expected {expect_network}")
    bits_text = d.get("bits")
    if not isinstance(bits_text, str):
        raise GenomeFileError(f"{where}: 'bits' must be a string of 0 and 1")
    expected = genome_table(kind).n_bits
    if "n_bits" in d and d["n_bits"] != expected:
        raise GenomeFileError(f"{where}: n_bits is {d['n_bits']!r} but a {kind} genome has "
                              f"{expected} bits")
    try:
        bits = bits_from_string(bits_text, kind)
    except ValueError as e:
        raise GenomeFileError(f"{where}: {e}") from None
    try:
        cond = Conditions.from_dict(d.get("conditions", {}))
    except (ConditionError, TypeError) as e:
        raise GenomeFileError(f"{where}: bad conditions: {e}") from None
    g = Genome(kind, bits, cond, d.get("origin") or {}, d.get("result") or {})
    params = d.get("parameters")
    if params is not None:
        _check_parameters(g, params, where)
    for key in ("origin", "result"):
        if not isinstance(d.get(key, {}) or {}, dict):
            raise GenomeFileError(f"{where}: {key!r} must be a JSON object")
    return g


def _check_parameters(g: Genome, params, where: str) -> None:
    if not isinstance(params, dict):
        raise GenomeFileError(f"{where}: 'parameters' must be a JSON object")
    p = g.params
    for name in ("tau", "theta", "w", "ws", "tn0"):
        if name not in params:
            continue
        try:
            given = np.asarray(params[name], dtype=np.float64)
        except (TypeError, ValueError):
            raise GenomeFileError(f"{where}: parameters.{name} is not an array of numbers") from None
        ref = getattr(p, name)
        if given.shape != ref.shape or not np.allclose(given, ref, atol=1e-5):
            raise GenomeFileError(
                f"{where}: parameters.{name} disagrees with the bits (the bits are what a "
                "replay uses; remove 'parameters' or fix them)")


def load_genome(path: str | os.PathLike, expect_network: str | None = None) -> Genome:
    """Load a genome file, checked; GenomeFileError names the problem."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as e:
        raise GenomeFileError(f"{path}: cannot read ({e.strerror})") from None
    if size > MAX_FILE_BYTES:
        raise GenomeFileError(f"{path}: {size} bytes is too large for a genome file")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise GenomeFileError(f"{path}: cannot read ({e.strerror or e})") from None
    return genome_from_bytes(data, expect_network, str(path), name=path.stem)


def genome_from_bytes(data: bytes, expect_network: str | None = None, where: str = "genome",
                      name: str = "") -> Genome:
    """A genome from a file's bytes, checked exactly as ``load_genome`` checks a file (the
    lab's uploads come through here, so an upload and a load cannot disagree)."""
    if len(data) > MAX_FILE_BYTES:
        raise GenomeFileError(f"{where}: {len(data)} bytes is too large for a genome file "
                              f"(at most {MAX_FILE_BYTES})")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise GenomeFileError(f"{where}: cannot read (not UTF-8 text: {e.reason} at byte "
                              f"{e.start})") from None
    return genome_from_text(text, expect_network, where, name=name)


def genome_from_text(text: str, expect_network: str | None = None, where: str = "genome",
                     name: str = "") -> Genome:
    """A Genome from a genome file's text, checked as ``load_genome`` checks a file."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise GenomeFileError(f"{where}: not valid JSON ({e.msg} at line {e.lineno} column "
                              f"{e.colno})") from None
    g = genome_from_dict(d, expect_network, where)
    g.name = name
    return g
