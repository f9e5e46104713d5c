"""The TN-map boundary dimension across a study's champions (MODEL.md section 11).

``study_tn_dimension(folder)`` estimates the uncertainty exponent alpha of every champion's
TN map (noise off, the default window, 6 levels, the default cap on points: the settings of
``ctrnn-lab tn-dimension``) and gives, per network kind, the distribution of alpha and of the
boundary dimension 2 - alpha, and, where two kinds share run seeds, the paired difference of
their dimensions (the same statistics as the goals: mean, 95 % CI, t-test and Wilcoxon p).

One estimate takes minutes, so the cache (``tn_dimension.json`` beside the study's summary) is
written after every champion, keyed by the champion's bits, its conditions, the model version
and the settings: an interrupted run resumes where it stopped, and a study that gains runs
estimates only the new champions. Inside a champion, the trials run so far are kept in a
journal (``tn_dimension.partial/<run>.json``, ``engine.tn_dimension.OutcomeJournal``, under the
same key), so a stopped estimate resumes from its last kept chunk of trials, with the same
result; the journal is removed once the champion's estimate is in the cache.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Callable

import numpy as np

from .constants import MODEL_VERSION
from .genome import bits_to_string
from .genome_file import atomic_write_text, load_genome
from .network import NETWORK_KINDS
from .rank_tests import signed_rank_p
from .study_stats import paired_difference
from .tn_dimension import (
    DEFAULT_LEVELS,
    DEFAULT_MAX_POINTS,
    DEFAULT_SEED,
    FINE_EPS,
    OutcomeJournal,
    level_done,
    scale_fits,
    tn_dimension,
)

DIMENSION_FILE = "tn_dimension.json"
PARTIAL_DIR = "tn_dimension.partial"  # the journals of estimates stopped part-way
LOCK_FILE = ".tn_dimension.lock"  # held while a process estimates the study's champions


class DimensionBusyError(RuntimeError):
    """Another process is estimating this study's TN dimensions (two would overwrite each
    other's cache and journal)."""


class _StudyLock:
    """An exclusive lock on ``FOLDER/.tn_dimension.lock`` while a process estimates; the OS
    drops it when its holder dies, however it dies."""

    def __init__(self, folder: Path):
        from .evolution import exclusive_lock

        try:
            self._file = exclusive_lock(folder / LOCK_FILE)
        except BlockingIOError:
            raise DimensionBusyError(f"another process is estimating the TN dimensions of "
                                     f"{folder}; wait for it or stop it") from None

    def release(self) -> None:
        self._file.close()
DIMENSION_VERSION = 1

#: What is kept of one estimate (the fitted line's points stay with it, for the figure).
KEPT = ("alpha", "alpha_se", "boundary_dimension", "n_fitted", "eps_relative", "n_points",
        "n_uncertain", "fraction_uncertain", "log10_fraction_se", "fitted", "trials", "steps",
        "seconds", "cpu_seconds")


def _champions(folder: Path, kinds=None) -> dict[str, list]:
    out: dict[str, list] = {}
    for kind in kinds or NETWORK_KINDS:
        runs = sorted(folder.glob(f"{kind}-[0-9]*/champion.json"))
        if runs:
            out[kind] = [(f.parent.name, load_genome(f, kind)) for f in runs]
    return out


def _genome_key(kind: str, g, settings: dict) -> str:
    text = (f"{MODEL_VERSION}/{DIMENSION_VERSION}/{kind}/{bits_to_string(g.bits)}/"
            f"{g.conditions.label()}/{json.dumps(settings, sort_keys=True)}")
    return hashlib.sha256(text.encode()).hexdigest()


def _read_cache(path: Path) -> dict:
    if not path.exists():
        return {}
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}  # a torn or hand-broken cache is recomputed, never trusted
    return saved if isinstance(saved, dict) else {}


def _settings(max_points: int, seed: int) -> dict:
    return {"max_points": int(max_points), "seed": int(seed), "levels": DEFAULT_LEVELS,
            "window": "default"}


def _cached_rows(saved: dict) -> tuple[dict, dict]:
    """A cache's estimates and their keys, per kind (copies: the caller may add to them)."""
    rows = {k: dict(v) for k, v in saved.get("per_genome", {}).items() if isinstance(v, dict)}
    keys = {k: dict(v) for k, v in saved.get("genome_keys", {}).items() if isinstance(v, dict)}
    return rows, keys


def _wanted(champions: dict, settings: dict) -> dict:
    """Per kind, each champion's cache key under these settings (run name -> key)."""
    return {kind: {name: _genome_key(kind, g, settings) for name, g in items}
            for kind, items in champions.items()}


def _current(rows: dict, keys: dict, wanted: dict) -> dict:
    """Per kind, the estimates made under the key each champion has now (a champion that
    changed, or one estimated under other settings or an older model, is left out)."""
    return {kind: {n: rows[kind][n] for n, gk in want.items()
                   if n in rows.get(kind, {}) and keys.get(kind, {}).get(n) == gk}
            for kind, want in wanted.items()}


def estimated_champions(folder: str | Path, *, max_points: int = DEFAULT_MAX_POINTS,
                        seed: int = DEFAULT_SEED) -> dict[str, dict]:
    """Per kind of the study's champions: ``champions`` (how many it has) and ``estimates``
    (run name -> the cached estimate under today's key, with its fine-scale fit,
    ``fine_scale``, merged in). Nothing is estimated and nothing is written; a study with no
    cache, or an unreadable one, has no estimates."""
    folder = Path(folder)
    champions = _champions(folder)
    settings = _settings(max_points, seed)
    rows, keys = _cached_rows(_read_cache(folder / DIMENSION_FILE))
    wanted = _wanted(champions, settings)
    cur = _current(rows, keys, wanted)
    return {kind: {"champions": len(wanted[kind]),
                   "estimates": {n: {**r, **fine_scale(r)} for n, r in cur[kind].items()}}
            for kind in wanted}


def study_tn_dimension(folder: str | Path, *, kinds=None, max_points: int = DEFAULT_MAX_POINTS,
                       seed: int = DEFAULT_SEED, threads: int | None = None,
                       progress: Callable[[str], None] | None = None,
                       estimate: bool = True) -> dict:
    """Per kind: every champion's alpha and dimension, their distribution, the paired difference.

    ``kinds`` limits the kinds estimated (default: every kind with champions). ``progress`` is
    told the champion about to be estimated, each of its levels as it is done (its points and
    uncertain points: a champion takes minutes) and its result. With ``estimate`` false
    nothing is estimated: the statistics are those of the champions the cache holds
    (``estimated`` of ``champions``), and the cache file is left as it is.
    """
    folder = Path(folder)
    champions = _champions(folder, kinds)
    settings = _settings(max_points, seed)
    cache = folder / DIMENSION_FILE
    rows, keys = _cached_rows(_read_cache(cache))
    wanted = _wanted(champions, settings)

    def write(save: bool = True) -> dict:
        cur = _current(rows, keys, wanted)
        out = {"model_version": MODEL_VERSION, "version": DIMENSION_VERSION,
               "study": folder.name, "settings": settings, "per_genome": rows,
               "genome_keys": keys, "kinds": _distributions(cur, wanted),
               "pairs": _pairs(cur)}
        if save:
            atomic_write_text(cache, json.dumps(out, indent=1) + "\n")
        return out

    if not estimate:
        return write(save=False)

    lock = _StudyLock(folder)
    try:
        _estimate(folder, champions, wanted, rows, keys, write, max_points, seed, threads,
                  progress)
    finally:
        lock.release()
    return write()


def _estimate(folder, champions, wanted, rows, keys, write, max_points, seed, threads,
              progress) -> None:
    """Estimate every champion the cache does not hold for its key, writing after each."""
    for kind, items in champions.items():
        rows.setdefault(kind, {})
        keys.setdefault(kind, {})
        for name, g in items:
            gk = wanted[kind][name]
            if keys[kind].get(name) == gk and name in rows[kind]:
                continue
            journal = OutcomeJournal(folder / PARTIAL_DIR / f"{name}.json", gk)
            if progress:
                if journal.note:
                    progress(journal.note)
                resumed = (f" (resumed: {journal.trials} trials kept)" if journal.trials
                           else "")
                progress(f"{folder.name}/{name}{resumed}")
            d = tn_dimension(g.params, g.conditions, max_points=max_points, seed=seed,
                             threads=threads, journal=journal,
                             progress=_level_done(progress, max_points,
                                                  f"{folder.name}/{name}")).to_dict()
            if progress:
                progress(f"{folder.name}/{name}: {_result_text(d)}")
            rows[kind][name] = {k: d[k] for k in KEPT}
            # the threads it ran on: its seconds are wall time, and the plan counts CPU time
            # (cpu_seconds where it is known; wall time x threads for an older estimate)
            rows[kind][name]["threads"] = _threads_used(threads)
            keys[kind][name] = gk
            write()  # after every champion: an interrupted study resumes here
            journal.discard()  # only once the estimate is in the cache


def _level_done(progress, max_points: int, who: str):
    """A level callback for ``tn_dimension`` that tells ``progress`` each level once it is
    done (it holds its target of uncertain points or the cap), None without ``progress``."""
    if not progress:
        return None

    def level(i: int, n_levels: int, n: int, u: int) -> None:
        if level_done(n, u, cap=max_points):
            progress(f"{who} level {i + 1}/{n_levels}: {u} uncertain of {n:,} points")
    return level


def _result_text(d: dict) -> str:
    """One line for a champion's estimate: its fits, trials and time."""
    fine = fine_scale(d)
    parts = [f"dimension {d['boundary_dimension']:.3f} over the whole range"
             if _finite(d["boundary_dimension"]) else "no fit",
             f"{fine['boundary_dimension_fine']:.3f} at fine scales"
             if _finite(fine["boundary_dimension_fine"]) else "no fine-scale fit"]
    return (", ".join(parts) + f" ({d['trials']:,} trials, {d['seconds']:.0f} s)")


def _threads_used(threads: int | None) -> int:
    import numba

    return int(threads) if threads else int(numba.get_num_threads())


def _summary(values: list[float]) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"n": 0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"n": int(v.size), "mean": float(v.mean()),
            "sd": float(v.std(ddof=1)) if v.size > 1 else None, "median": float(med),
            "iqr": [float(q1), float(q3)], "min": float(v.min()), "max": float(v.max())}


def fine_scale(row: dict) -> dict:
    """A cached estimate's fine-scale fit and local slopes (``engine.tn_dimension.scale_fits``,
    from the levels the cache keeps: no trial is run again)."""
    return scale_fits(row["eps_relative"], row["n_points"], row["n_uncertain"], row["fitted"])


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def _distributions(current: dict, wanted: dict) -> dict:
    """Per kind, over the champions estimated under the current key (``current``): alpha and
    the dimension over the whole range, and at the fine scales, with two counts per champion:
    *rough at fine scales* (the fine-scale dimension above 1 by more than twice its error)
    and *bends* (the whole range's dimension above the fine scales' by more than twice their
    combined error: roughness that the fine scales do not show); and the one-sided Wilcoxon p
    of the fine-scale dimensions above 1."""
    out = {}
    for kind, cur in current.items():  # a kind none of whose champions is estimated yet too
        alpha = [r["alpha"] for r in cur.values()]
        dim = [r["boundary_dimension"] for r in cur.values()]
        fine = [fine_scale(r) for r in cur.values()]
        dim_fine = [f["boundary_dimension_fine"] for f in fine]
        rough = bends = 0
        for r, f in zip(cur.values(), fine):
            if not _finite(f["boundary_dimension_fine"]):
                continue
            rough += f["boundary_dimension_fine"] - 1.0 > 2.0 * f["alpha_fine_se"]
            if _finite(r["boundary_dimension"]) and _finite(r["alpha_se"]):
                bends += (r["boundary_dimension"] - f["boundary_dimension_fine"]
                          > 2.0 * math.hypot(r["alpha_se"], f["alpha_fine_se"]))
        excess = [d - 1.0 for d in dim_fine if _finite(d)]
        p_rough = (signed_rank_p(excess, alternative="greater")
                   if len(excess) >= 2 and any(excess) else None)
        out[kind] = {"champions": len(wanted[kind]), "estimated": len(cur),
                     "no_fit": sum(1 for a in alpha if a is None),
                     "alpha": _summary(alpha), "boundary_dimension": _summary(dim),
                     "no_fine_fit": sum(1 for d in dim_fine if not _finite(d)),
                     "alpha_fine": _summary([f["alpha_fine"] for f in fine]),
                     "boundary_dimension_fine": _summary(dim_fine),
                     "rough_at_fine_scales": int(rough), "bends": int(bends),
                     "fine_above_one_wilcoxon_p": p_rough}
    return out


def _pairs(current: dict) -> dict:
    """Paired by run seed: dimension of the first kind minus the second's (over the whole
    range; ``fine``: at the fine scales)."""
    out = _pairs_of(current, lambda r: r["boundary_dimension"])
    for name, d in _pairs_of(current,
                             lambda r: fine_scale(r)["boundary_dimension_fine"]).items():
        out.setdefault(name, {})["fine"] = d
    return out


def _pairs_of(current: dict, value) -> dict:
    by_seed = {}
    for kind, cur in current.items():
        by_seed[kind] = {int(n.rsplit("-", 1)[1]): value(r)
                         for n, r in cur.items() if _finite(value(r))}
    out = {}
    kinds = [k for k in NETWORK_KINDS if k in by_seed]
    for i, a in enumerate(kinds):
        for b in kinds[i + 1:]:
            seeds = sorted(set(by_seed[a]) & set(by_seed[b]))
            if len(seeds) >= 2:
                d = paired_difference([by_seed[a][s] for s in seeds],
                                      [by_seed[b][s] for s in seeds])
                out[f"{a}-{b}"] = {**d, "seeds": seeds}
    return out


def _complete(kind: dict) -> bool:
    """Every champion of the kind is estimated. Until then its table row and pairs are
    interim: they give the counts and distributions so far and no test (the studies are
    pre-registered: no effect is reported from part of one)."""
    return bool(kind) and kind["estimated"] == kind["champions"]


def _dist(d: dict) -> str:
    if not d.get("n"):
        return "-"
    return f"{d['median']:.3f} [{d['iqr'][0]:.3f}, {d['iqr'][1]:.3f}]"


def dimension_markdown(by_study: dict[str, dict]) -> str:
    """One table: per study and kind, the boundary dimension's distribution over the whole
    range and at the fine scales, with the counts of champions rough at fine scales and of
    bends; then the pairs."""
    lines = ["| study | network | champions estimated | dimension, whole range: median [IQR] "
             f"| dimension, fine scales (eps <= {FINE_EPS:g}): median [IQR] | rough at fine "
             "scales (Wilcoxon p, D > 1) | bends |", "|---|---|---|---|---|---|---|"]
    for study, r in by_study.items():
        for kind, k in r["kinds"].items():
            fine = k.get("boundary_dimension_fine", {})
            n_fine = fine.get("n", 0)
            p = k.get("fine_above_one_wilcoxon_p")
            test = ("" if p is None else f" (p {p:.2g})") if _complete(k) else " (interim)"
            rough = f"{k['rough_at_fine_scales']}/{n_fine}{test}" if n_fine else "-"
            lines.append(f"| {study} | {kind} | {k['estimated']}/{k['champions']}"
                         + (f" ({k['no_fit']} without a fit)" if k["no_fit"] else "")
                         + f" | {_dist(k['boundary_dimension'])} | {_dist(fine)}"
                         + (f" ({k['no_fine_fit']} without)" if k.get("no_fine_fit") else "")
                         + f" | {rough} | {k['bends'] if n_fine else '-'} |")
    pair_lines = []
    for study, r in by_study.items():
        done = [kind for kind, k in r["kinds"].items() if _complete(k)]
        tested = {f"{a}-{b}" for a in done for b in done}  # (a kind's name may hold a '-')
        for name, pr in r["pairs"].items():
            if name not in tested:
                seeds = (pr if "n" in pr else pr.get("fine", {})).get("n", 0)
                wait = (f"interim ({seeds} seeds): no test until both networks' champions are "
                        "all estimated")
                pair_lines.append(f"| {study} | {name} | {wait} | {wait} |")
                continue
            cells = []
            for d in (pr if "n" in pr else None, pr.get("fine")):
                if not d:
                    cells.append("-")
                    continue
                pv = "n/a" if d["p"] is None else f"{d['p']:.3g}"
                cells.append(f"{d['mean']:+.3f} [{d['ci95'][0]:+.3f}, {d['ci95'][1]:+.3f}], "
                             f"p {pv} ({d['n']} seeds)")
            pair_lines.append(f"| {study} | {name} | {cells[0]} | {cells[1]} |")
    if pair_lines:
        lines += ["", "| study | pair (dimension A - B) | whole range: mean [95 % CI] | "
                  "fine scales: mean [95 % CI] |", "|---|---|---|---|", *pair_lines]
    return "\n".join(lines) + "\n"
