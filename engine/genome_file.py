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
the one expected, a wrong bit count, parameters that disagree with the bits, bad or missing
conditions (a file without them is refused: replaying it under the defaults would replay it
under a model it may not belong to; every file of format version 1 has written them). The
metadata (``origin``, ``result``) is checked too (``check_metadata``): JSON objects of finite
numbers, bounded strings and bounded nesting and size, with the known keys' types, so that
whatever shows a genome (the lab's page, ``genome show``) shows plain, bounded values. Only a
regular file is read (a FIFO or a device is refused before any read that could block), and at
most ``MAX_FILE_BYTES`` of it. Writes are atomic (temporary file, fsync, rename): an interrupted
write leaves the old file; the file gets the permissions the umask gives a new file.
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import stat
import tempfile
import threading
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
MAX_FILE_DEPTH = 16  # JSON nesting of a whole file (a genome file nests 4 levels)
MAX_META_DEPTH = 6  # arrays and objects nested inside origin / result
MAX_META_ITEMS = 10_000  # values inside origin / result, all levels together
MAX_META_STRING = 1000  # characters of a string in origin / result
MAX_META_KEY = 100  # characters of a key in origin / result
MAX_META_INT = 2 ** 63  # |an integer| in origin / result is below this
#: The keys the project writes into ``origin`` and ``result`` and the types they must have
#: (another key may hold any bounded JSON value).
_COUNT = ("a whole number >= 0", lambda v: _is_int(v) and v >= 0)
_NUMBER = ("a finite number", lambda v: _is_number(v))
_FLAG = ("true or false", lambda v: isinstance(v, bool))
_TEXT = ("a string", lambda v: isinstance(v, str))
KNOWN_METADATA = {
    "origin": {"source": _TEXT, "seed": _COUNT, "generation": _COUNT, "fitness": _NUMBER,
               "goals": _COUNT, "motor_noise": _FLAG, "shipped_from": _TEXT},
    "result": {"goals_reevaluated_mean": _NUMBER, "goals_last10_mean": _NUMBER,
               "goals_last_generation": _COUNT, "fitness_last_generation": _NUMBER,
               "generations": _COUNT, "seconds": _NUMBER, "motor_noise_at_end": _FLAG,
               "motor_noise_off_from": ("a whole number >= 0 or null",
                                        lambda v: v is None or (_is_int(v) and v >= 0)),
               "goals_reevaluated": ("a list of whole numbers >= 0",
                                     lambda v: isinstance(v, list)
                                     and all(_is_int(x) and x >= 0 for x in v))},
}


class GenomeFileError(ValueError):
    """A genome file that cannot be used; the message names the problem."""


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return (_is_int(v) and abs(v) < MAX_META_INT) or (isinstance(v, float) and math.isfinite(v))


def check_metadata(key: str, value, where: str = "genome") -> dict:
    """``value`` as a genome file's ``origin`` or ``result`` (``key``): a JSON object (null:
    an empty one) of finite numbers, integers below 2^63 in size, strings of at most
    ``MAX_META_STRING`` characters, nesting at most ``MAX_META_DEPTH`` levels and
    ``MAX_META_ITEMS`` values, whose known keys (``KNOWN_METADATA``) have their types;
    ``GenomeFileError`` names the first field that is not."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise GenomeFileError(f"{where}: {key!r} must be a JSON object")
    count = [0]

    def check(v, path: str, depth: int) -> None:
        count[0] += 1
        if count[0] > MAX_META_ITEMS:
            raise GenomeFileError(f"{where}: {key} holds more than {MAX_META_ITEMS} values")
        if isinstance(v, (list, dict)) and depth > MAX_META_DEPTH:
            raise GenomeFileError(f"{where}: {path} nests deeper than {MAX_META_DEPTH} levels "
                                  f"inside {key}")
        if v is None or isinstance(v, bool):
            return
        if isinstance(v, (int, float)):
            if not _is_number(v):
                raise GenomeFileError(f"{where}: {path} must be a finite number (an integer "
                                      f"below 2^63 in size), got {_shown(v)}")
            return
        if isinstance(v, str):
            if len(v) > MAX_META_STRING:
                raise GenomeFileError(f"{where}: {path} is a string of {len(v)} characters, "
                                      f"more than {MAX_META_STRING}")
            return
        if isinstance(v, list):
            for i, x in enumerate(v):
                check(x, f"{path}[{i}]", depth + 1)
            return
        if isinstance(v, dict):
            for k, x in v.items():
                if len(k) > MAX_META_KEY:
                    raise GenomeFileError(f"{where}: {path} has a key of {len(k)} characters, "
                                          f"more than {MAX_META_KEY}")
                check(x, f"{path}.{k}", depth + 1)
            return
        raise GenomeFileError(f"{where}: {path} is not a JSON value")

    check(value, key, 0)
    for name, (what, ok) in KNOWN_METADATA.get(key, {}).items():
        if name in value and not ok(value[name]):
            raise GenomeFileError(f"{where}: {key}.{name} must be {what}, got "
                                  f"{_shown(value[name])}")
    return value


def _shown(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def json_depth(data: bytes | str) -> int:
    """How deep a JSON text nests (arrays and objects; 0 for a scalar), counted without
    parsing it, so that a text too deep for the parser is refused before it is parsed.
    Brackets inside strings do not count; a malformed text gets some depth, and its parse
    then fails."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    a = np.frombuffer(_JSON_STRING.sub(b"", data), dtype=np.uint8)
    if a.size == 0:
        return 0
    step = ((a == ord("[")) | (a == ord("{"))).astype(np.int64) - (
        (a == ord("]")) | (a == ord("}")))
    return max(0, int(np.cumsum(step).max())) if step.size else 0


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


def _read_umask() -> int:
    """The process's umask, read once: from ``/proc/self/status`` where there is one (Linux:
    nothing changes), else by setting it and putting it back at import, before this module
    writes any file."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


UMASK = _read_umask()


def new_file_mode() -> int:
    """The permissions the umask gives a new file (0o666 & ~umask)."""
    return 0o666 & ~UMASK


def atomic_write_text(path: Path, text: str, exclusive: bool = False) -> None:
    """Write ``text`` via a temporary file, fsync and rename: a cut write leaves the old file.
    The file gets the permissions a plainly created file would (``new_file_mode``), not the
    temporary file's owner-only 0600. ``exclusive``: never replace a file already at ``path``
    (``FileExistsError``), even one another process puts there while this one writes: the
    finished file is hard-linked into place, which fails where a name is taken."""
    path = Path(path)
    if not path.parent.exists():
        raise OSError(f"folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, new_file_mode())
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if exclusive:
            _link_new(tmp, path)
        else:
            os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _link_new(tmp: str, path: Path) -> None:
    """Put the finished ``tmp`` at ``path`` only if nothing is there (``FileExistsError``),
    and remove ``tmp``. A file system without hard links falls back to a check and a rename
    under a lock, exclusive only against this process's own writers."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV):
            raise
        with _NO_LINK_LOCK:
            if path.exists():
                raise FileExistsError(errno.EEXIST, "file exists", str(path)) from None
            os.replace(tmp, path)
        return
    os.unlink(tmp)


_NO_LINK_LOCK = threading.Lock()  # _link_new's fallback: check and rename as one step


def genome_from_dict(d, expect_network: str | None = None, where: str = "genome") -> Genome:
    """A Genome from a genome file's JSON object, every field checked (GenomeFileError)."""
    if not isinstance(d, dict):
        raise GenomeFileError(f"{where}: a genome file is a JSON object")
    if d.get("format") != FORMAT:
        fmt = d.get("format")
        what = 'it has no "format"' if fmt is None else f"its format is {fmt!r}"
        raise GenomeFileError(f"{where}: not a ctrnn-lab genome file ({what}; a genome "
                              f"file's is {FORMAT!r})")
    version = d.get("format_version")
    if type(version) is not int or version != FORMAT_VERSION:  # 1.0 and true are not 1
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
    if "conditions" not in d:
        raise GenomeFileError(
            f"{where}: the file has no 'conditions' (the model conditions it was evolved "
            "under); replaying it under the defaults could replay it under another model, so "
            "it is refused. Add them (ctrnn-lab genome import --set NAME=VALUE writes them)")
    try:
        cond = Conditions.from_dict(d["conditions"])
    except (ConditionError, TypeError, ValueError) as e:
        raise GenomeFileError(f"{where}: bad conditions: {e}") from None
    origin = check_metadata("origin", d.get("origin"), where)
    result = check_metadata("result", d.get("result"), where)
    g = Genome(kind, bits, cond, origin, result)
    params = d.get("parameters")
    if params is not None:
        _check_parameters(g, params, where)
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
            raise GenomeFileError(f"{where}: parameters.{name} is not an array of "
                                  "numbers") from None
        ref = getattr(p, name)
        if given.shape != ref.shape or not np.allclose(given, ref, atol=1e-5):
            raise GenomeFileError(
                f"{where}: parameters.{name} disagrees with the bits (the bits are what a "
                "replay uses; remove 'parameters' or fix them)")


def read_regular_file(path: str | os.PathLike, limit: int, what: str = "file") -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes, else
    ``OSError`` saying why. A FIFO, a device or a folder is refused without a read that could
    block: the file is opened non-blocking and checked (``fstat``) before it is read."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    fd = os.open(path, flags)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a folder" if stat.S_ISDIR(st.st_mode) else
                    "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else
                    "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                    "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise OSError(f"{path} is {kind}, not a regular {what}")
        if st.st_size > limit:
            raise OSError(f"{path}: {st.st_size} bytes is too large for a {what} (at most "
                          f"{limit})")
        chunks, size = [], 0
        while True:
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                return b"".join(chunks)
            size += len(chunk)
            if size > limit:
                raise OSError(f"{path}: more than {limit} bytes, too large for a {what}")
            chunks.append(chunk)
    finally:
        os.close(fd)


def load_genome(path: str | os.PathLike, expect_network: str | None = None) -> Genome:
    """Load a genome file, checked; GenomeFileError names the problem (only a regular file
    is read: a FIFO or a device is refused at once)."""
    path = Path(path)
    try:
        data = read_regular_file(path, MAX_FILE_BYTES, "genome file")
    except OSError as e:
        reason = e.strerror if e.strerror else str(e)
        if e.strerror:
            raise GenomeFileError(f"{path}: cannot read ({reason})") from None
        raise GenomeFileError(reason) from None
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


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a JSON number (numbers are finite)")


def _refuse_lone_surrogates(d, where: str) -> None:
    """JSON's u-escapes (a backslash, u, four hex digits) can name half of a UTF-16
    surrogate pair alone, which is no character: such a string cannot be written out again
    as UTF-8 (every answer of the lab that shows it would fail), so the file is refused."""
    try:
        json.dumps(d, ensure_ascii=False).encode("utf-8")
    except UnicodeEncodeError as e:
        half = ord(e.object[e.start])
        raise GenomeFileError(f"{where}: not valid text (the escape \\u{half:04x} is half of "
                              "a UTF-16 surrogate pair, alone: no character)") from None


def genome_from_text(text: str, expect_network: str | None = None, where: str = "genome",
                     name: str = "") -> Genome:
    """A Genome from a genome file's text, checked as ``load_genome`` checks a file."""
    depth = json_depth(text)
    if depth > MAX_FILE_DEPTH:
        raise GenomeFileError(f"{where}: the JSON nests {depth} levels deep; a genome file "
                              f"nests at most {MAX_FILE_DEPTH}")
    try:
        d = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as e:
        raise GenomeFileError(f"{where}: not valid JSON ({e.msg} at line {e.lineno} column "
                              f"{e.colno})") from None
    except ValueError as e:  # NaN / Infinity, or an integer too long to convert
        raise GenomeFileError(f"{where}: not valid JSON ({e})") from None
    _refuse_lone_surrogates(d, where)
    g = genome_from_dict(d, expect_network, where)
    g.name = name
    return g
