"""The pre-registered studies, in the order they run: one list, fixed before any result.

Every study the project has committed to (MODEL.md sections 9-11) is a ``PlannedStudy``: its
folder under the studies root, its network kinds, its conditions, runs and generations, and the
question it answers. Two analyses close it: the TN-map boundary dimension of the
champions of the default and the 16-goal studies (``analysis``). The list does not change with
outcomes: the screen's two confirmatory
studies are named by the screen's own rule (``engine.screen``) once the screen is complete,
and until then they wait. ``plan_status`` says how far each study is (finished runs per kind,
checkpointed runs); ``ctrnn-lab plan --run`` resumes them in order, bit-identically, so a
session that stops mid-run loses at most the generations since the last checkpoint.

A study that gains a kind (``full11`` and ``masked`` on the default study, the three-level
networks on the 16-goal maze) lists only the kinds it adds and shares its folder and seeds with
the study it extends, so every comparison is paired by seed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from .conditions import Conditions
from .experiment import run_name
from .screen import (
    ALWAYS_CONFIRMED,
    N_CONFIRM_BY_DIFFERENCE,
    READINGS,
    SCREEN_GENERATIONS,
    SCREEN_RUNS,
    reading_label,
)

STUDY_RUNS = 20
STUDY_GENERATIONS = 200


@dataclass(frozen=True)
class PlannedStudy:
    """One pre-registered study: where it lives, what it evolves and why.

    ``folder`` is relative to the studies root (``genomes/replication`` in a checkout) or, for
    the screen, to the screen root; ``overrides`` are ``--set`` assignments; ``screen_pick``
    (1 or 2) marks a confirmatory study whose reading the screen's rule names.
    """

    key: str
    issue: str
    question: str
    kinds: tuple[str, ...] = ("bottleneck", "full")
    overrides: tuple[str, ...] = ()
    runs: int = STUDY_RUNS
    generations: int = STUDY_GENERATIONS
    screen_pick: int = 0
    is_screen: bool = False
    #: "tn-dimension": not runs but the TN-map boundary dimension of every champion of
    #: ``kinds`` in the study folder of ``overrides`` (``engine.study_dimension``), once
    #: that study's runs of those kinds have all finished
    analysis: str = ""

    def conditions(self, overrides: tuple[str, ...] | None = None) -> Conditions:
        """The study's conditions (``overrides`` in place of its own, for a screen pick)."""
        return Conditions().with_overrides(list(self.overrides if overrides is None
                                                else overrides))


PLAN: tuple[PlannedStudy, ...] = (
    PlannedStudy("full11", "9.4", "the paper's third network, 11 neurons fully connected, "
                 "under the defaults (paired with the default study's seeds)",
                 kinds=("full11",)),
    PlannedStudy("screen", "9.5", "every pre-registered reading, 8 pairs x 100 generations, "
                 "Holm-corrected", runs=SCREEN_RUNS, generations=SCREEN_GENERATIONS,
                 is_screen=True),
    PlannedStudy("depth=4", "9.5", "the 16-goal maze, studied in full whatever the screen "
                 "shows", overrides=("depth=4",)),
    PlannedStudy("screen pick 1", "9.5", "the reading with the largest bottleneck-minus-full "
                 "difference in the screen (defaults and depth=4 aside)", screen_pick=1),
    PlannedStudy("screen pick 2", "9.5", "the reading with the second largest difference",
                 screen_pick=2),
    PlannedStudy("masked", "10.1", "does a bottleneck emerge without a cost for connections "
                 "(paired with the default study's bottleneck and full)",
                 kinds=("masked",)),
    PlannedStudy("masked, cost 0.1", "10.1", "does it emerge with a cost of 0.1 per "
                 "connection (the fixed kinds' cost is a constant: selection ranks, so their "
                 "runs would equal the default study's and are not run again)",
                 kinds=("masked",), overrides=("connection_cost=0.1",)),
    PlannedStudy("modularly varying goals", "10.2", "goal_schedule=mvg:20: adaptation speed "
                 "after each switch, and goals", kinds=("bottleneck", "full", "masked"),
                 overrides=("goal_schedule=mvg:20",)),
    PlannedStudy("three levels", "10.3", "three-level vs the two-level bottleneck15 and "
                 "full11 on the 16-goal maze (with that study's bottleneck and full)",
                 kinds=("three-level", "bottleneck15", "full11"),
                 overrides=("depth=4",)),
    PlannedStudy("TN dimension, 8 goals", "10.4", "the TN map's boundary dimension of every "
                 "bottleneck and full champion of the default study, over the whole range and "
                 "at fine scales", analysis="tn-dimension"),
    PlannedStudy("TN dimension, 16 goals", "10.4", "the same for the 16-goal maze's "
                 "bottleneck, full and three-level champions: do longer sequences make the "
                 "map rougher", kinds=("bottleneck", "full", "three-level"),
                 overrides=("depth=4",), analysis="tn-dimension"),
)


def screen_choice(screen_root: Path) -> dict:
    """The screen's table (``screen.json``) as the plan reads it: complete, and its picks."""
    f = Path(screen_root) / "screen.json"
    try:
        table = json.loads(f.read_text())
    except (OSError, json.JSONDecodeError):
        return {"complete": False, "picks": []}
    picks = [c for c in table.get("confirm", []) if c not in ALWAYS_CONFIRMED]
    return {"complete": bool(table.get("complete")), "picks": picks[:N_CONFIRM_BY_DIFFERENCE]}


def pick_overrides(label: str) -> tuple[str, ...]:
    """The ``--set`` assignments of the screen reading labelled ``label``."""
    for reading in READINGS:
        if reading_label(reading) == label:
            return tuple(reading)
    raise ValueError(f"{label!r} is not a reading of the screen")


def resolve(study: PlannedStudy, screen_root: Path) -> tuple[str | None, tuple[str, ...] | None]:
    """(folder label, overrides) of a study; (None, None) while a screen pick waits."""
    if study.screen_pick:
        choice = screen_choice(screen_root)
        if not choice["complete"] or len(choice["picks"]) < study.screen_pick:
            return None, None
        label = choice["picks"][study.screen_pick - 1]
        return label, pick_overrides(label)
    return study.conditions().label(), study.overrides


def _history(run_dir: Path) -> list[float]:
    """The generation seconds of a run's history (empty when it has none or it is torn)."""
    try:
        return [float(json.loads(line)["seconds"])
                for line in (run_dir / "history.jsonl").read_text().splitlines() if line]
    except (OSError, ValueError, KeyError, TypeError):
        return []


#: A kind's rate in a folder counts once this many generations of it are measured there.
MIN_MEASURED_GENERATIONS = 10
#: A generation that took more than this many times its run's median was not all work: the
#: process was stopped meanwhile (a paused study, a suspended machine); its wall time is left
#: out of the run's rate.
STOPPED_FACTOR = 10.0


def _median(values: list[float]) -> float:
    v = sorted(values)
    m = len(v)
    return v[m // 2] if m % 2 else 0.5 * (v[m // 2 - 1] + v[m // 2])


def _run_rate(secs: list[float]) -> float:
    """A run's mean seconds per generation, leaving out generations over ``STOPPED_FACTOR``
    times its median (the wall time of a stopped process, not the work)."""
    cap = STOPPED_FACTOR * _median(secs)
    kept = [s for s in secs if s <= cap]
    return sum(kept) / len(kept)


def _rate(folder: Path, kind: str) -> float | None:
    """Median seconds per generation of ``kind``'s runs in ``folder`` (each run's own mean,
    ``_run_rate``, single-threaded; the median tempers runs that shared a core), None when
    too few."""
    per_run = []
    for run_dir in sorted(folder.glob(f"{kind}-[0-9]*")):
        secs = _history(run_dir)
        if len(secs) >= MIN_MEASURED_GENERATIONS:
            per_run.append(_run_rate(secs))
    return _median(per_run) if per_run else None


def _left(folder: Path, kinds, runs: int, generations: int, reference: Path,
          screened: Path | None = None) -> dict:
    """What is left of a study's runs: generations per kind, and CPU-seconds at the rate
    measured in ``folder`` for that kind, else in ``screened`` (the screen's reading of the
    same conditions: the same seconds per generation, measured on a nearer day), else at the
    ``reference`` (default) study's rate for it, else its bottleneck rate;
    ``estimated_from`` says which ("here", "screen" or "default", the least direct used)."""
    seconds, sources, gens_left = 0.0, set(), 0
    for kind in kinds:
        left = 0
        for s in range(1, runs + 1):
            run_dir = folder / run_name(kind, s)
            if not (run_dir / "champion.json").exists():
                left += max(0, generations - len(_history(run_dir)))
        if not left:
            continue
        gens_left += left
        rate, source = _rate(folder, kind), "here"
        if rate is None and screened is not None:
            rate, source = _rate(screened, kind), "screen"
        if rate is None:
            rate, source = _rate(reference, kind), "default"
        if rate is None:
            rate, source = _rate(reference, "bottleneck"), "default"
        if rate is None:
            return {"generations_left": None, "cpu_seconds_left": None, "estimated_from": None}
        seconds += left * rate
        sources.add(source)
    least = next((x for x in ("default", "screen") if x in sources), "here")
    return {"generations_left": gens_left, "cpu_seconds_left": round(seconds, 1),
            "estimated_from": least}


def _runs_state(folder: Path, kinds, runs: int) -> dict:
    out = {}
    for kind in kinds:
        dirs = [folder / run_name(kind, s) for s in range(1, runs + 1)]
        done = sum((d / "champion.json").exists() for d in dirs)
        started = sum((d / "checkpoint.json").exists() and not (d / "champion.json").exists()
                      for d in dirs)
        out[kind] = {"finished": done, "in_progress": started, "planned": runs}
    return out


def runs_finished(folder: Path, kinds, runs: int) -> bool:
    """True when every planned run of ``kinds`` in ``folder`` has its champion."""
    return all(k["finished"] == k["planned"] for k in _runs_state(folder, kinds, runs).values())


def plan_status(studies_root: str | Path, screen_root: str | Path) -> list[dict]:
    """Every planned study with its folder and how far it is, in the plan's order."""
    studies_root, screen_root = Path(studies_root), Path(screen_root)
    reference = studies_root / Conditions().label()
    rows = []
    for study in PLAN:
        row = {"key": study.key, "issue": study.issue, "question": study.question,
               "kinds": list(study.kinds), "runs": study.runs,
               "generations": study.generations}
        if study.analysis:
            rows.append(_analysis_row(study, row, studies_root))
            continue
        if study.is_screen:
            per = {}
            for reading in READINGS:
                label = reading_label(reading)
                per[label] = _runs_state(screen_root / label, study.kinds, study.runs)
            row["folder"] = str(screen_root)
            row["readings"] = per
            lefts = [_left(screen_root / reading_label(r), study.kinds, study.runs,
                           study.generations, reference) for r in READINGS]
            row["left"] = {
                "generations_left": sum(x["generations_left"] or 0 for x in lefts),
                "cpu_seconds_left": None if any(x["cpu_seconds_left"] is None for x in lefts)
                else round(sum(x["cpu_seconds_left"] for x in lefts), 1),
                "estimated_from": "default" if any(x["estimated_from"] == "default"
                                                   for x in lefts) else "here"}
            finished = sum(k["finished"] for r in per.values() for k in r.values())
            planned = sum(k["planned"] for r in per.values() for k in r.values())
        else:
            label, _ = resolve(study, screen_root)
            if label is None:
                row.update(folder=None, state="waits for the screen", finished=0,
                           planned=len(study.kinds) * study.runs)
                # not yet named: estimated at the default study's rate, from scratch
                row["left"] = _left(screen_root / "-", study.kinds, study.runs,
                                    study.generations, reference)
                rows.append(row)
                continue
            row["folder"] = str(studies_root / label)
            screened = screen_root / label
            row["left"] = _left(studies_root / label, study.kinds, study.runs,
                                study.generations, reference,
                                screened if screened.is_dir() else None)
            row["kinds_state"] = _runs_state(studies_root / label, study.kinds, study.runs)
            finished = sum(k["finished"] for k in row["kinds_state"].values())
            planned = sum(k["planned"] for k in row["kinds_state"].values())
            row["under_way"] = sum(k["in_progress"] for k in row["kinds_state"].values())
        if study.is_screen:
            row["under_way"] = sum(k["in_progress"] for r in per.values() for k in r.values())
        # a run with a checkpoint and no champion yet is under way: its study has started
        row.update(finished=finished, planned=planned,
                   state="done" if finished == planned else
                   "not started" if finished == 0 and not row["under_way"] else "in progress")
        rows.append(row)
    return rows


def _estimate_cpu_seconds(per_genome: dict) -> list[float]:
    """The CPU seconds of the estimates made so far, sorted: their own ``cpu_seconds`` where
    they kept it. Only where none did, an estimate's wall seconds times the threads it ran on
    (1 for estimates cached before the threads were kept): an upper bound, for wall time
    grows with whatever else shares the cores (a low-priority estimate beside two studies
    took 4-8x its CPU time)."""
    done = [x for rows in per_genome.values() for x in rows.values() if isinstance(x, dict)]
    cpu = sorted(float(x["cpu_seconds"]) for x in done if x.get("cpu_seconds") is not None)
    if cpu:
        return cpu
    return sorted(float(x["seconds"]) * int(x.get("threads", 1)) for x in done
                  if "seconds" in x)


def _analysis_seconds_left(study: PlannedStudy, r: dict) -> float | None:
    """CPU seconds left for a planned analysis: each network's champions not yet estimated at
    the median CPU seconds of that network's estimates so far (``_estimate_cpu_seconds``), or
    of all the study's estimates for a network not yet begun. Networks may differ: the first
    three-level champion of the 16-goal maze took 2.6 times the full ones' median CPU seconds
    (the median of all 20, 1.2 times). None before any estimate."""
    overall = _estimate_cpu_seconds(r["per_genome"])
    if not overall:
        return None
    total = 0.0
    for kind in study.kinds:
        seconds = _estimate_cpu_seconds({kind: r["per_genome"].get(kind, {})}) or overall
        done = r["kinds"].get(kind, {}).get("estimated", 0)
        total += max(study.runs - done, 0) * seconds[len(seconds) // 2]
    return round(total, 1)


def _analysis_row(study: PlannedStudy, row: dict, studies_root: Path) -> dict:
    """The status of a planned analysis: champions estimated of those planned, and the time
    left (``_analysis_seconds_left``)."""
    from .genome_file import GenomeFileError
    from .study_dimension import study_tn_dimension

    folder = studies_root / study.conditions().label()
    planned = len(study.kinds) * study.runs
    try:
        r = study_tn_dimension(folder, kinds=list(study.kinds), estimate=False)
    except (GenomeFileError, OSError) as e:  # the status reads; it never stops on one file
        row.update(analysis=study.analysis, folder=str(folder), finished=0, planned=planned,
                   left={"cpu_seconds_left": None, "estimated_from": "here"},
                   state=f"a champion is unreadable: {e}")
        return row
    estimated = sum(k["estimated"] for k in r["kinds"].values())
    left = _analysis_seconds_left(study, r)
    waits = not runs_finished(folder, study.kinds, study.runs)
    row.update(analysis=study.analysis, folder=str(folder), finished=estimated,
               planned=planned,
               left={"cpu_seconds_left": 0.0 if estimated == planned else left,
                     "estimated_from": "here"},
               state="done" if estimated == planned else
               "waits for its study" if waits and not estimated else
               "not started" if not estimated else "in progress")
    return row


def _hours(left: dict) -> str:
    secs = left.get("cpu_seconds_left")
    if secs is None:
        return "?"
    if not secs:
        return "0"
    mark = {"default": "*", "screen": "+"}.get(left["estimated_from"], "")
    return f"{secs / 3600:.1f}{mark}"


def plan_markdown(rows: list[dict], cores: int | None = None) -> str:
    """The plan as one markdown table: study, issue, kinds, runs finished, state, and the
    CPU-hours left at the measured rates, with their total and its wall time on ``cores``
    (default: this machine's)."""
    lines = ["| # | study | issue | kinds | runs x gens | finished | state | CPU-h left | "
             "folder |", "|---|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(rows, 1):
        size = (f"{r['runs']} champions per kind" if r.get("analysis")
                else f"{r['runs']} x {r['generations']}")
        lines.append(f"| {i} | {r['key']} | {r['issue']} | {', '.join(r['kinds'])} | "
                     f"{size} | {r['finished']}/{r['planned']}"
                     f"{f' ({u} under way)' if (u := r.get('under_way')) else ''} | "
                     f"{r['state']} | {_hours(r.get('left', {}))} | "
                     f"{r['folder'] or '(named by the screen)'} |")
    known = [r["left"]["cpu_seconds_left"] for r in rows
             if r.get("left", {}).get("cpu_seconds_left") is not None]
    cores = cores or os.cpu_count() or 1
    if not known:  # (a sum of nothing would read as "about 0.0": done, which it is not)
        return "\n".join(lines + ["", f"CPU-hours left: unknown: none of the {len(rows)} "
                                   "studies has a rate to go by yet (each is measured in a "
                                   "study's folder as its runs run)."]) + "\n"
    lines += ["", f"CPU-hours left: about {sum(known) / 3600:.1f}, or about "
              f"{sum(known) / 3600 / cores:.1f} hours on this machine's {cores} cores "
              f"(one single-threaded run per core; {len(rows) - len(known)} "
              "studies without a rate to go by left out): at the seconds per generation measured "
              "in each folder when its runs ran (the median over runs, leaving out the wall time "
              "of a generation during which the process was stopped); + at the screen's, for a "
              "study whose conditions the screen has run (the same seconds per generation); and "
              "* at the default study's, for work not yet measured (the 16-goal maze and "
              "network sub-steps run slower); an analysis at the median CPU seconds of each "
              "network's estimates so far, or all its networks' for one not yet begun (their "
              "wall time times their threads where none kept its CPU "
              "time: an upper bound when other work shared the cores). An estimate: a "
              "machine's speed varies with the day "
              "and its load (this one ran the defaults at 0.66 s per generation in one study "
              "and 7.7-8.9 s in the screen, the median of its runs' means)."]
    return "\n".join(lines) + "\n"
