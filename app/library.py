"""The genome library: the shipped genomes (read-only) and the genomes a user saved or uploaded.

Three sources share one namespace of names (a genome's name is its file name without .json):

- ``shipped``: the project's ``genomes/`` folder (or ``serve --genome-dir``), never written;
- ``study``: where that folder is a study's (``ctrnn-lab experiment`` wrote its
  ``experiment.json``), each finished run's champion instead, named by its run folder
  (``bottleneck-01``...): ``serve --genome-dir genomes/replication/default`` browses that
  study's 20 + 20 champions; never written;
- ``file``: genome files named on the command line (``serve --genome PATH``), never written;
- ``saved``: a folder of the user's data (``serve --data-dir``, by default
  ``~/.local/share/ctrnn-lab/genomes``): uploads and champions saved from the evolution panel.

Besides these, ``run:RUN:GEN`` names the best genome of generation GEN (``champion``: the final
champion) of an evolution run in the runs folder, so that a genome still evolving can be
replayed, and shared in a URL, without being copied into the library first. GEN is the engine's
0-based index (its file ``best/gen-NNNN.json``); the page counts generations from 1, so
``run:RUN:2`` is the best of the page's generation 3 (``generations_done``).

Every file is checked by the engine's loader (``engine.genome_file``); an upload goes through
the very same function (``genome_from_bytes``) before anything is written, so a file the lab
accepts is one it can load, and a refused one changes nothing. Writes are atomic (temporary
file, fsync, rename, fsync of the folder): a write interrupted at any point leaves either the
old library or the new one, never a half file under a genome's name. A temporary file left by a
killed writer does not end in .json, so it is never listed; stale ones are removed at start.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

from app.errors import BadRequest, Conflict, Forbidden, LabError, NotFound, TooLarge
from engine.constants import MODEL_VERSION
from engine.evolution import CHAMPION, RunNameError, check_run_name, run_genome_file
from engine.genome_file import (
    MAX_FILE_BYTES,
    Genome,
    GenomeFileError,
    atomic_write_text,
    genome_from_bytes,
    load_genome,
    read_regular_file,
)

MAX_UPLOAD_BYTES = MAX_FILE_BYTES  # the loader's own limit: an upload is a file to load
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}\Z")
# run:RUN:GEN or run:RUN:champion; RUN follows the engine's one rule for run names
RUN_GENOME_RE = re.compile(r"^run:([^:]+):([0-9]{1,6}|champion)\Z")
STALE_TMP_S = 60.0
STUDY_MARKER = "experiment.json"  # what ctrnn-lab experiment writes at a study's top


def is_study_folder(folder: Path) -> bool:
    """True where ``folder`` is a study's (its runs' champions are its genomes)."""
    return (Path(folder) / STUDY_MARKER).is_file()


def study_champions(folder: Path) -> dict[str, Path]:
    """Run folder name -> champion file, for every finished run of the study ``folder``."""
    return {p.parent.name: p for p in sorted(Path(folder).glob("*/champion.json"))
            if p.is_file() and NAME_RE.match(p.parent.name)}


def run_genome_name(run: str, which) -> str:
    """The library name of a run's champion (``which == "champion"``) or of the best of
    generation ``which``."""
    return f"run:{run}:{which}"


def parse_run_genome_name(name) -> tuple[str, str] | None:
    """(RUN, GEN or "champion") of a ``run:RUN:GEN`` name; None if ``name`` is not one."""
    m = RUN_GENOME_RE.match(name) if isinstance(name, str) else None
    if m is None:
        return None
    try:
        check_run_name(m.group(1))
    except RunNameError:
        return None
    return m.group(1), m.group(2)


def generations_done(origin: dict) -> int | None:
    """The generation a genome is the best of, counted from 1 as the lab's page counts them
    (the Nth generation: N generations evolved), or None where it is not known.

    The engine writes ``origin.generation`` as its own 0-based index (``best/gen-NNNN.json``,
    a champion's last generation: ``generations - 1``) into every genome it evolves
    (``source`` "evolve"), so there it is that index + 1. A file of another source (written by
    hand or by another tool) says nothing of how it counts: None, and the page shows the
    file's own number as it stands."""
    gen = origin.get("generation")
    if origin.get("source") != "evolve" or isinstance(gen, bool) or not isinstance(gen, int):
        return None
    return gen + 1


def default_data_dir() -> Path:
    """``$XDG_DATA_HOME/ctrnn-lab``, else ``~/.local/share/ctrnn-lab``."""
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "ctrnn-lab"


def check_file_name(filename: str) -> str:
    """The genome name of an uploaded file name, or ``BadRequest`` saying what is wrong."""
    if not isinstance(filename, str) or not filename:
        raise BadRequest("the upload needs a file name (?filename=NAME.json)")
    shown = repr(filename[:120])
    if "/" in filename or "\\" in filename:
        raise BadRequest(f"file name {shown} must not contain path separators (/ or \\): "
                         "give the file's own name, not a path")
    if not filename.endswith(".json"):
        raise BadRequest(f"file name {shown} must end in .json (a genome file)")
    name = filename[:-len(".json")]
    check_name(name, what=f"file name {shown}")
    return name


def check_name(name: str, what: str | None = None) -> str:
    """The name if it is a genome name (1-100 letters, digits, '.', '_', '-'), else BadRequest."""
    if not isinstance(name, str) or not NAME_RE.match(name) or ".." in name:
        what = what or f"genome name {name!r}"
        raise BadRequest(f"{what}: a genome name is 1-100 letters, digits, '.', '_' or '-', "
                         "starting with a letter or digit (no '..')")
    return name


def _taken(name: str) -> Conflict:
    return Conflict(f"a saved genome named {name!r} is already in the library: delete it "
                    "first or choose another name")


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class GenomeLibrary:
    """Shipped, command-line and saved genome files, loaded on demand and cached by mtime.
    Thread-safe for reading; writes are atomic on disk."""

    def __init__(self, folder: str | Path, extra: tuple = (), *, saved: str | Path | None = None,
                 runs: str | Path | None = None):
        self.folder = Path(folder)  # the shipped folder (read-only)
        self.extra = {Path(p).stem: Path(p) for p in extra}
        self.saved = Path(saved) if saved is not None else None
        self.runs = Path(runs) if runs is not None else None
        self._cache: dict[Path, tuple[tuple, Genome | GenomeFileError]] = {}
        if self.saved is not None:
            try:
                self.saved.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise LabError(f"cannot create the genome library folder {self.saved}: "
                               f"{e.strerror or e}") from None
            self._remove_stale_temporaries()

    def _remove_stale_temporaries(self) -> None:
        now = time.time()
        for p in self.saved.glob(".*.tmp"):
            try:
                if now - p.stat().st_mtime > STALE_TMP_S:
                    p.unlink()
            except OSError:
                pass

    # --- where the files are ---------------------------------------------------------------
    def sources(self) -> dict[str, tuple[Path, str]]:
        """Name -> (path, source); a shipped name hides a saved file of the same name."""
        found: dict[str, tuple[Path, str]] = {}
        if self.saved is not None and self.saved.is_dir():
            found.update({p.stem: (p, "saved") for p in self.saved.glob("*.json")
                          if p.is_file() and not p.name.startswith(".")})
        if is_study_folder(self.folder):
            found.update({name: (p, "study") for name, p in study_champions(self.folder).items()})
        elif self.folder.is_dir():
            found.update({p.stem: (p, "shipped") for p in self.folder.glob("*.json")
                          if p.is_file()})
        found.update({name: (p, "file") for name, p in self.extra.items()})
        return dict(sorted(found.items()))

    def paths(self) -> dict[str, Path]:
        """Every genome of the library: name -> file."""
        return {name: p for name, (p, _) in self.sources().items()}

    def names(self) -> list[str]:
        """The genome names of the library, sorted."""
        return list(self.sources())

    def run_genome_path(self, name: str) -> Path | None:
        """The file a ``run:RUN:GEN`` name stands for (None: not such a name)."""
        parsed = parse_run_genome_name(name)
        if parsed is None or self.runs is None:
            return None
        run, which = parsed
        return run_genome_file(self.runs / run, CHAMPION if which == CHAMPION else int(which))

    def locate(self, name: str) -> tuple[Path, str]:
        """(file, source) of genome name (NotFound if there is none)."""
        path = self.run_genome_path(name)
        if path is not None:
            if not path.is_file():
                run = parse_run_genome_name(name)[0]
                if not (self.runs / run).is_dir():
                    raise NotFound(f"no genome {name!r}: there is no evolution run {run!r} "
                                   f"in {self.runs}")
                raise NotFound(f"no genome {name!r}: the run has no such generation (yet)")
            return path, "run"
        hit = self.sources().get(name)
        if hit is None:
            raise NotFound(self._unknown(name))
        return hit

    def _unknown(self, name: str) -> str:
        names = self.names()
        known = ", ".join(names) if names else "none"
        where = str(self.folder) + (f" or {self.saved}" if self.saved is not None else "")
        return f"no genome named {name!r} in {where} (available: {known})"

    # --- reading ---------------------------------------------------------------------------
    def _load_path(self, path: Path) -> Genome | GenomeFileError:
        try:
            st = path.stat()
        except OSError:
            raise NotFound(f"genome file {path.name} is gone") from None
        key = (st.st_mtime_ns, st.st_size)
        hit = self._cache.get(path)
        if hit and hit[0] == key:
            return hit[1]
        try:
            g: Genome | GenomeFileError = load_genome(path)
        except GenomeFileError as e:
            g = e
        self._cache[path] = (key, g)
        return g

    def get(self, name: str) -> Genome:
        """The loaded genome name (LabError if its file cannot be used)."""
        path, _ = self.locate(name)
        g = self._load_path(path)
        if isinstance(g, GenomeFileError):
            raise LabError(f"genome {name!r} cannot be used: {g}")
        return g

    def file_path(self, name: str) -> Path:
        """The file to download for ``name``."""
        return self.locate(name)[0]

    def entry(self, name: str) -> dict:
        """One genome's metadata (network, goals, seed, generation...) or why it is unusable."""
        path, source = self.locate(name)
        return self._entry_of(name, source, self._load_path(path))

    @staticmethod
    def _entry_of(name: str, source: str, g) -> dict:
        """The entry of genome ``g`` (or the GenomeFileError it is) of ``source``."""
        base = {"name": name, "source": source, "read_only": source != "saved"}
        if isinstance(g, GenomeFileError):
            return {**base, "usable": False, "error": str(g)}
        origin, result = g.origin or {}, g.result or {}
        return {**base, "usable": True, "network": g.network,
                "has_levels": g.params.topology.has_levels,
                "conditions": g.conditions.label(), "n_goals": g.conditions.n_goals,
                "model_version": MODEL_VERSION,
                "seed": origin.get("seed"), "generation": origin.get("generation"),
                "generations_done": generations_done(origin),
                "goals": origin.get("goals"), "fitness": origin.get("fitness"),
                "goals_reevaluated_mean": result.get("goals_reevaluated_mean"),
                "origin": origin}

    def listing(self) -> list[dict]:
        """Every genome's entry, by name."""
        out = []
        for name in self.names():
            try:
                out.append(self.entry(name))
            except NotFound:  # removed while we listed
                continue
        return out

    # --- writing (the saved folder only) ---------------------------------------------------
    def _writable(self) -> Path:
        if self.saved is None:
            raise Forbidden("this lab has no folder for saved genomes (serve --data-dir)")
        return self.saved

    def check_new(self, name: str) -> None:
        """Refuse a name that is taken (409) or malformed (400) before any byte is read."""
        check_name(name)
        if self.run_genome_path(name) is not None:
            raise BadRequest(f"{name!r} is a run genome's name; choose another")
        hit = self.sources().get(name)
        if hit is not None:
            path, source = hit
            if source == "saved":
                raise _taken(name)
            raise Conflict(f"{name!r} is the name of a {source} genome (read-only); choose "
                           "another name")

    def add(self, filename: str, data: bytes) -> dict:
        """Validate an uploaded file exactly as loading it would, then store it under its name.
        Any refusal leaves the library as it was."""
        name = check_file_name(filename)
        self.check_new(name)
        folder = self._writable()
        if len(data) > MAX_UPLOAD_BYTES:
            raise TooLarge(f"{filename}: {len(data)} bytes is more than a genome file may hold "
                           f"({MAX_UPLOAD_BYTES} bytes)")
        try:
            genome = genome_from_bytes(data, where=filename, name=name)
        except GenomeFileError as e:
            raise LabError(f"refused: {e}") from None
        path = folder / f"{name}.json"
        try:  # exclusive: of two uploads under one name at once, the second is refused
            self._write(path, data.decode("utf-8"), exclusive=True)
        except FileExistsError:
            raise _taken(name) from None
        # the entry of what was written, not of the file read back: a delete of the name at
        # the same moment must not turn a stored upload into a 404
        return self._entry_of(name, "saved", genome)

    def save(self, name: str, source: Path) -> dict:
        """Copy a genome file (a run's best or champion) into the saved folder as ``name``."""
        try:
            data = read_regular_file(source, MAX_UPLOAD_BYTES, "genome file")
        except OSError as e:
            raise NotFound(f"cannot read {source}: {e.strerror or e}") from None
        return self.add(f"{name}.json", data)

    def _write(self, path: Path, text: str, exclusive: bool = False) -> None:
        try:
            atomic_write_text(path, text, exclusive=exclusive)
        except FileExistsError:
            raise
        except OSError as e:
            raise LabError(f"cannot write {path.name} into {path.parent}: {e.strerror or e}",
                           status=507) from None
        _fsync_dir(path.parent)  # the rename itself survives a power cut

    def delete(self, name: str) -> None:
        """Delete a saved genome (shipped and command-line ones are read-only: Forbidden)."""
        path, source = self.locate(name)
        if source != "saved":
            raise Forbidden(f"{name!r} is a {source} genome and read-only; only saved genomes "
                            "can be deleted")
        try:
            path.unlink()
        except FileNotFoundError:
            raise NotFound(f"no saved genome {name!r}") from None
        except OSError as e:
            raise LabError(f"cannot delete {path}: {e.strerror or e}", status=507) from None
        self._cache.pop(path, None)
        _fsync_dir(path.parent)
