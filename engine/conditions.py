"""Conditions: every parameter the paper leaves unstated, as one validated object.

MODEL.md section 8. A ``Conditions`` value is passed to every trial, saved in every run's config
and in every genome file, and replayed as saved. The defaults are the model's.

Each field is described once in ``CONDITION_TABLE`` (name, type, default, allowed range,
unit, meaning); parsing of ``--set key=value``, validation and the docs read that table.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

#: Default segment lengths per maze depth (home-J1, J1-J2, ..., last junction-goal centre).
#: Depth 3 is MODEL.md section 1; depth 4 (16 goals, the paper's proposed extension) is this
#: project's choice: the depth-3 tree's last two levels (400, 250) below a new level of 600,
#: with the level-1 cross doubled to 1200, leaving at least 190 mm of wall between corridors.
DEFAULT_SEGMENT_LENGTHS_MM = {
    1: (450.0, 250.0),
    2: (450.0, 600.0, 250.0),
    3: (450.0, 600.0, 400.0, 250.0),
    4: (450.0, 1200.0, 600.0, 400.0, 250.0),
}


class ConditionError(ValueError):
    """A condition name or value that is not allowed."""


@dataclass(frozen=True)
class ConditionField:
    """One condition: its name, type, default, allowed range (or choices), unit and meaning.

    ``kind`` is ``float``, ``int``, ``tuple`` (a list of numbers, each in [lo, hi]) or ``str``
    (one of ``choices``, or a value that ``pattern`` accepts).
    """

    name: str
    kind: type
    default: Any
    lo: float | None
    hi: float | None
    unit: str
    doc: str
    choices: tuple[str, ...] = ()
    pattern: str = ""  # a regular expression a str value may match instead of a choice
    section: str = "8"  # the MODEL.md section that defines it

    @property
    def range_text(self) -> str:
        """The allowed values, as the docs, the CLI help and the API error messages say them."""
        if self.kind is str:
            text = ", ".join(self.choices)
            return text + (f", {self.pattern_doc}" if self.pattern else "")
        return f"[{_fmt(self.lo)}, {_fmt(self.hi)}]"

    @property
    def pattern_doc(self) -> str:
        """The values ``pattern`` accepts, as the docs and the error messages say them."""
        return {r"mvg:[1-9][0-9]{0,3}": "mvg:N (N = 1..9999 generations)"}.get(self.pattern,
                                                                                self.pattern)


CONDITION_TABLE: tuple[ConditionField, ...] = (
    ConditionField("dt_ms", float, 32.0, 1.0, 1000.0, "ms",
                   "control step: one network Euler step and one motion update (Webots 4 default)"),
    ConditionField("cmd_max", int, 10, 1, 1000, "units",
                   "wheel command range is [-cmd_max, cmd_max] integer units"),
    ConditionField("mm_s_per_unit", float, 8.0, 0.01, 1000.0, "mm/s",
                   "wheel speed of one command unit (Khepera: 8 mm/s)"),
    ConditionField("slip", float, 0.0, 0.0, 0.9, "fraction",
                   "wheel slip: each wheel's speed times (1 + u), u uniform in [-slip, slip], "
                   "per step (Webots DifferentialWheels default: 0.1)"),
    ConditionField("sensor_noise", float, 0.05, 0.0, 1.0, "fraction",
                   "IR reading times (1 + u), u uniform in [-sensor_noise, sensor_noise]"),
    ConditionField("motor_noise_p", float, 0.2, 0.0, 1.0, "probability",
                   "per wheel per step, the integer command changes by +-1 with this probability"),
    ConditionField("sensor_range_mm", float, 50.0, 1.0, 1000.0, "mm",
                   "IR reading falls linearly from 1 at 0 mm to 0 at this distance"),
    ConditionField("corridor_width_mm", float, 160.0, 80.0, 1000.0, "mm",
                   "width of every corridor of the maze"),
    ConditionField("segment_lengths_mm", tuple, None, 1.0, 10000.0, "mm",
                   "home-J1, J1-J2, ..., last junction-goal centre (depth + 1 numbers; "
                   "default depends on depth)"),
    ConditionField("depth", int, 3, 1, 4, "levels",
                   "number of T-junctions on every path (3: 8 goals, 4: 16 goals)"),
    ConditionField("net_substeps", int, 1, 1, 20, "sub-steps",
                   "network Euler steps per control step, the inputs held; the wheel commands "
                   "come from the last; tau is then counted in sub-steps", section="9"),
    ConditionField("f_oa_norm", str, "trial_max", None, None, "",
                   "F_OA divides the obstacle sum by 24 x 2000 steps (trial_max) or by the "
                   "steps the 24 trials ran (steps_run)", ("trial_max", "steps_run"),
                   section="9"),
    ConditionField("motor_noise_schedule", str, "until_goals", None, None, "",
                   "motor noise off from the generation after the best first has F_goal >= 20 "
                   "(until_goals), or on for the whole run (always)", ("until_goals", "always"),
                   section="9"),
    ConditionField("weight_grid", str, "endpoints", None, None, "",
                   "the 32 levels of a weight gene (w, ws): lo + (hi - lo) k / 31 (endpoints) "
                   "or lo + (hi - lo) k / 32, which holds 0 (zero)", ("endpoints", "zero"),
                   section="9"),
    ConditionField("connection_cost", float, 0.0, 0.0, 100.0, "per connection",
                   "fitness F - connection_cost x (enabled connections): a masked genome's "
                   "enable bits that are 1, any other kind's fixed weight count (a constant "
                   "that leaves selection unchanged)", section="10"),
    ConditionField("goal_schedule", str, "all", None, None, "",
                   "the goals F_goal rewards: all, or mvg:N, alternating every N generations "
                   "between the goals whose sequence starts with L and those that start with "
                   "R, L first; every goal count still counts all goals", ("all",),
                   pattern=r"mvg:[1-9][0-9]{0,3}", section="10"),
)
_FIELDS = {f.name: f for f in CONDITION_TABLE}

# The dataclass's fields are made from the table, so the defaults live in one place.
_ConditionsFields = dataclasses.make_dataclass(
    "_ConditionsFields", [(f.name, Any, field(default=f.default)) for f in CONDITION_TABLE],
    frozen=True)


@dataclass(frozen=True)
class Conditions(_ConditionsFields):
    """The unstated parameters of one run (MODEL.md section 8), validated on construction.

    One field per row of ``CONDITION_TABLE``, with the table's default. Unknown names and
    out-of-range values raise ``ConditionError``.
    """

    def __post_init__(self) -> None:
        for f in CONDITION_TABLE:
            value = getattr(self, f.name)
            if f.name == "segment_lengths_mm":
                continue
            value = _coerce(f, value)
            object.__setattr__(self, f.name, value)
        lengths = self.segment_lengths_mm
        if lengths is None:
            lengths = DEFAULT_SEGMENT_LENGTHS_MM[self.depth]
        lengths = _coerce(_FIELDS["segment_lengths_mm"], lengths)
        if len(lengths) != self.depth + 1:
            raise ConditionError(
                f"segment_lengths_mm has {len(lengths)} numbers but depth {self.depth} needs "
                f"{self.depth + 1} (home-J1, one per junction level)")
        object.__setattr__(self, "segment_lengths_mm", lengths)
        half = self.corridor_width_mm / 2.0
        if lengths[-1] + half <= 200.0 + 1.0:
            raise ConditionError(
                f"the goal arms ({lengths[-1]} mm + half a corridor) must reach beyond the "
                "goal line 200 mm from the last junction")
        for k, length in enumerate(lengths[1:], start=1):
            if length < self.corridor_width_mm:
                raise ConditionError(
                    f"segment_lengths_mm[{k}] = {length} mm is shorter than a corridor width "
                    f"({self.corridor_width_mm} mm): junctions would overlap")
        # the maze these conditions describe must exist: corridors of distant branches that
        # touch (long segments fold the tree onto itself) are refused here, where every
        # genome file, override and request builds its conditions, not first in a trial
        from .maze import build_maze  # (maze imports this module; built once, cached)
        build_maze(self)

    # --- derived quantities -----------------------------------------------------------
    @property
    def dt_s(self) -> float:
        """The control step in seconds."""
        return self.dt_ms / 1000.0

    @property
    def n_goals(self) -> int:
        """Number of goals of the maze: 2 ** depth."""
        return 2 ** self.depth

    # --- (de)serialisation ----------------------------------------------------------
    def to_dict(self) -> dict:
        """The conditions as a JSON-ready dict of name -> value (lengths as a list)."""
        d = dataclasses.asdict(self)
        d["segment_lengths_mm"] = list(self.segment_lengths_mm)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Conditions":
        """Conditions from a dict of name -> value; ConditionError on a bad name or value."""
        if not isinstance(d, dict):
            raise ConditionError("conditions must be a JSON object of name: value")
        unknown = sorted(set(d) - set(_FIELDS))
        if unknown:
            raise ConditionError(f"unknown condition {unknown[0]!r}; known: {', '.join(_FIELDS)}")
        for name, value in d.items():
            _check_json_type(_FIELDS[name], value)
        return cls(**d)

    def with_overrides(self, assignments: list[str] | dict) -> "Conditions":
        """A copy with ``["slip=0.1", "dt_ms=64"]`` (or a dict) applied."""
        if isinstance(assignments, dict):
            items = list(assignments.items())
        else:
            items = [parse_assignment(a) for a in assignments]
        d = self.to_dict()
        for name, value in items:
            if name not in _FIELDS:
                raise ConditionError(
                    f"unknown condition {name!r}; known: {', '.join(_FIELDS)}")
            d[name] = value
        if any(n == "depth" for n, _ in items) and not any(
                n == "segment_lengths_mm" for n, _ in items):
            d["segment_lengths_mm"] = None  # the new depth's default lengths
        return Conditions(**d)

    def differences(self) -> dict:
        """The conditions that differ from the defaults, name -> value (segment lengths only
        where they differ from their depth's default)."""
        base = Conditions().to_dict()
        base["segment_lengths_mm"] = list(DEFAULT_SEGMENT_LENGTHS_MM[self.depth])
        return {k: v for k, v in self.to_dict().items() if base[k] != v}

    def label(self) -> str:
        """``default``, or the conditions that differ from the defaults: ``slip=0.1,...``."""
        diff = self.differences()
        return "default" if not diff else ",".join(f"{k}={_fmt(v)}" for k, v in diff.items())

    def to_json(self) -> str:
        """The conditions as JSON with sorted keys."""
        return json.dumps(self.to_dict(), sort_keys=True)


def conditions_markdown() -> str:
    """The conditions table of MODEL.md section 8, rendered from ``CONDITION_TABLE``."""
    rows = ["| name | default | allowed | unit | meaning | section |",
            "|---|---|---|---|---|---|"]
    for f in CONDITION_TABLE:
        default = "by depth" if f.default is None else _fmt(f.default)
        rows.append(f"| `{f.name}` | {default} | {f.range_text} | {f.unit} | {f.doc} | "
                    f"{f.section} |")
    return "\n".join(rows) + "\n"


def help_text() -> str:
    """One line per condition for ``--set`` help: name=default, allowed values, unit."""
    return "; ".join(f"{f.name}={'by depth' if f.default is None else _fmt(f.default)} "
                     f"{f.range_text} {f.unit}".rstrip() for f in CONDITION_TABLE)


def api_limits() -> dict:
    """Per condition: kind, default, bounds or choices (what /api/state.limits serves)."""
    out = {}
    for f in CONDITION_TABLE:
        d = {"kind": f.kind.__name__, "default": f.default, "unit": f.unit, "doc": f.doc}
        if f.kind is str:
            d["choices"] = list(f.choices)
            if f.pattern:
                d["pattern"] = f.pattern
        else:
            d["lo"], d["hi"] = f.lo, f.hi
        out[f.name] = d
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, list):
        return ":".join(_fmt(x) for x in v)
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"slip=0.1"`` -> ``("slip", "0.1")`` (the value is checked by ``Conditions``)."""
    if "=" not in text:
        raise ConditionError(f"expected NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    name = name.strip()
    if name not in _FIELDS:
        raise ConditionError(f"unknown condition {name!r}; known: {', '.join(_FIELDS)}")
    return name, value.strip()


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_json_type(f: ConditionField, value: Any) -> None:
    """Refuse a value of the wrong JSON type: a file holds numbers as numbers.

    ``--set`` text goes through ``with_overrides``, which parses; a saved file was written
    from ``to_dict`` and holds each condition as its own type, so ``"dt_ms": "64"`` in a file
    is a hand edit or another program's file, and converting it would hide that.
    """
    if f.kind is str:
        ok = isinstance(value, str)
        wanted = "a string"
    elif f.kind is tuple:
        ok = value is None or (isinstance(value, (list, tuple))
                               and all(_is_number(v) for v in value))
        wanted = "a list of numbers (or null: the depth's default)"
    else:
        ok = _is_number(value)
        wanted = "a number"
    if not ok:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:40] + "..."
        raise ConditionError(f"{f.name} must be {wanted} in a saved file, got "
                             f"{type(value).__name__} {shown}")


def _coerce(f: ConditionField, value: Any) -> Any:
    if f.kind is str:
        if not isinstance(value, str):
            raise ConditionError(f"{f.name} must be one of {f.range_text}, got {value!r}")
        v = value.strip()
        if v in f.choices or (f.pattern and re.fullmatch(f.pattern, v)):
            return v
        raise ConditionError(f"{f.name} = {v[:40]!r} is not one of {f.range_text}")
    if f.kind is tuple:
        if isinstance(value, str):
            parts = [p for p in value.replace(":", ",").split(",") if p.strip()]
        else:
            try:
                parts = list(value)
            except TypeError:
                raise ConditionError(f"{f.name} must be a list of numbers, got {value!r}") from None
        out = tuple(_number(f, p, float) for p in parts)
        for x in out:
            _check_range(f, x)
        return out
    v = _number(f, value, f.kind)
    _check_range(f, v)
    return v


_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)


def _number(f: ConditionField, value: Any, kind: type) -> Any:
    if isinstance(value, bool):
        raise ConditionError(f"{f.name} must be a number, got {value!r}")
    try:
        if isinstance(value, str):
            # a plain decimal number as a person writes it; Python's float() takes more
            # ("1_0" as 10, other scripts' digits), which must not pass for a value
            if not _DECIMAL.fullmatch(value.strip()):
                raise ValueError(value)
            value = float(value.strip())
        v = float(value)
    except (TypeError, ValueError):
        raise ConditionError(f"{f.name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConditionError(f"{f.name} must be finite, got {value!r}")
    if kind is int:
        if not v.is_integer():
            raise ConditionError(f"{f.name} must be a whole number, got {value!r}")
        return int(v)
    return v


def _check_range(f: ConditionField, v: float) -> None:
    if not (f.lo <= v <= f.hi):
        raise ConditionError(
            f"{f.name} = {_fmt(v)} is out of range [{_fmt(f.lo)}, {_fmt(f.hi)}] {f.unit}")
