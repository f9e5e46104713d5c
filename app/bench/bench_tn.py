"""How fast the TN-map questions of issue 10 can be asked: two timed workloads on one genome.

- ``tn_dimension``: the 6-level uncertainty exponent of the genome's TN map over [-10, 10]^2
  with the default cap on points (``engine.tn_dimension``), target at most 5 minutes on 2 cores;
- ``tn_map``: an N x N TN map (default 1001 x 1001, a million trials) through
  ``engine.analysis.tn_map``, target at most 60 s on 2 cores.

Both run noise-free with a warm numba cache. Each reports trials, steps, mean steps per trial,
trials/s and steps/s, so that a missed target says where the time goes: a map's time is its
total steps over the steps/s the kernels reach, and ``steps_per_s_needed`` is the rate that
would meet the target. ``kernel_steps_per_s`` times the batch kernel alone on the map's first
``KERNEL_SAMPLE`` cells (no turn sequences, no Python per cell); per CPU second
(``steps_per_cpu_s`` against ``kernel_steps_per_cpu_s``) the two say what the map's Python
adds. The load average is recorded at the start and the end. On a shared machine neither the
wall time nor the CPU time stands in for a quiet one: with the load average at 5-9 on 2 cores
the kernels did about 0.8 M steps per CPU second, against the 3.8 M per thread that
``ctrnn-lab bench`` measured on the same machine when it was quiet.

``bench_tn_dimension`` returns one JSON-ready dict (``ctrnn-lab bench`` can embed it);
``python -m app.bench.bench_tn GENOME [--grid N] [--max-points N] [--threads T] [--skip-map]``
prints it.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from engine.analysis import DEFAULT_WINDOW, grid_axes, tn_map
from engine.genome_file import Genome, load_genome
from engine.tn_dimension import DEFAULT_MAX_POINTS, DEFAULT_SEED, TnOutcome, tn_dimension
from engine.trial import resolve_threads

TARGETS_S = {"tn_dimension": 300.0, "tn_map_1001": 60.0}  # issue 10 item 5, on 2 cores
KERNEL_SAMPLE = 20_000  # cells of the map timed through the batch kernel alone


def _rates(trials: int, steps: int, seconds: float, cpu_s: float) -> dict:
    return {"trials": int(trials), "steps": int(steps),
            "mean_steps": steps / trials if trials else None, "seconds": seconds,
            "cpu_s": cpu_s, "cpu_per_wall": cpu_s / seconds if seconds else None,
            "steps_per_cpu_s": steps / cpu_s if cpu_s else None,
            "trials_per_s": trials / seconds if seconds else None,
            "steps_per_s": steps / seconds if seconds else None}


def bench_tn_dimension(genome: str | os.PathLike | Genome, *,
                       max_points: int = DEFAULT_MAX_POINTS, seed: int = DEFAULT_SEED,
                       map_grid: int | None = 1001, threads: int | None = None,
                       say=None) -> dict:
    """Time the uncertainty exponent (default cap, 6 levels) and an N x N TN map of ``genome``
    (a path or a loaded ``Genome``; ``map_grid=None`` skips the map); ``say(message)`` is told
    what runs next."""
    say = say or (lambda msg: None)
    g = genome if isinstance(genome, Genome) else load_genome(genome)
    name = g.name or (Path(genome).name if not isinstance(genome, Genome) else "genome")
    threads = resolve_threads(threads)
    report = {"genome": name, "network": g.network, "threads": threads,
              "machine": {"cpus": os.cpu_count(), "load_avg_start": list(os.getloadavg())},
              "targets_s": TARGETS_S}
    tn_map(g.params, 1, conditions=g.conditions, threads=threads)  # load the compiled kernels
    say(f"{name}: uncertainty exponent, 6 levels, at most {max_points} points per level")
    c0 = time.process_time()
    d = tn_dimension(g.params, g.conditions, max_points=max_points, seed=seed, threads=threads)
    cpu_s = time.process_time() - c0
    ex = d.exponent
    report["tn_dimension"] = {
        **_rates(d.trials, d.steps, d.seconds, cpu_s), "max_points": max_points, "seed": seed,
        "levels": len(ex.eps), "n_fitted": ex.n_fitted, "n_points": ex.n_points,
        "n_uncertain": ex.n_uncertain, "alpha": ex.alpha if ex.has_fit else None,
        "alpha_se": ex.alpha_se if ex.has_fit else None,
        "boundary_dimension": ex.boundary_dimension if ex.has_fit else None,
        "n_fitted_fine": ex.n_fitted_fine,
        "alpha_fine": ex.alpha_fine if ex.n_fitted_fine >= 2 else None,
        "boundary_dimension_fine": ex.boundary_dimension_fine if ex.n_fitted_fine >= 2 else None,
        "target_s": TARGETS_S["tn_dimension"],  # the target is for the default cap only
        "met": d.seconds <= TARGETS_S["tn_dimension"] if max_points == DEFAULT_MAX_POINTS
        else None}
    if map_grid:
        say(f"{name}: TN map {map_grid} x {map_grid}")
        t0, c0 = time.perf_counter(), time.process_time()
        m = tn_map(g.params, map_grid, conditions=g.conditions, threads=threads)
        seconds, cpu_s = time.perf_counter() - t0, time.process_time() - c0
        steps = int(m.steps.sum())
        target = TARGETS_S["tn_map_1001"]
        fig = {"grid": map_grid, **_rates(m.outcome.size, steps, seconds, cpu_s),
               "target_s": target if map_grid == 1001 else None,
               "steps_per_s_needed": steps / target if map_grid == 1001 else None,
               "met": seconds <= target if map_grid == 1001 else None}
        x, y = grid_axes(map_grid, DEFAULT_WINDOW)
        xx, yy = np.meshgrid(x, y)
        sample = np.column_stack([xx.ravel(), yy.ravel()])[:KERNEL_SAMPLE]
        f = TnOutcome(g.params, g.conditions, threads=threads)
        t0, c0 = time.perf_counter(), time.process_time()
        f(sample)
        fig["kernel_steps_per_s"] = f.steps / (time.perf_counter() - t0)
        fig["kernel_steps_per_cpu_s"] = f.steps / max(time.process_time() - c0, 1e-9)
        fig["kernel_sample_cells"] = int(sample.shape[0])
        report["tn_map"] = fig
    report["machine"]["load_avg_end"] = list(os.getloadavg())
    return report


def main(argv: list[str] | None = None) -> int:
    """``python -m app.bench.bench_tn``: print ``bench_tn_dimension``'s report as JSON."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m app.bench.bench_tn", description=__doc__.split(
        "\n")[0])
    p.add_argument("genome")
    p.add_argument("--grid", type=int, default=1001, help="TN map cells per side (default 1001)")
    p.add_argument("--skip-map", action="store_true", help="time the exponent only")
    p.add_argument("--max-points", type=int, default=DEFAULT_MAX_POINTS)
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--threads", type=int, default=None)
    args = p.parse_args(argv)
    report = bench_tn_dimension(args.genome, max_points=args.max_points, seed=args.seed,
                                map_grid=None if args.skip_map else args.grid,
                                threads=args.threads, say=lambda m: print(m, file=sys.stderr))
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
