"""``ctrnn-lab tn-map | bn-map | trace | report``: the analyses of paper section 3.2.

Maps use the grid convention of ``engine.analysis``: x (TN1 or BN1) along the columns, y (TN2
or BN2) along the rows, rows ordered by y ascending; the text output prints the highest y first
so that it reads like the figure. Maps of more than ``PROGRESS_MIN_CELLS`` cells show a progress
bar on stderr.
"""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path

from app.commands import CommandError, UsageError
from engine.maze import goal_char

PROGRESS_MIN_CELLS = 2000
NOISE_CHOICES = ("off", "sensor", "both")


def register(sub) -> None:
    """Add the analysis sub-commands (tn-map, bn-map, trace, report)."""
    tn = sub.add_parser("tn-map", help="goal and turn sequence per TN initial state (Fig. 6)")
    tn.add_argument("genome")
    _grid_args(tn)
    tn.add_argument("--noise", choices=NOISE_CHOICES, default="off",
                    help="sensor noise, sensor and motor noise, or none (default)")
    tn.add_argument("--seed", type=int, default=None, help="noise seed (with --noise; default 0)")
    tn.set_defaults(func=run_tn_map)

    bn = sub.add_parser("bn-map", help="turn per clamped BN state, upper level cut (Fig. 4)")
    bn.add_argument("genome")
    _grid_args(bn)
    bn.set_defaults(func=run_bn_map)

    tr = sub.add_parser("trace", help="one trial's full trace (Fig. 3), optionally cut (Fig. 5)")
    tr.add_argument("genome")
    which = tr.add_mutually_exclusive_group()
    which.add_argument("--session", type=int, metavar="K", help="evolved TN pair 1-12 (default 1)")
    which.add_argument("--tn", type=float, nargs=2, metavar=("A", "B"),
                       help="TN1 and TN2 initial gamma")
    tr.add_argument("--cut-lower", action="store_true",
                    help="zero the BN-lower weights; also compare with the intact trial")
    tr.add_argument("--cut-upper", action="store_true", help="zero the BN-upper weights")
    tr.add_argument("--zero-neuron", type=int, action="append", default=[], metavar="I",
                    help="zero every weight into and out of neuron I (0-based; repeatable)")
    tr.add_argument("--zero-weight", type=int, nargs=2, action="append", default=[],
                    metavar=("I", "J"), help="zero w_IJ, from neuron J into I (repeatable)")
    tr.add_argument("--noise", choices=NOISE_CHOICES, default="off",
                    help="sensor noise, sensor and motor noise, or none (default)")
    tr.add_argument("--seed", type=int, default=None, help="noise seed (with --noise; default 0)")
    tr.add_argument("--json", action="store_true", help="print one JSON object with the trace")
    tr.set_defaults(func=run_trace)

    rp = sub.add_parser("report", help="self-contained HTML report of all analyses and claims")
    rp.add_argument("genomes", nargs="+", metavar="GENOME")
    rp.add_argument("--out", required=True, help="HTML file to write")
    rp.add_argument("--grid", type=int, default=21, help="TN map cells per side (default 21)")
    rp.add_argument("--bn-grid", type=int, default=21, help="BN map cells per side (default 21)")
    rp.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    rp.add_argument("--json", action="store_true", help="also print the claims as JSON")
    rp.set_defaults(func=run_report)


def _grid_args(p) -> None:
    from engine.analysis import MAX_GRID
    p.add_argument("--grid", type=int, default=21,
                   help=f"cells per side, 1-{MAX_GRID} (default 21)")
    p.add_argument("--window", type=float, nargs=4, metavar=("X0", "X1", "Y0", "Y1"),
                   default=None, help="the plane's window (default -10 10 -10 10)")
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def load_genome_arg(path: str):
    """The genome file a command was given: the one way a command loads a genome.

    Args:
        path: the genome file's path, as typed on the command line.

    Returns:
        The ``engine.genome_file.Genome``.

    Raises:
        CommandError: the file cannot be read or is not a valid genome file; the message is
            the loader's reason.
    """
    from engine.genome_file import GenomeFileError, load_genome
    try:
        return load_genome(path)
    except GenomeFileError as e:
        raise CommandError(str(e)) from None


@contextmanager
def engine_errors():
    """Engine argument errors (ValueError subclasses with their own message) -> one line.

    Raises:
        CommandError: in place of an ``AnalysisError``, ``LesionError`` or other
            ``ValueError`` raised in the block (window, grid, cap, seed, threads, session or
            TN pair out of range), with its message.
    """
    from engine.analysis import AnalysisError
    from engine.trial import LesionError
    try:
        yield
    except (AnalysisError, LesionError) as e:
        raise CommandError(str(e)) from None
    except ValueError as e:  # threads, session or TN pair out of range
        raise CommandError(str(e)) from None


@contextmanager
def _progress(cells: int, quiet: bool, what: str):
    if quiet or cells < PROGRESS_MIN_CELLS:
        yield None
        return
    from tqdm import tqdm
    bar = tqdm(total=cells, unit="trial", desc=what, file=sys.stderr, leave=False)

    def update(done: int, total: int) -> None:
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        bar.close()


def _noise(args) -> dict:
    """The trial's noise switches and seed; a seed without noise is refused (CommandError):
    it would seed nothing, and the user would think the trial depends on it."""
    if args.seed is not None and args.noise == "off":
        raise UsageError("--seed goes with --noise sensor or --noise both: with noise off "
                         "every trial is the same and there is nothing to seed")
    return {"sensor_noise": args.noise in ("sensor", "both"), "motor_noise": args.noise == "both",
            "seed": 0 if args.seed is None else args.seed}


def _grid_cells(args) -> int:
    from engine.analysis import check_grid
    with engine_errors():
        return check_grid(args.grid) ** 2


def run_tn_map(args) -> int:
    """Print (or write as JSON) the TN initial-state map; the exit status."""
    from engine.analysis import DEFAULT_WINDOW, tn_map
    g = load_genome_arg(args.genome)
    cells = _grid_cells(args)
    noise = _noise(args)
    with engine_errors(), _progress(cells, args.quiet, "TN map") as cb:
        m = tn_map(g.params, args.grid, args.window or DEFAULT_WINDOW, g.conditions,
                   threads=args.threads, progress=cb, **noise)
    if args.json:
        print(json.dumps(m.to_dict()))
        return 0
    noisy = ("noise off" if args.noise == "off" else
             f"{'sensor' if args.noise == 'sensor' else 'sensor and motor'} noise, seed "
             f"{noise['seed']}")
    print(f"{args.genome}: TN map {m.grid}x{m.grid} over TN1 {m.window[0]:g}..{m.window[1]:g}, "
          f"TN2 {m.window[2]:g}..{m.window[3]:g}, {noisy} ({m.seconds:.2f} s)")
    if m.grid <= 61:
        n = g.conditions.n_goals  # one character a cell: goals past 9 are letters
        goals = (f"1-{n} goal" if n <= 9 else
                 f"1-9 and {goal_char(10)}-{goal_char(n)}: goals 1-{n}")
        print("rows: TN2 from high (top) to low; columns: TN1 low to high; "
              f"{goals}, x collision, . timeout")
        for row in m.outcome[::-1]:
            print("  " + "".join({-1: "x", 0: "."}.get(int(v)) or goal_char(int(v))
                                 for v in row))
    seqs = m.goal_sequences()
    counts = {gl: int((m.outcome == gl).sum()) for gl in m.goals_found}
    print(f"goals found: {len(m.goals_found)}: " + ", ".join(
        f"{gl} {seqs[gl]} ({counts[gl]} cells)" for gl in m.goals_found))
    print(f"collision {int((m.outcome == -1).sum())} cells, timeout {int((m.outcome == 0).sum())}")
    return 0


def run_bn_map(args) -> int:
    """Print (or write as JSON) the BN clamp map; the exit status."""
    from engine.analysis import BN_DEFAULT_WINDOW, bn_clamp_map
    g = load_genome_arg(args.genome)
    cells = _grid_cells(args)
    with engine_errors(), _progress(cells, args.quiet, "BN map") as cb:
        m = bn_clamp_map(g.params, args.grid, args.window or BN_DEFAULT_WINDOW, g.conditions,
                         threads=args.threads, progress=cb)
    if args.json:
        print(json.dumps(m.to_dict()))
        return 0
    print(f"{args.genome}: BN clamp map {m.grid}x{m.grid}, upper level cut, over BN1 "
          f"{m.window[0]:g}..{m.window[1]:g}, BN2 {m.window[2]:g}..{m.window[3]:g} "
          f"({m.seconds:.2f} s)")
    if m.grid <= 61:
        print("rows: BN2 from high (top) to low; columns: BN1 low to high; "
              "L P1, R P2, C collision, - neither")
        for row in m.labels()[::-1]:
            print("  " + "".join(row))
    c = m.counts()
    print(f"L {c['L']}, R {c['R']}, collision {c['C']}, neither {c['-']} cells")
    return 0


TRACE_ROWS = 20


def trace_rows(steps: int) -> list[int]:
    """The steps (0-based) ``trace`` prints: every ``steps // 20``-th from the first, at most
    20 of them, and the last step."""
    rows = list(range(0, steps, max(1, steps // TRACE_ROWS)))[:TRACE_ROWS]
    if steps and rows[-1] != steps - 1:
        rows.append(steps - 1)
    return rows


def run_trace(args) -> int:
    """Print (or write as JSON) one trial's trace; the exit status."""
    from engine.analysis import cut_lower_comparison, trace_trial
    from engine.trial import Lesion
    g = load_genome_arg(args.genome)
    p = g.params
    top = p.topology
    where = ({"tn0": tuple(args.tn)} if args.tn else
             {"session": 1 if args.session is None else args.session})
    with engine_errors():
        lesion = Lesion(cut_upper=args.cut_upper, cut_lower=args.cut_lower,
                        neurons=tuple(args.zero_neuron),
                        connections=tuple(tuple(c) for c in args.zero_weight))
        result = trace_trial(p, g.conditions, lesion=lesion, **where, **_noise(args))
        comparison = (cut_lower_comparison(p, g.conditions, cut_upper=args.cut_upper, **where,
                                           **_noise(args)) if args.cut_lower else None)
    labels = [top.neuron_label(i) for i in range(top.n_neurons)]
    if args.json:
        d = {"genome": args.genome, "network": p.kind, **{k: list(v) if isinstance(v, tuple)
                                                          else v for k, v in where.items()},
             "cut_lower": args.cut_lower, "cut_upper": args.cut_upper,
             "zero_neurons": args.zero_neuron, "zero_weights": args.zero_weight,
             "noise": args.noise,
             "neurons": labels, "tau": p.tau.tolist(), **result.to_dict()}
        if comparison is not None:
            d["comparison"] = comparison.to_dict(with_traces=False)
        print(json.dumps(d))
        return 0
    start = (f"session {where['session']}" if "session" in where
             else f"TN pair ({args.tn[0]:g}, {args.tn[1]:g})")
    cuts = [n for n, on in (("lower", args.cut_lower), ("upper", args.cut_upper)) if on]
    zeroed = [labels[i] if 0 <= i < len(labels) else str(i) for i in args.zero_neuron]
    zeroed += [f"w{i},{j}" for i, j in args.zero_weight]
    print(f"{args.genome}: {p.kind} network, {start}"
          + (f", {' and '.join(cuts)} level cut" if cuts else "")
          + (f", zeroed {', '.join(zeroed)}" if zeroed else "") + f", noise {args.noise}")
    print(f"outcome: {result.outcome_name}"
          + (f" {result.sequence}" if result.sequence else "") + f" after {result.steps} steps")
    for e in result.trace.events:
        detail = {"turn": lambda e: f"turn {e['side']} at junction {e['junction']}",
                  "goal": lambda e: f"goal {e['goal']}"}.get(e["kind"], lambda e: e["kind"])(e)
        print(f"  step {e['step']:5d}  {detail}")
    show = list(top.task) + list(top.bottleneck) + list(top.motor)
    print("\n  step  " + "  ".join(f"{labels[i]:>7}" for i in show) + "   (activity A)")
    for s in trace_rows(result.steps):
        print(f"  {s + 1:4d}  " + "  ".join(f"{result.trace.act[s, i]:7.3f}" for i in show))
    if comparison is not None:
        c = comparison
        if args.zero_neuron or args.zero_weight:
            print("\n(the comparison cuts the level(s) only, not the zeroed neurons / weights)")
        print(f"\ncut lower vs intact over the intact trial's {c.steps} steps:")
        for lab, r, d in zip(c.labels, c.corr_gamma, c.rms_act):
            print(f"  {lab:<4} correlation of gamma {r:+.3f}   RMS difference of A {d:.3f}")
        print(f"  mean correlation of gamma {c.mean_corr_gamma:.3f}, RMS difference of A "
              f"{c.rms_act_all:.3f}")
    return 0


def run_report(args) -> int:
    """Write the self-contained HTML report; the exit status."""
    from app.report import _jsonable, build_report, claims_json
    from engine.analysis import check_grid
    from engine.genome_file import atomic_write_text
    genomes = [load_genome_arg(path) for path in args.genomes]
    out = Path(args.out)
    if not out.parent.exists():
        raise CommandError(f"folder {out.parent} does not exist")
    if out.is_dir():  # said before the report is computed, not after
        raise CommandError(f"{out} is a folder: --out names the HTML file to write")
    with engine_errors():
        cells = check_grid(args.grid) ** 2
        check_grid(args.bn_grid)
        with _progress(cells * len(genomes), False, "report") as cb:
            base = [-cells]

            def progress(k: int, total: int) -> None:  # one TN map per genome, in order
                if k == 0:
                    base[0] += cells
                if cb:
                    cb(base[0] + k, cells * len(genomes))

            rep = build_report(genomes, tn_grid=args.grid, bn_grid=args.bn_grid,
                               threads=args.threads, progress=progress)
    try:
        atomic_write_text(out, rep.html)
    except OSError as e:
        raise CommandError(f"cannot write {out}: {e}") from None
    if args.json:
        print(json.dumps(claims_json(rep), default=_jsonable))
        return 0
    print(f"wrote {out} ({len(rep.html) / 1e6:.1f} MB, {rep.seconds:.1f} s)")
    for name, cl in rep.claims.items():
        print(f"\n{name or 'across genomes'}:")
        for c in cl:
            word = {True: "holds", False: "DOES NOT HOLD", None: "not testable"}[c.holds]
            print(f"  [{word}] {c.section}: {c.key}: {c.measured}")
    return 0
