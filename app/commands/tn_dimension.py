"""``ctrnn-lab tn-dimension``: the boundary dimension of a genome's TN map (MODEL.md section 11).

The uncertainty exponent alpha of the map's boundaries (noise off) and the boundary dimension
2 - alpha, with the fitted line and its points (eps, uncertain fraction f with its binomial error,
points drawn, uncertain points), as text or one JSON object. The estimate lives in
``engine.tn_dimension``; a progress bar on stderr counts the trials.
"""

from __future__ import annotations

import json
import math
import sys
from contextlib import contextmanager

from app.commands import UsageError
from app.commands.analysis import engine_errors, load_genome_arg

MIN_LEVELS = 6  # MODEL.md section 11: at least 6 values of eps


def register(sub) -> None:
    """Add ``tn-dimension`` to the ``ctrnn-lab`` sub-commands."""
    from engine.tn_dimension import DEFAULT_LEVELS, DEFAULT_MAX_POINTS, DEFAULT_SEED
    p = sub.add_parser(
        "tn-dimension", help="uncertainty exponent and boundary dimension of the TN map",
        description="Estimate the uncertainty exponent alpha of the TN map's boundaries (noise "
                    "off): the fraction f of points whose outcome changes within eps, for eps "
                    "from 1e-1 to 1e-6 of the window's width, scales as eps^alpha; the boundary "
                    "dimension is 2 - alpha (1 for a smooth boundary).")
    p.add_argument("genome")
    p.add_argument("--window", type=float, nargs=4, metavar=("X0", "X1", "Y0", "Y1"),
                   default=None, help="TN1 from X0 to X1, TN2 from Y0 to Y1 "
                                      "(default -10 10 -10 10)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED,
                   help=f"seed of the points and directions (default {DEFAULT_SEED})")
    p.add_argument("--max-points", type=int, default=DEFAULT_MAX_POINTS,
                   help="cap on the points per level; a level stops earlier at 100 uncertain "
                        f"points (default {DEFAULT_MAX_POINTS})")
    p.add_argument("--levels", type=int, default=DEFAULT_LEVELS,
                   help=f"values of eps, at least {MIN_LEVELS} (default {DEFAULT_LEVELS})")
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


@contextmanager
def _progress(quiet: bool):
    """(level progress, trial progress) callbacks driving one tqdm bar, or (None, None). The bar
    opens at the first report, so that an argument refused before any trial prints no bar."""
    if quiet:
        yield None, None
        return
    from tqdm import tqdm
    state = {"bar": None, "last": 0}

    def bar():
        if state["bar"] is None:
            state["bar"] = tqdm(unit="trial", desc="TN dimension", file=sys.stderr, leave=False)
        return state["bar"]

    def level(k: int, n_levels: int, n_points: int, n_uncertain: int) -> None:
        bar().set_postfix_str(f"level {k + 1}/{n_levels}: {n_uncertain} uncertain of "
                              f"{n_points}")

    def trials(done: int, total: int) -> None:  # done counts within one call of the outcome
        bar().update(done - state["last"])
        state["last"] = 0 if done >= total else done

    try:
        yield level, trials
    finally:
        if state["bar"] is not None:
            state["bar"].close()


def run(args) -> int:
    """Estimate, then print the text report or the JSON object."""
    from engine.analysis import DEFAULT_WINDOW
    from engine.tn_dimension import tn_dimension

    if args.levels < MIN_LEVELS:
        raise UsageError(f"--levels must be at least {MIN_LEVELS}, got {args.levels}")
    if args.max_points < 1:
        raise UsageError(f"--max-points must be at least 1, got {args.max_points}")
    if args.seed < 0:
        raise UsageError(f"--seed must be 0 or more, got {args.seed}")
    g = load_genome_arg(args.genome)
    window = args.window or DEFAULT_WINDOW
    with _progress(args.quiet) as (level, trials), engine_errors():
        d = tn_dimension(g.params, g.conditions, window, max_points=args.max_points,
                         seed=args.seed, n_levels=args.levels, threads=args.threads,
                         progress=level, trial_progress=trials)
    if args.json:
        print(json.dumps({"genome": args.genome, "network": g.network, **d.to_dict()}))
        return 0
    print(_text(args.genome, g.network, d))
    return 0


def _text(name: str, network: str, d) -> str:
    from engine.tn_dimension import FINE_EPS

    ex = d.exponent
    x0, x1, y0, y1 = ex.window
    lines = [f"{name}: {network} network, TN map over TN1 {x0:g}..{x1:g}, TN2 {y0:g}..{y1:g}, "
             "noise off"]
    levels = len(ex.eps)
    if ex.has_fit:
        lines += [
            f"uncertainty exponent alpha = {ex.alpha:.3f} +- {ex.alpha_se:.3f} (least squares "
            f"over {ex.n_fitted} of {levels} levels with >= {ex.min_fit_uncertain} uncertain "
            "points)",
            f"boundary dimension 2 - alpha = {ex.boundary_dimension:.3f} +- {ex.alpha_se:.3f}",
            f"fitted line: log10 f = {ex.intercept:.3f} + {ex.alpha:.3f} log10 eps"]
    else:
        lines.append(f"no fit: {ex.n_fitted} of {levels} levels have >= {ex.min_fit_uncertain} "
                     "uncertain points, 2 are needed (a window inside one region has no "
                     "boundary; otherwise a larger --max-points finds more)")
    if ex.n_fitted_fine >= 2:
        lines.append(f"fine scales (eps <= {FINE_EPS:g} of the width, {ex.n_fitted_fine} levels): "
                     f"alpha = {ex.alpha_fine:.3f} +- {ex.alpha_fine_se:.3f}, boundary dimension "
                     f"{ex.boundary_dimension_fine:.3f} (the exponent is a limit as eps -> 0; "
                     "where the two differ, the local slopes below say where the line bends)")
    else:
        lines.append(f"fine scales (eps <= {FINE_EPS:g} of the width): {ex.n_fitted_fine} level(s) "
                     "fitted, 2 are needed (a larger --max-points reaches them)")
    lines.append(f"  {'eps':>9}  {'eps/width':>9}  {'f':>9}  {'+- se(f)':>9}  {'points':>9}  "
                 f"{'uncertain':>9}  fit  local slope to the next")
    for k in range(levels):
        f, se = ex.fraction_uncertain[k], ex.fraction_se[k]
        slope = ""
        if k < levels - 1 and math.isfinite(ex.local_slopes[k]):
            slope = f"  {ex.local_slopes[k]:.3f} +- {ex.local_slopes_se[k]:.3f}"
        lines.append(f"  {ex.eps[k]:9.2e}  {ex.eps_relative[k]:9.1e}  {f:9.3e}  {se:9.1e}  "
                     f"{ex.n_points[k]:9d}  {ex.n_uncertain[k]:9d}  "
                     f"{'yes' if ex.fitted[k] else 'no ':3}{slope}".rstrip())
    steps = f"{d.mean_steps:.0f}" if math.isfinite(d.mean_steps) else "-"
    lines.append(f"{d.trials:,} trials, {steps} steps per trial on average, {d.seconds:.1f} s; "
                 f"seed {ex.seed}, at most {ex.max_points:,} points per level")
    return "\n".join(lines)
