"""The kinds of job the worker runs, in one registry: each kind's job type, how it runs and
what becomes of it when the worker dies.

- ``tn_map`` (``TnMapJob``): ``engine.analysis.tn_map`` (paper Fig. 6) of the genome sent with
  the job, and its figure (``app.figures.tn_map_figure``, the evolved TN pairs marked);
- ``bn_map`` (``BnMapJob``): ``engine.analysis.bn_clamp_map`` (Fig. 4) and its figure;
- ``tn_dimension`` (``TnDimensionJob``): ``engine.tn_dimension.tn_dimension`` of the genome's
  TN map over a window (MODEL.md section 11), with its figure
  (``app.figures.tn_dimension_figure``); its progress counts points, ``max_points`` per level;
- ``batch`` (``BatchJob``): the genome re-evaluated ``repeats`` times with fresh noise, 12
  sessions x 2 trials each (``engine.evaluate.evaluate_population`` with the re-evaluation seed
  stream), the model's measure of a genome's goals (MODEL.md section 5);
- ``repeat`` (``RepeatJob``): one trial setup of the lab (``engine.live.TrialSetup``, its cuts
  and clamps included) run once per given noise seed, each exactly as the lab would run it, and
  what each reached (the page's *repeat x N*);
- ``evolve`` (``EvolveJob``): an ``engine.evolution.EvolutionRun`` in its run folder, one
  generation at a time. It runs in the background: between two generations the worker runs any
  other job that waits, so its cores never run two jobs at once. The run checkpoints after
  every generation, so a cancelled run, or one whose worker died, resumes from there
  bit-identical; ``engine.evolution.RunLock`` keeps two processes from evolving one run.

A one-shot kind has ``run(job, threads, progress) -> result`` (``progress(done, total)`` may
raise to abort it); a background kind has ``begin(job_id, job, threads)`` giving a
``Background`` task that the worker steps. The runners import the engine and plotly when they
run (in the worker process), not when this module is imported.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Callable

from app.worker.protocol import EvolutionState, Generation, JobReply, Progress, Result

# --- the jobs ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class TnMapJob:
    """A TN initial-state map of ``genome`` (a genome file's JSON)."""

    genome: dict
    genome_name: str
    grid: int
    window: tuple
    sensor_noise: bool = False
    motor_noise: bool = False
    seed: int = 0


@dataclass(frozen=True)
class BnMapJob(TnMapJob):
    """A BN clamp map; ``session``'s TN pair starts the (cut) upper level."""

    session: int = 1


@dataclass(frozen=True)
class TnDimensionJob:
    """The uncertainty exponent of ``genome``'s TN map over ``window``: at most
    ``max_points`` points per level, ``levels`` values of eps, points drawn with ``seed``."""

    genome: dict
    genome_name: str
    window: tuple
    max_points: int
    levels: int
    seed: int = 0


@dataclass(frozen=True)
class BatchJob:
    """``repeats`` evaluations of ``genome`` with fresh noise."""

    genome: dict
    genome_name: str
    repeats: int
    seed: int = 0
    sensor_noise: bool = True
    motor_noise: bool = True


@dataclass(frozen=True)
class RepeatJob:
    """One trial of ``setup`` (``TrialSetup.to_dict``) of ``genome`` per seed of ``seeds``."""

    genome: dict
    genome_name: str
    setup: dict
    seeds: tuple


@dataclass(frozen=True)
class EvolveJob:
    """An evolution run in ``run_dir`` with ``config`` (``RunConfig.to_dict``)."""

    run_dir: str
    config: dict
    resume: bool = False


# --- running them ------------------------------------------------------------------------------

def _genome(job):
    from engine.genome_file import genome_from_dict

    return genome_from_dict(job.genome, where=job.genome_name or "genome")


def _figure(fig) -> dict:
    """A plotly figure as plain JSON data (built here, so the server only forwards it)."""
    return json.loads(fig.to_json())


def run_tn_map(job: TnMapJob, threads: int, progress) -> dict:
    """The map and its figure."""
    from app.figures import tn_map_figure
    from engine.analysis import tn_map
    from engine.maze import build_maze

    g = _genome(job)
    m = tn_map(g.params, job.grid, job.window, g.conditions, sensor_noise=job.sensor_noise,
               motor_noise=job.motor_noise, seed=job.seed, threads=threads, progress=progress)
    fig = tn_map_figure(m, points=g.params.tn0, n_goals=build_maze(g.conditions).n_goals)
    return {"map": m.to_dict(), "figure": _figure(fig)}


def run_bn_map(job: BnMapJob, threads: int, progress) -> dict:
    """The map and its figure, with the BN paths of the goal-reaching sessions over it."""
    from app.figures import bn_map_figure, session_bn_paths
    from engine.analysis import bn_clamp_map

    g = _genome(job)
    m = bn_clamp_map(g.params, job.grid, job.window, g.conditions, session=job.session,
                     sensor_noise=job.sensor_noise, motor_noise=job.motor_noise, seed=job.seed,
                     threads=threads, progress=progress)
    paths = session_bn_paths(g.params, g.conditions)
    return {"map": m.to_dict(), "figure": _figure(bn_map_figure(m, paths))}


def run_tn_dimension(job: TnDimensionJob, threads: int, progress) -> dict:
    """``engine.tn_dimension.tn_dimension``'s result (``TnDimension.to_dict``: alpha, its
    error, the boundary dimension, and per level eps, points, uncertain points, f and its
    error) with ``n_levels``, the CLI's default cap (``cli_max_points``) and the figure.

    Progress counts points: a level adds up to ``max_points`` (all of them once it is done,
    whether it stopped at the cap or at its target of uncertain points), ``levels`` x
    ``max_points`` in all; a cancel is heard after every growth step and every chunk of trials.
    """
    from app.figures import tn_dimension_figure
    from engine.tn_dimension import DEFAULT_MAX_POINTS, TARGET_UNCERTAIN, tn_dimension

    g = _genome(job)
    cap, total = job.max_points, job.levels * job.max_points
    done = [0]

    def level(k: int, n_levels: int, n_points: int, n_uncertain: int) -> None:
        finished = n_uncertain >= TARGET_UNCERTAIN or n_points >= cap
        done[0] = (k + 1) * cap if finished else k * cap + n_points
        progress(done[0], total)

    progress(0, total)
    d = tn_dimension(g.params, g.conditions, job.window, max_points=cap, seed=job.seed,
                     n_levels=job.levels, threads=threads, progress=level,
                     trial_progress=lambda _done, _total: progress(done[0], total))
    return {**d.to_dict(), "n_levels": job.levels, "cli_max_points": DEFAULT_MAX_POINTS,
            "figure": _figure(tn_dimension_figure(d.exponent))}


def run_batch(job: BatchJob, threads: int, progress) -> dict:
    """Each repeat's goals and fitness, and the goals' mean, min and max."""
    import numpy as np

    from engine.evaluate import evaluate_population
    from engine.seeds import TAG_REEVALUATION

    g = _genome(job)
    rows = []
    progress(0, job.repeats)
    for r in range(job.repeats):
        ev = evaluate_population(g.network, g.bits[None, :], g.conditions, run_seed=job.seed,
                                 generation=r, sensor_noise=job.sensor_noise,
                                 motor_noise=job.motor_noise, threads=threads,
                                 seed_tag=TAG_REEVALUATION)
        rows.append({"repeat": r, "goals_reached": int(ev.goals_reached[0]),
                     "fitness": float(ev.fitness[0]), "f_oa": float(ev.f_oa[0]),
                     "f_goal": float(ev.f_goal[0]), "trial_goals": ev.trial_goals[0].tolist()})
        progress(r + 1, job.repeats)
    goals = np.array([row["goals_reached"] for row in rows], dtype=float)
    return {"repeats": rows, "mean_goals_reached": float(goals.mean()),
            "min_goals_reached": int(goals.min()), "max_goals_reached": int(goals.max()),
            "sensor_noise": job.sensor_noise, "motor_noise": job.motor_noise, "seed": job.seed}


def run_repeat(job: RepeatJob, threads: int, progress) -> dict:
    """Each seed's outcome (as the lab's trial result), and how many reached a goal."""
    from app.figures import repeat_summary
    from engine.constants import MAX_STEPS
    from engine.live import ScheduledTrial, TrialSetup

    g = _genome(job)
    params = g.params
    base = TrialSetup(**job.setup)
    rows = []
    progress(0, len(job.seeds))
    for k, seed in enumerate(job.seeds):
        t = ScheduledTrial(params, g.conditions, replace(base, seed=int(seed)))
        t.advance_to(MAX_STEPS)
        r = t.result().to_dict(with_trace=False)
        rows.append({"seed": int(seed), **{key: r[key] for key in (
            "outcome", "outcome_name", "goal", "sequence", "steps", "p_first")}})
        progress(k + 1, len(job.seeds))
    return {"repeats": rows, "setup": job.setup, **repeat_summary(rows)}


class Background:
    """A job the worker advances a step at a time between other jobs."""

    job_id: int

    def opening(self) -> list[JobReply]:
        """The replies right after it started."""
        return []

    def step(self) -> list[JobReply]:
        """One step; its replies (a ``Result`` when it is done)."""
        raise NotImplementedError

    @property
    def done(self) -> bool:
        """Whether it has nothing left to do."""
        raise NotImplementedError

    def close(self) -> None:
        """Release what it holds (called once, however it ends)."""


class RunWriteFailed(ValueError):
    """An evolution that could not write its files; the message says what stayed."""

    @classmethod
    def of(cls, e: OSError, run) -> "RunWriteFailed":
        """The error for ``run`` (an ``EvolutionRun``) whose write raised ``e``."""
        from engine.evolution import RunError, read_history

        try:
            kept = f"{len(read_history(run.dir))} of {run.config.generations} generations"
        except RunError:  # spoilt since it was written: said so
            kept = "unreadable now"
        return cls(f"could not write the run's files in {run.dir} "
                   f"({e.strerror or e}); the run stopped. Its last good checkpoint "
                   f"({kept}) is kept: resume it once the folder can be written again")


class Evolving(Background):
    """The evolution a worker process is running: its run and the run folder's lock."""

    def __init__(self, job_id: int, job: EvolveJob, threads: int):
        from engine.evolution import EvolutionRun, RunConfig, RunLock

        self.job_id = job_id
        self._lock = RunLock(job.run_dir)
        try:
            self.run = EvolutionRun(RunConfig.from_dict(job.config), job.run_dir,
                                    resume=job.resume, threads=threads)
        except BaseException:
            self.close()
            raise
        self._done = False

    def opening(self) -> list[JobReply]:
        """Where the checkpoint stands (a resume starts from its history)."""
        er = self.run
        return [EvolutionState(self.job_id, er.generation, er.config.generations,
                               tuple(er.history))]

    def step(self) -> list[JobReply]:
        """One generation (and the champion after the last). A write that fails (a full or
        read-only disk) ends the run with ``RunWriteFailed``: the run folder keeps its last
        good checkpoint (every write is atomic), and a resume continues from there."""
        er, out = self.run, []
        try:
            if not er.finished:
                rep = er.step()
                out += [Generation(self.job_id, rep.to_dict()),
                        Progress(self.job_id, er.generation, er.config.generations)]
            if er.finished:
                out.append(Result(self.job_id, {"result": er.finish(),
                                                "history": list(er.history)}))
                self._done = True
        except OSError as e:
            raise RunWriteFailed.of(e, er) from None
        return out

    @property
    def done(self) -> bool:
        """Whether the champion is written."""
        return self._done

    def close(self) -> None:
        """Release the run folder's lock (the checkpoint on disk is where a resume starts)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None


# --- the registry ------------------------------------------------------------------------------

@dataclass(frozen=True)
class JobKind:
    """One kind of job: its name (``job["kind"]``), job type, title, and how it runs."""

    name: str
    job_type: type
    title: str
    run: Callable | None = None  # one-shot: (job, threads, progress) -> result
    begin: Callable | None = None  # background: (job_id, job, threads) -> Background
    # what a job whose worker died becomes: None, it fails (re-running a job that may have
    # killed the worker could kill the next one too); else the job to send to the next worker
    after_death: Callable | None = None

    @property
    def background(self) -> bool:
        """Whether it runs a step at a time between other jobs (one such job at a time)."""
        return self.begin is not None


JOB_KINDS: dict[str, JobKind] = {k.name: k for k in (
    JobKind("tn_map", TnMapJob, "TN map", run=run_tn_map),
    JobKind("bn_map", BnMapJob, "BN map", run=run_bn_map),
    JobKind("tn_dimension", TnDimensionJob, "TN-map dimension", run=run_tn_dimension),
    JobKind("batch", BatchJob, "batch", run=run_batch),
    JobKind("repeat", RepeatJob, "repeats", run=run_repeat),
    JobKind("evolve", EvolveJob, "evolution", begin=Evolving,
            after_death=lambda job: replace(job, resume=True)),
)}


def kind_of(job) -> JobKind:
    """The kind of a job (by its exact type), or ``ValueError``."""
    for kind in JOB_KINDS.values():
        if type(job) is kind.job_type:
            return kind
    raise ValueError(f"not a job of any kind: {type(job).__name__}")
