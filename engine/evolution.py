"""One evolutionary run (MODEL.md sections 5, 6): the GA loop, noise schedule, checkpoints, result.

A run directory holds:

- ``config.json``: network, generations, seed, conditions, model version;
- ``checkpoint.json``: after every generation, written atomically (temporary file, fsync,
  rename): the population to evaluate next, the motor-noise state and the history so far, with
  a SHA-256 of its body. A run killed at any moment and resumed ends bit-identical to one never
  interrupted, because every random stream is derived from (seed, generation, ...) and the
  checkpoint holds everything else;
- ``history.jsonl``: one row per generation (best / mean F, F_OA, F_goal, goals of the best,
  the population's maximum goals, motor noise, seconds; under a ``goal_schedule`` also the
  rewarded set and the best's goals in it, for a masked network or a ``connection_cost`` the
  best's connections: MODEL.md section 10);
- ``best/gen-NNNN.json``: the best genome of each generation;
- ``champion.json``: the final champion with the run's result: the last generation's best
  re-evaluated 10 times with fresh noise (noise as at the end of the run), its mean goals the
  primary figure; also its single evaluation in the last generation and the mean of the best's
  goals over the last 10 generations.

Motor noise is on until the first generation whose best individual has F_goal >= 20, and off
from the next generation on. Sensor noise stays on.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .conditions import ConditionError, Conditions
from .constants import GOAL_REWARD, MODEL_VERSION
from .evaluate import evaluate_population
from .fitness import goals_reached_in
from .ga import POPULATION, initial_population, next_population
from .genome import bits_from_string, bits_to_string
from .genome_file import Genome, atomic_write_text, save_genome
from .goal_schedule import adaptation_summary, goal_mask, rewarded_set
from .graph import graph_measures
from .network import NETWORK_KINDS, topology
from .seeds import TAG_REEVALUATION

CHECKPOINT_FORMAT = "ctrnn-lab-checkpoint"
CHECKPOINT_VERSION = 1
REEVALUATIONS = 10
LAST_GENERATIONS = 10


class RunError(ValueError):
    """A run that cannot start or resume; the message says why."""


@dataclass(frozen=True)
class RunConfig:
    """The settings of one run: network kind, generations, seed, conditions, population."""
    network: str
    generations: int
    seed: int
    conditions: Conditions = field(default_factory=Conditions)
    population: int = POPULATION

    def __post_init__(self):
        if self.network not in NETWORK_KINDS:
            raise RunError(f"unknown network kind {self.network!r}; choose one of "
                           f"{', '.join(NETWORK_KINDS)}")
        if int(self.generations) < 1:
            raise RunError(f"generations must be at least 1, got {self.generations}")
        if int(self.seed) < 0:
            raise RunError(f"seed must be a non-negative integer, got {self.seed}")
        if self.population < 4 or self.population % 4:
            raise RunError("population must be a positive multiple of 4")

    def to_dict(self) -> dict:
        """The config as ``config.json`` holds it, with the model version."""
        return {"network": self.network, "generations": int(self.generations),
                "seed": int(self.seed), "population": int(self.population),
                "conditions": self.conditions.to_dict(), "model_version": MODEL_VERSION}

    @classmethod
    def from_dict(cls, d: dict) -> "RunConfig":
        """A config read from ``config.json``; RunError on another model version or bad fields."""
        if d.get("model_version") != MODEL_VERSION:
            raise RunError(f"run was made with model version {d.get('model_version')!r}, "
                           f"this lab is {MODEL_VERSION!r}")
        try:
            return cls(d["network"], int(d["generations"]), int(d["seed"]),
                       Conditions.from_dict(d["conditions"]), int(d.get("population", POPULATION)))
        except (KeyError, TypeError, ConditionError) as e:
            raise RunError(f"bad run config: {e}") from None


@dataclass
class GenerationReport:
    """One generation's figures: a row of ``history.jsonl``."""
    generation: int
    best_fitness: float
    mean_fitness: float
    best_f_oa: float
    best_f_goal: float
    best_goals: int
    max_goals: int
    motor_noise: bool
    seconds: float
    steps: int
    extra: dict = field(default_factory=dict)  # section 10's figures, only where they apply

    def to_dict(self) -> dict:
        """The report as a JSON-ready dict (``extra``'s keys at the top level)."""
        d = {k: v for k, v in self.__dict__.items() if k != "extra"}
        d.update(self.extra)
        return d


def _body_hash(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def checkpoint_body(d, path: Path) -> dict:
    """The body of the checkpoint ``d`` read from ``path``: its format, version and checksum
    checked (RunError saying which is wrong; the file is not changed)."""
    if not isinstance(d, dict) or d.get("format") != CHECKPOINT_FORMAT:
        raise RunError(f"{path} is not a ctrnn-lab checkpoint")
    body = d.get("body")
    if d.get("version") != CHECKPOINT_VERSION or not isinstance(body, dict):
        raise RunError(f"checkpoint {path} has an unsupported version")
    if d.get("sha256") != _body_hash(body):
        raise RunError(f"checkpoint {path} is corrupt (checksum mismatch); it was not "
                       "changed. Remove the run folder to start over")
    return body


def check_checkpoint_config(body: dict, config: "RunConfig", path: Path) -> None:
    """RunError unless the checkpoint ``body`` (read from ``path``) is of the run ``config``
    (compared by value: a condition added later with a neutral default is the same run)."""
    try:
        saved = RunConfig.from_dict(body.get("config") or {}).to_dict()
    except (RunError, TypeError, AttributeError):
        saved = None
    if saved != config.to_dict():
        raise RunError(f"checkpoint {path} belongs to another run config")


def check_history(history) -> list[dict]:
    """A checkpoint's generation reports as a new list, each an object whose ``generation`` is
    its place (0, 1, 2...), as ``EvolutionRun`` writes them; ValueError otherwise."""
    if not isinstance(history, list):
        raise ValueError("its history is not a list of generation reports")
    for i, h in enumerate(history):
        g = h.get("generation") if isinstance(h, dict) else None
        if isinstance(g, bool) or g != i:
            raise ValueError(f"its history's entry {i} is not generation {i}'s report")
    return list(history)


class EvolutionRun:
    """A resumable run in ``out_dir``. ``run()`` evolves to the end and writes the champion."""

    def __init__(self, config: RunConfig, out_dir: str | Path, *, resume: bool = False,
                 threads: int | None = None):
        self.config = config
        self.dir = Path(out_dir)
        self.threads = threads
        self._prepare(resume)

    # --- set-up and checkpoints ---------------------------------------------------------
    def _prepare(self, resume: bool) -> None:
        cfg_path = self.dir / "config.json"
        ck_path = self.dir / "checkpoint.json"
        if self.dir.exists() and not self.dir.is_dir():
            raise RunError(f"{self.dir} exists and is not a folder")
        existing = cfg_path.exists() or ck_path.exists()
        if existing and not resume:
            raise RunError(f"{self.dir} already holds a run; use --resume to continue it or "
                           "choose another --out")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            (self.dir / "best").mkdir(exist_ok=True)
        except OSError as e:
            raise RunError(f"cannot write to {self.dir}: {e.strerror or e}") from None
        probe = self.dir / ".write-test"
        try:
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            raise RunError(f"cannot write to {self.dir}: {e.strerror or e}") from None
        if existing:
            if cfg_path.exists():
                try:
                    saved = RunConfig.from_dict(json.loads(cfg_path.read_text()))
                except (json.JSONDecodeError, OSError) as e:
                    raise RunError(f"{cfg_path} is unreadable: {e}") from None
                if saved.to_dict() != self.config.to_dict():
                    diff = [k for k in self.config.to_dict()
                            if self.config.to_dict()[k] != saved.to_dict().get(k)]
                    raise RunError(f"{self.dir} holds a run with another config (differs in "
                                   f"{', '.join(diff)}); resume it with the same settings")
            if ck_path.exists():
                self._load_checkpoint(ck_path)
                return
        atomic_write_text(cfg_path, json.dumps(self.config.to_dict(), indent=1) + "\n")
        self.generation = 0
        self.population = initial_population(self.config.network, self.config.seed,
                                             self.config.population)
        self.motor_noise = True
        self.history: list[dict] = []

    def _load_checkpoint(self, path: Path) -> None:
        try:
            d = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, OSError) as e:
            raise RunError(f"checkpoint {path} is corrupt ({e}); it was not changed. Remove "
                           "the run folder to start over") from None
        body = checkpoint_body(d, path)
        check_checkpoint_config(body, self.config, path)
        try:
            self.generation = int(body["next_generation"])
            self.motor_noise = bool(body["motor_noise"])
            self.history = check_history(body["history"])
            pop = [bits_from_string(s, self.config.network) for s in body["population"]]
        except (KeyError, TypeError, ValueError) as e:
            raise RunError(f"checkpoint {path} is corrupt ({e})") from None
        if len(pop) != self.config.population or len(self.history) != self.generation:
            raise RunError(f"checkpoint {path} is inconsistent (population or history size)")
        self.population = np.array(pop, dtype=np.uint8)

    def _write_checkpoint(self) -> None:
        body = {"config": self.config.to_dict(), "next_generation": self.generation,
                "motor_noise": self.motor_noise, "history": self.history,
                "population": [bits_to_string(b) for b in self.population]}
        d = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
             "sha256": _body_hash(body), "body": body}
        atomic_write_text(self.dir / "checkpoint.json", json.dumps(d) + "\n")
        atomic_write_text(self.dir / "history.jsonl",
                          "".join(json.dumps(h) + "\n" for h in self.history))

    # --- the loop -------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """True once every generation has been evaluated."""
        return self.generation >= self.config.generations

    def step(self) -> GenerationReport:
        """Evaluate the current generation, record it, breed the next one, checkpoint."""
        if self.finished:
            raise RunError("the run has already evolved all its generations")
        cfg = self.config
        g = self.generation
        t0 = time.perf_counter()
        which = rewarded_set(cfg.conditions, g)
        rewarded = None if which == "all" else goal_mask(cfg.conditions, which)
        ev = evaluate_population(cfg.network, self.population, cfg.conditions, run_seed=cfg.seed,
                                 generation=g, motor_noise=self.motor_noise, sensor_noise=True,
                                 threads=self.threads, rewarded=rewarded)
        best = int(np.argsort(-ev.fitness, kind="stable")[0])
        seconds = time.perf_counter() - t0
        extra = {}
        if rewarded is not None:
            extra["rewarded"] = which
            extra["best_goals_rewarded"] = int(goals_reached_in(
                ev.trial_goals[best:best + 1], cfg.conditions.n_goals, rewarded)[0])
        if topology(cfg.network).masked or cfg.conditions.connection_cost:
            extra["best_connections"] = int(ev.connections[best])
        rep = GenerationReport(g, float(ev.fitness[best]), float(ev.fitness.mean()),
                               float(ev.f_oa[best]), float(ev.f_goal[best]),
                               int(ev.goals_reached[best]), int(ev.goals_reached.max()),
                               self.motor_noise, round(seconds, 4), ev.total_steps, extra)
        save_genome(Genome(cfg.network, self.population[best], cfg.conditions,
                           {"source": "evolve", "seed": cfg.seed, "generation": g,
                            "fitness": rep.best_fitness, "goals": rep.best_goals,
                            "motor_noise": self.motor_noise}),
                    self.dir / "best" / f"gen-{g:04d}.json")
        self.history.append(rep.to_dict())
        if (self.motor_noise and ev.f_goal[best] >= 2 * GOAL_REWARD
                and cfg.conditions.motor_noise_schedule == "until_goals"):
            self.motor_noise = False  # off from the next generation on
        self.population = next_population(self.population, ev.fitness, cfg.seed, g)
        self.generation = g + 1
        self._write_checkpoint()
        return rep

    def run(self, progress: Callable[[GenerationReport], None] | None = None) -> dict:
        """Evolve to the end (``progress`` after each generation); returns the champion's result."""
        while not self.finished:
            rep = self.step()
            if progress is not None:
                progress(rep)
        return self.finish()

    def finish(self) -> dict:
        """Re-evaluate the last generation's best and write ``champion.json`` (idempotent)."""
        champion_path = self.dir / "champion.json"
        if champion_path.exists():
            from .genome_file import load_genome
            return load_genome(champion_path).result
        cfg = self.config
        last = cfg.generations - 1
        from .genome_file import load_genome
        best = load_genome(self.dir / "best" / f"gen-{last:04d}.json", cfg.network)
        reps = np.repeat(best.bits[None, :], REEVALUATIONS, axis=0)
        goals = []
        for r in range(REEVALUATIONS):
            ev = evaluate_population(cfg.network, reps[r:r + 1], cfg.conditions,
                                     run_seed=cfg.seed, generation=r, seed_tag=TAG_REEVALUATION,
                                     motor_noise=self.motor_noise, sensor_noise=True,
                                     threads=self.threads)
            goals.append(int(ev.goals_reached[0]))
        tail = [h["best_goals"] for h in self.history[-LAST_GENERATIONS:]]
        result = {
            "goals_reevaluated_mean": float(np.mean(goals)),
            "goals_reevaluated": goals,
            "goals_last_generation": int(self.history[-1]["best_goals"]),
            "goals_last10_mean": float(np.mean(tail)),
            "fitness_last_generation": float(self.history[-1]["best_fitness"]),
            "motor_noise_at_end": self.motor_noise,
            "motor_noise_off_from": next((h["generation"] + 1 for h in self.history
                                          if h["best_f_goal"] >= 2 * GOAL_REWARD), None)
            if cfg.conditions.motor_noise_schedule == "until_goals" else None,
            "generations": cfg.generations,
            "seconds": round(sum(h["seconds"] for h in self.history), 2),
        }
        if topology(cfg.network).masked:  # MODEL.md section 10: the evolved graph
            result["graph"] = graph_measures(best.params)
        if cfg.conditions.goal_schedule != "all":
            result["adaptation"] = adaptation_summary(self.history)
        origin = dict(best.origin)
        origin.update({"source": "evolve", "seed": cfg.seed, "generation": last})
        save_genome(Genome(cfg.network, best.bits, cfg.conditions, origin, result), champion_path)
        return result


# --- run folders: names, listing and reading ---------------------------------------------------
# The lab (app.evolution_job, app.library) and the command line read run folders only through
# these functions, so the layout described at the top of this module lives here alone.

#: The one rule for run names (a folder's name under the runs folder, and the RUN of a
#: ``run:RUN:GEN`` genome name): letters, digits, '.', '_', '-', starting with a letter or digit.
RUN_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,119}\Z")
CHAMPION = "champion"


class RunNameError(RunError):
    """A string that cannot be a run's name."""


class RunNotFound(RunError):
    """No run (or no such generation of it) where one was asked for."""


def check_run_name(name) -> str:
    """``name`` if it is a run name (``RUN_NAME_RE``, no '..'), else ``RunNameError``."""
    if not isinstance(name, str) or not RUN_NAME_RE.match(name) or ".." in name:
        raise RunNameError(f"{name!r} is not a run name")
    return name


def find_run(runs_dir: str | Path, name: str) -> Path:
    """The folder of run ``name`` under ``runs_dir`` (``RunNameError``, ``RunNotFound``)."""
    folder = Path(runs_dir) / check_run_name(name)
    if not folder.is_dir():
        raise RunNotFound(f"no run {name!r} in {runs_dir}")
    return folder


def create_run_folder(runs_dir: str | Path, network: str, seed: int,
                      when: float | None = None) -> Path:
    """A new, empty folder ``NETWORK-sSEED-YYYYmmdd-HHMMSS`` (``-2``, ``-3``... if taken) for a
    run started at ``when`` (seconds since the epoch; default now, local time)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(time.time() if when is None else when))
    base = check_run_name(f"{network}-s{int(seed)}-{stamp}")
    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    k = 1
    while True:
        folder = runs_dir / (base if k == 1 else f"{base}-{k}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            k += 1


def run_genome_file(run_dir: str | Path, which) -> Path:
    """The genome file of a run: its champion (``which == "champion"``) or the best of
    generation ``which`` (it may not exist yet)."""
    run_dir = Path(run_dir)
    if which == CHAMPION:
        return run_dir / "champion.json"
    return run_dir / "best" / f"gen-{int(which):04d}.json"


def best_generations(run_dir: str | Path) -> list[int]:
    """The generations whose best genome is written so far, in order."""
    out = []
    for p in (Path(run_dir) / "best").glob("gen-*.json"):
        digits = p.stem[len("gen-"):]
        if digits.isdigit():
            out.append(int(digits))
    return sorted(out)


@dataclass(frozen=True)
class RunInfo:
    """What a run folder holds, as read (leniently: a run being written may be half-way)."""

    name: str
    dir: Path
    config: dict  # config.json as written (RunConfig.to_dict)
    history: list  # the generation reports of the last checkpoint
    finished: bool  # champion.json is written
    result: dict | None  # the champion's result, once finished
    modified: float  # the folder's mtime (seconds since the epoch)
    error: str | None = None  # why the run cannot be shown or resumed (a bad config.json or
    # checkpoint), None where it can

    @property
    def generations(self):
        """Generations the run was configured for."""
        return self.config.get("generations")

    @property
    def generations_done(self) -> int:
        """Generations evaluated and checkpointed."""
        return len(self.history)

    @property
    def conditions_label(self) -> str | None:
        """'default' or the conditions that differ from it (None: unreadable conditions)."""
        return conditions_label(self.config)


def conditions_label(config: dict) -> str | None:
    """'default', or a run config's conditions that differ from the defaults (k=v,...); None
    if they cannot be read."""
    try:
        return Conditions.from_dict(config.get("conditions") or {}).label()
    except (ConditionError, TypeError, ValueError, AttributeError):
        return None


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_history(run_dir: str | Path, config: "RunConfig | None" = None) -> list[dict]:
    """A run's generation reports from its checkpoint (what a resume continues from): [] where
    it has none yet; RunError where the checkpoint is unreadable, corrupt or malformed, or not
    of the run ``config`` (where given: the run's config.json, as a resume checks it)."""
    path = Path(run_dir) / "checkpoint.json"
    if not path.exists():
        return []
    d = _read_json(path)
    if d is None:
        raise RunError(f"checkpoint {path} cannot be read as JSON; it was not changed")
    body = checkpoint_body(d, path)
    if config is not None:
        check_checkpoint_config(body, config, path)
    try:
        return check_history(body.get("history"))
    except ValueError as e:
        raise RunError(f"checkpoint {path} is corrupt ({e}); it was not changed") from None


def read_run(run_dir: str | Path) -> RunInfo | None:
    """The run in ``run_dir``; None if it is not a run folder (no readable config.json). A run
    whose config.json holds no valid run config, or whose checkpoint is corrupt, comes with
    its ``error`` (and no history): listed, never shown or resumed as if it were whole."""
    run_dir = Path(run_dir)
    config = _read_json(run_dir / "config.json") if run_dir.is_dir() else None
    if not isinstance(config, dict):
        return None
    error, history = None, []
    try:
        history = read_history(run_dir, RunConfig.from_dict(config))
    except (ValueError, TypeError, AttributeError) as e:  # RunError is a ValueError
        error = f"run {run_dir.name} cannot be used: {e}"
    champion = run_genome_file(run_dir, CHAMPION)
    finished = champion.is_file()
    result = None
    if finished:
        d = _read_json(champion)
        result = d.get("result") if isinstance(d, dict) else None
    try:
        modified = run_dir.stat().st_mtime
    except OSError:
        return None
    return RunInfo(run_dir.name, run_dir, config, history, finished, result, modified, error)


def list_runs(runs_dir: str | Path) -> list[RunInfo]:
    """Every run in ``runs_dir``, newest (last modified) first."""
    runs_dir = Path(runs_dir)
    found = [read_run(p) for p in runs_dir.iterdir()] if runs_dir.is_dir() else []
    return sorted((r for r in found if r is not None), key=lambda r: r.modified, reverse=True)


def exclusive_lock(path: str | Path):
    """An open file holding an exclusive lock on ``path``; close it to release the lock.

    The OS drops the lock when its holder dies, however it dies; ``BlockingIOError`` when
    another process holds it. Where ``fcntl`` is missing (not Linux or macOS) the file is
    returned unlocked: one process per folder is then the user's to keep.
    """
    f = open(path, "w")
    try:
        import fcntl
    except ImportError:
        return f
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise BlockingIOError(f"{path} is locked by another process") from None
    return f


class RunLock:
    """An exclusive lock on ``RUN/.lock`` while a process evolves the run: a second process is
    refused (``RunError``), and the OS drops the lock when its holder dies, however it dies."""

    def __init__(self, run_dir: str | Path):
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        try:
            self._file = exclusive_lock(run_dir / ".lock")
        except BlockingIOError:
            raise RunError(f"run {run_dir.name} is being evolved by another process") from None

    def release(self) -> None:
        """Drop the lock (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None
