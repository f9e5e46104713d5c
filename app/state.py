"""The lab's state: one lock-protected object that every request and the replay loop share.

``Lab`` holds the loaded genome, the controls (speed, noise, TN sliders, BN clamp, the two level
cuts), the running ``engine.trial.LiveTrial`` and the results of finished trials and maps. Every
method takes the lock, so several browser tabs (or scripts) can drive the same lab without
corrupting it; the browser only reads and asks, it never holds the only copy of anything.

Time: a trial advances in the server, paced by the wall clock. At speed s the trial stands at
``position = anchor_step + (now - anchor_time) * s / dt`` control steps (1x = one 32 ms step per
32 ms). The trial is computed up to ``ceil(position)`` and the scene shows the pose interpolated
between the two steps around ``position``, so the robot glides at any speed. "As fast as
possible" (speed ``None``) computes for a few milliseconds per frame and shows the newest step.

Errors a user can fix raise ``LabError`` with the HTTP status it maps to and a message that says
what is wrong; the server turns them into 4xx answers.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engine import kernels as K
from engine.constants import BN_CLAMP_RANGE, MAX_STEPS, N_SESSIONS, TN0_RANGE
from app.errors import Conflict, LabError, NotFound  # noqa: F401 (re-exported)
from app.library import GenomeLibrary
from engine.genome_file import Genome
from engine.maze import maze_arrays
from engine.trial import SENSORS, LiveTrial, Lesion, LesionError, lesion_masks

SPEED_RANGE = (0.25, 32.0)  # times real time; None means "as fast as possible"
MAX_STEP_REQUEST = 2000  # steps one "step" request may ask for
FAST_BUDGET_S = 0.004  # compute time per frame at "as fast as possible"
HISTORY = 50  # finished trials kept


# --- what the scene draws --------------------------------------------------------------------

@dataclass(frozen=True)
class Frame:
    """What the 3-D scene shows at one moment of a trial (units: mm, rad)."""

    trial_id: int
    step: float  # displayed position in control steps (fractional between steps)
    pose: tuple[float, float, float]  # x_mm, y_mm, heading_rad
    readings: np.ndarray  # (8,) noise-free IR readings at ``pose``, in [0, 1]
    path: np.ndarray  # (k, 2) robot centre from home to ``pose``, mm
    done: bool
    outcome: str
    version: int = 0  # the lab's version this frame shows
    playing: bool = False


def _check_pair(name: str, value, lo: float, hi: float) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise LabError(f"{name} must be two numbers, got {value!r}") from None
    for label, v in (("first", a), ("second", b)):
        if not math.isfinite(v) or not lo <= v <= hi:
            raise LabError(f"{name}: the {label} value {v:g} is outside [{lo:g}, {hi:g}]")
    return a, b


def check_tn0(value) -> tuple[float, float]:
    return _check_pair("TN initial states", value, *TN0_RANGE)


def check_bn(value) -> tuple[float, float]:
    return _check_pair("BN clamp", value, *BN_CLAMP_RANGE)


def check_speed(value) -> float | None:
    """A speed in times real time; "max" (or None) is as fast as possible (None)."""
    if value is None or value == "max":
        return None
    try:
        s = float(value)
    except (TypeError, ValueError):
        raise LabError(f"speed must be a number or 'max' (as fast as possible), got "
                       f"{value!r}") from None
    if not math.isfinite(s) or not SPEED_RANGE[0] <= s <= SPEED_RANGE[1]:
        raise LabError(f"speed {value!r} is outside [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}] "
                       "times real time ('max': as fast as possible)")
    return s


def check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise LabError(f"seed must be an integer in [0, 2^63), got {seed!r}")
    return seed


def check_schedule(events) -> tuple:
    """Cuts and clamps at given steps, as ``{"step": k, "kind": "lesion", "cut_upper": bool,
    "cut_lower": bool}`` (the cut state from step k on) or ``{"step": k, "kind": "clamp",
    "bn": [BN1, BN2] or None}``; sorted by step, order kept within a step."""
    if events is None:
        return ()
    if not isinstance(events, (list, tuple)):
        raise LabError("schedule must be a list of events")
    out = []
    for i, e in enumerate(events):
        if not isinstance(e, dict):
            raise LabError(f"schedule[{i}] must be an object with step and kind")
        step = e.get("step")
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < MAX_STEPS:
            raise LabError(f"schedule[{i}]: step must be an integer 0-{MAX_STEPS - 1}, "
                           f"got {step!r}")
        kind = e.get("kind")
        if kind == "lesion":
            extra = set(e) - {"step", "kind", "cut_upper", "cut_lower"}
            up, low = e.get("cut_upper", False), e.get("cut_lower", False)
            if not isinstance(up, bool) or not isinstance(low, bool):
                raise LabError(f"schedule[{i}]: cut_upper and cut_lower must be true or false")
            item = {"step": step, "kind": "lesion", "cut_upper": up, "cut_lower": low}
        elif kind == "clamp":
            extra = set(e) - {"step", "kind", "bn"}
            bn = e.get("bn")
            item = {"step": step, "kind": "clamp",
                    "bn": None if bn is None else list(check_bn(bn))}
        else:
            raise LabError(f"schedule[{i}]: kind must be 'lesion' or 'clamp', got {kind!r}")
        if extra:
            raise LabError(f"schedule[{i}]: unknown field(s) {', '.join(sorted(extra))}")
        out.append(item)
    return tuple(sorted(out, key=lambda d: d["step"]))


@dataclass
class TrialSetup:
    """Everything a trial starts from; kept so that reset replays it exactly."""

    tn0: tuple[float, float]
    session: int | None = None
    bn_clamp: tuple[float, float] | None = None
    cut_upper: bool = False
    cut_lower: bool = False
    sensor_noise: bool = False
    motor_noise: bool = False
    seed: int = 0
    stop_at_checkpoint: bool = False
    origin: str = "controls"  # controls, session, tn-map, bn-map, url, script
    # cuts and clamps to apply at given steps (``check_schedule``): a shared URL replays the
    # cuts and clamps someone made while their trial ran, at the steps they made them
    schedule: tuple = ()

    def to_dict(self) -> dict:
        return {"tn0": list(self.tn0), "session": self.session,
                "bn_clamp": None if self.bn_clamp is None else list(self.bn_clamp),
                "cut_upper": self.cut_upper, "cut_lower": self.cut_lower,
                "sensor_noise": self.sensor_noise, "motor_noise": self.motor_noise,
                "seed": self.seed, "stop_at_checkpoint": self.stop_at_checkpoint,
                "origin": self.origin, "schedule": [dict(e) for e in self.schedule]}


@dataclass
class Controls:
    """The lab's controls, as the sliders and toggles show them."""

    speed: float | None = 1.0
    sensor_noise: bool = False
    motor_noise: bool = False
    seed: int = 0
    session: int | None = 1
    tn0: tuple[float, float] = (0.0, 0.0)
    bn_clamp: tuple[float, float] | None = None
    cut_upper: bool = False
    cut_lower: bool = False


@dataclass
class _Run:
    """The current trial and its clock."""

    id: int
    setup: TrialSetup
    trial: LiveTrial
    playing: bool = False
    position: float = 0.0  # displayed position, control steps
    anchor_time: float = 0.0
    anchor_position: float = 0.0
    events: list = field(default_factory=list)  # cuts and clamps applied mid-trial
    result: dict | None = None  # once done
    scheduled: int = 0  # entries of setup.schedule applied so far


class Lab:
    """The one lab state object. All methods are thread-safe."""

    def __init__(self, genome_dir: str | Path, genome: str | None = None, *,
                 extra_genomes: tuple = (), library: GenomeLibrary | None = None,
                 clock=time.monotonic):
        self.lock = threading.RLock()
        self.changed = threading.Event()  # set on every change (wakes the replay loop)
        self.library = library or GenomeLibrary(genome_dir, extra_genomes)
        self.clock = clock
        self.version = 0
        self.controls = Controls()
        self.genome: Genome | None = None
        self.genome_name = ""
        self.run: _Run | None = None
        self._next_id = 1
        self.history: list[dict] = []
        self.maps: dict[str, dict] = {}  # kind -> latest finished map of the current genome
        self._maze = None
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
        try:
            lesion_masks(self.genome.params.topology, Lesion(cut_upper=True))
        except LesionError as e:
            return str(e)
        return None

    def _check_levels(self, what: str) -> None:
        reason = self.lesion_unavailable()
        if reason is not None:
            raise Conflict(f"{what} is not available for genome {self.genome_name!r}: {reason}")

    def warm_up(self) -> None:
        """Load the compiled kernels (numba's cache) now, so the first click is fast."""
        with self.lock:
            if self.genome is not None:
                t = LiveTrial(self.genome.params, self.genome.conditions, max_steps=2)
                t.advance(1)
                self.readings(t.pose)

    # --- genome ----------------------------------------------------------------------------
    def select_genome(self, name: str) -> None:
        genome = self.library.get(name)  # outside the lock: file I/O
        params = genome.params
        with self.lock:
            self.genome = genome
            self.genome_name = name
            self.maps = {}
            c = self.controls
            c.session = 1
            c.tn0 = tuple(float(v) for v in params.tn0[0])
            if not params.topology.has_levels:
                c.bn_clamp, c.cut_upper, c.cut_lower = None, False, False
            self._maze = maze_arrays(genome.conditions)
            self._new_run(self._setup_from_controls("session", session=1), play=False)

    # --- controls --------------------------------------------------------------------------
    def update_controls(self, *, speed=..., sensor_noise=None, motor_noise=None, seed=None,
                        tn0=None) -> None:
        """Change settings; speed applies at once, the others from the next trial."""
        with self.lock:
            if speed is not ...:
                speed = check_speed(speed)
                self._reanchor()
                self.controls.speed = speed
            if sensor_noise is not None:
                self.controls.sensor_noise = bool(sensor_noise)
            if motor_noise is not None:
                self.controls.motor_noise = bool(motor_noise)
            if seed is not None:
                self.controls.seed = check_seed(seed)
            if tn0 is not None:
                self.controls.tn0 = check_tn0(tn0)
                self.controls.session = None
            self._touch()

    def set_lesion(self, *, cut_upper: bool | None = None, cut_lower: bool | None = None) -> None:
        """Cut or restore a level; the running trial uses it from its next step."""
        with self.lock:
            self._need_genome()
            if cut_upper or cut_lower:
                self._check_levels("cutting a level")
            c = self.controls
            if cut_upper is not None:
                c.cut_upper = bool(cut_upper)
            if cut_lower is not None:
                c.cut_lower = bool(cut_lower)
            run = self.run
            if run is not None and not run.trial.done:
                lesion = Lesion(cut_upper=c.cut_upper, cut_lower=c.cut_lower)
                if lesion != run.trial.lesion:
                    run.trial.set_lesion(lesion)
                    run.events.append({"step": run.trial.steps, "kind": "lesion",
                                       "cut_upper": c.cut_upper, "cut_lower": c.cut_lower})
            self._touch()

    def set_clamp(self, bn) -> None:
        """Hold the BNs at ``bn`` (None releases them) from the running trial's next step."""
        with self.lock:
            self._need_genome()
            value = None
            if bn is not None:
                self._check_levels("clamping the BNs")
                value = check_bn(bn)
            self.controls.bn_clamp = value
            run = self.run
            if run is not None and not run.trial.done and run.trial.bn_clamp != value:
                run.trial.set_clamp(value)
                run.events.append({"step": run.trial.steps, "kind": "clamp",
                                   "bn": None if value is None else list(value)})
            self._touch()

    # --- trials ----------------------------------------------------------------------------
    def _setup_from_controls(self, origin: str, *, session=None, tn0=None, bn_clamp=...,
                             cut_upper=None, cut_lower=None, stop_at_checkpoint=False,
                             sensor_noise=None, motor_noise=None, seed=None,
                             schedule=None) -> TrialSetup:
        g = self._need_genome()
        c = self.controls
        n_sessions = g.params.tn0.shape[0]
        if session is not None:
            if isinstance(session, bool) or not isinstance(session, int) \
                    or not 1 <= session <= n_sessions:
                raise LabError(f"session must be an integer 1-{n_sessions}, got {session!r}")
            pair = tuple(float(v) for v in g.params.tn0[session - 1])
        elif tn0 is not None:
            pair = check_tn0(tn0)
        else:
            pair, session = c.tn0, c.session
        if bn_clamp is ...:
            clamp = c.bn_clamp
        else:
            clamp = None if bn_clamp is None else check_bn(bn_clamp)
        up = c.cut_upper if cut_upper is None else bool(cut_upper)
        low = c.cut_lower if cut_lower is None else bool(cut_lower)
        if clamp is not None:
            self._check_levels("clamping the BNs")
        if up or low:
            self._check_levels("cutting a level")
        plan = check_schedule(schedule)
        if any(e["kind"] == "clamp" and e["bn"] is not None for e in plan):
            self._check_levels("clamping the BNs")
        if any(e["kind"] == "lesion" and (e["cut_upper"] or e["cut_lower"]) for e in plan):
            self._check_levels("cutting a level")
        sn = c.sensor_noise if sensor_noise is None else bool(sensor_noise)
        mn = c.motor_noise if motor_noise is None else bool(motor_noise)
        sd = c.seed if seed is None else check_seed(seed)
        return TrialSetup(pair, session, clamp, up, low, sn, mn, sd, bool(stop_at_checkpoint),
                          origin, plan)

    def _new_run(self, setup: TrialSetup, play: bool) -> _Run:
        g = self._need_genome()
        try:
            trial = LiveTrial(g.params, g.conditions, tn0=setup.tn0,
                              sensor_noise=setup.sensor_noise, motor_noise=setup.motor_noise,
                              seed=setup.seed, bn_clamp=setup.bn_clamp,
                              lesion=Lesion(cut_upper=setup.cut_upper, cut_lower=setup.cut_lower),
                              stop_at_checkpoint=setup.stop_at_checkpoint, max_steps=MAX_STEPS)
        except LesionError as e:
            raise Conflict(str(e)) from None
        except ValueError as e:
            raise LabError(str(e)) from None
        run = _Run(self._next_id, setup, trial, playing=play,
                   anchor_time=self.clock(), anchor_position=0.0)
        self._next_id += 1
        self.run = run
        c = self.controls
        c.tn0, c.session = setup.tn0, setup.session
        c.bn_clamp, c.cut_upper, c.cut_lower = setup.bn_clamp, setup.cut_upper, setup.cut_lower
        self._apply_scheduled(run)  # events at step 0
        self._touch()
        return run

    def start_trial(self, *, session=None, tn0=None, bn_clamp=..., cut_upper=None,
                    cut_lower=None, stop_at_checkpoint=False, play=True, origin="controls",
                    genome=None, sensor_noise=None, motor_noise=None, seed=None,
                    schedule=None) -> int:
        """A new trial from home (it replaces the current one); returns its id. ``genome``
        loads that genome first and the noise settings and seed become the controls: a shared
        URL starts its trial in one step, and a refusal anywhere changes nothing."""
        with self.lock:
            before = (self.genome, self.genome_name, self.maps, self._maze, self.run,
                      Controls(**self.controls.__dict__), self.version)
            try:
                if genome is not None and genome != self.genome_name:
                    self.select_genome(genome)
                setup = self._setup_from_controls(
                    origin, session=session, tn0=tn0, bn_clamp=bn_clamp, cut_upper=cut_upper,
                    cut_lower=cut_lower, stop_at_checkpoint=stop_at_checkpoint,
                    sensor_noise=sensor_noise, motor_noise=motor_noise, seed=seed,
                    schedule=schedule)
                run = self._new_run(setup, play)
                c = self.controls  # given noise settings and seed are the lab's from now on
                if sensor_noise is not None:
                    c.sensor_noise = setup.sensor_noise
                if motor_noise is not None:
                    c.motor_noise = setup.motor_noise
                if seed is not None:
                    c.seed = setup.seed
                return run.id
            except Exception:
                (self.genome, self.genome_name, self.maps, self._maze, self.run,
                 self.controls, _) = before
                self._touch()
                raise

    def reset(self) -> int:
        """The current trial again from home, paused at step 0."""
        with self.lock:
            run = self._need_run()
            setup = TrialSetup(**{**run.setup.__dict__})
            return self._new_run(setup, play=False).id

    def _need_run(self) -> _Run:
        self._need_genome()
        if self.run is None:
            raise Conflict("no trial is loaded")
        return self.run

    def _need_running(self) -> _Run:
        run = self._need_run()
        if run.result is not None:
            raise Conflict(f"trial {run.id} has ended ({run.result['outcome_name']}); "
                           "reset or start another")
        return run

    def play(self) -> None:
        with self.lock:
            run = self._need_running()
            run.playing = True
            run.anchor_time, run.anchor_position = self.clock(), run.position
            self._touch()

    def pause(self) -> None:
        with self.lock:
            run = self._need_run()
            self._reanchor()
            run.playing = False
            self._touch()

    def step(self, n: int = 1) -> None:
        """Pause and advance ``n`` control steps."""
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_STEP_REQUEST:
            raise LabError(f"steps must be an integer 1-{MAX_STEP_REQUEST}, got {n!r}")
        with self.lock:
            run = self._need_running()
            run.playing = False
            base = math.ceil(run.position - 1e-9)
            self._advance_to(run, base + n)
            run.position = float(min(base + n, run.trial.steps))
            self._finish_if_done(run)
            self._touch()

    def _reanchor(self) -> None:
        run = self.run
        if run is not None and run.playing:
            # catch the trial up with the clock first: the position never runs ahead of the
            # steps computed (a frame between two ticks would show a pose that does not exist)
            pos = min(self._position_now(run, self.clock()), float(MAX_STEPS))
            self._advance_to(run, math.ceil(pos - 1e-9))
            run.position = min(pos, float(run.trial.steps))
            run.anchor_time, run.anchor_position = self.clock(), run.position

    def _position_now(self, run: _Run, now: float) -> float:
        speed = self.controls.speed
        if speed is None:
            return float(run.trial.steps)
        dt = self.genome.conditions.dt_s
        return run.anchor_position + max(0.0, now - run.anchor_time) * speed / dt

    # --- the replay loop's tick -------------------------------------------------------------
    def _advance_to(self, run: _Run, target: int) -> None:
        t = run.trial
        while not t.done and t.steps < target:
            self._apply_scheduled(run)
            t.advance(1)  # one step at a time: LiveTrial then records the P1/P2 step exactly

    def _apply_scheduled(self, run: _Run) -> None:
        """Apply the setup's cuts and clamps that are due before the trial's next step, as
        ``set_lesion`` / ``set_clamp`` would have at that step."""
        plan, t, c = run.setup.schedule, run.trial, self.controls
        while run.scheduled < len(plan) and plan[run.scheduled]["step"] <= t.steps:
            e = plan[run.scheduled]
            run.scheduled += 1
            if t.done:
                continue
            if e["kind"] == "lesion":
                lesion = Lesion(cut_upper=e["cut_upper"], cut_lower=e["cut_lower"])
                c.cut_upper, c.cut_lower = lesion.cut_upper, lesion.cut_lower
                if lesion != t.lesion:
                    t.set_lesion(lesion)
                    run.events.append({"step": t.steps, "kind": "lesion", "scheduled": True,
                                       "cut_upper": lesion.cut_upper,
                                       "cut_lower": lesion.cut_lower})
            else:
                value = None if e["bn"] is None else tuple(e["bn"])
                c.bn_clamp = value
                if t.bn_clamp != value:
                    t.set_clamp(value)
                    run.events.append({"step": t.steps, "kind": "clamp", "scheduled": True,
                                       "bn": None if value is None else list(value)})

    def _finish_if_done(self, run: _Run) -> None:
        if run.trial.done and run.position >= run.trial.steps and run.result is None:
            run.playing = False
            res = run.trial.result()
            d = res.to_dict(with_trace=False)
            d.update(trial_id=run.id, setup=run.setup.to_dict(), events=res.trace.events,
                     live_events=list(run.events))
            run.result = d
            self.history.append(d)
            del self.history[:-HISTORY]

    def tick(self) -> Frame | None:
        """Advance the playing trial to the clock; the frame to show (None: no trial)."""
        with self.lock:
            run = self.run
            if run is None or self.genome is None:
                return None
            if run.playing:
                now = self.clock()
                if self.controls.speed is None:
                    deadline = time.perf_counter() + FAST_BUDGET_S
                    t = run.trial
                    while not t.done and time.perf_counter() < deadline:
                        self._advance_to(run, t.steps + 50)
                    run.position = float(t.steps)
                else:
                    pos = min(self._position_now(run, now), float(MAX_STEPS))
                    self._advance_to(run, math.ceil(pos - 1e-9))
                    run.position = min(pos, float(run.trial.steps))
                self._finish_if_done(run)
                self._touch(wake=False)
            return self.frame()

    def frame(self) -> Frame:
        with self.lock:
            run = self._need_run()
            t = run.trial
            pos = run.position
            lo = int(math.floor(pos + 1e-9))
            frac = pos - lo
            poses = t.tr_pose[:t.steps]
            start = self._maze.home

            def pose_at(k: int) -> np.ndarray:
                return start if k <= 0 or t.steps == 0 else poses[min(k, t.steps) - 1]

            a = pose_at(lo)
            if frac > 1e-9 and lo + 1 <= t.steps:
                b = pose_at(lo + 1)
                dh = (b[2] - a[2] + math.pi) % (2 * math.pi) - math.pi
                pose = (a[0] + (b[0] - a[0]) * frac, a[1] + (b[1] - a[1]) * frac,
                        a[2] + dh * frac)
            else:
                pose = (float(a[0]), float(a[1]), float(a[2]))
            n_path = min(lo, t.steps)
            path = np.empty((n_path + 2, 2))
            path[0] = start[:2]
            path[1:n_path + 1] = poses[:n_path, :2]
            path[n_path + 1] = pose[:2]
            readings = self.readings(pose)
            outcome = run.result["outcome_name"] if run.result else "running"
            return Frame(run.id, pos, tuple(float(v) for v in pose), readings, path,
                         run.result is not None, outcome, self.version, run.playing)

    def readings(self, pose) -> np.ndarray:
        """Noise-free IR readings of a robot at ``pose`` (what its rays touch)."""
        m = self._maze
        out = np.zeros(8)
        x, y, h = pose
        K.sense(float(x), float(y), math.cos(h), math.sin(h), SENSORS,
                float(self.genome.conditions.sensor_range_mm), m.walls, m.grid, m.cell_start,
                m.cell_walls, out)
        return out

    # --- reading -----------------------------------------------------------------------------
    def trial_status(self) -> dict:
        with self.lock:
            run = self._need_run()
            t = run.trial
            x, y, h = t.pose
            shown = self.frame().pose
            status = "done" if run.result else ("playing" if run.playing else "paused")
            d = {"id": run.id, "status": status, "step": t.steps, "position": run.position,
                 "pose": {"x_mm": x, "y_mm": y, "heading_rad": h},
                 "shown_pose": {"x_mm": shown[0], "y_mm": shown[1], "heading_rad": shown[2]},
                 "setup": run.setup.to_dict(),
                 "lesion": {"cut_upper": t.lesion.cut_upper, "cut_lower": t.lesion.cut_lower},
                 "bn_clamp": None if t.bn_clamp is None else list(t.bn_clamp),
                 "exits": [list(e) for e in t.exit_list()],
                 "p_first": {0: "", 1: "L", 2: "R"}[int(t.ist[K.I_PFIRST])],
                 "live_events": list(run.events), "replay_schedule": self._replay_schedule(run),
                 "result": run.result}
            return d

    @staticmethod
    def _replay_schedule(run: _Run) -> list[dict]:
        """Every cut and clamp of this trial with its step (the setup's schedule and those made
        while it ran): with the setup, all it takes to run the same trial again."""
        made = [{k: v for k, v in e.items() if k != "scheduled"} for e in run.events
                if not e.get("scheduled")]
        return sorted([dict(e) for e in run.setup.schedule] + made, key=lambda e: e["step"])

    def snapshot(self) -> dict:
        with self.lock:
            g = self.genome
            c = self.controls
            genome = None
            if g is not None:
                p = g.params
                top = p.topology
                genome = {"name": self.genome_name, "network": g.network,
                          "has_levels": top.has_levels, "conditions": g.conditions.to_dict(),
                          "dt_ms": g.conditions.dt_ms, "origin": g.origin, "result": g.result,
                          "sessions": [{"session": i + 1, "tn0": [float(v) for v in p.tn0[i]]}
                                       for i in range(p.tn0.shape[0])],
                          "neurons": [{"index": i, "label": top.neuron_label(i),
                                       "role": top.roles[i], "tau": float(p.tau[i])}
                                      for i in range(top.n_neurons)]}
            return {
                "version": self.version,
                "genome": genome,
                "genome_dir": str(self.library.folder), "note": self.note,
                "lesion_unavailable": self.lesion_unavailable(),
                "controls": {"speed": "max" if c.speed is None else c.speed,
                             "sensor_noise": c.sensor_noise, "motor_noise": c.motor_noise, "seed": c.seed,
                             "session": c.session, "tn0": list(c.tn0),
                             "bn_clamp": None if c.bn_clamp is None else list(c.bn_clamp),
                             "cut_upper": c.cut_upper, "cut_lower": c.cut_lower},
                "limits": {"tn0": list(TN0_RANGE), "bn_clamp": list(BN_CLAMP_RANGE),
                           "speed": list(SPEED_RANGE), "sessions": N_SESSIONS,
                           "max_steps": MAX_STEPS, "max_step_request": MAX_STEP_REQUEST},
                "trial": self.trial_status() if self.run is not None else None,
                "history": list(self.history[-10:]),
                "maps": {k: {key: v[key] for key in ("job", "grid", "genome")}
                         for k, v in self.maps.items()},
            }

    def trace(self, since: int = 0, trial_id: int | None = None) -> dict:
        """Per-step record of the current trial from step ``since`` up to the shown step."""
        with self.lock:
            run = self._need_run()
            if trial_id is not None and trial_id != run.id:
                raise NotFound(f"trial {trial_id} is not the current trial ({run.id}); "
                               "only the current trial's trace is kept")
            if isinstance(since, bool) or not isinstance(since, int) or since < 0:
                raise LabError(f"since must be a step number >= 0, got {since!r}")
            t = run.trial
            upto = min(int(math.floor(run.position + 1e-9)), t.steps)
            lo = min(since, upto)
            top = t.top
            # the engine's events (turns, P1 / P2, goal, collision, timeout) up to the shown
            # step, and the cuts and clamps applied while the trial ran
            engine_events = (run.result["events"] if run.result is not None
                             else t.result().trace.events)
            events = [e for e in engine_events if e["step"] < upto]
            events += [e for e in run.events if e["step"] <= upto]
            return {"trial_id": run.id, "since": lo, "upto": upto, "done": run.result is not None,
                    "neurons": [{"index": i, "label": top.neuron_label(i), "role": top.roles[i]}
                                for i in range(top.n_neurons)],
                    "act": t.tr_act[lo:upto].tolist(), "gamma": t.tr_gamma[lo:upto].tolist(),
                    "inputs": t.tr_inputs[lo:upto].tolist(),
                    "commands": t.tr_cmd[lo:upto].tolist(),
                    "pose": t.tr_pose[lo:upto].tolist(),
                    "events": sorted(events, key=lambda e: e["step"])}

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
        with self.lock:
            entry = self.maps.get(kind)
            if entry is None:
                raise NotFound(f"no {kind.upper()} map yet for genome {self.genome_name!r}: "
                               f"POST /api/maps/{kind} computes one")
            return entry

    def store_map(self, kind: str, genome_name: str, entry: dict) -> bool:
        """Keep a finished map if it belongs to the current genome."""
        with self.lock:
            if genome_name != self.genome_name:
                return False
            self.maps[kind] = entry
            self._touch()
            return True
