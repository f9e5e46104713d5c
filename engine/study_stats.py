"""The statistics of a replication study (MODEL.md sections 5, 6, 9): per kind and per pair of
kinds, from the study's finished runs; and the markdown of a study and of all of them.

``summarise`` reads nothing but the runs' records (``engine.experiment`` reads them from the
study folder), so a study's summary can be recomputed from its ``runs.json`` alone. Run i of
every kind shares seed i, so two kinds are compared paired by seed (``paired_difference``: the
mean difference, its 95 % t interval, the paired t-test and the Wilcoxon signed-rank p), as in
the paper (5.1 vs 2.3 goals, p = 0.015; >= 5 goals in 14/20 vs 6/20 runs).
"""

from __future__ import annotations

import math

import numpy as np

from .conditions import Conditions
from .constants import MODEL_VERSION
from .network import NETWORK_KINDS, topology
from .rank_tests import signed_rank_p
from .study_measures import (
    _ms,
    _stats,
    adaptation_study,
    beyond_markdown,
    graph_study,
    pair_adaptation,
)

#: The paper's two networks: a study's default kinds.
KINDS = ("bottleneck", "full")
PAPER = {"goals_mean": {"bottleneck": 5.1, "full": 2.3}, "p": 0.015,
         "runs_ge5": {"bottleneck": 14, "full": 6}, "runs": 20,
         "median_tau": {"motor": 1.0, "bottleneck": 41.0, "task": 52.0}}

#: Learning speed (MODEL.md section 9): generations until the best first reaches k goals.
LEARNING_K = (3, 4, 5, 6)


def generations_to_reach(best_goals: list[int], k: int) -> int:
    """Generations until the generation's best first reaches ``k`` goals: the generation's
    number + 1 (1 = the initial population), or len + 1 if it never does."""
    for g, v in enumerate(best_goals):
        if v >= k:
            return g + 1
    return len(best_goals) + 1


def paired_difference(a, b) -> dict:
    """Paired difference a - b: mean, sd, the 95 % t interval, t-test and Wilcoxon p."""
    from scipy import stats

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = a - b
    n = int(d.size)
    out = {"n": n, "mean": float(d.mean()) if n else math.nan,
           "sd": float(d.std(ddof=1)) if n > 1 else math.nan,
           "ci95": [math.nan, math.nan], "t": None, "p": None, "wilcoxon_p": None}
    if n > 1:
        se = out["sd"] / math.sqrt(n)
        q = float(stats.t.ppf(0.975, n - 1))
        out["ci95"] = [out["mean"] - q * se, out["mean"] + q * se]
        if np.any(d != 0):
            r = stats.ttest_rel(a, b)
            out["t"], out["p"] = float(r.statistic), float(r.pvalue)
            out["wilcoxon_p"] = signed_rank_p(d)
    return out


def _kind_order(kinds) -> list[str]:
    return sorted(set(kinds), key=lambda k: (NETWORK_KINDS.index(k)
                                             if k in NETWORK_KINDS else 99, k))


def summarise(runs: list[dict], conditions: Conditions, generations: int) -> dict:
    """The statistics of a study's finished runs: per kind and per pair of kinds."""
    from scipy import stats

    kinds = _kind_order([r["kind"] for r in runs] + list(KINDS))
    by_kind = {k: sorted([r for r in runs if r["kind"] == k], key=lambda r: r["seed"])
               for k in kinds}
    s: dict = {"conditions": conditions.to_dict(), "condition_label": conditions.label(),
               "generations": generations, "runs": len(by_kind["bottleneck"]),
               "model_version": MODEL_VERSION, "paper": PAPER, "kinds": {}}
    for kind, rs in by_kind.items():
        if not rs and kind not in KINDS:
            continue
        primary = [r["result"]["goals_reevaluated_mean"] for r in rs]
        top = topology(kind)
        taus = np.array([r["tau"] for r in rs])
        roles = {}
        for role in dict.fromkeys(top.roles):
            idx = list(top.neurons(role))
            roles[role] = float(np.median(taus[:, idx])) if len(rs) else math.nan
        s["kinds"][kind] = {
            "seeds": [r["seed"] for r in rs],
            "goals_reevaluated": _stats(primary),
            "goals_last_generation": _stats([r["result"]["goals_last_generation"] for r in rs]),
            "goals_last10": _stats([r["result"]["goals_last10_mean"] for r in rs]),
            "runs_ge5": int(sum(v >= 5 for v in primary)),
            "median_tau": roles,
            "median_tau_per_neuron": np.median(taus, axis=0).tolist() if len(rs) else [],
            "run_seconds_mean": float(np.mean([r["result"]["seconds"] for r in rs]))
            if rs else math.nan,
            "generations_to_reach": {
                str(k): [generations_to_reach(r["best_goals"], k) for r in rs]
                for k in LEARNING_K if all("best_goals" in r for r in rs)},
        }
        for name, measure in (("graph", graph_study(kind, rs)),
                              ("adaptation", adaptation_study(rs))):
            if measure is not None:  # MODEL.md section 10 (engine.study_measures)
                s["kinds"][kind][name] = measure
    # the paper's measures paired by seed: run i of one kind against run i of the other, over
    # the seeds both have finished (a study cut short may hold a run whose partner has not)
    seeds_b = s["kinds"]["bottleneck"]["seeds"]
    seeds_f = s["kinds"]["full"]["seeds"]
    common = sorted(set(seeds_b) & set(seeds_f))
    ib = [seeds_b.index(x) for x in common]
    jf = [seeds_f.index(x) for x in common]

    def paired(kind, name, idx):
        return np.array(s["kinds"][kind][name]["values"], dtype=np.float64)[idx]

    b = paired("bottleneck", "goals_reevaluated", ib)
    f = paired("full", "goals_reevaluated", jf)
    tests = {}
    for name in ("goals_reevaluated", "goals_last_generation", "goals_last10"):
        bb = paired("bottleneck", name, ib)
        ff = paired("full", name, jf)
        if len(bb) > 1 and np.any(bb - ff != 0):
            t, p = stats.ttest_rel(bb, ff)
            tests[name] = {"t": float(t), "p": float(p)}
        else:
            tests[name] = {"t": None, "p": None}
    s["paired_t_test"] = tests
    s["bottleneck_minus_full"] = float((b - f).mean()) if len(b) else math.nan
    # every pair of kinds over their common seeds: the primary measure's paired difference
    # with its 95 % interval (claim 3.1) and learning speed (claim 4.6, paired Wilcoxon per k)
    present = [k for k in s["kinds"] if s["kinds"][k]["seeds"]]
    pairs = {}
    for i, ka in enumerate(present):
        for kb in present[i + 1:]:
            ra = {r["seed"]: r for r in by_kind[ka]}
            rb = {r["seed"]: r for r in by_kind[kb]}
            common = sorted(set(ra) & set(rb))
            pa = [ra[x]["result"]["goals_reevaluated_mean"] for x in common]
            pb = [rb[x]["result"]["goals_reevaluated_mean"] for x in common]
            entry = {"seeds": common, "goals_reevaluated": paired_difference(pa, pb),
                     "learning": {}}
            if all("best_goals" in r for r in by_kind[ka] + by_kind[kb]):
                for k in LEARNING_K:
                    ga = [generations_to_reach(ra[x]["best_goals"], k) for x in common]
                    gb = [generations_to_reach(rb[x]["best_goals"], k) for x in common]
                    d = paired_difference(ga, gb)
                    entry["learning"][str(k)] = {
                        "median_a": float(np.median(ga)) if ga else math.nan,
                        "median_b": float(np.median(gb)) if gb else math.nan,
                        "mean_difference": d["mean"], "wilcoxon_p": d["wilcoxon_p"]}
            adapt = pair_adaptation(ra, rb, common)
            if adapt is not None:
                entry["adaptation"] = adapt
            pairs[f"{ka}-{kb}"] = entry
    s["pairs"] = pairs
    return s


def write_summary_files(folder, summary: dict) -> None:
    """A study's ``summary.json`` and its ``summary.md``, each written atomically."""
    import json
    from pathlib import Path

    from .genome_file import atomic_write_text

    folder = Path(folder)
    atomic_write_text(folder / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(folder / "summary.md", summary_markdown(summary))


def summary_markdown(s: dict) -> str:
    """A study's summary as markdown: the paper's measures, then every pair of kinds."""
    kb, kf = s["kinds"]["bottleneck"], s["kinds"]["full"]
    p = s["paired_t_test"]

    def pv(name):
        v = p[name]["p"]
        return "n/a (no differences)" if v is None else f"{v:.3g}"

    lines = [
        f"### Condition: {s['condition_label']} ({s['runs']} "
        f"{'paired runs' if kf['seeds'] or not kb['seeds'] else 'runs'} x {s['generations']} "
        f"generations" + (f"; {s['pairs_finished']} of {s['pairs_planned']} planned pairs "
                          "finished" if s.get("pairs_finished", s["runs"]) < s.get(
                              "pairs_planned", s["runs"]) else "") + ")",
        "",
        "| measure | bottleneck | fully connected | paired t-test p | paper |",
        "|---|---|---|---|---|",
        f"| goals, champion re-evaluated 10x (primary) | {_ms(kb['goals_reevaluated'])} | "
        f"{_ms(kf['goals_reevaluated'])} | {pv('goals_reevaluated')} | 5.1 vs 2.3, p = 0.015 |",
        f"| goals, best of last generation (single evaluation) | "
        f"{_ms(kb['goals_last_generation'])} | {_ms(kf['goals_last_generation'])} | "
        f"{pv('goals_last_generation')} | |",
        f"| goals, best's mean over last 10 generations | {_ms(kb['goals_last10'])} | "
        f"{_ms(kf['goals_last10'])} | {pv('goals_last10')} | |",
        f"| runs with >= 5 goals (primary) | {kb['runs_ge5']}/{s['runs']} | "
        f"{kf['runs_ge5']}/{s['runs']} | | 14/20 vs 6/20 |",
        f"| median tau motor | {kb['median_tau']['motor']:.1f} | {kf['median_tau']['motor']:.1f} "
        f"| | 1 |",
        f"| median tau BN | {kb['median_tau']['bottleneck']:.1f} | - | | 41 |",
        f"| median tau TN | {kb['median_tau']['task']:.1f} | {kf['median_tau']['task']:.1f} | "
        f"| 52 |",
        f"| mean seconds per run (1 thread) | {kb['run_seconds_mean']:.0f} | "
        f"{kf['run_seconds_mean']:.0f} | | |",
        "",
    ]
    if not s["runs"]:  # a study of other kinds only, with no reference study to borrow from
        lines[2:] = ["No bottleneck or fully connected runs: the paper's measures are not "
                     "compared here.", ""]
    elif not kf["seeds"]:  # bottleneck runs without their fully connected partners
        lines[2:] = ["No fully connected runs: the paper's measures (bottleneck against fully "
                     "connected) are not compared here.", ""]
    if s.get("borrowed"):
        b = s["borrowed"]
        lines += [f"The {' and '.join(b['kinds'])} runs are the {b['from']} study's: {b['why']}.",
                  ""]
    lines += _pairs_markdown(s)
    beyond = beyond_markdown([s])
    if beyond:
        lines += [beyond]
    if s.get("claims"):
        from .study_claims import fractions_markdown

        lines += ["How common is each finding (MODEL.md section 9; champions judged noise off, "
                  "held / testable):", "",
                  fractions_markdown({s["condition_label"]: s["claims"]})]
    if "wall_s" in s:
        # every run of every kind the study holds (borrowed ones too: they were run before)
        total = sum(len(k["seeds"]) for k in s["kinds"].values())
        now = s.get("runs_run_now", total)
        if now >= total:
            lines += [f"Wall time of the study: {s['wall_s'] / 60:.1f} min.", ""]
        else:  # resumed: the wall time is that of the last invocation only
            lines += [f"Wall time of the last invocation: {s['wall_s'] / 60:.1f} min, for {now} "
                      f"of the {total} runs (the others were finished before; resumed study).",
                      ""]
    return "\n".join(lines)


def _p(v) -> str:
    return "n/a" if v is None else f"{v:.3g}"


def _pairs_markdown(s: dict) -> list[str]:
    """Per kind its primary goals; per pair of kinds the paired difference with its 95 %
    interval and the learning speed (generations to first reach k goals, medians)."""
    pairs = s.get("pairs")
    if pairs is None or not any(d["seeds"] for d in s["kinds"].values()):
        return []
    lines = ["| network | runs | goals, re-evaluated (primary) | >= 5 goals |",
             "|---|---|---|---|"]
    for kind, d in s["kinds"].items():
        n = len(d["seeds"])
        if n:
            lines.append(f"| {kind} | {n} | {_ms(d['goals_reevaluated'])} | "
                         f"{d['runs_ge5']}/{n} |")
    if not pairs:  # one kind only
        return lines + [""]
    lines += ["", "| pair (a - b) | seeds | goals difference [95 % CI] | paired t p | "
              "gens to 3 / 4 / 5 / 6 goals, median a vs b (Wilcoxon p) |", "|---|---|---|---|---|"]
    for name, e in pairs.items():
        d = e["goals_reevaluated"]
        ci = d["ci95"]
        learn = "; ".join(f"{v['median_a']:.0f} vs {v['median_b']:.0f} ({_p(v['wilcoxon_p'])})"
                          for v in e["learning"].values()) or "-"
        lines.append(f"| {name} | {d['n']} | {d['mean']:+.2f} [{ci[0]:+.2f}, {ci[1]:+.2f}] | "
                     f"{_p(d['p'])} | {learn} |")
    if any(e["learning"] for e in pairs.values()):
        lines += ["", f"Generations to k goals: the generation whose best first reaches k (1: "
                      f"the initial population); a run that never does counts as "
                      f"{s['generations'] + 1}."]
    return lines + [""]


def _partial(s: dict) -> str:
    done, planned = s.get("pairs_finished", s["runs"]), s.get("pairs_planned", s["runs"])
    return f" (partial: {done} of {planned} planned pairs)" if done < planned else ""


def with_pairs(summary: dict, runs: list[dict]) -> dict:
    """A summary written before pairs were reported, completed from its runs (in memory)."""
    if "pairs" in summary:
        return summary
    fresh = summarise(runs, Conditions.from_dict(summary["conditions"]), summary["generations"])
    return dict(summary, pairs=fresh["pairs"], kinds={
        k: dict(v, **{x: fresh["kinds"][k][x] for x in fresh["kinds"][k] if x not in v})
        for k, v in summary["kinds"].items()})


def _pair_text(d: dict) -> str:
    """A paired difference as ``+0.12 [-0.50, +0.74], p 0.61`` (its 95 % CI and t-test p)."""
    p = "n/a" if d.get("p") is None else f"{d['p']:.2g}"
    return f"{d['mean']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}], p {p}"


def comparison_markdown(summaries: list[dict]) -> str:
    """Every condition side by side with the paper's figures (one row per condition): goals of
    each kind, the bottleneck-minus-full difference with its 95 % interval, its p, and any
    third kind the study holds."""
    head = ("| condition | runs x gens | bottleneck goals | full goals | B - F [95 % CI] | "
            "paired p | >= 5 goals (B / F) | median tau motor / BN / TN (B) | "
            "median tau motor / TN (F) | other kinds |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    rows = ["| **paper** (Webots 4) | 20 x 200 | 5.1 | 2.3 | +2.8 | 0.015 | 14/20 / 6/20 | "
            "1 / 41 / 52 | | full11: \"similar\" |"]
    for s in summaries:
        kb, kf = s["kinds"]["bottleneck"], s["kinds"]["full"]
        p = s["paired_t_test"]["goals_reevaluated"]["p"]
        tb, tf = kb["median_tau"], kf["median_tau"]
        pair = s.get("pairs", {}).get("bottleneck-full", {}).get("goals_reevaluated")
        diff = ("" if not pair else f"{pair['mean']:+.2f} [{pair['ci95'][0]:+.2f}, "
                                    f"{pair['ci95'][1]:+.2f}]")
        others = "; ".join(
            f"{k}: {_ms(v['goals_reevaluated'])} ({len(v['seeds'])} runs"
            + "".join(f", {label} {_pair_text(s['pairs'][name]['goals_reevaluated'])}"
                      for name, label in ((f"bottleneck-{k}", f"B - {k}"),
                                          (f"full-{k}", f"F - {k}"))
                      if name in s.get("pairs", {})) + ")"
            for k, v in s["kinds"].items() if k not in KINDS and v["seeds"])
        label = s["condition_label"] + (f" (B and F: the {s['borrowed']['from']} study's runs)"
                                        if s.get("borrowed") else "")
        rows.append(
            f"| {label} | {s['runs']} x {s['generations']}"
            f"{_partial(s)} | "
            f"{_ms(kb['goals_reevaluated'])} | {_ms(kf['goals_reevaluated'])} | {diff} | "
            f"{'n/a' if p is None else f'{p:.3g}'} | {kb['runs_ge5']}/{s['runs']} / "
            f"{kf['runs_ge5']}/{s['runs']} | {tb['motor']:.0f} / {tb['bottleneck']:.0f} / "
            f"{tb['task']:.0f} | {tf['motor']:.0f} / {tf['task']:.0f} | {others} |")
    return head + "\n".join(rows) + "\n"
