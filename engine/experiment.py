"""The replication study (MODEL.md sections 5, 6): N paired runs per network kind, and statistics.

Run i of every kind shares seed i, so a paired t-test (scipy.stats.ttest_rel) pairs them, as
in the paper (5.1 vs 2.3 goals, p = 0.015; >= 5 goals in 14/20 vs 6/20 runs). Each run is a
single-threaded ``EvolutionRun`` in ``DIR/<kind>-<seed>``: one run per core is the efficient
layout. Runs are resumable and finished runs are not redone; a study can grow in runs (more
seeds) and in network kinds (``full11`` added to a finished two-kind study), and the numbers
of what was there do not change.

The engine is the model: it starts no process. *Where* runs execute is the caller's choice,
passed in as a ``RunExecutor`` (``SerialExecutor`` here; the command line offers a local
process pool and a Dask cluster). An executor whose ``remote`` is true runs each run in a
scratch folder of its own machine and returns the run's files, which the client writes into
the study folder as each run finishes, so every champion, history and best-per-generation
lands on the machine that asked (a run in flight when the client dies is redone on resume).
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable, Iterator, Protocol

import numpy as np

from .conditions import Conditions
from .constants import MODEL_VERSION
from .evolution import EvolutionRun, RunConfig, RunError
from .genome_file import atomic_write_text, load_genome
from .network import NETWORK_KINDS, topology
from .study_measures import adaptation_study, beyond_markdown, graph_study, pair_adaptation

#: The paper's two networks: a study's default kinds.
KINDS = ("bottleneck", "full")
PAPER = {"goals_mean": {"bottleneck": 5.1, "full": 2.3}, "p": 0.015,
         "runs_ge5": {"bottleneck": 14, "full": 6}, "runs": 20,
         "median_tau": {"motor": 1.0, "bottleneck": 41.0, "task": 52.0}}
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
    summary["pairs_finished"] = sum(1 for s in by_seed.values() if set(KINDS) <= s)
    summary["kinds_planned"] = kinds
    summary["runs_finished"] = {k: sum(1 for r in done if r["kind"] == k) for k in kinds}
    atomic_write_text(out / "runs.json", json.dumps(done) + "\n")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(summary))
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
    return _write_summary(out, done, config, summary)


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
        try:
            prev = json.loads(previous.read_text())
        except (OSError, json.JSONDecodeError):
            prev = {}
        for key in ("wall_s", "runs_run_now"):  # none recorded (a summarised-only study):
            if key in prev:                     # none is invented
                summary[key] = prev[key]
            else:
                summary.pop(key)
    return _write_summary(out, done, saved, summary)


def _stats(values) -> dict:
    a = np.asarray(values, dtype=np.float64)
    return {"mean": float(a.mean()) if a.size else math.nan,
            "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "values": a.tolist()}


#: Learning speed (MODEL.md section 9): generations until the best first reaches k goals.
LEARNING_K = (3, 4, 5, 6)


def generations_to_reach(best_goals: list[int], k: int) -> int:
    """Generations until the generation's best first reaches ``k`` goals: the generation's
    number + 1 (1 = the initial population), or len + 1 if it never does."""
    for g, v in enumerate(best_goals):
        if v >= k:
            return g + 1
    return len(best_goals) + 1


def paired_difference(a, b) -> dict:
    """Paired difference a - b: mean, sd, the 95 % t interval, t-test and Wilcoxon p."""
    from scipy import stats

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = a - b
    n = int(d.size)
    out = {"n": n, "mean": float(d.mean()) if n else math.nan,
           "sd": float(d.std(ddof=1)) if n > 1 else math.nan,
           "ci95": [math.nan, math.nan], "t": None, "p": None, "wilcoxon_p": None}
    if n > 1:
        se = out["sd"] / math.sqrt(n)
        q = float(stats.t.ppf(0.975, n - 1))
        out["ci95"] = [out["mean"] - q * se, out["mean"] + q * se]
        if np.any(d != 0):
            r = stats.ttest_rel(a, b)
            out["t"], out["p"] = float(r.statistic), float(r.pvalue)
            out["wilcoxon_p"] = float(stats.wilcoxon(a, b).pvalue)
    return out


def _kind_order(kinds) -> list[str]:
    return sorted(set(kinds), key=lambda k: (NETWORK_KINDS.index(k)
                                             if k in NETWORK_KINDS else 99, k))


def summarise(runs: list[dict], conditions: Conditions, generations: int) -> dict:
    """The statistics of a study's finished runs: per kind and per pair of kinds."""
    from scipy import stats

    kinds = _kind_order([r["kind"] for r in runs] + list(KINDS))
    by_kind = {k: sorted([r for r in runs if r["kind"] == k], key=lambda r: r["seed"])
               for k in kinds}
    s: dict = {"conditions": conditions.to_dict(), "condition_label": conditions.label(),
               "generations": generations, "runs": len(by_kind["bottleneck"]),
               "model_version": MODEL_VERSION, "paper": PAPER, "kinds": {}}
    for kind, rs in by_kind.items():
        if not rs and kind not in KINDS:
            continue
        primary = [r["result"]["goals_reevaluated_mean"] for r in rs]
        top = topology(kind)
        taus = np.array([r["tau"] for r in rs])
        roles = {}
        for role in dict.fromkeys(top.roles):
            idx = list(top.neurons(role))
            roles[role] = float(np.median(taus[:, idx])) if len(rs) else math.nan
        s["kinds"][kind] = {
            "seeds": [r["seed"] for r in rs],
            "goals_reevaluated": _stats(primary),
            "goals_last_generation": _stats([r["result"]["goals_last_generation"] for r in rs]),
            "goals_last10": _stats([r["result"]["goals_last10_mean"] for r in rs]),
            "runs_ge5": int(sum(v >= 5 for v in primary)),
            "median_tau": roles,
            "median_tau_per_neuron": np.median(taus, axis=0).tolist() if len(rs) else [],
            "run_seconds_mean": float(np.mean([r["result"]["seconds"] for r in rs]))
            if rs else math.nan,
            "generations_to_reach": {
                str(k): [generations_to_reach(r["best_goals"], k) for r in rs]
                for k in LEARNING_K if all("best_goals" in r for r in rs)},
        }
        for name, measure in (("graph", graph_study(kind, rs)),
                              ("adaptation", adaptation_study(rs))):
            if measure is not None:  # MODEL.md section 10 (engine.study_measures)
                s["kinds"][kind][name] = measure
    b = np.array(s["kinds"]["bottleneck"]["goals_reevaluated"]["values"])
    f = np.array(s["kinds"]["full"]["goals_reevaluated"]["values"])
    tests = {}
    for name in ("goals_reevaluated", "goals_last_generation", "goals_last10"):
        bb = np.array(s["kinds"]["bottleneck"][name]["values"])
        ff = np.array(s["kinds"]["full"][name]["values"])
        if len(bb) > 1 and len(bb) == len(ff) and np.any(bb - ff != 0):
            t, p = stats.ttest_rel(bb, ff)
            tests[name] = {"t": float(t), "p": float(p)}
        else:
            tests[name] = {"t": None, "p": None}
    s["paired_t_test"] = tests
    s["bottleneck_minus_full"] = float((b - f).mean()) if len(b) and len(b) == len(f) \
        else math.nan
    # every pair of kinds over their common seeds: the primary measure's paired difference
    # with its 95 % interval (claim 3.1) and learning speed (claim 4.6, paired Wilcoxon per k)
    present = [k for k in s["kinds"] if s["kinds"][k]["seeds"]]
    pairs = {}
    for i, ka in enumerate(present):
        for kb in present[i + 1:]:
            ra = {r["seed"]: r for r in by_kind[ka]}
            rb = {r["seed"]: r for r in by_kind[kb]}
            common = sorted(set(ra) & set(rb))
            pa = [ra[x]["result"]["goals_reevaluated_mean"] for x in common]
            pb = [rb[x]["result"]["goals_reevaluated_mean"] for x in common]
            entry = {"seeds": common, "goals_reevaluated": paired_difference(pa, pb),
                     "learning": {}}
            if all("best_goals" in r for r in by_kind[ka] + by_kind[kb]):
                for k in LEARNING_K:
                    ga = [generations_to_reach(ra[x]["best_goals"], k) for x in common]
                    gb = [generations_to_reach(rb[x]["best_goals"], k) for x in common]
                    d = paired_difference(ga, gb)
                    entry["learning"][str(k)] = {
                        "median_a": float(np.median(ga)) if ga else math.nan,
                        "median_b": float(np.median(gb)) if gb else math.nan,
                        "mean_difference": d["mean"], "wilcoxon_p": d["wilcoxon_p"]}
            adapt = pair_adaptation(ra, rb, common)
            if adapt is not None:
                entry["adaptation"] = adapt
            pairs[f"{ka}-{kb}"] = entry
    s["pairs"] = pairs
    return s


def _ms(st: dict) -> str:
    return f"{st['mean']:.2f} ± {st['sd']:.2f}"


def summary_markdown(s: dict) -> str:
    """A study's summary as markdown: the paper's measures, then every pair of kinds."""
    kb, kf = s["kinds"]["bottleneck"], s["kinds"]["full"]
    p = s["paired_t_test"]

    def pv(name):
        v = p[name]["p"]
        return "n/a (no differences)" if v is None else f"{v:.3g}"

    lines = [
        f"### Condition: {s['condition_label']} ({s['runs']} paired runs x {s['generations']} "
        f"generations" + (f"; {s['pairs_finished']} of {s['pairs_planned']} planned pairs "
                          "finished" if s.get("pairs_finished", s["runs"]) < s.get(
                              "pairs_planned", s["runs"]) else "") + ")",
        "",
        "| measure | bottleneck | fully connected | paired t-test p | paper |",
        "|---|---|---|---|---|",
        f"| goals, champion re-evaluated 10x (primary) | {_ms(kb['goals_reevaluated'])} | "
        f"{_ms(kf['goals_reevaluated'])} | {pv('goals_reevaluated')} | 5.1 vs 2.3, p = 0.015 |",
        f"| goals, best of last generation (single evaluation) | "
        f"{_ms(kb['goals_last_generation'])} | {_ms(kf['goals_last_generation'])} | "
        f"{pv('goals_last_generation')} | |",
        f"| goals, best's mean over last 10 generations | {_ms(kb['goals_last10'])} | "
        f"{_ms(kf['goals_last10'])} | {pv('goals_last10')} | |",
        f"| runs with >= 5 goals (primary) | {kb['runs_ge5']}/{s['runs']} | "
        f"{kf['runs_ge5']}/{s['runs']} | | 14/20 vs 6/20 |",
        f"| median tau motor | {kb['median_tau']['motor']:.1f} | {kf['median_tau']['motor']:.1f} "
        f"| | 1 |",
        f"| median tau BN | {kb['median_tau']['bottleneck']:.1f} | - | | 41 |",
        f"| median tau TN | {kb['median_tau']['task']:.1f} | {kf['median_tau']['task']:.1f} | "
        f"| 52 |",
        f"| mean seconds per run (1 thread) | {kb['run_seconds_mean']:.0f} | "
        f"{kf['run_seconds_mean']:.0f} | | |",
        "",
    ]
    if not s["runs"]:  # a study of other kinds only, with no reference study to borrow from
        lines[2:] = ["No bottleneck or fully connected runs: the paper's measures are not "
                     "compared here.", ""]
    if s.get("borrowed"):
        b = s["borrowed"]
        lines += [f"The {' and '.join(b['kinds'])} runs are the {b['from']} study's: {b['why']}.",
                  ""]
    lines += _pairs_markdown(s)
    beyond = beyond_markdown([s])
    if beyond:
        lines += [beyond]
    if "wall_s" in s:
        total = len(s.get("kinds", KINDS)) * s["runs"]  # every kind the study holds
        now = s.get("runs_run_now", total)
        if now >= total:
            lines += [f"Wall time of the study: {s['wall_s'] / 60:.1f} min.", ""]
        else:  # resumed: the wall time is that of the last invocation only
            lines += [f"Wall time of the last invocation: {s['wall_s'] / 60:.1f} min, for {now} "
                      f"of the {total} runs (the others were finished before; resumed study).",
                      ""]
    return "\n".join(lines)


def _p(v) -> str:
    return "n/a" if v is None else f"{v:.3g}"


def _pairs_markdown(s: dict) -> list[str]:
    """Per kind its primary goals; per pair of kinds the paired difference with its 95 %
    interval and the learning speed (generations to first reach k goals, medians)."""
    pairs = s.get("pairs")
    if not pairs:
        return []
    lines = ["| network | runs | goals, re-evaluated (primary) | >= 5 goals |",
             "|---|---|---|---|"]
    for kind, d in s["kinds"].items():
        n = len(d["seeds"])
        lines.append(f"| {kind} | {n} | {_ms(d['goals_reevaluated'])} | {d['runs_ge5']}/{n} |")
    lines += ["", "| pair (a - b) | seeds | goals difference [95 % CI] | paired t p | "
              "gens to 3 / 4 / 5 / 6 goals, median a vs b (Wilcoxon p) |", "|---|---|---|---|---|"]
    for name, e in pairs.items():
        d = e["goals_reevaluated"]
        ci = d["ci95"]
        learn = "; ".join(f"{v['median_a']:.0f} vs {v['median_b']:.0f} ({_p(v['wilcoxon_p'])})"
                          for v in e["learning"].values()) or "-"
        lines.append(f"| {name} | {d['n']} | {d['mean']:+.2f} [{ci[0]:+.2f}, {ci[1]:+.2f}] | "
                     f"{_p(d['p'])} | {learn} |")
    return lines + [""]


def _partial(s: dict) -> str:
    done, planned = s.get("pairs_finished", s["runs"]), s.get("pairs_planned", s["runs"])
    return f" (partial: {done} of {planned} planned pairs)" if done < planned else ""


def with_pairs(summary: dict, runs: list[dict]) -> dict:
    """A summary written before pairs were reported, completed from its runs (in memory)."""
    if "pairs" in summary:
        return summary
    fresh = summarise(runs, Conditions.from_dict(summary["conditions"]), summary["generations"])
    return dict(summary, pairs=fresh["pairs"], kinds={
        k: dict(v, **{x: fresh["kinds"][k][x] for x in fresh["kinds"][k] if x not in v})
        for k, v in summary["kinds"].items()})


def _pair_text(d: dict) -> str:
    """A paired difference as ``+0.12 [-0.50, +0.74], p 0.61`` (its 95 % CI and t-test p)."""
    p = "n/a" if d.get("p") is None else f"{d['p']:.2g}"
    return f"{d['mean']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}], p {p}"


def comparison_markdown(summaries: list[dict]) -> str:
    """Every condition side by side with the paper's figures (one row per condition): goals of
    each kind, the bottleneck-minus-full difference with its 95 % interval, its p, and any
    third kind the study holds."""
    head = ("| condition | runs x gens | bottleneck goals | full goals | B - F [95 % CI] | "
            "paired p | >= 5 goals (B / F) | median tau motor / BN / TN (B) | "
            "median tau motor / TN (F) | other kinds |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    rows = ["| **paper** (Webots 4) | 20 x 200 | 5.1 | 2.3 | +2.8 | 0.015 | 14/20 / 6/20 | "
            "1 / 41 / 52 | | full11: \"similar\" |"]
    for s in summaries:
        kb, kf = s["kinds"]["bottleneck"], s["kinds"]["full"]
        p = s["paired_t_test"]["goals_reevaluated"]["p"]
        tb, tf = kb["median_tau"], kf["median_tau"]
        pair = s.get("pairs", {}).get("bottleneck-full", {}).get("goals_reevaluated")
        diff = ("" if not pair else f"{pair['mean']:+.2f} [{pair['ci95'][0]:+.2f}, "
                                    f"{pair['ci95'][1]:+.2f}]")
        others = "; ".join(
            f"{k}: {_ms(v['goals_reevaluated'])} ({len(v['seeds'])} runs"
            + "".join(f", {label} {_pair_text(s['pairs'][name]['goals_reevaluated'])}"
                      for name, label in ((f"bottleneck-{k}", f"B - {k}"),
                                          (f"full-{k}", f"F - {k}"))
                      if name in s.get("pairs", {})) + ")"
            for k, v in s["kinds"].items() if k not in KINDS and v["seeds"])
        label = s["condition_label"] + (f" (B and F: the {s['borrowed']['from']} study's runs)"
                                        if s.get("borrowed") else "")
        rows.append(
            f"| {label} | {s['runs']} x {s['generations']}"
            f"{_partial(s)} | "
            f"{_ms(kb['goals_reevaluated'])} | {_ms(kf['goals_reevaluated'])} | {diff} | "
            f"{'n/a' if p is None else f'{p:.3g}'} | {kb['runs_ge5']}/{s['runs']} / "
            f"{kf['runs_ge5']}/{s['runs']} | {tb['motor']:.0f} / {tb['bottleneck']:.0f} / "
            f"{tb['task']:.0f} | {tf['motor']:.0f} / {tf['task']:.0f} | {others} |")
    return head + "\n".join(rows) + "\n"
