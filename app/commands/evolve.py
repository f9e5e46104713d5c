"""``ctrnn-lab evolve``: one resumable evolutionary run with a progress bar."""

from __future__ import annotations

import sys

from app.commands import CommandError


def add_condition_args(p) -> None:
    """Add ``--set NAME=VALUE`` (repeatable); its help lists every condition from the table."""
    from engine.conditions import help_text

    p.add_argument("--set", dest="assignments", action="append", default=[],
                   metavar="NAME=VALUE",
                   help="a condition other than its default (repeatable), e.g. --set slip=0.1 "
                        "--set dt_ms=64. Conditions (default, allowed, unit; MODEL.md section "
                        "8): " + help_text().replace("%", "%%"))


def parse_conditions(assignments):
    """``["slip=0.1", ...]`` -> Conditions, or a CommandError saying what is allowed."""
    from engine.conditions import ConditionError, Conditions
    try:
        return Conditions().with_overrides(assignments)
    except ConditionError as e:
        raise CommandError(str(e)) from None


def _int_at_least(lowest: int):
    def parse(text: str) -> int:
        import argparse
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if v < lowest:
            raise argparse.ArgumentTypeError(f"must be at least {lowest}, got {v}")
        return v
    return parse


positive_int = _int_at_least(1)
non_negative_int = _int_at_least(0)


def register(sub) -> None:
    """Add the ``evolve`` sub-command."""
    from engine.network import NETWORK_KINDS

    p = sub.add_parser("evolve", help="evolve a controller with the paper's GA (resumable)")
    p.add_argument("--net", required=True, choices=list(NETWORK_KINDS))
    p.add_argument("--generations", type=positive_int, default=200,
                   help="generations to evolve (default 200, the paper's)")
    p.add_argument("--seed", type=non_negative_int, default=1,
                   help="the run's seed: the same seed evolves the same champion (default 1)")
    p.add_argument("--out", required=True, help="run folder (config, checkpoint, history, "
                                                "best genomes, champion)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="numba threads (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_condition_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Evolve (or resume) one run with a progress bar; the exit status."""
    from pathlib import Path

    from tqdm import tqdm

    from engine.evolution import EvolutionRun, RunConfig, RunError
    from engine.trial import resolve_threads

    cond = parse_conditions(args.assignments)
    out = Path(args.out)
    if args.resume and not ((out / "config.json").exists() or (out / "checkpoint.json").exists()):
        raise CommandError(f"--resume: {out} holds no run to resume (no config.json or "
                           "checkpoint.json); leave out --resume to start one there")
    try:
        resolve_threads(args.threads)  # before the run folder is written
        config = RunConfig(args.net, args.generations, args.seed, cond)
        er = EvolutionRun(config, args.out, resume=args.resume, threads=args.threads)
    except (RunError, ValueError) as e:
        raise CommandError(str(e)) from None
    bar = tqdm(total=config.generations, initial=er.generation, desc=f"{args.net} seed {args.seed}",
               unit="gen", file=sys.stderr, disable=args.quiet, dynamic_ncols=True)

    def progress(rep):
        bar.set_postfix_str(f"best F {rep.best_fitness:.2f} goals {rep.best_goals} "
                            f"(pop max {rep.max_goals}) motor noise "
                            f"{'on' if rep.motor_noise else 'off'} {rep.seconds:.2f} s/gen")
        bar.update(1)

    try:
        result = er.run(progress)
    finally:
        bar.close()
    print(f"champion: {er.dir / 'champion.json'}: re-evaluated {len(result['goals_reevaluated'])} "
          f"times, mean goals {result['goals_reevaluated_mean']:.1f} "
          f"(last generation {result['goals_last_generation']}, last-10 mean "
          f"{result['goals_last10_mean']:.1f})")
    return 0
