"""The replication study (MODEL.md sections 5, 6): N paired runs per network kind, and statistics.

Run i of both kinds shares seed i, so a paired t-test (scipy.stats.ttest_rel) pairs them, as
in the paper (5.1 vs 2.3 goals, p = 0.015; >= 5 goals in 14/20 vs 6/20 runs). Each run is a
single-threaded ``EvolutionRun`` in ``DIR/<kind>-<seed>``: one run per core is the efficient
layout. Runs are resumable and finished runs are not redone. The same run function executes
locally (a spawn process pool) or on a Dask cluster (``scheduler`` address); results do not
depend on where a run executed.
"""

from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Callable

import numpy as np

from .conditions import Conditions
from .constants import MODEL_VERSION
from .evolution import EvolutionRun, RunConfig, RunError
from .genome_file import atomic_write_text, load_genome
from .network import topology

KINDS = ("bottleneck", "full")
PAPER = {"goals_mean": {"bottleneck": 5.1, "full": 2.3}, "p": 0.015,
         "runs_ge5": {"bottleneck": 14, "full": 6}, "runs": 20,
         "median_tau": {"motor": 1.0, "bottleneck": 41.0, "task": 52.0}}


def run_name(kind: str, seed: int) -> str:
    return f"{kind}-{seed:02d}"


def run_one(kind: str, seed: int, generations: int, conditions: dict, out_dir: str) -> dict:
    """Evolve (or resume, or just read) one run; returns its result and history summary.

    The run is single-threaded through ``threads=1`` (numba.set_num_threads); it changes no
    environment variable, since it also runs inside the caller's process (summaries).
    """
    cond = Conditions.from_dict(conditions)
    run_dir = Path(out_dir) / run_name(kind, seed)
    champion = run_dir / "champion.json"
    if not champion.exists():
        er = EvolutionRun(RunConfig(kind, generations, seed, cond), run_dir,
                          resume=True, threads=1)
        er.run()
    g = load_genome(champion, kind)
    history = [json.loads(line) for line in (run_dir / "history.jsonl").read_text().splitlines()]
    return {"kind": kind, "seed": seed, "result": g.result,
            "tau": g.params.tau.tolist(),
            "best_fitness": [h["best_fitness"] for h in history],
            "mean_fitness": [h["mean_fitness"] for h in history],
            "best_goals": [h["best_goals"] for h in history]}


def _check_experiment_config(out: Path, config: dict) -> None:
    """The study folder's settings must match, except the number of runs: runs are
    independent seeds, so a study can grow (20 -> 30) and finished runs are kept."""
    path = out / "experiment.json"
    if path.exists():
        try:
            saved = json.loads(path.read_text())
        except (json.JSONDecodeError, OSError) as e:
            raise RunError(f"{path} is unreadable ({e})") from None
        diff = [k for k in config if k != "runs" and saved.get(k) != config[k]]
        if diff:
            raise RunError(f"{out} holds an experiment with other settings (differs in "
                           f"{', '.join(diff)}); use the same settings or another --out")
        if saved.get("runs") == config["runs"]:
            return
    atomic_write_text(path, json.dumps(config, indent=1) + "\n")


def summarise_finished(out_dir: str | Path) -> dict:
    """Summarise the seeds whose runs of both kinds have finished (a study still running or
    cut short); ``pairs_finished`` / ``pairs_planned`` say how far it got."""
    out = Path(out_dir)
    try:
        config = json.loads((out / "experiment.json").read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise RunError(f"{out} holds no readable experiment ({e})") from None
    cond = Conditions.from_dict(config["conditions"])
    done = []
    for seed in range(1, config["runs"] + 1):
        if all((out / run_name(k, seed) / "champion.json").exists() for k in KINDS):
            done += [run_one(k, seed, config["generations"], cond.to_dict(), str(out))
                     for k in KINDS]
    if not done:
        raise RunError(f"{out}: no seed has finished runs of both kinds yet")
    summary = summarise(done, cond, config["generations"])
    summary["pairs_planned"] = config["runs"]
    summary["pairs_finished"] = len(done) // 2
    atomic_write_text(out / "runs.json", json.dumps(done) + "\n")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(summary))
    return summary


def run_experiment(out_dir: str | Path, runs: int, generations: int,
                   conditions: Conditions | None = None, *, scheduler: str | None = None,
                   workers: int | None = None,
                   progress: Callable[[dict], None] | None = None) -> dict:
    """Evolve every run (locally or on a Dask cluster) and return the summary."""
    cond = conditions or Conditions()
    if runs < 1:
        raise RunError(f"runs must be at least 1, got {runs}")
    if generations < 1:
        raise RunError(f"generations must be at least 1, got {generations}")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise RunError(f"cannot write to {out}: {e.strerror or e}") from None
    config = {"runs": runs, "generations": generations, "conditions": cond.to_dict(),
              "model_version": MODEL_VERSION}
    _check_experiment_config(out, config)
    tasks = [(kind, seed) for seed in range(1, runs + 1) for kind in KINDS]
    to_compute = [t for t in tasks if not (out / run_name(*t) / "champion.json").exists()]
    t0 = time.perf_counter()
    results: dict[tuple[str, int], dict] = {}
    args = lambda k, s: (k, s, generations, cond.to_dict(), str(out))  # noqa: E731
    if scheduler:
        from dask.distributed import Client, as_completed
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as e:
            raise RunError(f"cannot reach the Dask scheduler at {scheduler}: {e}") from None
        try:
            futures = [client.submit(run_one, *args(k, s), key=f"ctrnn-{run_name(k, s)}-"
                                     f"{abs(hash(str(out))) % 10**8}", pure=False)
                       for k, s in tasks]
            for fut in as_completed(futures):
                r = fut.result()
                results[(r["kind"], r["seed"])] = r
                if progress:
                    progress(r)
        finally:
            client.close()
    else:
        workers = workers or os.cpu_count() or 1
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            pending = {pool.submit(run_one, *args(k, s)) for k, s in tasks}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    r = fut.result()
                    results[(r["kind"], r["seed"])] = r
                    if progress:
                        progress(r)
    wall = time.perf_counter() - t0
    ordered = [results[t] for t in tasks]
    summary = summarise(ordered, cond, generations)
    summary["wall_s"] = round(wall, 1)
    summary["runs_run_now"] = len(to_compute)  # the wall time covers these runs only
    previous = out / "summary.json"
    if not to_compute and previous.exists():
        # nothing was evolved this time: keep the wall time of the study that did the work
        try:
            prev = json.loads(previous.read_text())
            summary["wall_s"] = prev.get("wall_s", summary["wall_s"])
            summary["runs_run_now"] = prev.get("runs_run_now", len(tasks))
        except (OSError, json.JSONDecodeError):
            pass
    summary["pairs_planned"] = summary["pairs_finished"] = runs
    atomic_write_text(out / "runs.json", json.dumps(ordered) + "\n")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(summary))
    return summary


def _stats(values) -> dict:
    a = np.asarray(values, dtype=np.float64)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "values": a.tolist()}


def summarise(runs: list[dict], conditions: Conditions, generations: int) -> dict:
    from scipy import stats

    by_kind = {k: sorted([r for r in runs if r["kind"] == k], key=lambda r: r["seed"])
               for k in KINDS}
    s: dict = {"conditions": conditions.to_dict(), "condition_label": conditions.label(),
               "generations": generations, "runs": len(by_kind["bottleneck"]),
               "model_version": MODEL_VERSION, "paper": PAPER, "kinds": {}}
    for kind, rs in by_kind.items():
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
            "run_seconds_mean": float(np.mean([r["result"]["seconds"] for r in rs])),
        }
    b = np.array(s["kinds"]["bottleneck"]["goals_reevaluated"]["values"])
    f = np.array(s["kinds"]["full"]["goals_reevaluated"]["values"])
    tests = {}
    for name in ("goals_reevaluated", "goals_last_generation", "goals_last10"):
        bb = np.array(s["kinds"]["bottleneck"][name]["values"])
        ff = np.array(s["kinds"]["full"][name]["values"])
        if len(bb) > 1 and np.any(bb - ff != 0):
            t, p = stats.ttest_rel(bb, ff)
            tests[name] = {"t": float(t), "p": float(p)}
        else:
            tests[name] = {"t": None, "p": None}
    s["paired_t_test"] = tests
    s["bottleneck_minus_full"] = float((b - f).mean()) if len(b) else math.nan
    return s


def _ms(st: dict) -> str:
    return f"{st['mean']:.2f} ± {st['sd']:.2f}"


def summary_markdown(s: dict) -> str:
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
    if "wall_s" in s:
        total = 2 * s["runs"]
        now = s.get("runs_run_now", total)
        if now >= total:
            lines += [f"Wall time of the study: {s['wall_s'] / 60:.1f} min.", ""]
        else:  # resumed: the wall time is that of the last invocation only
            lines += [f"Wall time of the last invocation: {s['wall_s'] / 60:.1f} min, for {now} "
                      f"of the {total} runs (the others were finished before; resumed study).",
                      ""]
    return "\n".join(lines)


def _partial(s: dict) -> str:
    done, planned = s.get("pairs_finished", s["runs"]), s.get("pairs_planned", s["runs"])
    return f" (partial: {done} of {planned} planned pairs)" if done < planned else ""


def comparison_markdown(summaries: list[dict]) -> str:
    """Every condition side by side with the paper's figures (one row per condition)."""
    head = ("| condition | runs x gens | bottleneck goals | full goals | paired p | "
            ">= 5 goals (B / F) | median tau motor / BN / TN (B) | median tau motor / TN (F) |\n"
            "|---|---|---|---|---|---|---|---|\n")
    rows = ["| **paper** (Webots 4) | 20 x 200 | 5.1 | 2.3 | 0.015 | 14/20 / 6/20 | 1 / 41 / 52 |"
            " |"]
    for s in summaries:
        kb, kf = s["kinds"]["bottleneck"], s["kinds"]["full"]
        p = s["paired_t_test"]["goals_reevaluated"]["p"]
        tb, tf = kb["median_tau"], kf["median_tau"]
        rows.append(
            f"| {s['condition_label']} | {s['runs']} x {s['generations']}"
            f"{_partial(s)} | "
            f"{_ms(kb['goals_reevaluated'])} | {_ms(kf['goals_reevaluated'])} | "
            f"{'n/a' if p is None else f'{p:.3g}'} | {kb['runs_ge5']}/{s['runs']} / "
            f"{kf['runs_ge5']}/{s['runs']} | {tb['motor']:.0f} / {tb['bottleneck']:.0f} / "
            f"{tb['task']:.0f} | {tf['motor']:.0f} / {tf['task']:.0f} |")
    return head + "\n".join(rows) + "\n"
