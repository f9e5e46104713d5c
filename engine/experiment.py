"""The replication study (MODEL.md sections 5, 6): N paired runs per network kind, in a folder.

Run i of every kind shares seed i, so the statistics (``engine.study_stats``) pair them by seed.
Each run is a single-threaded ``EvolutionRun`` in ``DIR/<kind>-<seed>``: one run per core is the
efficient layout. Runs are resumable and finished runs are not redone; a study can grow in runs
(more seeds) and in network kinds (``full11`` added to a finished two-kind study), and the
numbers of what was there do not change.

The engine is the model: it starts no process. *Where* runs execute is the caller's choice,
passed in as a ``RunExecutor`` (``SerialExecutor`` here; the command line offers a local
process pool and a Dask cluster). An executor whose ``remote`` is true runs each run in a
scratch folder of its own machine and returns the run's files, which the client writes into
the study folder as each run finishes, so every champion, history and best-per-generation
lands on the machine that asked (a run in flight when the client dies is redone on resume).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable, Iterator, Protocol

from .conditions import Conditions
from .constants import MODEL_VERSION
from .evolution import EvolutionRun, RunConfig, RunError
from .genome_file import atomic_write_text, load_genome
from .network import NETWORK_KINDS
from .study_stats import KINDS, summarise, write_summary_files

#: Files of a finished run, as a remote executor returns them (name -> text).
RUN_FILES = ("config.json", "history.jsonl", "champion.json")


def run_name(kind: str, seed: int) -> str:
    """The folder name of run ``seed`` of network ``kind`` in a study (the one rule)."""
    return f"{kind}-{seed:02d}"


class RunExecutor(Protocol):
    """Where a study's runs execute. ``map_unordered`` yields each call's result as it ends."""

    remote: bool

    def map_unordered(self, fn: Callable, calls: list[tuple]) -> Iterator:
        """Call ``fn(*args)`` for every args tuple, yielding results in finishing order."""


class SerialExecutor:
    """Every run in this process, one after the other (tests, a single run)."""

    remote = False

    def map_unordered(self, fn: Callable, calls: list[tuple]) -> Iterator:
        """Call ``fn(*args)`` for each args tuple in order."""
        for args in calls:
            yield fn(*args)


def _run_summary(kind: str, seed: int, run_dir: Path) -> dict:
    g = load_genome(run_dir / "champion.json", kind)
    history = [json.loads(line) for line in (run_dir / "history.jsonl").read_text().splitlines()]
    return {"kind": kind, "seed": seed, "result": g.result,
            "tau": g.params.tau.tolist(),
            "best_fitness": [h["best_fitness"] for h in history],
            "mean_fitness": [h["mean_fitness"] for h in history],
            "best_goals": [h["best_goals"] for h in history]}


def run_one(kind: str, seed: int, generations: int, conditions: dict,
            out_dir: str | None) -> dict:
    """Evolve (or resume, or just read) one run; returns its result and history summary.

    With ``out_dir`` None (a remote executor) the run evolves in a scratch folder and the
    summary carries its files under ``"files"`` (name -> text; ``best/`` included) for the
    client to write. The run is single-threaded through ``threads=1``
    (numba.set_num_threads); it changes no environment variable, since it also runs inside
    the caller's process (summaries).
    """
    cond = Conditions.from_dict(conditions)
    if out_dir is None:
        with tempfile.TemporaryDirectory(prefix="ctrnn-run-") as scratch:
            run_dir = Path(scratch) / run_name(kind, seed)
            EvolutionRun(RunConfig(kind, generations, seed, cond), run_dir, threads=1).run()
            r = _run_summary(kind, seed, run_dir)
            r["files"] = {str(f.relative_to(run_dir)): f.read_text()
                          for f in sorted(run_dir.rglob("*.json*")) if f.name != "checkpoint.json"}
            return r
    run_dir = Path(out_dir) / run_name(kind, seed)
    if not (run_dir / "champion.json").exists():
        er = EvolutionRun(RunConfig(kind, generations, seed, cond), run_dir,
                          resume=True, threads=1)
        er.run()
    return _run_summary(kind, seed, run_dir)


def write_run_files(out: Path, kind: str, seed: int, files: dict) -> None:
    """Write a remote run's files into ``out/<run>`` (champion last: it marks the run done)."""
    run_dir = out / run_name(kind, seed)
    for name in sorted(files, key=lambda n: n == "champion.json"):
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise RunError(f"a worker returned a file outside its run folder: {name!r}")
        path = run_dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, files[name])


def _same_conditions(a: dict, b: dict) -> bool:
    try:
        return Conditions.from_dict(a).to_dict() == Conditions.from_dict(b).to_dict()
    except Exception:  # noqa: BLE001 - an unreadable saved value is simply not the same
        return False


def _study_kinds(config: dict) -> list[str]:
    return list(config.get("kinds", KINDS))


def _check_experiment_config(out: Path, config: dict) -> dict:
    """The study folder's settings must match, except the number of runs and the kinds: runs
    are independent seeds, so a study can grow (20 -> 30 runs, or a third kind) and finished
    runs are kept. Returns the config as saved (runs and kinds the union of old and new).
    Conditions compare by value, so a condition added to the model with a default that keeps
    old runs bit-identical does not orphan the studies made before it."""
    path = out / "experiment.json"
    if path.exists():
        try:
            saved = json.loads(path.read_text())
        except (json.JSONDecodeError, OSError) as e:
            raise RunError(f"{path} is unreadable ({e})") from None
        diff = [k for k in config if k not in ("runs", "kinds", "conditions")
                and saved.get(k) != config[k]]
        if not _same_conditions(saved.get("conditions", {}), config["conditions"]):
            diff.append("conditions")
        if diff:
            raise RunError(f"{out} holds an experiment with other settings (differs in "
                           f"{', '.join(diff)}); use the same settings or another --out")
        kinds = _study_kinds(saved) + [k for k in config["kinds"] if k not in _study_kinds(saved)]
        merged = dict(saved, runs=max(int(saved.get("runs", 0)), config["runs"]))
        if kinds != list(KINDS):
            merged["kinds"] = kinds
        if merged != saved:
            atomic_write_text(path, json.dumps(merged, indent=1) + "\n")
        return merged
    saved = {k: v for k, v in config.items() if k != "kinds" or list(v) != list(KINDS)}
    atomic_write_text(path, json.dumps(saved, indent=1) + "\n")
    return saved


def _read_config(out: Path) -> dict:
    try:
        return json.loads((out / "experiment.json").read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise RunError(f"{out} holds no readable experiment ({e})") from None


#: Conditions under which a kind with fixed connections evolves exactly as under the defaults
#: (MODEL.md section 10.1): a connection cost lowers every such genome's F by the same
#: constant, and selection ranks.
FIXED_KIND_INVARIANT = ("connection_cost",)


def reference_study(out: Path, config: dict) -> Path | None:
    """The study whose bottleneck and full runs a study of other kinds only borrows: the
    sibling folder of the same conditions with every ``FIXED_KIND_INVARIANT`` one at its
    default, when it exists with the same generations and model (None otherwise, and for a
    study that runs bottleneck or full itself)."""
    if any(k in _study_kinds(config) for k in KINDS):
        return None
    cond = Conditions.from_dict(config["conditions"])
    here, default = cond.to_dict(), Conditions().to_dict()
    if all(here[k] == default[k] for k in FIXED_KIND_INVARIANT):
        return None
    ref = cond.with_overrides({k: default[k] for k in FIXED_KIND_INVARIANT})
    folder = out.parent / ref.label()
    try:
        saved = json.loads((folder / "experiment.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if (saved.get("generations") != config["generations"]
            or saved.get("model_version") != config.get("model_version")
            or not _same_conditions(saved.get("conditions", {}), ref.to_dict())):
        return None
    return folder


def _with_borrowed(out: Path, config: dict, done: list[dict]) -> tuple[list[dict], dict | None]:
    """``done`` and, for a study that only borrows the paper's kinds (``reference_study``),
    the reference's finished bottleneck and full runs of its seeds, each marked
    ``borrowed_from``; with a note of what was borrowed and why (None when nothing)."""
    ref = reference_study(out, config)
    if ref is None:
        return done, None
    ref_config = _read_config(ref)
    seeds = range(1, config["runs"] + 1)
    borrowed = []
    for seed in seeds:
        for k in KINDS:
            if seed <= ref_config["runs"] and (ref / run_name(k, seed) / "champion.json").exists():
                r = run_one(k, seed, ref_config["generations"], ref_config["conditions"],
                            str(ref))
                r["borrowed_from"] = ref.name
                borrowed.append(r)
    if not borrowed:
        return done, None
    note = {"from": ref.name, "kinds": list(KINDS),
            "why": f"{', '.join(FIXED_KIND_INVARIANT)} leaves the evolution of a network with "
                   "fixed connections unchanged (its F moves by a constant; selection ranks), "
                   "so their runs here would be those of the reference study"}
    return borrowed + done, note


def _finished_runs(out: Path, config: dict) -> list[dict]:
    cond = Conditions.from_dict(config["conditions"])
    done = []
    for seed in range(1, config["runs"] + 1):
        for k in _study_kinds(config):
            if (out / run_name(k, seed) / "champion.json").exists():
                done.append(run_one(k, seed, config["generations"], cond.to_dict(), str(out)))
    return done


def _write_summary(out: Path, done: list[dict], config: dict, summary: dict) -> dict:
    kinds = _study_kinds(config)
    by_seed: dict[int, set] = {}
    for r in done:
        by_seed.setdefault(r["seed"], set()).add(r["kind"])
    summary["pairs_planned"] = config["runs"]
    # a pair: the paper's two networks of one seed; in a study without both, every kind it
    # plans of one seed
    pair = set(KINDS) if set(KINDS) <= set(kinds) else set(kinds)
    summary["pairs_finished"] = sum(1 for s in by_seed.values() if pair <= s)
    summary["kinds_planned"] = kinds
    summary["runs_finished"] = {k: sum(1 for r in done if r["kind"] == k) for k in kinds}
    from .study_claims import cached_claims, summary_claims

    # the runs first: the claims' cache is judged against the runs this summary covers
    atomic_write_text(out / "runs.json", json.dumps(done) + "\n")
    claims = cached_claims(out)  # the claim fractions, where they are judged for these runs
    if claims is not None:
        summary["claims"] = summary_claims(claims)
    write_summary_files(out, summary)
    return summary


def summarise_finished(out_dir: str | Path) -> dict:
    """Summarise the runs that have finished (a study still running or cut short);
    ``pairs_finished`` / ``pairs_planned`` say how far it got."""
    out = Path(out_dir)
    config = _read_config(out)
    done, borrowed = _with_borrowed(out, config, _finished_runs(out, config))
    seeds = {}
    for r in done:
        seeds.setdefault(r["seed"], set()).add(r["kind"])
    # the two-kind comparison counts only the seeds whose runs of both kinds have finished
    done = [r for r in done if r["kind"] not in KINDS or set(KINDS) <= seeds[r["seed"]]]
    if not any(r["kind"] in KINDS for r in done):
        raise RunError(f"{out}: no seed has finished runs of both kinds yet")
    summary = summarise(done, Conditions.from_dict(config["conditions"]), config["generations"])
    if borrowed:
        summary["borrowed"] = borrowed
    summary.update(_recorded_wall_time(out))  # summarising is no invocation: keep the last's
    return _write_summary(out, done, config, summary)


def _recorded_wall_time(out: Path) -> dict:
    """The ``wall_s`` and ``runs_run_now`` of the study's last summary, where it has them."""
    try:
        prev = json.loads((out / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return {k: prev[k] for k in ("wall_s", "runs_run_now") if isinstance(prev, dict) and k in prev}


def run_experiment(out_dir: str | Path, runs: int, generations: int,
                   conditions: Conditions | None = None, *,
                   kinds: Iterable[str] = KINDS, executor: RunExecutor | None = None,
                   progress: Callable[[dict], None] | None = None) -> dict:
    """Evolve every run of ``kinds`` through ``executor`` (default: serially, here) and
    return the summary of the whole study folder (every kind it holds)."""
    cond = conditions or Conditions()
    kinds = list(kinds)
    if runs < 1:
        raise RunError(f"runs must be at least 1, got {runs}")
    if generations < 1:
        raise RunError(f"generations must be at least 1, got {generations}")
    bad = [k for k in kinds if k not in NETWORK_KINDS]
    if bad or not kinds:
        raise RunError(f"unknown network kind {bad[0] if bad else ''!r}; choose from "
                       f"{', '.join(NETWORK_KINDS)}")
    executor = executor or SerialExecutor()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise RunError(f"cannot write to {out}: {e.strerror or e}") from None
    config = {"runs": runs, "generations": generations, "conditions": cond.to_dict(),
              "model_version": MODEL_VERSION, "kinds": kinds}
    saved = _check_experiment_config(out, config)
    tasks = [(kind, seed) for seed in range(1, runs + 1) for kind in kinds]
    to_compute = [t for t in tasks if not (out / run_name(*t) / "champion.json").exists()]
    t0 = time.perf_counter()
    target = None if executor.remote else str(out.resolve())
    calls = [(k, s, generations, cond.to_dict(), target) for k, s in to_compute]
    for r in executor.map_unordered(run_one, calls):
        files = r.pop("files", None)
        if files is not None:
            write_run_files(out, r["kind"], r["seed"], files)
        if progress:
            progress(r)
    wall = time.perf_counter() - t0
    done, borrowed = _with_borrowed(out, saved, _finished_runs(out, saved))
    summary = summarise(done, cond, generations)
    if borrowed:
        summary["borrowed"] = borrowed
    summary["wall_s"] = round(wall, 1)
    summary["runs_run_now"] = len(to_compute)  # the wall time covers these runs only
    previous = out / "summary.json"
    if not to_compute and previous.exists():
        # nothing was evolved this time: keep the wall time of the study that did the work
        prev = _recorded_wall_time(out)
        for key in ("wall_s", "runs_run_now"):  # none recorded (a summarised-only study):
            if key in prev:                     # none is invented
                summary[key] = prev[key]
            else:
                summary.pop(key)
    return _write_summary(out, done, saved, summary)
