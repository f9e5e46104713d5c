"""The lab's state: one lock-protected object that every request and the replay loop share.

``Lab`` holds the loaded genome, the controls (speed, noise, seed, TN sliders), the current
trial (an ``engine.live.ScheduledTrial`` with its ``Pacer``), the finished trials and the maps
(``MapCache``). Every method takes the lock, so several browser tabs (or scripts) can drive the
same lab without corrupting it; the browser only reads and asks, it never holds the only copy
of anything.

The running trial owns its levels: a cut or clamp asked for while it runs goes to the trial
(``change_levels`` / ``change_clamp``) and is recorded there, and what the lab shows of the
trial's levels is read from the trial. The lab keeps one more set of levels, the *standing*
ones: what the level controls were last set to (``set_lesion`` / ``set_clamp``), the levels a
trial starts with when it is not given its own. A trial given its own levels (a BN-map cell:
clamped, upper level cut; a TN-map cell: intact) has them for itself only: the next trial
started without levels runs with the standing ones again.

Noise: a trial started without a seed draws a fresh one (``fresh_seed``), unless a seed was
set for the next trial (``update_controls(seed=...)``, used once); ``again`` runs the current
trial's setup once more with a new (or a given) seed, and ``reset`` with the same one.

Time: a playing trial advances in the server, paced by the lab's clock (``app.lab.pacing``);
the scene's frames interpolate between steps (``app.lab.frames``). JSON views of the state are
built by ``app.lab.views``.
"""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

from app.errors import Conflict, LabError, NotFound
from app.lab import views
from app.lab.frames import Frame, FrameBuilder
from app.lab.maps import MapCache, fingerprint
from app.lab.pacing import Clock, Pacer, check_speed, steps_to_show
from app.library import GenomeLibrary
from app.limits import MAX_STEP_REQUEST
from engine.constants import MAX_STEPS
from engine.genome_file import Genome
from engine.live import (
    SEED_RANGE,
    ScheduledTrial,
    TrialSetup,
    check_bn_clamp,
    check_bottleneck,
    check_bottleneck_cuts,
    check_seed,
    check_session,
    check_tn0,
    levels_unavailable,
    schedule_from_dicts,
)
from engine.network import NetworkParams, Topology
from engine.trial import Lesion, clamp_arrays, kernels_cached, lesion_masks

FAST_BUDGET_S = 0.004  # compute time per frame at "as fast as possible"
HISTORY = 50  # finished trials kept


#: Origins of trials whose own settings (noise, levels) are theirs only, never the lab's.
ONE_OFF_ORIGINS = ("tn-map", "bn-map", "repeat")
#: Kernels whose compiled form the lab loads before the first trial (numba's cache).


#: Fresh seeds are drawn below 2^53 (within ``SEED_RANGE``): a JavaScript number, hence the
#: page and a shared URL, carries every one of them exactly. Any seed of ``SEED_RANGE`` may be
#: given through the API.
FRESH_SEED_RANGE = (SEED_RANGE[0], min(SEED_RANGE[1], 2 ** 53))


def fresh_seed() -> int:
    """A new noise seed from the operating system's randomness, in ``FRESH_SEED_RANGE``."""
    lo, hi = FRESH_SEED_RANGE
    return lo + secrets.randbelow(hi - lo)


@dataclass
class Controls:
    """The lab's controls that are not the trial's: speed and noise of the next trial, a seed
    set for it (None: a fresh one), and the TN pair (a session's, or the sliders') it starts
    from."""

    speed: float | None = 1.0
    sensor_noise: bool = False
    motor_noise: bool = False
    next_seed: int | None = None  # used by the next trial started without a seed, once
    session: int | None = 1
    tn0: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Levels:
    """Level cuts and BN clamp (of a trial now, or for the next trial): the upper and lower
    level, the other bottleneck cuts (``engine.live.LevelCut``), the clamp and its pair."""

    cut_upper: bool = False
    cut_lower: bool = False
    bn_clamp: tuple[float, float] | None = None
    cut_bottlenecks: tuple[tuple[int, str], ...] = ()
    clamp_bottleneck: int = 0  # the pair bn_clamp holds (0: BN1, BN2)

    def fitted(self, top: Topology) -> "Levels":
        """These levels as far as ``top`` has them: no cut or clamp without levels; a cut or
        clamp of a bottleneck it lacks dropped; the cuts in its one form."""
        if not top.has_levels:
            return Levels()
        n = len(top.bottlenecks)
        lesion = Lesion(cut_upper=self.cut_upper, cut_lower=self.cut_lower,
                        cut_bottlenecks=tuple(c for c in self.cut_bottlenecks if c[0] < n))
        lesion = lesion.canonical(n)
        clamp, pair = self.bn_clamp, self.clamp_bottleneck
        if pair >= n:
            clamp, pair = None, 0
        return Levels(lesion.cut_upper, lesion.cut_lower, clamp, lesion.cut_bottlenecks, pair)


@dataclass
class Run:
    """The current trial: its setup, where it came from, the engine trial and its clock."""

    id: int
    setup: TrialSetup
    origin: str  # controls, session, tn-map, bn-map, url, script
    trial: ScheduledTrial
    pacer: Pacer
    result: dict | None = None  # once done and shown to the end


class Lab:
    """The one lab state object. All methods are thread-safe."""

    def __init__(self, genome_dir: str | Path, genome: str | None = None, *,
                 extra_genomes: tuple = (), library: GenomeLibrary | None = None,
                 clock: Clock = time.monotonic):
        self.default_genome = genome  # where the page goes when the loaded genome is deleted
        self.kernels = {"cached": True, "seconds": None, "worker_ready": False}
        self.lock = threading.RLock()
        self.changed = threading.Event()  # set on every change (wakes the replay loop)
        self.library = library or GenomeLibrary(genome_dir, extra_genomes)
        self.clock = clock
        self.version = 0
        self.controls = Controls()
        self.genome: Genome | None = None
        self.params: NetworkParams | None = None  # the genome's, decoded once
        self.genome_name = ""
        self.genome_load = 0  # counts loads: a genome loaded again under its name is another
        self._graph: tuple | None = None  # (genome, its graph view), built once per load
        self.run: Run | None = None
        self._next_id = 1
        self.standing = Levels()  # the level controls: what a trial not given levels starts with
        self.history: list[dict] = []
        self.maps = MapCache()
        self._frames: FrameBuilder | None = None
        # ``genome`` is a preference: where that file is absent or unusable (the shipped
        # champion not there yet, a test folder, another model version) the first usable
        # genome of the folder loads instead, and ``note`` says why.
        self.note = ""
        if genome is not None:
            try:
                self.select_genome(genome)
            except LabError as e:
                self.note = f"{e.message}; opened the folder's first usable genome instead"
        if self.genome is None:
            for item in self.library.listing():
                if item["usable"]:
                    self.select_genome(item["name"])
                    break
        if self.genome is not None:
            self.default_genome = self.genome_name

    # --- helpers ---------------------------------------------------------------------------
    def _touch(self, wake: bool = True) -> None:
        self.version += 1
        if wake:  # the replay loop's own ticks must not wake it (it would spin)
            self.changed.set()

    def _need_genome(self) -> Genome:
        if self.genome is None:
            raise Conflict(f"no genome is loaded: put a genome file in {self.library.folder} "
                           "and select it")
        return self.genome

    def lesion_unavailable(self) -> str | None:
        """Why level cuts and BN clamps cannot be used on this genome (None: they can)."""
        if self.genome is None:
            return "no genome is loaded"
        return levels_unavailable(self.params.topology)

    def _check_levels(self, what: str) -> None:
        reason = self.lesion_unavailable()
        if reason is not None:
            raise Conflict(f"{what} is not available for genome {self.genome_name!r}: {reason}")

    def graph(self) -> dict:
        """The loaded genome's graph (``views.graph_view``: neurons by role, enabled
        connections, graph measures, bottlenecks), built once per load."""
        with self.lock:
            genome = self._need_genome()
            # once per load: the same genome loaded again is a new load, whose number the
            # page compares with the state's (a graph of the last load is never current)
            if self._graph is None or self._graph[0] != self.genome_load:
                self._graph = (self.genome_load,
                               views.graph_view(self.genome_name, genome, self.params,
                                                self.genome_load))
            return self._graph[1]

    def levels(self) -> Levels:
        """The levels a trial not given its own starts with: the standing ones (what the level
        controls were last set to), never those a BN-map cell gave its trial."""
        with self.lock:
            return self.standing

    def warm_up(self, say=None) -> dict:
        """Load the compiled kernels (numba's cache) now, so the first click is fast; on a
        first start (an empty cache) numba compiles them, and ``say(text)`` is told so before
        and how long it took after. ``{"cached", "seconds"}``, also kept in ``kernels``."""
        cached = kernels_cached()
        if not cached and say is not None:
            say("compiling the simulation kernels (first start only; later starts load them "
                "from numba's cache)...")
        t0 = time.perf_counter()
        with self.lock:
            if self.genome is not None:
                t = ScheduledTrial(self.params, self.genome.conditions,
                                   TrialSetup(self.controls.tn0), max_steps=2)
                t.advance_to(1)
                self._frames.sensing.readings(t.view().pose)
        seconds = time.perf_counter() - t0
        if say is not None:
            say(f"kernels compiled in {seconds:.1f} s" if not cached else
                f"kernels loaded from numba's cache in {seconds:.1f} s")
        with self.lock:
            self.kernels.update(cached=cached, seconds=round(seconds, 2))
        return {"cached": cached, "seconds": seconds}

    def worker_ready(self) -> None:
        """The worker has finished a job with its kernels: they are compiled there too."""
        with self.lock:
            if not self.kernels["worker_ready"]:
                self.kernels["worker_ready"] = True
                self._touch()

    # --- genome ----------------------------------------------------------------------------
    def select_genome(self, name: str) -> None:
        """Load genome ``name`` of the library; a paused session-1 trial of it is ready."""
        genome = self.library.get(name)  # outside the lock: file I/O
        params = genome.params
        with self.lock:
            before = self._snapshot()
            try:
                self._select(name, genome, params)
            except Exception:  # nothing half-switched: a refused load changes nothing
                self._restore(before)
                raise

    def delete_genome(self, name: str) -> str | None:
        """Delete saved genome ``name`` (``GenomeLibrary.delete``'s refusals). Where it is the
        genome loaded, the lab moves in the same step to the default genome (else the
        library's first usable one), so that no name ever stands for a genome that is gone
        (a genome uploaded under the name later would be another under the same name); with
        no other genome to move to, Conflict and nothing is deleted. Returns the genome the
        lab moved to (None: it did not move)."""
        fallback = self._fallback(name) if name == self.genome_name else None  # file I/O
        with self.lock:
            if name != self.genome_name:
                self.library.delete(name)
                return None
            fallback = fallback or self._fallback(name)  # loaded meanwhile: rare, under the lock
            if fallback is None:
                raise Conflict(f"{name!r} is the genome loaded and the library has no other "
                               "usable genome to move to: it is kept")
            before = self._snapshot()
            try:
                self._select(*fallback)
                self.library.delete(name)  # a refusal (read-only, gone) moves nothing back
            except Exception:
                self._restore(before)
                raise
            return fallback[0]

    def _fallback(self, name: str) -> tuple | None:
        """(name, genome, params) of the genome to show instead of ``name``: the default one,
        else the library's first usable one; None where there is no other."""
        names = [self.default_genome] + [e["name"] for e in self.library.listing()
                                         if e["usable"]]
        for other in names:
            if other is None or other == name:
                continue
            try:
                g = self.library.get(other)
            except LabError:
                continue
            return other, g, g.params
        return None

    def _snapshot(self) -> tuple:
        """What loading a genome or starting a trial changes, to restore on a refusal."""
        return (self.genome, self.params, self.genome_name, self.genome_load, self.maps.copy(),
                self._frames, self.run, replace(self.controls), self.standing)

    def _restore(self, before: tuple) -> None:
        (self.genome, self.params, self.genome_name, self.genome_load, self.maps, self._frames,
         self.run, self.controls, self.standing) = before
        self._touch()

    def _select(self, name: str, genome: Genome, params: NetworkParams) -> None:
        same_kind = self.genome is not None and self.genome.network == genome.network
        self.genome, self.params = genome, params
        self.genome_name = name
        self.genome_load += 1
        self.maps.select(name, genome)  # maps of it computed before are shown again
        # the standing cuts and clamp go on with another genome of the same network (one
        # lesion across champions); a genome of another network starts intact: there a
        # cut of the same name is another cut (three-level BN1-BN2 from above would be the
        # bottleneck network's upper level), and a lesion must never follow unseen
        self.standing = self.standing.fitted(params.topology) if same_kind else Levels()
        c = self.controls
        c.session = 1
        c.tn0 = tuple(float(v) for v in params.tn0[0])
        self._frames = FrameBuilder(genome.conditions)
        plain = {} if params.topology.has_levels else {
            "bn_clamp": None, "cut_upper": False, "cut_lower": False,
            "cut_bottlenecks": ()}
        self._new_run(self._setup_from_controls(session=1, **plain), "session", play=False)

    # --- controls --------------------------------------------------------------------------
    def update_controls(self, *, speed=..., sensor_noise=None, motor_noise=None, seed=None,
                        tn0=None) -> None:
        """Change settings; speed applies at once, the others from the next trial."""
        with self.lock:
            if speed is not ...:
                speed = check_speed(speed)
                self._catch_up_and_anchor()
                self.controls.speed = speed
            if sensor_noise is not None:
                self.controls.sensor_noise = bool(sensor_noise)
            if motor_noise is not None:
                self.controls.motor_noise = bool(motor_noise)
            if seed is not None:
                self.controls.next_seed = check_seed(seed)
            if tn0 is not None:
                self.controls.tn0 = check_tn0(tn0)
                self.controls.session = None
            self._touch()

    def _running_trial(self) -> ScheduledTrial | None:
        run = self.run
        return run.trial if run is not None and not run.trial.done else None

    def set_lesion(self, *, cut_upper: bool | None = None, cut_lower: bool | None = None,
                   cut_bottlenecks=None) -> None:
        """Cut or restore a level; a running trial changes from its next step on.

        ``cut_bottlenecks`` (None: as they are) replaces the other cuts of a bottleneck,
        ``[[index, "below" | "above"], ...]`` (a three-level network's middle level: 0 from
        above, 1 from below). A cut the genome does not have (no levels: 409; a bottleneck it
        lacks: the engine's ``LesionError``, 409) changes nothing.
        """
        with self.lock:
            self._need_genome()
            cuts = None if cut_bottlenecks is None else check_bottleneck_cuts(cut_bottlenecks)
            if cut_upper or cut_lower or cuts:
                self._check_levels("cutting a level")
            top = self.params.topology
            lv = self.standing
            lesion = Lesion(cut_upper=lv.cut_upper if cut_upper is None else bool(cut_upper),
                            cut_lower=lv.cut_lower if cut_lower is None else bool(cut_lower),
                            cut_bottlenecks=lv.cut_bottlenecks if cuts is None else cuts)
            lesion = lesion.canonical(len(top.bottlenecks))
            lesion_masks(top, lesion)  # a bottleneck it lacks: refused before any change
            trial = self._running_trial()
            if trial is not None:
                trial.change_levels(cut_upper, cut_lower, cuts)
            self.standing = replace(lv, cut_upper=lesion.cut_upper, cut_lower=lesion.cut_lower,
                                    cut_bottlenecks=lesion.cut_bottlenecks)
            self._touch()

    def set_clamp(self, bn, bottleneck: int = 0) -> None:
        """Hold the BNs of bottleneck ``bottleneck`` (default 0: BN1, BN2; 1: a three-level
        genome's BN3, BN4) at ``bn`` (None releases them); a running trial changes from its
        next step on."""
        with self.lock:
            self._need_genome()
            value, pair = None, 0
            if bn is not None:
                self._check_levels("clamping the BNs")
                value = check_bn_clamp(bn)
                pair = check_bottleneck(bottleneck)
                clamp_arrays(self.params.topology, value, pair)  # a pair it lacks: refused
            trial = self._running_trial()
            if trial is not None:
                trial.change_clamp(value, pair)
            self.standing = replace(self.standing, bn_clamp=value, clamp_bottleneck=pair)
            self._touch()

    # --- trials ----------------------------------------------------------------------------
    def _setup_from_controls(self, *, session=None, tn0=None, bn_clamp=..., cut_upper=None,
                             cut_lower=None, stop_at_checkpoint=False, sensor_noise=None,
                             motor_noise=None, seed=None, schedule=None, cut_bottlenecks=None,
                             clamp_bottleneck=None) -> TrialSetup:
        self._need_genome()
        c = self.controls
        levels = self.levels()
        tn0s = self.params.tn0
        if session is not None:
            check_session(session, tn0s.shape[0])
            pair = tuple(float(v) for v in tn0s[session - 1])
        elif tn0 is not None:
            pair = check_tn0(tn0)
        else:
            pair, session = c.tn0, c.session
        if seed is None:  # a seed set for this trial, else a fresh one
            seed, c.next_seed = (c.next_seed, None) if c.next_seed is not None else (
                fresh_seed(), None)
        # levels given are the trial's whole levels: cuts given (upper or lower) without the
        # other bottleneck cuts mean none of those; a clamp given without its pair, BN1, BN2
        if cut_bottlenecks is None:
            given = cut_upper is not None or cut_lower is not None
            cut_bottlenecks = () if given else levels.cut_bottlenecks
        if clamp_bottleneck is None:
            clamp_bottleneck = levels.clamp_bottleneck if bn_clamp is ... else 0
        setup = TrialSetup(
            pair, session, levels.bn_clamp if bn_clamp is ... else bn_clamp,
            levels.cut_upper if cut_upper is None else bool(cut_upper),
            levels.cut_lower if cut_lower is None else bool(cut_lower),
            c.sensor_noise if sensor_noise is None else bool(sensor_noise),
            c.motor_noise if motor_noise is None else bool(motor_noise),
            seed, bool(stop_at_checkpoint),
            schedule_from_dicts(schedule), cut_bottlenecks, clamp_bottleneck)
        for use in setup.level_uses():
            self._check_levels(use)
        return setup

    def _new_run(self, setup: TrialSetup, origin: str, play: bool) -> Run:
        g = self._need_genome()
        trial = ScheduledTrial(self.params, g.conditions, setup, max_steps=MAX_STEPS)
        run = Run(self._next_id, setup, origin, trial, Pacer(self.clock, playing=play))
        self._next_id += 1
        self.run = run
        self.controls.tn0, self.controls.session = setup.tn0, setup.session
        self._touch()
        return run

    def start_trial(self, *, session=None, tn0=None, bn_clamp=..., cut_upper=None,
                    cut_lower=None, stop_at_checkpoint=False, play=True, origin="controls",
                    genome=None, sensor_noise=None, motor_noise=None, seed=None,
                    schedule=None, cut_bottlenecks=None, clamp_bottleneck=None,
                    genome_fingerprint=None) -> int:
        """A new trial from home (it replaces the current one); returns its id.

        Absent arguments come from the controls (levels: ``levels()``, the standing ones; no
        seed: a fresh one). Given levels are this trial's only, and whole: ``cut_upper`` or
        ``cut_lower`` given without ``cut_bottlenecks`` cuts no other bottleneck, and
        ``bn_clamp`` given without ``clamp_bottleneck`` holds BN1, BN2. Given noise settings become
        the controls (a shared URL starts its trial in one step), except for a trial from a
        map cell or a repeat's histogram (``ONE_OFF_ORIGINS``), which is the cell's or that
        repeat's trial and changes no control.
        ``genome`` loads that genome first; ``genome_fingerprint`` (``app.lab.maps.fingerprint``)
        refuses (409) a genome that is not that one, as a name re-used by another genome is
        not; a refusal anywhere changes nothing. ``schedule``
        lists cuts and clamps at given steps (``engine.live`` events or their JSON form).
        """
        with self.lock:
            before = self._snapshot()
            try:
                if genome is not None and (genome != self.genome_name or
                                           self.library.get(genome) is not self.genome):
                    self.select_genome(genome)  # another genome, or its file replaced since
                if genome_fingerprint is not None and self.genome is not None \
                        and fingerprint(self.genome) != genome_fingerprint:
                    raise Conflict(f"{self.genome_name} is not the genome this trial was made "
                                   "with (a genome of that name replaced it since)")
                setup = self._setup_from_controls(
                    session=session, tn0=tn0, bn_clamp=bn_clamp, cut_upper=cut_upper,
                    cut_lower=cut_lower, stop_at_checkpoint=stop_at_checkpoint,
                    sensor_noise=sensor_noise, motor_noise=motor_noise, seed=seed,
                    schedule=schedule, cut_bottlenecks=cut_bottlenecks,
                    clamp_bottleneck=clamp_bottleneck)
                run = self._new_run(setup, origin, play)
                c = self.controls  # given noise settings are the lab's from now on
                if origin not in ONE_OFF_ORIGINS:
                    if sensor_noise is not None:
                        c.sensor_noise = setup.sensor_noise
                    if motor_noise is not None:
                        c.motor_noise = setup.motor_noise
                return run.id
            except Exception:
                self._restore(before)
                raise

    def reset(self) -> int:
        """The current trial again from home, paused at step 0."""
        with self.lock:
            run = self._need_run()
            return self._new_run(run.setup.again(), run.origin, play=False).id

    def again(self, seed: int | None = None, play: bool = True) -> int:
        """The current trial's setup once more from home with another noise seed (``seed``,
        else a fresh one): the same TN pair, levels, noise switches and every cut and clamp at
        the step it was made (``replay_schedule``). Returns the new trial's id."""
        with self.lock:
            run = self._need_run()
            seed = fresh_seed() if seed is None else check_seed(seed)
            return self._new_run(replace(self.current_setup(), seed=seed), run.origin, play).id

    def current_setup(self) -> TrialSetup:
        """The current trial's setup with every cut and clamp of it at its step (what runs
        the same trial again, noise aside)."""
        with self.lock:
            run = self._need_run()
            return replace(run.setup, schedule=tuple(run.trial.replay_schedule()))

    def finish(self) -> None:
        """Compute the current trial to its end and show the end at once ("to the end")."""
        with self.lock:
            run = self._need_running()
            run.trial.advance_to(MAX_STEPS)
            run.pacer.settle(float(run.trial.steps), run.trial.steps)
            run.pacer.anchor()
            self._finish_if_done(run)
            self._touch()

    def pose_at_step(self, step: int) -> tuple[int, tuple[float, float, float], int]:
        """The current trial's pose after ``step`` control steps (0: home), within the steps
        shown; the step used, the pose (the trace's hover marks the robot there) and the
        trial's id."""
        with self.lock:
            run = self._need_run()
            if isinstance(step, bool) or not isinstance(step, int) or step < 0:
                raise LabError(f"step must be a step number >= 0, got {step!r}")
            shown = min(int(run.pacer.position + 1e-9), run.trial.steps)
            k = min(step, shown)
            return k, self._frames.pose_at(run.trial, float(k)), run.id

    def _need_run(self) -> Run:
        self._need_genome()
        if self.run is None:
            raise Conflict("no trial is loaded")
        return self.run

    def _need_running(self) -> Run:
        run = self._need_run()
        if run.result is not None:
            raise Conflict(f"trial {run.id} has ended ({run.result['outcome_name']}); "
                           "reset or start another")
        return run

    def play(self) -> None:
        """Play the current trial at the lab's speed."""
        with self.lock:
            self._need_running().pacer.play()
            self._touch()

    def pause(self) -> None:
        """Pause the current trial where the clock has brought it."""
        with self.lock:
            run = self._need_run()
            self._catch_up_and_anchor()
            run.pacer.pause()
            self._touch()

    def step(self, n: int = 1) -> None:
        """Pause and advance ``n`` control steps."""
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_STEP_REQUEST:
            raise LabError(f"steps must be an integer 1-{MAX_STEP_REQUEST}, got {n!r}")
        with self.lock:
            run = self._need_running()
            run.pacer.pause()
            base = steps_to_show(run.pacer.position)
            run.trial.advance_to(base + n)
            run.pacer.settle(float(base + n), run.trial.steps)
            self._finish_if_done(run)
            self._touch()

    def _follow_clock(self, run: Run) -> None:
        """Compute the playing trial up to where its clock says it stands, and show that."""
        pos = min(run.pacer.target(self.controls.speed, self.genome.conditions.dt_s,
                                   run.trial.steps), float(MAX_STEPS))
        run.trial.advance_to(steps_to_show(pos))
        run.pacer.settle(pos, run.trial.steps)

    def _catch_up_and_anchor(self) -> None:
        # catch the trial up with the clock first: the position never runs ahead of the
        # steps computed (a frame between two ticks would show a pose that does not exist)
        run = self.run
        if run is not None and run.pacer.playing:
            self._follow_clock(run)
            run.pacer.anchor()

    def _finish_if_done(self, run: Run) -> None:
        t = run.trial
        if t.done and run.pacer.position >= t.steps and run.result is None:
            run.pacer.pause()
            run.result = views.finished_trial(run, t.result())
            self.history.append(run.result)
            del self.history[:-HISTORY]

    # --- the replay loop's tick -------------------------------------------------------------
    def tick(self) -> Frame | None:
        """Advance the playing trial to the clock; the frame to show (None: no trial)."""
        with self.lock:
            run = self.run
            if run is None or self.genome is None:
                return None
            if run.pacer.playing:
                if self.controls.speed is None:
                    deadline = time.perf_counter() + FAST_BUDGET_S  # compute time, not pacing
                    t = run.trial
                    while not t.done and time.perf_counter() < deadline:
                        t.advance_to(t.steps + 50)
                    run.pacer.settle(float(t.steps), t.steps)
                else:
                    self._follow_clock(run)
                self._finish_if_done(run)
                self._touch(wake=False)
            return self.frame()

    def frame(self) -> Frame:
        """What the scene shows of the current trial now."""
        with self.lock:
            run = self._need_run()
            outcome = run.result["outcome_name"] if run.result else "running"
            return self._frames.build(run.id, run.trial, run.pacer.position,
                                      done=run.result is not None, outcome=outcome,
                                      version=self.version, playing=run.pacer.playing)

    # --- reading -----------------------------------------------------------------------------
    def trial_status(self) -> dict:
        """The current trial as JSON (``/api/trial``)."""
        with self.lock:
            run = self._need_run()
            return views.trial_status(run, self.frame().pose)

    def snapshot(self) -> dict:
        """The whole lab state as JSON (``/api/state``, without the server's parts)."""
        with self.lock:
            return views.snapshot(self)

    def trace(self, since: int = 0, trial_id: int | None = None) -> dict:
        """Per-step record of the current trial from step ``since`` up to the shown step."""
        with self.lock:
            run = self._need_run()
            if trial_id is not None and trial_id != run.id:
                raise NotFound(f"trial {trial_id} is not the current trial ({run.id}); "
                               "only the current trial's trace is kept")
            if isinstance(since, bool) or not isinstance(since, int) or since < 0:
                raise LabError(f"since must be a step number >= 0, got {since!r}")
            return views.trace(run, since)

    # --- maps --------------------------------------------------------------------------------
    def current_genome(self, needs_levels: str | None = None) -> tuple[str, Genome]:
        """The loaded genome's name and genome (for a job); ``needs_levels`` names a job that
        is defined only for a network with levels."""
        with self.lock:
            genome = self._need_genome()
            if needs_levels:
                self._check_levels(needs_levels)
            return self.genome_name, genome

    def latest_map(self, kind: str) -> dict:
        """The ``kind`` map ("tn", "bn") of the current genome that the lab shows."""
        with self.lock:
            return self.maps.latest(self.genome_name, kind)

    def store_map(self, kind: str, genome_name: str, entry: dict, genome=None) -> bool:
        """Keep a finished map of ``genome_name`` (``genome``: the genome it was computed
        for; a map of a genome since replaced under that name is dropped); it becomes the
        one shown if it belongs to the current genome. Whether it is the current genome's."""
        with self.lock:
            self.kernels["worker_ready"] = True
            kept = self.maps.store(genome_name, kind, entry, genome)
            self._touch()
            return kept and genome_name == self.genome_name

    def show_cached_map(self, kind: str, grid: int, window, *, genome: str | None = None,
                        sensor_noise=False, motor_noise=False, seed=0,
                        session=1) -> dict | None:
        """Show a map of ``genome`` (default: the current one) computed before with these
        settings again (the entry), or None if there is none; either way, the map of these
        settings is the one asked for last (``MapCache.want``): a map of other settings
        finishing later is kept, not shown."""
        with self.lock:
            name = self.genome_name if genome is None else genome
            settings = dict(grid=grid, window=list(window), sensor_noise=sensor_noise,
                            motor_noise=motor_noise, seed=seed, session=session)
            self.maps.want(name, kind, settings)
            entry = self.maps.find(name, kind, grid, window, sensor_noise, motor_noise, seed,
                                   session)
            if entry is not None:
                self.maps.show(name, kind, entry)
                self._touch()
            return entry
