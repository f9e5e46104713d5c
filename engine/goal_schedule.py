"""Modularly varying goals: the ``goal_schedule`` condition (MODEL.md section 10).

``all`` (the default) rewards every goal. ``mvg:N`` rewards, in generations 0..N-1, the goals
whose turn sequence starts with L; in generations N..2N-1 those that start with R; and so on,
alternating. F_goal counts only the rewarded goals (``engine.fitness.goal_fitness``); every
goal count (goals reached, a history's ``best_goals``, a champion's re-evaluation) still counts
all goals. An evolution's history rows then also say which set was rewarded (``rewarded``:
``"L"`` or ``"R"``) and how many of its goals the best reached (``best_goals_rewarded``).

Adaptation speed (``adaptation``): at each switch, from generation s - 1 (set X) to s (set Y),
the target is the best's count of reached goals of X at s - 1; the speed is the number of
generations d >= 0 until the best of generation s + d reaches at least the target among the
goals of Y (0: the first generation under Y already does). If no generation of Y's period
(before the next switch or the run's end) does, the switch is censored: d is None, and
``censored_after`` says how many generations were watched.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .conditions import Conditions

ALL = "all"
SETS = ("L", "R")
_MVG = re.compile(r"mvg:([1-9][0-9]{0,3})")


def period(cond: Conditions) -> int | None:
    """N of ``mvg:N``; None for ``all``."""
    m = _MVG.fullmatch(cond.goal_schedule)
    return int(m.group(1)) if m else None


def rewarded_set(cond: Conditions, generation: int) -> str:
    """``"all"``, or the set (``"L"`` / ``"R"``) rewarded in ``generation`` (0-based)."""
    n = period(cond)
    if n is None:
        return ALL
    if generation < 0:
        raise ValueError(f"generation must be >= 0, got {generation}")
    return SETS[(generation // n) % 2]


@lru_cache(maxsize=64)
def _first_turns(cond: Conditions) -> tuple[str, ...]:
    from .maze import build_maze
    return tuple(g.sequence[0] for g in build_maze(cond).goals)


def goal_mask(cond: Conditions, which: str) -> np.ndarray:
    """(n_goals,) bool: the goals of set ``which`` (``"all"``, ``"L"``, ``"R"``), goal g at
    index g - 1."""
    first = _first_turns(cond)
    if which == ALL:
        return np.ones(len(first), dtype=bool)
    if which not in SETS:
        raise ValueError(f"a goal set is all, L or R, got {which!r}")
    return np.array([t == which for t in first], dtype=bool)


def rewarded_goals(cond: Conditions, generation: int) -> np.ndarray | None:
    """The goal mask rewarded in ``generation``; None when every goal is (``all``)."""
    which = rewarded_set(cond, generation)
    return None if which == ALL else goal_mask(cond, which)


@dataclass(frozen=True)
class Switch:
    """One switch of the rewarded set and how fast the best adapted to it."""
    generation: int  # s: the first generation under the new set
    before: str  # the set rewarded in s - 1
    after: str  # the set rewarded from s on
    target: int  # goals of ``before`` the best reached in s - 1
    generations: int | None  # d: s + d is the first to reach ``target`` in ``after``
    censored_after: int  # generations of ``after`` watched (its period, or up to the end)

    def to_dict(self) -> dict:
        """JSON: the switch's fields."""
        return dict(self.__dict__)


def adaptation(history: list[dict]) -> list[Switch]:
    """Every switch of a run's history (rows with ``rewarded`` and ``best_goals_rewarded``,
    in generation order) with its adaptation speed (module docstring)."""
    rows = [h for h in history if "rewarded" in h]
    out = []
    for s in range(1, len(rows)):
        if rows[s]["rewarded"] == rows[s - 1]["rewarded"]:
            continue
        target = int(rows[s - 1]["best_goals_rewarded"])
        end = s
        while end < len(rows) and rows[end]["rewarded"] == rows[s]["rewarded"]:
            end += 1
        d = next((t - s for t in range(s, end)
                  if int(rows[t]["best_goals_rewarded"]) >= target), None)
        out.append(Switch(int(rows[s]["generation"]), rows[s - 1]["rewarded"],
                          rows[s]["rewarded"], target, d, end - s))
    return out


def adaptation_summary(history: list[dict]) -> dict:
    """A run's switches and their speeds: ``switches`` (each ``Switch.to_dict``), ``speeds``
    (d of the uncensored switches), ``censored`` (how many never reached their target)."""
    sw = adaptation(history)
    return {"switches": [s.to_dict() for s in sw],
            "speeds": [s.generations for s in sw if s.generations is not None],
            "censored": sum(s.generations is None for s in sw)}
