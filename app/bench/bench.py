"""Benchmarks of the trial engine, measured on one workload in one run (``ctrnn-lab bench``).

A workload is a population evaluated as in evolution: P genomes x 12 sessions x 2 trials,
motor and sensor noise on, trial seeds from (run seed, generation, individual, session, trial).
Two workloads: a fixed-seed random population (many early crashes, many timeouts) and, when a
shipped champion exists, P copies of it (long goal-reaching trials, each with its own noise).

Figures per workload:

- ``steps_per_s_1_thread``, ``steps_per_s_all_threads``: control steps per second of
  ``evaluate_population`` on 1 thread and on all numba threads (best of ``repeats`` runs,
  alternated so both see the same machine); ``thread_speedup`` is their ratio and
  ``generation_s`` the all-threads time of one evaluation. ``cpu_per_wall_all_threads`` is the
  process CPU time over wall time of that run: below the thread count, other processes had the
  cores. ``thread_balance`` is total steps / (threads x the most steps one thread ran) under
  ``run_batch``'s strided trial assignment: the speedup load balance alone allows (and
  ``contiguous_balance`` the same for one contiguous block per thread, numba's own schedule).
  ``process_speedup``: as many single-thread processes as threads, started together, their
  summed rate over the 1-thread rate: what the cores allow at all (hyperthreads or busy cores
  give less than the thread count), the ceiling for ``thread_speedup``.
- ``python_reference_steps_per_s``: the same trials (a shuffled prefix of them) through the
  same code with NUMBA_DISABLE_JIT=1, in a subprocess, for about ``python_budget_s``; its
  outcomes must equal the engine's (``python_reference_identical``).
- ``pymunk_reference_steps_per_s``: ``app.bench.reference`` (pymunk + numpy) on a shuffled prefix
  of the trials; ``pymunk_reference_agree`` is the share with the engine's outcome and steps.
- Both references are timed as the engine is, best of several rounds (``best_of_rounds``: the
  budget split into 4 rounds over the same trials, the first of which picks them and warms up;
  ``*_rounds_s`` lists them), so that a moment of load from elsewhere on a shared machine
  moves neither side of a ratio alone.
- ``speedup_vs_python`` / ``speedup_vs_pymunk``: the 1-thread engine over each reference (all
  three run on one thread).

With a champion: ``tn_map.tn_map_21_s`` and ``tn_map.tn_map_201_s``, one TN map of that grid
(noise off, warm cache; issue targets 0.5 s and 30 s).
And per run: ``compile_s``, the time from the first import to the end of the first evaluation,
first stepped trial and first TN map (every kernel the lab runs) in a fresh process with an
empty ``NUMBA_CACHE_DIR``; ``cache_load_s``,
the same in a second fresh process with that cache (numba's own import and start-up included).

This module imports pymunk (through ``app.bench.reference``) only when the pymunk figure is
asked for; nothing in ``engine`` imports it. The reference runs that need a process of their own
(the interpreted engine, the separate processes, the compile time) run this module with
``python -m`` in subprocesses: the engine itself starts none.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from engine.conditions import Conditions
from engine.constants import N_SESSIONS, N_TRIALS
from engine.evaluate import evaluate_population
from engine.genome import decode, random_population
from engine.seeds import TAG_TRIAL, derive_seeds

TARGETS = {
    "steps_per_s_1_thread": ">= 2000000",
    "thread_speedup": ">= 1.8 on 2 threads",
    "speedup_vs_python": ">= 300",
    "speedup_vs_pymunk": ">= 50",
    "compile_s": "<= 20",
    "cache_load_s": "<= 1",
    "tn_map_21_s": "<= 0.5",
    "tn_map_201_s": "<= 30",
}


@dataclass
class Workload:
    """A population evaluated as in evolution: every genome's 12 sessions x 2 trials."""

    name: str
    kind: str
    bits: np.ndarray  # (P, n_bits)
    conditions: Conditions = field(default_factory=Conditions)
    run_seed: int = 0
    generation: int = 0
    motor_noise: bool = True
    sensor_noise: bool = True

    @property
    def n_trials(self) -> int:
        """Trials of one evaluation (genomes x sessions x trials)."""
        return self.bits.shape[0] * N_SESSIONS * N_TRIALS

    def trial(self, k: int) -> tuple[int, int, int, int]:
        """(individual, session 0-11, trial 0-1, seed) of flat trial index k."""
        p, rest = divmod(int(k), N_SESSIONS * N_TRIALS)
        m, t = divmod(rest, N_TRIALS)
        seed = int(derive_seeds(TAG_TRIAL, self.run_seed, self.generation, p, m, t))
        return p, m, t, seed

    def evaluate(self, threads: int):
        """One ``evaluate_population`` of the workload on ``threads`` numba threads."""
        return evaluate_population(self.kind, self.bits, self.conditions,
                                   run_seed=self.run_seed, generation=self.generation,
                                   motor_noise=self.motor_noise, sensor_noise=self.sensor_noise,
                                   threads=threads)


def random_workload(size: int = 80, seed: int = 0, kind: str = "bottleneck") -> Workload:
    """A fixed-seed population of ``size`` genomes of uniformly random bits."""
    bits = random_population(kind, size, np.random.default_rng(seed))
    return Workload("random", kind, bits, run_seed=seed)


def champion_workload(path, size: int = 80) -> Workload | None:
    """``size`` copies of a shipped genome (each copy gets its own trial noise)."""
    from engine.genome_file import load_genome

    path = Path(path)
    if not path.exists():
        return None
    g = load_genome(path)
    return Workload(f"champion ({path.name})", g.network, np.repeat(g.bits[None, :], size, 0),
                    g.conditions)


def trial_order(n_trials: int, seed: int = 0) -> np.ndarray:
    """A fixed shuffle of the trials, so that a reference's prefix is a fair sample."""
    return np.random.default_rng(seed).permutation(n_trials)


def stride_balance(steps: np.ndarray, threads: int, contiguous: bool = False) -> float:
    """Total steps / (threads x the largest per-thread total) for a split of the trials."""
    steps = np.asarray(steps).ravel()
    if threads <= 1 or steps.sum() == 0:
        return 1.0
    if contiguous:
        per = [b.sum() for b in np.array_split(steps, threads)]
    else:
        per = [steps[q::threads].sum() for q in range(threads)]
    return float(steps.sum() / (threads * max(per)))


def measure_evaluation(w: Workload, threads_all: int, repeats: int) -> dict:
    """Best-of-``repeats`` wall time of one evaluation on 1 thread and on ``threads_all``."""
    w.evaluate(1)  # compile / load, and warm the caches
    runs = {1: [], threads_all: []}
    ev = None
    for _ in range(repeats):
        for t in runs:
            c0, t0 = time.process_time(), time.perf_counter()
            ev = w.evaluate(t)
            runs[t].append((time.perf_counter() - t0, time.process_time() - c0))
    steps = ev.total_steps
    best1 = min(runs[1])
    best_all = min(runs[threads_all])
    return {
        "trials": w.n_trials, "steps": steps, "mean_trial_steps": steps / w.n_trials,
        "steps_per_s_1_thread": steps / best1[0],
        "steps_per_s_all_threads": steps / best_all[0],
        "threads": threads_all,
        "thread_speedup": best1[0] / best_all[0],
        "generation_s": best_all[0],
        "cpu_per_wall_all_threads": best_all[1] / best_all[0],
        "thread_balance": stride_balance(ev.trial_steps, threads_all),
        "contiguous_balance": stride_balance(ev.trial_steps, threads_all, contiguous=True),
        "wall_s_1_thread_runs": [r[0] for r in runs[1]],
        "wall_s_all_threads_runs": [r[0] for r in runs[threads_all]],
    }, ev


def best_of_rounds(order, budget_s: float, rounds: int, run) -> dict:
    """Time ``run(k)`` (it returns (outcome, steps)) as the engine's figure is timed: best of
    several rounds over the same trials. The first round picks the trials, from ``order``
    until ``budget_s / rounds`` has passed (at least one), and warms what ``run`` caches; the
    ``rounds - 1`` others repeat exactly those trials (their results must repeat too), and the
    fastest of them counts. Only the calls are timed."""
    def one_round(ks, budget=None):
        elapsed, res = 0.0, []
        for k in ks:
            t0 = time.perf_counter()
            res.append(run(k))
            elapsed += time.perf_counter() - t0
            if budget is not None and elapsed >= budget:
                break
        return elapsed, res

    first, results = one_round(order, budget_s / rounds)
    picked = [int(k) for k in order[:len(results)]]
    times = [first]
    for _ in range(rounds - 1):
        t, again = one_round(picked)
        if again != results:
            raise RuntimeError("a reference trial gave another result when repeated")
        times.append(t)
    return {"trials": picked, "results": results, "seconds": min(times[1:] or times),
            "rounds_s": times}


def _share_as_engine(w: Workload, ev, trials, results) -> float:
    """The share of (outcome, steps) ``results`` of ``trials`` equal to the engine's own."""
    same = 0
    for k, (o, st) in zip(trials, results):
        p, m, t, _ = w.trial(k)
        same += (o, st) == (int(ev.trial_goals[p, m, t]), int(ev.trial_steps[p, m, t]))
    return same / len(trials)


def measure_pymunk(w: Workload, ev, budget_s: float, order: np.ndarray,
                   rounds: int = 4) -> dict:
    """app.bench.reference on trials in ``order``: best of ``rounds`` over ~``budget_s`` in all."""
    try:
        from .reference import ReferenceWorld, reference_trial
    except ImportError as e:  # pymunk is a test / bench dependency
        return {"pymunk_reference_steps_per_s": None, "pymunk_error": str(e)}
    world = ReferenceWorld(w.conditions)
    params = {}

    def run(k):
        p, m, t, seed = w.trial(k)
        if p not in params:
            params[p] = decode(w.kind, w.bits[p])
        r = reference_trial(params[p], w.conditions, session=m + 1, seed=seed, world=world,
                            sensor_noise=w.sensor_noise, motor_noise=w.motor_noise)
        return r.outcome, r.steps

    for k in order[:1]:
        run(k)  # warm-up: pymunk's space and numpy's first calls
    out = best_of_rounds(order, budget_s, rounds, run)
    steps = sum(st for _, st in out["results"])
    return {"pymunk_reference_steps_per_s": steps / out["seconds"],
            "pymunk_reference_trials": len(out["trials"]), "pymunk_reference_steps": steps,
            "pymunk_reference_agree": _share_as_engine(w, ev, out["trials"], out["results"]),
            "pymunk_reference_rounds_s": out["rounds_s"]}


def _python_worker(job_path: str) -> None:
    """Run in a NUMBA_DISABLE_JIT=1 process: best of rounds over the same trials."""
    from engine.trial import run_trials

    np.seterr(over="ignore")  # splitmix64 wraps around in uint64 on purpose
    job, w = _read_job(job_path)
    bits = w.bits
    params = {}

    def run(k):
        p, m, t, seed = w.trial(k)
        if p not in params:
            params[p] = decode(w.kind, bits[p])
        pr = params[p]
        gamma0 = np.zeros((1, pr.topology.n_neurons))
        gamma0[0, list(pr.topology.task)] = pr.tn0[m]
        res = run_trials(pr.tau, pr.theta, pr.w, pr.ws, np.zeros(1, np.int64),
                         gamma0, np.array([seed], np.uint64), w.conditions,
                         sensor_noise=w.sensor_noise, motor_noise=w.motor_noise, threads=1)
        return int(res.outcome[0]), int(res.steps[0])

    r = best_of_rounds(job["order"], job["budget_s"], job["rounds"], run)
    print(json.dumps({"jit_disabled": bool(numba.config.DISABLE_JIT), "trials": r["trials"],
                      "outcome": [o for o, _ in r["results"]],
                      "steps": [st for _, st in r["results"]], "seconds": r["seconds"],
                      "rounds_s": r["rounds_s"]}))


def _write_job(w: Workload, tmp: str, **extra) -> str:
    np.save(Path(tmp) / "bits.npy", w.bits)
    job = {"kind": w.kind, "bits": str(Path(tmp) / "bits.npy"),
           "conditions": w.conditions.to_dict(), "run_seed": w.run_seed,
           "generation": w.generation, "motor_noise": w.motor_noise,
           "sensor_noise": w.sensor_noise, **extra}
    path = Path(tmp) / "job.json"
    path.write_text(json.dumps(job))
    return str(path)


def _read_job(job_path: str) -> tuple[dict, Workload]:
    job = json.loads(Path(job_path).read_text())
    w = Workload("", job["kind"], np.load(job["bits"]), Conditions.from_dict(job["conditions"]),
                 job["run_seed"], job["generation"], job["motor_noise"], job["sensor_noise"])
    return job, w


def measure_python(w: Workload, ev, budget_s: float, order: np.ndarray,
                   rounds: int = 4) -> dict:
    """The same trials through the same code, interpreted (NUMBA_DISABLE_JIT=1): best of
    ``rounds`` over ~``budget_s`` in all."""
    import subprocess

    with tempfile.TemporaryDirectory(prefix="ctrnn-bench-") as tmp:
        job = _write_job(w, tmp, order=[int(k) for k in order[:5000]], budget_s=budget_s,
                         rounds=rounds)
        env = dict(os.environ, NUMBA_DISABLE_JIT="1")
        res = subprocess.run([sys.executable, "-m", "app.bench.bench", "--python-worker", job],
                             env=env, capture_output=True, text=True, cwd=_repo_root(),
                             timeout=budget_s * 20 + 120)
    if res.returncode != 0:
        raise RuntimeError(f"python reference worker failed:\n{res.stderr[-3000:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    steps = sum(out["steps"])
    return {"python_reference_steps_per_s": steps / out["seconds"],
            "python_reference_trials": len(out["trials"]), "python_reference_steps": steps,
            "python_reference_identical": _share_as_engine(
                w, ev, out["trials"], list(zip(out["outcome"], out["steps"]))),
            "python_reference_jit_disabled": out["jit_disabled"],
            "python_reference_rounds_s": out["rounds_s"]}


def _process_worker(job_path: str) -> None:
    """One of several processes started together: 1-thread evaluations for a fixed time."""
    job, w = _read_job(job_path)
    w.evaluate(1)  # load the kernels before the common start
    while time.time() < job["start_at"]:
        time.sleep(0.001)
    t0 = time.perf_counter()
    steps = 0
    while time.perf_counter() - t0 < job["duration_s"]:
        steps += w.evaluate(1).total_steps
    print(json.dumps({"steps": steps, "seconds": time.perf_counter() - t0}))


def measure_processes(w: Workload, n_procs: int, duration_s: float) -> dict:
    """``n_procs`` single-thread processes at once: can the machine run that many in parallel?

    The summed rate over the 1-thread rate of one process is what the cores allow (two real
    cores: ~2; two hyperthreads of one core, or cores busy with other work: less), the ceiling
    for ``thread_speedup``.
    """
    import subprocess

    with tempfile.TemporaryDirectory(prefix="ctrnn-bench-") as tmp:
        job = _write_job(w, tmp, start_at=time.time() + 3.0 + 0.5 * n_procs,
                         duration_s=duration_s)
        env = dict(os.environ, CTRNN_LAB_THREADS="1")
        env.pop("NUMBA_DISABLE_JIT", None)
        procs = [subprocess.Popen([sys.executable, "-m", "app.bench.bench", "--process-worker",
                                   job], env=env, cwd=_repo_root(), stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for _ in range(n_procs)]
        outs = [p.communicate(timeout=duration_s * 10 + 300) for p in procs]
    rates = []
    for p, (out, err) in zip(procs, outs):
        if p.returncode != 0:
            raise RuntimeError(f"process worker failed:\n{err[-3000:]}")
        d = json.loads(out.strip().splitlines()[-1])
        rates.append(d["steps"] / d["seconds"])
    return {"processes": n_procs, "process_steps_per_s": rates,
            "processes_steps_per_s_total": float(sum(rates))}


_STARTUP = r"""
import time
t0 = time.perf_counter()
import json
import numpy as np
from engine.evaluate import evaluate_population
from engine.genome import decode, random_population
from engine.trial import run_trial
t1 = time.perf_counter()
bits = random_population("bottleneck", 2, np.random.default_rng(0))
evaluate_population("bottleneck", bits, max_steps=100)
t2 = time.perf_counter()
run_trial(decode("bottleneck", bits[0]), max_steps=100, sensor_noise=True, motor_noise=True)
t3 = time.perf_counter()
from engine.analysis import tn_map
from engine.kernels import LANES
import math
side = math.isqrt(LANES - 1) + 1  # side * side >= LANES trials of one genome: the lanes kernel
tn_map(decode("bottleneck", bits[0]), side)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_evaluation_s": t2 - t1,
                  "first_live_trial_s": t3 - t2, "first_map_s": t4 - t3, "total_s": t4 - t0}))
"""


def measure_startup() -> dict:
    """compile_s (empty numba cache) and cache_load_s (that cache, now filled), fresh processes."""
    import subprocess

    out = {}
    with tempfile.TemporaryDirectory(prefix="ctrnn-numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        env.pop("NUMBA_DISABLE_JIT", None)
        for name in ("compile", "cache_load"):
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", _STARTUP], env=env, cwd=_repo_root(),
                                 capture_output=True, text=True, timeout=900)
            wall = time.perf_counter() - t0
            if res.returncode != 0:
                raise RuntimeError(f"start-up worker failed:\n{res.stderr[-3000:]}")
            d = json.loads(res.stdout.strip().splitlines()[-1])
            out[f"{name}_s"] = d["total_s"]
            out[f"{name}_detail"] = {**d, "process_wall_s": wall}
    return out


def _repo_root() -> str:
    # the folder holding the ``app`` and ``engine`` packages this process runs (the checkout, or
    # site-packages): a worker started there with ``python -m`` imports the same copies
    return str(Path(__file__).resolve().parents[2])


def run_benchmark(*, quick: bool = False, size: int | None = None, repeats: int | None = None,
                  seed: int = 0, threads: int | None = None, champion: str | None = None,
                  python_budget_s: float | None = None, pymunk_budget_s: float | None = None,
                  startup: bool = True, tn: bool = False, progress=None) -> dict:
    """All figures of the module docstring, as one JSON-ready dict.

    ``tn``: also the TN-map questions of ``app.bench.bench_tn`` on the champion (the 6-level
    uncertainty exponent and a 1001 x 1001 map, several minutes), as ``report["tn_questions"]``.
    """
    say = progress or (lambda msg: None)
    size = size or (8 if quick else 80)
    repeats = repeats or (1 if quick else 7)
    python_budget_s = python_budget_s or (1.0 if quick else 10.0)
    pymunk_budget_s = pymunk_budget_s or (1.0 if quick else 8.0)
    process_s = 1.0 if quick else 5.0
    threads = threads or numba.config.NUMBA_NUM_THREADS
    workloads = [random_workload(size, seed)]
    if champion:
        cw = champion_workload(champion, max(2, size // 2) if quick else size)
        if cw is not None:
            workloads.append(cw)
    report = {"quick": quick, "threads": threads, "population": size, "repeats": repeats,
              "machine": {"cpus": os.cpu_count(), "numba_threads": numba.config.NUMBA_NUM_THREADS,
                          "load_avg_start": list(os.getloadavg())},
              "targets": TARGETS, "workloads": {}}
    for w in workloads:
        order = trial_order(w.n_trials, seed)
        say(f"{w.name}: evaluating {w.bits.shape[0]} genomes x 24 trials on 1 and {threads} "
            f"threads, best of {repeats}")
        fig, ev = measure_evaluation(w, threads, repeats)
        report.setdefault("threading_layer", numba.threading_layer())
        say(f"{w.name}: python reference (NUMBA_DISABLE_JIT=1) for ~{python_budget_s:g} s")
        fig.update(measure_python(w, ev, python_budget_s, order))
        say(f"{w.name}: pymunk reference for ~{pymunk_budget_s:g} s")
        fig.update(measure_pymunk(w, ev, pymunk_budget_s, order))
        if w.name == "random" and threads > 1:
            say(f"{w.name}: {threads} single-thread processes at once for ~{process_s:g} s")
            fig.update(measure_processes(w, threads, process_s))
            fig["process_speedup"] = (fig["processes_steps_per_s_total"]
                                      / fig["steps_per_s_1_thread"])
        one = fig["steps_per_s_1_thread"]
        fig["speedup_vs_python"] = one / fig["python_reference_steps_per_s"]
        ref = fig.get("pymunk_reference_steps_per_s")
        fig["speedup_vs_pymunk"] = one / ref if ref else None
        report["workloads"]["random" if w.name == "random" else "champion"] = {
            "name": w.name, **fig}
    if champion and Path(champion).exists():
        from engine.genome_file import load_genome
        from engine.step_costs import step_components

        say(f"where a step's time goes: each part alone over {Path(champion).name}'s map "
            "trials, 1 thread")
        report["step_components"] = step_components(load_genome(champion),
                                                    cells=50 if quick else 200)
        report["tn_map"] = measure_tn_maps(champion, quick, threads, say)
        if tn:
            from app.bench.bench_tn import bench_tn_dimension

            report["tn_questions"] = bench_tn_dimension(
                champion, map_grid=201 if quick else 1001, threads=threads, say=say,
                **({"max_points": 20_000} if quick else {}))
    if startup:
        say("compile and cache load in fresh processes")
        report.update(measure_startup())
    report["machine"]["load_avg_end"] = list(os.getloadavg())
    main = report["workloads"]["random"]
    for key in ("steps_per_s_1_thread", "steps_per_s_all_threads", "thread_speedup",
                "thread_balance", "generation_s", "python_reference_steps_per_s",
                "pymunk_reference_steps_per_s", "speedup_vs_python", "speedup_vs_pymunk"):
        report[key] = main[key]
    return report


def measure_tn_maps(champion: str, quick: bool, threads: int, say) -> dict:
    """Seconds for a 21 x 21 and a 201 x 201 TN map of the champion (noise off, warm cache)."""
    from engine.genome_file import load_genome

    g = load_genome(champion)
    out = {"genome": Path(champion).name}
    for grid in ((21, 51) if quick else (21, 201)):
        say(f"TN map {grid} x {grid} of {Path(champion).name}")
        out[f"tn_map_{grid}_s"] = bench_tn_map(g.params, grid, g.conditions, threads=threads)
    return out


def format_table(report: dict) -> str:
    """The report as a plain-text table, one column per workload."""
    names = list(report["workloads"])
    rows = [
        ("trials", "trials", "{:.0f}"), ("steps", "steps", "{:.0f}"),
        ("mean steps per trial", "mean_trial_steps", "{:.0f}"),
        ("steps/s, 1 thread", "steps_per_s_1_thread", "{:,.0f}"),
        (f"steps/s, {report['threads']} threads", "steps_per_s_all_threads", "{:,.0f}"),
        ("thread speedup", "thread_speedup", "{:.2f}x"),
        ("  load-balance bound (strided)", "thread_balance", "{:.3f}"),
        ("  load-balance bound (contiguous)", "contiguous_balance", "{:.3f}"),
        ("  CPU / wall, all threads", "cpu_per_wall_all_threads", "{:.2f}"),
        ("  same in separate processes", "process_speedup", "{:.2f}x"),
        ("one generation (s)", "generation_s", "{:.3f}"),
        ("python reference steps/s", "python_reference_steps_per_s", "{:,.0f}"),
        ("  trials run / identical", ("python_reference_trials", "python_reference_identical"),
         "{:.0f} / {:.0%}"),
        ("pymunk reference steps/s", "pymunk_reference_steps_per_s", "{:,.0f}"),
        ("  trials run / agree", ("pymunk_reference_trials", "pymunk_reference_agree"),
         "{:.0f} / {:.0%}"),
        ("speedup vs python", "speedup_vs_python", "{:,.0f}x"),
        ("speedup vs pymunk", "speedup_vs_pymunk", "{:,.0f}x"),
    ]
    width = 44
    col = 20
    lines = ["".ljust(width) + "".join(n.ljust(col) for n in names)]
    for label, key, fmt in rows:
        cells = []
        for n in names:
            d = report["workloads"][n]
            try:
                vals = [d[k] for k in key] if isinstance(key, tuple) else [d[key]]
                cells.append(fmt.format(*vals) if None not in vals else "n/a")
            except KeyError:
                cells.append("n/a")
        lines.append(label.ljust(width) + "".join(c.ljust(col) for c in cells))
    if "compile_s" in report:
        lines.append("")
        lines.append("compile, empty numba cache (s)".ljust(width) + f"{report['compile_s']:.2f}")
        lines.append("load from cache + first trial (s)".ljust(width)
                     + f"{report['cache_load_s']:.2f}")
    if "tn_map" in report:
        lines.append("")
        for key, value in report["tn_map"].items():
            if key.endswith("_s"):
                n = key.split("_")[2]
                lines.append(f"TN map {n} x {n} of {report['tn_map']['genome']} (s)".ljust(width)
                             + f"{value:.2f}")
    if "step_components" in report:
        lines.extend(["", *format_components(report["step_components"], width)])
    if "tn_questions" in report:
        lines.extend(["", *format_tn_questions(report["tn_questions"], width)])
    m = report["machine"]
    lines.append("")
    lines.extend(f"{n}: {report['workloads'][n]['name']}" for n in names if n != "random")
    lines.append(f"{m['cpus']} CPUs, {m['numba_threads']} numba threads "
                 f"({report.get('threading_layer', '?')} layer); load average "
                 f"{m['load_avg_start'][0]:.2f} at start, {m['load_avg_end'][0]:.2f} at end")
    lines.append("targets: " + "; ".join(f"{k} {v}" for k, v in TARGETS.items()))
    return "\n".join(lines)


def format_components(sc: dict, width: int = 44) -> list[str]:
    """Lines of ``step_components``' report: ns per step and share of the whole, per part."""
    lines = [f"a step of {sc['genome']}, 1 thread (ns)".ljust(width)
             + f"{sc['ns_per_step']:.0f}  ({sc['trials']} map trials, {sc['steps']:,} steps)"]
    label = {"sense": "8 IR rays", "network": "network step",
             "motion": "motion, collision, goals, exits", "commands": "wheel commands, F_OA",
             "rest": "the rest (loop, state, calls)"}
    for key, v in sc["ns"].items():
        lines.append(f"  {label[key]}".ljust(width) + f"{v:.0f}  ({sc['share'][key]:.0%})")
        if key == "network":
            lines.append(f"    of which {sc['neurons']} sigmoids (libm exp)".ljust(width)
                         + f"{sc['sigmoids_ns']:.0f}")
    return lines


def format_tn_questions(tq: dict, width: int = 44) -> list[str]:
    """The lines of ``bench_tn_dimension``'s report: seconds beside their targets, the rates."""
    lines = []
    def verdict(met, target_s, otherwise):
        return otherwise if met is None else (f"target <= {target_s:.0f}: "
                                              + ("met" if met else "NOT met"))

    d = tq["tn_dimension"]
    said = verdict(d["met"], d["target_s"], "no target at this cap")
    lines.append(f"uncertainty exponent of {tq['genome']} (s)".ljust(width)
                 + f"{d['seconds']:.1f}  ({said}; {d['trials']:,} trials, "
                 f"{d['mean_steps']:.0f} steps each, at most {d['max_points']:,} points a level)")
    if "tn_map" in tq:
        m = tq["tn_map"]
        said = verdict(m["met"], m["target_s"] or 0, "no target at this grid")
        lines.append(f"TN map {m['grid']} x {m['grid']} (s)".ljust(width)
                     + f"{m['seconds']:.1f}  ({said}; {m['steps_per_s'] / 1e6:.2f} M steps/s"
                     + (f", {m['steps_per_s_needed'] / 1e6:.2f} M needed"
                        if m["steps_per_s_needed"] else "") + ")")
        lines.append("  batch kernel alone, steps/s".ljust(width)
                     + f"{m['kernel_steps_per_s'] / 1e6:.2f} M")
    return lines


def bench_tn_map(params, grid: int = 21, conditions=None, *, threads: int | None = None) -> float:
    """Seconds for one ``tn_map`` of an N x N grid over [-10, 10]^2, noise off, after a
    one-cell warm-up that loads the compiled kernels (numba's cache)."""
    from engine.analysis import tn_map

    tn_map(params, 1, conditions=conditions, threads=threads)
    t0 = time.perf_counter()
    tn_map(params, grid, conditions=conditions, threads=threads)
    return time.perf_counter() - t0


if __name__ == "__main__":
    workers = {"--python-worker": _python_worker, "--process-worker": _process_worker}
    if len(sys.argv) == 3 and sys.argv[1] in workers:
        workers[sys.argv[1]](sys.argv[2])
    else:
        print("usage: python -m app.bench.bench --python-worker|--process-worker JOB.json "
              "(this is ctrnn-lab bench's helper)", file=sys.stderr)
        sys.exit(2)
