"""Study statistics of the measures beyond the paper (MODEL.md section 10): the evolved graph of
a masked network, and the adaptation speed under modularly varying goals.

Both are read from the champions' results in a study's runs (``result["graph"]``,
``result["adaptation"]``), so a study's summary can be recomputed from ``runs.json`` alone.

- **Graph** (per kind whose champions carry a graph): connections, Newman's Q and the separator
  sizes over the champions, each champion's Q and separator set against the null of
  ``engine.graph.random_graph_null`` (random graphs of the kind with the champion's number of
  connections, seeded by the run's seed). A champion's Q is *above chance* when its one-sided
  empirical p, (1 + #{null Q >= Q}) / (1 + samples), is below 0.05; the study's count of such
  champions is tested against 5 % (one-sided binomial). Its emerged bottlenecks (2-neuron
  separators) are tested against the mean null rate of a 2-neuron separator (one-sided
  binomial at that mean rate: conservative for the sum of the champions' own rates, whose
  upper tail is never heavier). Each champion's rate is counted as (1 + hits) / (1 + samples),
  the real graph among the random ones, so that a null in which no random graph has a
  2-neuron separator gives a small rate, not an impossible event with p = 0.
- **Adaptation** (per kind whose champions carry one): every switch's speed d (generations
  until the best regains, in the new rewarded set, its goal count of the old one), pooled and
  per run. A run's *mean adaptation* counts a censored switch (never regained within its
  period) as the generations watched, so it is a lower bound of the true mean; the runs of two
  kinds are paired by seed (``pair_adaptation``). A switch whose target is 0 goals (the best
  reached none of the old set) is regained at once by definition and says nothing about
  adaptation: it is left out of every figure (counted as ``trivial``). The pooled median is
  the Kaplan-Meier median of the switches' speeds, the censored ones as censored at the
  generations watched (the median of the uncensored speeds alone is biased low); None when
  fewer than half of the switches are ever regained.
"""

from __future__ import annotations

import math

import numpy as np

#: A champion's Q is above chance when its empirical p is below this.
ALPHA = 0.05


def _stats(values) -> dict:
    """Mean, sd (ddof 1; 0 for one value) and the values (nan mean for none): the one form of
    a study's per-kind figures (engine.study_stats uses it too)."""
    a = np.asarray(values, dtype=np.float64)
    return {"mean": float(a.mean()) if a.size else math.nan,
            "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0, "values": a.tolist()}


def _size_key(size) -> str:
    return "none" if size is None else ("3+" if size >= 3 else str(int(size)))


def graph_study(kind: str, runs: list[dict]) -> dict | None:
    """The graph statistics of ``runs`` (one kind's finished runs, with their seeds), or None
    when their champions carry no graph."""
    from scipy import stats

    from .graph import NULL_SAMPLES, against_null

    rs = [r for r in runs if "graph" in r.get("result", {})]
    if not rs or len(rs) != len(runs):
        return None
    conn, q, p_q, null_q, null_two = [], [], [], [], []
    sizes = {"0": 0, "1": 0, "2": 0, "3+": 0, "none": 0}
    emerged = 0
    for r in rs:
        g = r["result"]["graph"]
        null = against_null(kind, g, r["seed"])
        conn.append(g["connections"])
        q.append(g["modularity"])
        p_q.append(null["modularity_p"])
        null_q.append(null["modularity_mean"])
        null_two.append(null["two_neuron_rate"])
        sizes[_size_key(g["separator"]["size"])] += 1
        emerged += bool(g["two_neuron_separator"])
    n = len(rs)
    above = int(sum(p < ALPHA for p in p_q))
    rate_raw = float(np.mean(null_two))
    rate = float(np.mean([(v * NULL_SAMPLES + 1.0) / (NULL_SAMPLES + 1.0) for v in null_two]))
    return {
        "n": n, "null_samples": NULL_SAMPLES,
        "connections": _stats(conn),
        "modularity": _stats(q),
        "modularity_null_mean": float(np.mean(null_q)),
        "modularity_p": p_q,
        "modularity_above_null": above,
        "modularity_above_null_p": float(stats.binomtest(above, n, ALPHA,
                                                         alternative="greater").pvalue),
        "separator_sizes": sizes,
        "emerged_bottlenecks": int(emerged),
        "emerged_null_rate": rate,
        "emerged_null_rate_raw": rate_raw,
        "emerged_p": float(stats.binomtest(emerged, n, rate, alternative="greater").pvalue)
        if rate < 1.0 else 1.0,
    }


def _informative(result: dict) -> list[dict]:
    """A run's switches that say something about adaptation: target > 0 goals."""
    return [s for s in result.get("adaptation", {}).get("switches", []) if s["target"] > 0]


def run_adaptation(result: dict) -> float | None:
    """A run's mean adaptation speed over its informative switches (target > 0), a censored
    switch counted as the generations watched (a lower bound); None for a run without one."""
    sw = _informative(result)
    if not sw:
        return None
    return float(np.mean([s["generations"] if s["generations"] is not None
                          else s["censored_after"] for s in sw]))


def km_median(times, events) -> float | None:
    """The Kaplan-Meier median of ``times`` (``events`` True: observed; False: censored at that
    time): the smallest time at which the survival estimate falls to 0.5 or below; None when
    it never does (fewer than half are ever observed) or there are no times."""
    t = np.asarray(times, dtype=np.float64)
    e = np.asarray(events, dtype=bool)
    if t.size == 0:
        return None
    surv = 1.0
    for v in np.unique(t[e]):
        at_risk = int(np.sum(t >= v))
        surv *= 1.0 - int(np.sum((t == v) & e)) / at_risk
        if surv <= 0.5:
            return float(v)
    return None


def adaptation_study(runs: list[dict]) -> dict | None:
    """The adaptation statistics of one kind's runs, or None when they carry none."""
    rs = [r for r in runs if "adaptation" in r.get("result", {})]
    if not rs or len(rs) != len(runs):
        return None
    every = [s for r in rs for s in r["result"]["adaptation"]["switches"]]
    sw = [s for r in rs for s in _informative(r["result"])]
    speeds = [s["generations"] for s in sw if s["generations"] is not None]
    censored = sum(s["generations"] is None for s in sw)
    per_run = [v for v in (run_adaptation(r["result"]) for r in rs) if v is not None]
    times = [s["generations"] if s["generations"] is not None else s["censored_after"]
             for s in sw]
    return {"n": len(rs), "switches": len(sw), "trivial": len(every) - len(sw),
            "censored": int(censored), "speeds": speeds,
            "median_speed": km_median(times, [s["generations"] is not None for s in sw]),
            "median_uncensored": float(np.median(speeds)) if speeds else math.nan,
            "per_run_mean": _stats(per_run)}


def pair_adaptation(ra: dict, rb: dict, common: list[int]) -> dict | None:
    """Kinds a and b's per-run mean adaptation (``run_adaptation``) over the ``common`` seeds
    (``ra``, ``rb``: seed -> run), paired: ``engine.study_stats.paired_difference``."""
    from .study_stats import paired_difference

    a, b = [], []
    for s in common:
        va, vb = run_adaptation(ra[s]["result"]), run_adaptation(rb[s]["result"])
        if va is not None and vb is not None:
            a.append(va)
            b.append(vb)
    if not a:
        return None
    d = paired_difference(a, b)
    d["median_a"], d["median_b"] = float(np.median(a)), float(np.median(b))
    return d


def _ms(st: dict) -> str:
    return f"{st['mean']:.2f} ± {st['sd']:.2f}"


def _p(v) -> str:
    return "n/a" if v is None else f"{v:.2g}"


def graph_text(g: dict) -> str:
    """One champion set's graph statistics in a line."""
    sizes = ", ".join(f"{k}: {v}" for k, v in g["separator_sizes"].items() if v)
    return (f"connections {_ms(g['connections'])}; Q {_ms(g['modularity'])} (random graphs "
            f"of the same size {g['modularity_null_mean']:.2f}; above chance in "
            f"{g['modularity_above_null']}/{g['n']}, p {_p(g['modularity_above_null_p'])}); "
            f"separator sizes {sizes}; emerged bottlenecks {g['emerged_bottlenecks']}/{g['n']} "
            f"(chance {100 * g['emerged_null_rate']:.1f} %, p {_p(g['emerged_p'])})")


def adaptation_text(a: dict) -> str:
    """One kind's adaptation statistics in a line."""
    med = ("not reached (fewer than half regained)" if a["median_speed"] is None
           else f"{a['median_speed']:.0f} gens")
    return (f"{a['switches']} switches ({a.get('trivial', 0)} more from 0 goals left out), "
            f"{a['censored']} never regained; Kaplan-Meier median speed {med}; per-run mean "
            f"(censored as watched) {_ms(a['per_run_mean'])}")


def beyond_markdown(summaries: list[dict]) -> str:
    """The graph and adaptation statistics of every study that has any, one row per study and
    kind, then the paired adaptation differences; empty when none has."""
    rows = []
    pairs = []
    for s in summaries:
        for kind, d in s["kinds"].items():
            if d.get("graph"):
                rows.append(f"| {s['condition_label']} | {kind} | graph | "
                            f"{graph_text(d['graph'])} |")
            if d.get("adaptation"):
                rows.append(f"| {s['condition_label']} | {kind} | adaptation | "
                            f"{adaptation_text(d['adaptation'])} |")
        for name, e in s.get("pairs", {}).items():
            a = e.get("adaptation")
            if a:
                ci = a["ci95"]
                pairs.append(f"| {s['condition_label']} | {name} | {a['n']} | "
                             f"{a['median_a']:.1f} vs {a['median_b']:.1f} | {a['mean']:+.2f} "
                             f"[{ci[0]:+.2f}, {ci[1]:+.2f}] | {_p(a['wilcoxon_p'])} |")
    if not rows:
        return ""
    out = ["| condition | network | measure | champions |", "|---|---|---|---|", *rows, ""]
    if pairs:
        out += ["| condition | pair (a - b) | runs | mean adaptation, median a vs b (gens) | "
                "difference [95 % CI] | Wilcoxon p |", "|---|---|---|---|---|---|", *pairs, ""]
    return "\n".join(out)
