"""The running trial: a trial's setup, its schedule of cuts and clamps, and a view of it.

A ``TrialSetup`` is everything a trial starts from: the TN initial states (a session's evolved
pair or any pair), a BN clamp (of BN1, BN2, or of another bottleneck's pair), the level cuts
(upper, lower, and any other cut of a bottleneck: a three-level network's middle level), noise,
seed, whether it ends at P1 / P2, and a *schedule*: typed events (``LevelCut``, ``BnClamp``)
that change the cuts or the clamp at given steps. It is checked once, on construction, against
the engine's ranges (``TN0_RANGE`` of the genome table, ``BN_CLAMP_RANGE``, seeds in
[0, 2^63), steps in [0, MAX_STEPS), bottlenecks 0..MAX_BOTTLENECKS - 1).

``ScheduledTrial`` runs one setup a step at a time (``engine.trial.LiveTrial``): before each
step it applies the scheduled events that fall due, and ``change_levels`` / ``change_clamp``
apply a change made *now* (by a user, while the trial runs) from the next step on. Both kinds
are recorded as ``AppliedChange`` in the trial's own record, so that nothing outside the trial
keeps a copy of its cut state: callers read ``view()`` (step, pose, outcome, levels, changes),
``record(lo, hi)`` (the per-step activity), ``marks(upto)`` (every event of the trace, built
here and nowhere else) and ``replay_schedule()`` (the setup's schedule and the changes made
live: with the setup, all it takes to run the same trial again, step for step).

A change takes effect at the next control step: an event at step k is applied before step k
is computed, exactly as a live change made while the trial stands at step k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar, Union

import numpy as np

from . import kernels as K
from .conditions import Conditions
from .constants import BN_CLAMP_RANGE, MAX_STEPS
from .genome import genome_table
from .network import BOTTLENECK_SIDES, MAX_BOTTLENECKS, NetworkParams, Topology
from .trial import (
    SENSORS,
    Lesion,
    LesionError,
    LiveTrial,
    Trace,
    TrialResult,
    clamp_arrays,
    kernel_maze,
    lesion_masks,
    outcome_name,
)

#: Seeds of the noise streams: what splitmix64 and the JSON of a URL both carry exactly.
SEED_RANGE = (0, 2 ** 63)  # lo included, hi excluded


class TrialSetupError(ValueError):
    """A trial setup or schedule event outside the engine's ranges; the message says which."""


def tn0_range() -> tuple[float, float]:
    """The TN initial-state range: the genome table's ``tn0`` field (both networks share it)."""
    f = genome_table("bottleneck").field("tn0")
    return float(f.lo), float(f.hi)


def n_sessions() -> int:
    """Evolved TN pairs per genome: the rows of the genome table's ``tn0`` field."""
    return int(genome_table("bottleneck").field("tn0").shape[0])


# --- checks (the request schemas of the app call these too) -----------------------------------

def check_pair(name: str, value, lo: float, hi: float) -> tuple[float, float]:
    """Two finite numbers in [lo, hi], or ``TrialSetupError`` naming the one that is not."""
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TrialSetupError(f"{name} must be two numbers, got {value!r}") from None
    for label, v in (("first", a), ("second", b)):
        if not math.isfinite(v) or not lo <= v <= hi:
            raise TrialSetupError(f"{name}: the {label} value {v:g} is outside [{lo:g}, {hi:g}]")
    return a, b


def check_tn0(value) -> tuple[float, float]:
    """TN initial states within the genome table's ``tn0`` range."""
    return check_pair("TN initial states", value, *tn0_range())


def check_bn_clamp(value) -> tuple[float, float]:
    """BN clamp values (gamma of BN1, BN2) within ``BN_CLAMP_RANGE``."""
    return check_pair("BN clamp", value, *BN_CLAMP_RANGE)


def check_seed(seed) -> int:
    """A noise seed: an integer (not a bool) in [0, 2^63)."""
    lo, hi = SEED_RANGE
    if isinstance(seed, bool) or not isinstance(seed, int) or not lo <= seed < hi:
        raise TrialSetupError(f"seed must be an integer in [0, 2^63), got {seed!r}")
    return seed


def check_session(session, count: int | None = None) -> int:
    """A session number 1..count (default: the genome table's number of TN pairs)."""
    count = n_sessions() if count is None else count
    if isinstance(session, bool) or not isinstance(session, int) or not 1 <= session <= count:
        raise TrialSetupError(f"session must be an integer 1-{count}, got {session!r}")
    return session


def check_step(step, where: str | None = None) -> int:
    """A control step 0..MAX_STEPS - 1 (``where`` prefixes the message)."""
    if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < MAX_STEPS:
        prefix = f"{where}: " if where else ""
        raise TrialSetupError(f"{prefix}step must be an integer 0-{MAX_STEPS - 1}, "
                              f"got {step!r}")
    return step


def check_bottleneck(b, where: str = "bottleneck") -> int:
    """A bottleneck index (lowest first): an integer (not a bool) 0..MAX_BOTTLENECKS - 1.
    Whether the loaded network has that bottleneck is the network's question
    (``lesion_masks`` / ``clamp_arrays``: a ``LesionError``)."""
    if isinstance(b, bool) or not isinstance(b, int) or not 0 <= b < MAX_BOTTLENECKS:
        raise TrialSetupError(f"{where} must be an integer 0-{MAX_BOTTLENECKS - 1} (0: BN1-BN2, "
                              f"the pair next to the motors), got {b!r}")
    return b


def check_bottleneck_cuts(value) -> tuple[tuple[int, str], ...]:
    """Cuts of bottlenecks, ``[[bottleneck, "below" | "above"], ...]``, as a sorted tuple of
    (index, side) pairs, each once (None: none)."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise TrialSetupError("cut_bottlenecks must be a list of [bottleneck, side] pairs, "
                              f"got {value!r}"[:200])
    cuts = set()
    for k, c in enumerate(value):
        if not isinstance(c, (list, tuple)) or len(c) != 2:
            raise TrialSetupError(f"cut_bottlenecks[{k}] must be a pair [bottleneck, side], "
                                  f"got {c!r}"[:200])
        b = check_bottleneck(c[0], f"cut_bottlenecks[{k}]: the bottleneck")
        if c[1] not in BOTTLENECK_SIDES:
            raise TrialSetupError(f"cut_bottlenecks[{k}]: the side must be 'below' or 'above', "
                                  f"got {c[1]!r}"[:200])
        cuts.add((b, c[1]))
    return tuple(sorted(cuts, key=lambda c: (c[0], BOTTLENECK_SIDES.index(c[1]))))


def levels_unavailable(top: Topology) -> str | None:
    """Why level cuts and BN clamps do not apply to this topology (None: they do)."""
    try:
        lesion_masks(top, Lesion(cut_upper=True))
    except LesionError as e:
        return str(e)
    return None


# --- schedule events ---------------------------------------------------------------------------

@dataclass(frozen=True)
class LevelCut:
    """From ``step`` on, the levels are cut as given (the whole cut state): the upper and the
    lower level, and ``cut_bottlenecks``, any other cut of a bottleneck as (index, ``"below"``
    or ``"above"``) (``engine.trial.Lesion``; a three-level network's middle level)."""

    step: int
    cut_upper: bool = False
    cut_lower: bool = False
    cut_bottlenecks: tuple[tuple[int, str], ...] = ()
    kind: ClassVar[str] = "lesion"

    def __post_init__(self):
        check_step(self.step)
        if not isinstance(self.cut_upper, bool) or not isinstance(self.cut_lower, bool):
            raise TrialSetupError("cut_upper and cut_lower must be true or false")
        object.__setattr__(self, "cut_bottlenecks", check_bottleneck_cuts(self.cut_bottlenecks))

    @property
    def lesion(self) -> Lesion:
        """The ``Lesion`` this event puts in place."""
        return Lesion(cut_upper=self.cut_upper, cut_lower=self.cut_lower,
                      cut_bottlenecks=self.cut_bottlenecks)

    @property
    def needs_levels(self) -> bool:
        """Whether the event cuts anything (only a network with levels can be cut)."""
        return self.cut_upper or self.cut_lower or bool(self.cut_bottlenecks)

    def to_dict(self) -> dict:
        """The event as JSON: ``{"step", "kind": "lesion", "cut_upper", "cut_lower"}``, with
        ``"cut_bottlenecks": [[index, side], ...]`` where it has any."""
        d = {"step": self.step, "kind": self.kind, "cut_upper": self.cut_upper,
             "cut_lower": self.cut_lower}
        if self.cut_bottlenecks:
            d["cut_bottlenecks"] = [list(c) for c in self.cut_bottlenecks]
        return d


@dataclass(frozen=True)
class BnClamp:
    """From ``step`` on, the BNs are held at ``bn`` (gamma of BN1, BN2); None releases them.

    ``bottleneck`` names the pair held (0, the default: BN1, BN2; 1: a three-level network's
    BN3, BN4); a release has bottleneck 0.
    """

    step: int
    bn: tuple[float, float] | None = None
    bottleneck: int = 0
    kind: ClassVar[str] = "clamp"

    def __post_init__(self):
        check_step(self.step)
        check_bottleneck(self.bottleneck)
        if self.bn is not None:
            object.__setattr__(self, "bn", check_bn_clamp(self.bn))
        else:
            object.__setattr__(self, "bottleneck", 0)

    @property
    def needs_levels(self) -> bool:
        """Whether the event clamps (only a network with bottleneck neurons can be clamped)."""
        return self.bn is not None

    def to_dict(self) -> dict:
        """The event as JSON: ``{"step", "kind": "clamp", "bn": [BN1, BN2] or null}``, with
        ``"bottleneck"`` where it holds another pair than BN1, BN2."""
        d = {"step": self.step, "kind": self.kind,
             "bn": None if self.bn is None else list(self.bn)}
        if self.bottleneck:
            d["bottleneck"] = self.bottleneck
        return d


ScheduleEvent = Union[LevelCut, BnClamp]
EVENT_KINDS: dict[str, type] = {LevelCut.kind: LevelCut, BnClamp.kind: BnClamp}
_EVENT_FIELDS = {LevelCut.kind: {"cut_upper", "cut_lower", "cut_bottlenecks"},
                 BnClamp.kind: {"bn", "bottleneck"}}


def event_from_dict(d, where: str = "event") -> ScheduleEvent:
    """One event from its JSON form (``LevelCut.to_dict`` / ``BnClamp.to_dict``), checked."""
    if not isinstance(d, dict):
        raise TrialSetupError(f"{where} must be an object with step and kind")
    step = check_step(d.get("step"), where)
    kind = d.get("kind")
    if kind not in EVENT_KINDS:
        raise TrialSetupError(f"{where}: kind must be 'lesion' or 'clamp', got {kind!r}")
    extra = set(d) - {"step", "kind"} - _EVENT_FIELDS[kind]
    if extra:
        raise TrialSetupError(f"{where}: unknown field(s) {', '.join(sorted(extra))}")
    try:
        if kind == LevelCut.kind:
            return LevelCut(step, d.get("cut_upper", False), d.get("cut_lower", False),
                            d.get("cut_bottlenecks", ()))
        return BnClamp(step, d.get("bn"), d.get("bottleneck", 0))
    except TrialSetupError as e:
        raise TrialSetupError(f"{where}: {e}") from None


def schedule_from_dicts(events) -> tuple[ScheduleEvent, ...]:
    """A schedule from a JSON list of events, sorted by step (order kept within a step)."""
    if events is None:
        return ()
    if not isinstance(events, (list, tuple)):
        raise TrialSetupError("schedule must be a list of events")
    out = [e if isinstance(e, (LevelCut, BnClamp)) else event_from_dict(e, f"schedule[{i}]")
           for i, e in enumerate(events)]
    return tuple(sorted(out, key=lambda e: e.step))


# --- the setup ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrialSetup:
    """Everything a trial starts from, checked on construction; ``reset`` replays it exactly.

    ``cut_bottlenecks`` are the cuts other than the upper and the lower level (``LevelCut``);
    ``clamp_bottleneck`` is the pair ``bn_clamp`` holds (0: BN1, BN2; 1: BN3, BN4).
    """

    tn0: tuple[float, float]
    session: int | None = None  # the session whose evolved pair ``tn0`` is (None: any pair)
    bn_clamp: tuple[float, float] | None = None
    cut_upper: bool = False
    cut_lower: bool = False
    sensor_noise: bool = False
    motor_noise: bool = False
    seed: int = 0
    stop_at_checkpoint: bool = False
    schedule: tuple[ScheduleEvent, ...] = field(default=())
    cut_bottlenecks: tuple[tuple[int, str], ...] = ()
    clamp_bottleneck: int = 0

    def __post_init__(self):
        object.__setattr__(self, "tn0", check_tn0(self.tn0))
        if self.session is not None:
            check_session(self.session)
        if self.bn_clamp is not None:
            object.__setattr__(self, "bn_clamp", check_bn_clamp(self.bn_clamp))
        for name in ("cut_upper", "cut_lower", "sensor_noise", "motor_noise",
                     "stop_at_checkpoint"):
            object.__setattr__(self, name, bool(getattr(self, name)))
        check_seed(self.seed)
        object.__setattr__(self, "schedule", schedule_from_dicts(self.schedule))
        object.__setattr__(self, "cut_bottlenecks", check_bottleneck_cuts(self.cut_bottlenecks))
        check_bottleneck(self.clamp_bottleneck, "clamp_bottleneck")
        if self.bn_clamp is None:
            object.__setattr__(self, "clamp_bottleneck", 0)

    @property
    def lesion(self) -> Lesion:
        """The cuts the trial starts with."""
        return Lesion(cut_upper=self.cut_upper, cut_lower=self.cut_lower,
                      cut_bottlenecks=self.cut_bottlenecks)

    def level_uses(self) -> list[str]:
        """What of this setup needs a network with levels: "clamping the BNs" and / or
        "cutting a level" (empty: it runs on any network)."""
        uses = []
        if self.bn_clamp is not None or any(
                isinstance(e, BnClamp) and e.needs_levels for e in self.schedule):
            uses.append("clamping the BNs")
        if self.cut_upper or self.cut_lower or self.cut_bottlenecks or any(
                isinstance(e, LevelCut) and e.needs_levels for e in self.schedule):
            uses.append("cutting a level")
        return uses

    def again(self) -> "TrialSetup":
        """The same setup (a fresh trial of it starts from home)."""
        return replace(self)

    def to_dict(self) -> dict:
        """The setup as JSON (what ``/api/trial`` shows and a shared URL encodes)."""
        return {"tn0": list(self.tn0), "session": self.session,
                "bn_clamp": None if self.bn_clamp is None else list(self.bn_clamp),
                "cut_upper": self.cut_upper, "cut_lower": self.cut_lower,
                "sensor_noise": self.sensor_noise, "motor_noise": self.motor_noise,
                "seed": self.seed, "stop_at_checkpoint": self.stop_at_checkpoint,
                "schedule": [e.to_dict() for e in self.schedule],
                "cut_bottlenecks": [list(c) for c in self.cut_bottlenecks],
                "clamp_bottleneck": self.clamp_bottleneck}


# --- the record of changes --------------------------------------------------------------------

def _level_action(before: Lesion, after: Lesion, top: Topology) -> str:
    parts = [("cut " if now else "uncut ") + level
             for level, was, now in (("upper", before.cut_upper, after.cut_upper),
                                     ("lower", before.cut_lower, after.cut_lower)) if was != now]
    was, now = set(before.cut_bottlenecks), set(after.cut_bottlenecks)
    for b, side in sorted(was ^ now, key=lambda c: (c[0], BOTTLENECK_SIDES.index(c[1]))):
        parts.append(f"{'cut' if (b, side) in now else 'uncut'} {top.bottleneck_label(b)} "
                     f"from {side}")
    return ", ".join(parts)


def _clamp_action(bn, bottleneck: int, top: Topology) -> str:
    if bn is None:
        return "unclamp"
    return "clamp" if bottleneck == 0 else f"clamp {top.bottleneck_label(bottleneck)}"


@dataclass(frozen=True)
class AppliedChange:
    """A cut or clamp that changed the running trial: the event (its step is the step it took
    effect at), whether it came from the setup's schedule or was made live, and what it did
    ("cut lower", "uncut upper", "clamp", "unclamp")."""

    event: ScheduleEvent
    scheduled: bool
    action: str

    def to_dict(self) -> dict:
        """The event as JSON, with ``"scheduled": true`` for one from the setup's schedule."""
        d = self.event.to_dict()
        if self.scheduled:
            d = {"step": d.pop("step"), "kind": d.pop("kind"), "scheduled": True, **d}
        return d

    def mark(self) -> dict:
        """The trace mark of this change: its JSON and what it did."""
        return {**self.to_dict(), "action": self.action}


@dataclass(frozen=True)
class TrialView:
    """What a running trial shows: where it stands, its levels now and the changes so far."""

    step: int
    pose: tuple[float, float, float]  # x_mm, y_mm, heading_rad after the last step
    done: bool
    outcome: int | None  # as TrialResult.outcome once done, else None
    outcome_name: str  # "running" until done
    lesion: Lesion
    bn_clamp: tuple[float, float] | None
    exits: tuple[tuple[int, str, int], ...]
    p_first: str
    changes: tuple[AppliedChange, ...]
    clamp_bottleneck: int = 0  # the pair ``bn_clamp`` holds (0: BN1, BN2)


# --- the running trial ------------------------------------------------------------------------

class ScheduledTrial:
    """One trial of a ``TrialSetup``, advanced a step at a time with its schedule applied.

    ``LesionError`` if the setup, or any event of its schedule, cuts or clamps what the
    network does not have (a network without levels, a bottleneck it lacks): checked here,
    before the first step, so that no scheduled event fails later. Cuts are kept in the
    network's one form (``Lesion.canonical``): a cut of BN1-BN2 from below *is* "cut lower".
    """

    def __init__(self, params: NetworkParams, conditions: Conditions, setup: TrialSetup, *,
                 max_steps: int = MAX_STEPS):
        self.setup = setup
        self.conditions = conditions
        self.topology = top = params.topology
        for e in setup.schedule:
            if isinstance(e, LevelCut):
                lesion_masks(top, e.lesion)
            else:
                clamp_arrays(top, e.bn, e.bottleneck)
        self._trial = LiveTrial(params, conditions, tn0=setup.tn0,
                                sensor_noise=setup.sensor_noise, motor_noise=setup.motor_noise,
                                seed=setup.seed, bn_clamp=setup.bn_clamp,
                                clamp_bottleneck=setup.clamp_bottleneck,
                                lesion=setup.lesion.canonical(len(top.bottlenecks)),
                                stop_at_checkpoint=setup.stop_at_checkpoint, max_steps=max_steps)
        self._due = 0  # events of setup.schedule applied (or passed) so far
        self._changes: list[AppliedChange] = []
        self._apply_due()  # events at step 0

    # --- reading -------------------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Control steps computed so far."""
        return self._trial.steps

    @property
    def done(self) -> bool:
        """Whether the trial has ended (goal, collision, timeout or P1 / P2)."""
        return self._trial.done

    @property
    def lesion(self) -> Lesion:
        """The cuts in place now (for the next step)."""
        return self._trial.lesion

    @property
    def bn_clamp(self) -> tuple[float, float] | None:
        """The BN clamp in place now (for the next step)."""
        return self._trial.bn_clamp

    @property
    def clamp_bottleneck(self) -> int:
        """The pair the BN clamp holds now (0: BN1, BN2; 0 also when nothing is held)."""
        return self._trial.clamp_bottleneck

    def view(self) -> TrialView:
        """Step, pose, outcome, levels and changes, as one frozen value."""
        t = self._trial
        res = t.outcome if t.done else None
        name = "running" if res is None else outcome_name(res)
        return TrialView(t.steps, t.pose, t.done, res, name, t.lesion, t.bn_clamp,
                         tuple(t.exit_list()), t.p_first, tuple(self._changes),
                         t.clamp_bottleneck)

    def record(self, lo: int = 0, hi: int | None = None) -> Trace:
        """Steps ``lo``..``hi`` (default: all so far) of the per-step record, copied."""
        return self._trial.record(lo, hi)

    def poses(self, upto: int | None = None) -> np.ndarray:
        """(k, 3) pose after each of the first ``upto`` steps (a read-only view)."""
        return self._trial.poses(upto)

    def marks(self, upto: int | None = None) -> list[dict]:
        """Every event of the trace up to step ``upto`` (default: all so far), sorted by step:
        the engine's turns, P1 / P2 and end (``LiveTrial.events``, before ``upto``) and the cuts
        and clamps applied (at or before ``upto``, as they take effect at that step)."""
        upto = self.steps if upto is None else upto
        out = [e for e in self._trial.events() if e["step"] < upto]
        out += [c.mark() for c in self._changes if c.event.step <= upto]
        return sorted(out, key=lambda e: e["step"])

    def replay_schedule(self) -> list[ScheduleEvent]:
        """Every cut and clamp of this trial with its step: the setup's schedule and the
        changes made live. With the setup, all it takes to run the same trial again."""
        made = [c.event for c in self._changes if not c.scheduled]
        return sorted(list(self.setup.schedule) + made, key=lambda e: e.step)

    def result(self) -> TrialResult:
        """The trial's result and full trace (call once it is done)."""
        return self._trial.result()

    # --- advancing -----------------------------------------------------------------------
    def advance_to(self, target: int) -> None:
        """Compute steps until ``target`` steps are done or the trial ends, applying each
        scheduled event before the step it falls due at."""
        t = self._trial
        while not t.done and t.steps < target:
            self._apply_due()
            t.advance(1)  # one step at a time: LiveTrial then records the P1/P2 step exactly

    def _apply_due(self) -> None:
        plan, t = self.setup.schedule, self._trial
        while self._due < len(plan) and plan[self._due].step <= t.steps:
            e = plan[self._due]
            self._due += 1
            if not t.done:
                self._apply(replace(e, step=t.steps), scheduled=True)

    def _apply(self, event: ScheduleEvent, scheduled: bool) -> bool:
        t = self._trial
        if isinstance(event, LevelCut):
            lesion = event.lesion.canonical(len(self.topology.bottlenecks))
            if lesion == t.lesion:
                return False
            action = _level_action(t.lesion, lesion, self.topology)
            t.set_lesion(lesion)  # LesionError (nothing changed) for a cut it does not have
            event = replace(event, cut_upper=lesion.cut_upper, cut_lower=lesion.cut_lower,
                            cut_bottlenecks=lesion.cut_bottlenecks)
        else:
            if (event.bn, event.bottleneck) == (t.bn_clamp, t.clamp_bottleneck):
                return False
            action = _clamp_action(event.bn, event.bottleneck, self.topology)
            t.set_clamp(event.bn, event.bottleneck)
        self._changes.append(AppliedChange(event, scheduled, action))
        return True

    # --- changes made now ------------------------------------------------------------------
    def change_levels(self, cut_upper: bool | None = None, cut_lower: bool | None = None,
                      cut_bottlenecks=None) -> bool:
        """Cut or restore a level from the next step on (None: as it is); ``cut_bottlenecks``
        (None: as they are) replaces the other bottleneck cuts (``LevelCut``). Whether the
        trial changed (False once it is done, or if it already had these cuts);
        ``LesionError`` (and no change) for a cut the network does not have."""
        if self.done:
            return False
        now = self._trial.lesion
        event = LevelCut(self.steps, now.cut_upper if cut_upper is None else bool(cut_upper),
                         now.cut_lower if cut_lower is None else bool(cut_lower),
                         now.cut_bottlenecks if cut_bottlenecks is None else cut_bottlenecks)
        return self._apply(event, scheduled=False)

    def change_clamp(self, bn, bottleneck: int = 0) -> bool:
        """Hold the BNs of bottleneck ``bottleneck`` (default 0: BN1, BN2) at ``bn`` (None
        releases them) from the next step on; whether the trial changed."""
        if self.done:
            return False
        return self._apply(BnClamp(self.steps, bn, bottleneck), scheduled=False)


# --- sensing at any pose --------------------------------------------------------------------

def sense_at(conditions: Conditions, pose) -> np.ndarray:
    """(8,) noise-free IR readings of a robot at ``pose`` (x_mm, y_mm, heading_rad) in the maze
    of ``conditions``: what its rays touch (the scene draws them between two steps)."""
    walls, grid, cell_start, cell_walls = kernel_maze(conditions)[:4]
    out = np.zeros(SENSORS.shape[1])
    x, y, h = pose
    K.sense(float(x), float(y), math.cos(h), math.sin(h), SENSORS,
            float(conditions.sensor_range_mm), walls, grid, cell_start, cell_walls, out)
    return out
