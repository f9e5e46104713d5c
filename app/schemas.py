"""The request bodies of the lab's HTTP API: pydantic models, only here at the HTTP edge.

Every bound comes from the engine's tables or from ``app.limits`` (the same place the page's
limits come from): TN pairs from the genome table's ``tn0`` field, BN clamps from
``BN_CLAMP_RANGE``, grids and windows from ``engine.analysis``, conditions from
``CONDITION_TABLE``, seeds from ``engine.live.SEED_RANGE``. The checks are the engine's own
functions, so a value refused here is refused with the engine's message, and one accepted here
is one the engine takes. Bounds also appear in the OpenAPI schema (``/docs``).

Every body is strict (issue 13 item 3): a field takes its own JSON type only, so ``"5"`` is not
5 and ``true`` is not 1 (pydantic's strict mode; a pair or window is a JSON array of numbers,
an integer counts as a number), unknown fields are refused, and every string and list has a
bound: names of genomes, runs and library entries at most ``MAX_NAME`` characters (genome
names of the library at most 100, by their own pattern), seeds in [0, 2^63), schedules at most
``MAX_SCHEDULE_EVENTS`` events. A value accepted here does not fail later for a reason that
could have been seen at the door.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Strict,
    Tag,
    WithJsonSchema,
    model_validator,
)

from app.lab.pacing import check_speed, speed_shape_message
from app.library import check_name
from app.limits import (
    DIMENSION_LEVELS_RANGE,
    DIMENSION_POINTS,
    DIMENSION_POINTS_RANGE,
    GRID_RANGE,
    MAX_CONDITION_TEXT,
    MAX_GENERATIONS,
    MAX_GENOME_REF,
    MAX_NAME,
    MAX_REPEATS,
    MAX_SCHEDULE_EVENTS,
    MAX_SETTINGS,
    MAX_STEP_REQUEST,
    MIN_DIMENSION_WIDTH,
    SPEED_RANGE,
)
from engine.analysis import DEFAULT_WINDOW, check_grid, check_window
from engine.conditions import Conditions
from engine.constants import BN_CLAMP_RANGE, MAX_STEPS
from engine.evolution import RunConfig
from engine.live import (
    SEED_RANGE,
    check_bn_clamp,
    check_bottleneck,
    check_seed,
    check_session,
    check_step,
    check_tn0,
    n_sessions,
    schedule_from_dicts,
    tn0_range,
)
from engine.network import BOTTLENECK_SIDES, MAX_BOTTLENECKS, NETWORK_KINDS


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


def _number_in(lo: float, hi: float):
    return WithJsonSchema({"type": "number", "minimum": lo, "maximum": hi})


def _lab_check(check):
    """A validator from a check function of the lab (``LabError``): pydantic reports it as a
    422 with the check's message; the value passes unchanged."""
    from app.errors import LabError

    def validate(value):
        try:
            check(value)
        except LabError as e:
            raise ValueError(e.message) from None
        return value
    return AfterValidator(validate)


# a pair or window is a JSON array (Strict(False) on the tuple) of strict numbers
Number = Annotated[float, Strict()]
_TN = tn0_range()
TnPair = Annotated[tuple[Annotated[Number, _number_in(*_TN)], Annotated[Number, _number_in(*_TN)]],
                   Strict(False), AfterValidator(check_tn0)]
BnPair = Annotated[tuple[Annotated[Number, _number_in(*BN_CLAMP_RANGE)],
                         Annotated[Number, _number_in(*BN_CLAMP_RANGE)]],
                   Strict(False), AfterValidator(check_bn_clamp)]
# a genome's name (a name the library does not hold: 404 with the names it holds)
GenomeName = Annotated[str, Field(min_length=1, max_length=MAX_GENOME_REF)]
# a genome's behaviour (network, bits, conditions): app.lab.maps.fingerprint
Fingerprint = Annotated[str, Field(pattern=r"^[0-9a-f]{40}$")]  # Rust regex: $ ends the text
# a run's name: at most MAX_NAME characters here, then the engine's rule as the request is
# answered (RunNameError: 400)
RunName = Annotated[str, Field(max_length=MAX_NAME)]
# [0, 2^63) as exclusiveMaximum: the OpenAPI model writes bounds as floats, and 2^63 is one
Seed = Annotated[int, AfterValidator(check_seed),
                 WithJsonSchema({"type": "integer", "minimum": SEED_RANGE[0],
                                 "exclusiveMaximum": SEED_RANGE[1]})]
Session = Annotated[int, AfterValidator(check_session),
                    WithJsonSchema({"type": "integer", "minimum": 1, "maximum": n_sessions()})]
Grid = Annotated[int, AfterValidator(check_grid),
                 WithJsonSchema({"type": "integer", "minimum": GRID_RANGE[0],
                                 "maximum": GRID_RANGE[1]})]
Window = Annotated[tuple[Number, Number, Number, Number], Strict(False),
                   AfterValidator(check_window)]


def _speed_shape(value):
    """A number or "max", or one message that says so (not one per member of the union,
    each tagged with its type)."""
    if value == "max" or (isinstance(value, (int, float)) and not isinstance(value, bool)):
        return value
    raise ValueError(speed_shape_message(value))


Speed = Annotated[Union[Number, Literal["max"]], BeforeValidator(_speed_shape),
                  _lab_check(check_speed)]
def _check_generation(n: int) -> int:
    if not 0 <= n < MAX_GENERATIONS:
        raise ValueError(f"generation must be a whole number 0-{MAX_GENERATIONS - 1}, got {n}")
    return n


def _check_generations(n: int) -> int:
    if n < 1:
        raise ValueError(f"generations must be at least 1, got {n}")
    if n > MAX_GENERATIONS:
        raise ValueError(f"generations must be at most {MAX_GENERATIONS}, got {n}")
    return n


def _check_run_seed(n: int) -> int:
    if n < 0:
        raise ValueError(f"seed must be a non-negative integer, got {n}")
    return check_seed(n)


Generation = Annotated[int, AfterValidator(_check_generation),
                       WithJsonSchema({"type": "integer", "minimum": 0,
                                       "maximum": MAX_GENERATIONS - 1})]
Generations = Annotated[int, AfterValidator(_check_generations),
                        WithJsonSchema({"type": "integer", "minimum": 1,
                                        "maximum": MAX_GENERATIONS})]
RunSeed = Annotated[int, AfterValidator(_check_run_seed),
                    WithJsonSchema({"type": "integer", "minimum": SEED_RANGE[0],
                                    "exclusiveMaximum": SEED_RANGE[1]})]
Step = Annotated[int, AfterValidator(check_step),
                 WithJsonSchema({"type": "integer", "minimum": 0, "maximum": MAX_STEPS - 1})]
# a bottleneck (lowest first: 0 is BN1-BN2, next to the motors; 1 a three-level network's
# BN3-BN4); whether the loaded genome has it is the lab's question (409 with the reason)
BottleneckIndex = Annotated[int, AfterValidator(check_bottleneck),
                            WithJsonSchema({"type": "integer", "minimum": 0,
                                            "maximum": MAX_BOTTLENECKS - 1})]
# one cut of a bottleneck: [index, "below" | "above"] (a JSON array)
BottleneckCut = Annotated[tuple[BottleneckIndex, Literal[BOTTLENECK_SIDES]], Strict(False)]
# at most every cut once, twice over (a list may repeat a cut; the engine keeps it once)
BottleneckCuts = Annotated[list[BottleneckCut], Field(max_length=4 * MAX_BOTTLENECKS)]
_CUTS_HELP = ("other cuts of a bottleneck, [[index, 'below' | 'above'], ...] (0: BN1-BN2, 1: "
              "BN3-BN4 of a three-level genome; [0, 'below'] is cut_lower, the highest from "
              "'above' cut_upper)")


def _check_steps(n: int) -> int:
    if not 1 <= n <= MAX_STEP_REQUEST:
        raise ValueError(f"steps must be an integer 1-{MAX_STEP_REQUEST}, got {n!r}")
    return n


def _check_repeats(n: int) -> int:
    if not 1 <= n <= MAX_REPEATS:
        raise ValueError(f"repeats must be 1-{MAX_REPEATS}, got {n}")
    return n


class GenomeChoice(_Body):
    """Load a genome of the library."""

    name: GenomeName = Field(description="a genome's name in the library (a file name "
                                         "without .json, or run:RUN:GEN)")


class ControlsPatch(_Body):
    """Speed (now), noise, seed and TN sliders (next trial); absent fields stay as they are."""

    speed: Optional[Speed] = Field(
        None, description=f"times real time, {SPEED_RANGE[0]:g}-{SPEED_RANGE[1]:g} "
                          "(1 = one control step per control step of time), or 'max'")
    sensor_noise: Optional[bool] = None
    motor_noise: Optional[bool] = None
    seed: Optional[Seed] = Field(None, description="noise seed of the next trials")
    tn0: Optional[TnPair] = Field(None, description="TN slider values (next trial)")

    @model_validator(mode="after")
    def _speed_given_is_a_speed(self):
        if "speed" in self.model_fields_set and self.speed is None:
            raise ValueError(f"speed must be a number {SPEED_RANGE[0]:g}-{SPEED_RANGE[1]:g} "
                             "or 'max'")
        return self


class LesionEvent(_Body):
    """From ``step`` on, the levels are cut as given."""

    step: Step
    kind: Literal["lesion"]
    cut_upper: bool = False
    cut_lower: bool = False
    cut_bottlenecks: BottleneckCuts = Field([], description=_CUTS_HELP)


class ClampEvent(_Body):
    """From ``step`` on, the BNs are held at ``bn`` (null: released)."""

    step: Step
    kind: Literal["clamp"]
    bn: Optional[BnPair] = None
    bottleneck: BottleneckIndex = Field(0, description="the pair held: 0 BN1, BN2; 1 BN3, BN4")


def _event_kind(v):
    kind = v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)
    return kind if kind in ("lesion", "clamp") else None


ScheduleEvent = Annotated[
    Union[Annotated[LesionEvent, Tag("lesion")], Annotated[ClampEvent, Tag("clamp")]],
    Discriminator(_event_kind, custom_error_type="event_kind",
                  custom_error_message="kind must be 'lesion' or 'clamp'")]


def _check_schedule(events):
    if events is None:
        return None
    return list(schedule_from_dicts([e.model_dump() for e in events]))


class TrialStart(_Body):
    """A trial from home; absent fields come from the lab's controls."""

    session: Optional[Session] = Field(None, description="start from this evolved TN pair")
    tn0: Optional[TnPair] = Field(None, description="or from these TN initial states")
    bn_clamp: Optional[BnPair] = Field(None, description="BN gammas held from the start; "
                                       "null: none; absent: the lab's clamp control")
    cut_upper: Optional[bool] = None
    cut_lower: Optional[bool] = None
    cut_bottlenecks: Optional[BottleneckCuts] = Field(
        None, description=_CUTS_HELP + "; absent: the lab's, or none where cut_upper or "
                                       "cut_lower is given")
    clamp_bottleneck: Optional[BottleneckIndex] = Field(
        None, description="the pair bn_clamp holds (0: BN1, BN2; 1: BN3, BN4); absent: the "
                          "lab's, or 0 where bn_clamp is given")
    stop_at_checkpoint: bool = Field(False, description="end the trial at P1 / P2 (BN map)")
    play: bool = True
    origin: Literal["controls", "session", "tn-map", "bn-map", "repeat", "url", "script"] = "script"
    genome: Optional[GenomeName] = Field(None, description="load this genome first (a shared "
                                                          "URL)")
    genome_fingerprint: Optional[Fingerprint] = Field(
        None, description="run only if the genome (``genome``, else the current one) is still "
                          "the one of this fingerprint (/api/state's genome.fingerprint), else "
                          "409: a repeat's seed replayed under a genome replaced under its name")
    sensor_noise: Optional[bool] = Field(None, description="sensor noise of this trial and "
                                         "the next ones (absent: the lab's control)")
    motor_noise: Optional[bool] = None
    seed: Optional[Seed] = Field(None, description="noise seed of this trial and the next ones")
    schedule: Annotated[Optional[list[ScheduleEvent]],
                        Field(max_length=MAX_SCHEDULE_EVENTS),
                        AfterValidator(_check_schedule)] = Field(
        None, description="cuts and clamps at given steps: {step, kind: 'lesion', cut_upper, "
                          "cut_lower, cut_bottlenecks} (the cut state from that step on) or "
                          "{step, kind: 'clamp', bn: [BN1, BN2] or null, bottleneck}; at most "
                          f"{MAX_SCHEDULE_EVENTS}")

    @model_validator(mode="after")
    def _one_start(self):
        if self.session is not None and self.tn0 is not None:
            raise ValueError("give a session or TN initial states (tn0), not both")
        return self

    def lab_arguments(self) -> dict:
        """The keyword arguments of ``Lab.start_trial`` (an absent ``bn_clamp`` stays
        absent: the lab's levels)."""
        kw = {k: getattr(self, k) for k in (
            "session", "tn0", "cut_upper", "cut_lower", "stop_at_checkpoint", "play", "origin",
            "genome", "sensor_noise", "motor_noise", "seed", "schedule", "cut_bottlenecks",
            "clamp_bottleneck", "genome_fingerprint")}
        if "bn_clamp" in self.model_fields_set:
            kw["bn_clamp"] = self.bn_clamp
        return kw


class StepRequest(_Body):
    """Advance the current trial."""

    steps: Annotated[int, AfterValidator(_check_steps),
                     WithJsonSchema({"type": "integer", "minimum": 1,
                                     "maximum": MAX_STEP_REQUEST})] = Field(
        1, description=f"control steps to advance, 1-{MAX_STEP_REQUEST} (the trial pauses)")


class LesionPatch(_Body):
    """Cut or restore a level (absent: as it is)."""

    cut_upper: Optional[bool] = None
    cut_lower: Optional[bool] = None
    cut_bottlenecks: Optional[BottleneckCuts] = Field(
        None, description=_CUTS_HELP + "; given: all of them from now on; absent: as they are")


class ClampRequest(_Body):
    """Clamp or release the BNs."""

    bn: Optional[BnPair] = Field(..., description="BN1, BN2 gamma in "
                                 f"[{BN_CLAMP_RANGE[0]:g}, {BN_CLAMP_RANGE[1]:g}]; "
                                 "null releases")
    bottleneck: BottleneckIndex = Field(0, description="the pair held: 0 BN1, BN2 (the "
                                        "default); 1 a three-level genome's BN3, BN4")


class MapRequest(_Body):
    """A TN or BN map of the current genome, computed in the worker."""

    grid: Grid = Field(21, description=f"cells per side, {GRID_RANGE[0]}-{GRID_RANGE[1]}")
    window: Optional[Window] = Field(
        None, description="x0, x1, y0, y1 (default [-10, 10]^2)")
    sensor_noise: bool = False
    motor_noise: bool = False
    seed: Seed = 0
    session: Session = Field(1, description="BN map only: the session whose TN pair starts "
                                            "the (cut) upper level")

    @property
    def window_or_default(self) -> tuple[float, float, float, float]:
        """The window asked for, or the whole TN / BN range."""
        return tuple(self.window) if self.window is not None else DEFAULT_WINDOW


Repeats = Annotated[int, AfterValidator(_check_repeats),
                   WithJsonSchema({"type": "integer", "minimum": 1, "maximum": MAX_REPEATS})]


class BatchRequest(_Body):
    """Re-evaluations of the current genome with fresh noise, in the worker."""

    repeats: Repeats = Field(
        10, description=f"evaluations of 12 sessions x 2 trials, 1-{MAX_REPEATS}")
    seed: Seed = 0
    sensor_noise: bool = True
    motor_noise: bool = True


class EvolutionStart(_Body):
    """A new evolution run (the paper's GA) in the worker."""

    network: Literal[NETWORK_KINDS] = "bottleneck"
    seed: RunSeed = Field(1, description="the run's seed (MODEL.md section 6), in [0, 2^63)")
    generations: Generations = Field(
        200, description=f"generations to evolve, 1-{MAX_GENERATIONS} (the paper: 200)")
    set: Annotated[list[Annotated[str, Field(max_length=MAX_CONDITION_TEXT)]],
                   Field(max_length=MAX_SETTINGS)] = Field(
        [], description="conditions other than the defaults, as NAME=VALUE (as evolve --set; "
                        "ranges: CONDITION_TABLE)")

    def run_config(self) -> RunConfig:
        """The run's ``RunConfig`` (``RunError`` / ``ConditionError`` with the reason)."""
        return RunConfig(self.network, self.generations, self.seed,
                         Conditions().with_overrides(list(self.set)))

    @model_validator(mode="after")
    def _a_run(self):
        self.run_config()  # refused at the door with the engine's reason
        return self


class EvolutionResume(_Body):
    """Resume a run."""

    run: Optional[RunName] = Field(None, description="the run to resume (default: the last "
                                                     "one)")


class EvolutionPick(_Body):
    """A run's genome to replay or save."""

    run: Optional[RunName] = Field(None, description="default: the current run")
    generation: Optional[Generation] = Field(None, description="the best of this generation, "
                                             "the engine's 0-based index (best/gen-NNNN.json; "
                                             "the page's generation N is N - 1; default: the "
                                             "champion of a finished run, else the newest "
                                             "generation's best)")
    name: Optional[Annotated[str, Field(max_length=MAX_NAME), _lab_check(check_name)]] = Field(
        None, description="save: the library name, 1-100 letters, digits, '.', '_' or '-' "
                          "(default RUN-champion or RUN-genN, N = generation + 1)")


# --- the page's trial tools (app.routes.tools) -------------------------------------------------

class AgainRequest(_Body):
    """The current trial's setup once more, with another noise seed."""

    seed: Optional[Seed] = Field(None, description="this seed (absent or null: a fresh one)")
    play: bool = True


class MarkerRequest(_Body):
    """Where the scene marks the current trial's robot (the trace's hover)."""

    step: Optional[Annotated[int, Field(ge=0)]] = Field(
        ..., description="the step whose pose is marked (0: home); null removes the mark")


class RepeatRequest(_Body):
    """N noisy trials of the current trial's setup, in the worker."""

    repeats: Repeats = Field(
        20, description=f"trials, 1-{MAX_REPEATS}, each with a fresh noise seed")
    sensor_noise: Optional[bool] = Field(None, description="absent: the trial's own; both off "
                                         "in the trial: both on (else every repeat is equal)")
    motor_noise: Optional[bool] = None


# --- the TN map's boundary dimension (app.routes.maps) ---------------------------------------

def _check_dimension_points(n: int) -> int:
    lo, hi = DIMENSION_POINTS_RANGE
    if not lo <= n <= hi:
        raise ValueError(f"max_points must be {lo}-{hi} points per level, got {n}")
    return n


def _check_dimension_levels(n: int) -> int:
    lo, hi = DIMENSION_LEVELS_RANGE
    if not lo <= n <= hi:
        raise ValueError(f"levels must be {lo}-{hi} values of eps, got {n}")
    return n


def _check_dimension_window(window):
    x0, x1, y0, y1 = window
    lo, hi = tn0_range()
    if min(x0, y0) < lo or max(x1, y1) > hi:
        raise ValueError(f"window must lie within the TN range [{lo:g}, {hi:g}] on both axes, "
                         f"got TN1 {x0:g}..{x1:g}, TN2 {y0:g}..{y1:g}")
    if min(x1 - x0, y1 - y0) < MIN_DIMENSION_WIDTH:
        raise ValueError(f"window must be at least {MIN_DIMENSION_WIDTH:g} wide on both axes "
                         f"(the smallest eps is 1e-6 of its width), got {x1 - x0:g} x "
                         f"{y1 - y0:g}")
    return window


class TnDimensionRequest(_Body):
    """The boundary dimension of the current genome's TN map over a window, in the worker
    (``engine.tn_dimension.tn_dimension``, MODEL.md section 11), with the lab's small settings
    (the CLI's cap is 200,000 points per level)."""

    window: Optional[Annotated[Window, AfterValidator(_check_dimension_window)]] = Field(
        None, description="x0, x1, y0, y1 within the TN range, each side at least "
                          f"{MIN_DIMENSION_WIDTH:g} wide (default: the whole range, "
                          "[-10, 10]^2)")
    max_points: Annotated[int, AfterValidator(_check_dimension_points),
                          WithJsonSchema({"type": "integer",
                                          "minimum": DIMENSION_POINTS_RANGE[0],
                                          "maximum": DIMENSION_POINTS_RANGE[1]})] = Field(
        DIMENSION_POINTS, description="the cap on points per level (a level stops earlier at "
                                      f"100 uncertain points), {DIMENSION_POINTS_RANGE[0]}-"
                                      f"{DIMENSION_POINTS_RANGE[1]}")
    levels: Annotated[int, AfterValidator(_check_dimension_levels),
                      WithJsonSchema({"type": "integer", "minimum": DIMENSION_LEVELS_RANGE[0],
                                      "maximum": DIMENSION_LEVELS_RANGE[1]})] = Field(
        DIMENSION_LEVELS_RANGE[0], description="values of eps, geometric from 1e-1 to 1e-6 of "
                                               "the window's width, "
                                               f"{DIMENSION_LEVELS_RANGE[0]}-"
                                               f"{DIMENSION_LEVELS_RANGE[1]}")
    seed: Seed = Field(0, description="seed of the points and their directions")

    @property
    def window_or_default(self) -> tuple[float, float, float, float]:
        """The window asked for, or the whole TN range."""
        return tuple(self.window) if self.window is not None else DEFAULT_WINDOW
