"""The claims of paper section 3.2, judged on one genome (or a set of genomes) from the analyses.

``analyse_genome`` runs every analysis of ``engine.analysis`` for one genome (noise off, so the
numbers are reproducible); ``genome_claims`` and ``population_claims`` turn them into a list of
``Claim``: the paper's statement, the criterion used here to judge it, whether it holds (``None``
where it cannot be tested on this input, e.g. a BN claim on a fully connected network, or a
t-test on one genome), and the measured figure. A claim that does not hold is reported as such.

The criteria are this project's reading of qualitative sentences; each one states its
threshold, so a reader can disagree with the threshold and still use the measured figure.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .analysis import (BN_COLLISION, BnMap, CutLowerComparison, Progress, TnMap, bn_clamp_map,
                       cut_lower_comparison, lesion_outcomes, map_clusters, pick_session,
                       time_constants, tn_map, tn_points, trace_trial)
from .conditions import Conditions
from .network import NetworkParams
from .trial import Lesion, TrialResult

TURN_WINDOW_STEPS = 30  # BN activity "at a turn": mean over the 30 steps (~1 s) up to the exit


@dataclass
class Claim:
    """One claim of the paper judged on a genome or a set of genomes, with its figure."""
    key: str
    section: str  # paper section and figure
    text: str  # the paper's statement, paraphrased
    criterion: str  # how this project judges it
    holds: bool | None  # None: not testable on this input
    measured: str  # the measured figure, in words
    values: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The claim as a JSON-ready dict."""
        return asdict(self)


@dataclass
class GenomeAnalyses:
    """Every analysis of one genome, noise off."""

    name: str
    params: NetworkParams
    conditions: Conditions
    sessions: list[dict]  # per session: intact / cut-upper / cut-lower outcome
    session_traces: list[TrialResult]  # intact trial of each session, with trace
    shown_session: int  # the session shown as Fig. 3 / Fig. 5
    trace: TrialResult
    tn_map: TnMap
    bn_map: BnMap | None = None  # None on a fully connected network
    cut_lower: CutLowerComparison | None = None

    @property
    def has_levels(self) -> bool:
        """True for a network with levels (the bottleneck network)."""
        return self.params.topology.has_levels


def analyse_genome(params: NetworkParams, conditions: Conditions | None = None, *,
                   name: str = "", tn_grid: int = 21, bn_grid: int = 21,
                   threads: int | None = None, progress: Progress | None = None
                   ) -> GenomeAnalyses:
    """The analyses of MODEL.md section 7 that concern one genome, noise off."""
    cond = conditions or Conditions()
    top = params.topology
    intact = tn_points(params, params.tn0, cond, threads=threads)
    rows = [{"session": k + 1, "tn0": params.tn0[k].tolist(),
             "intact": int(intact.outcome[k]), "intact_sequence": intact.sequence[k],
             "intact_steps": int(intact.steps[k])} for k in range(params.tn0.shape[0])]
    if top.has_levels:
        for key, lesion in (("cut_upper", Lesion(cut_upper=True)),
                            ("cut_lower", Lesion(cut_lower=True))):
            r = lesion_outcomes(params, lesion, cond, threads=threads)
            for k, row in enumerate(rows):
                row[key] = int(r.outcome[k])
                row[key + "_sequence"] = r.sequence[k]
                row[key + "_steps"] = int(r.steps[k])
    traces = [trace_trial(params, cond, session=k + 1) for k in range(params.tn0.shape[0])]
    shown = pick_session(params, cond)
    tmap = tn_map(params, tn_grid, conditions=cond, threads=threads, progress=progress)
    an = GenomeAnalyses(name, params, cond, rows, traces, shown, traces[shown - 1], tmap)
    if top.has_levels:
        an.bn_map = bn_clamp_map(params, bn_grid, conditions=cond, threads=threads)
        an.cut_lower = cut_lower_comparison(params, cond, session=shown)
    return an


# --- measurements the claims read ----------------------------------------------------------

def turn_activity(traces: list[TrialResult], neurons, window: int = TURN_WINDOW_STEPS) -> dict:
    """Mean activity A of ``neurons`` over the ``window`` steps up to each junction exit, for
    every exit of the given trials; the point-biserial correlation of each neuron's value with
    the exit side (R = 1, L = 0)."""
    values, sides = [], []
    for tr in traces:
        if tr.trace is None:
            continue
        for _j, side, step in tr.exits:
            lo = max(0, step - window + 1)
            values.append(tr.trace.act[lo:step + 1, list(neurons)].mean(axis=0))
            sides.append(1.0 if side == "R" else 0.0)
    v = np.array(values).reshape(-1, len(neurons))
    s = np.array(sides)
    r = []
    for q in range(len(neurons)):
        if s.size >= 3 and 0 < s.sum() < s.size and np.std(v[:, q]) > 1e-12:
            r.append(float(np.corrcoef(v[:, q], s)[0, 1]))
        else:
            r.append(float("nan"))
    return {"n_left": int(np.sum(s == 0)), "n_right": int(np.sum(s == 1)),
            "mean_left": [float(np.mean(v[s == 0, q])) if np.any(s == 0) else None
                          for q in range(len(neurons))],
            "mean_right": [float(np.mean(v[s == 1, q])) if np.any(s == 1) else None
                           for q in range(len(neurons))],
            "r": r}


def bn_states_in_region(bn: BnMap, traces: list[TrialResult], neurons, code: int) -> dict:
    """Of all steps of the given trials, the fraction whose (BN1, BN2) gamma falls in a cell of
    the map with ``code`` (nearest cell), and the fraction outside the map's window."""
    x, y = bn.x, bn.y
    hx = (x[-1] - x[0]) / (2 * (x.size - 1)) if x.size > 1 else 0.0
    hy = (y[-1] - y[0]) / (2 * (y.size - 1)) if y.size > 1 else 0.0
    total = inside = outside = 0
    for tr in traces:
        g = tr.trace.gamma[:, list(neurons)]
        c = np.abs(g[:, 0:1] - x[None, :]).argmin(axis=1)
        r = np.abs(g[:, 1:2] - y[None, :]).argmin(axis=1)
        out = ((g[:, 0] < x[0] - hx) | (g[:, 0] > x[-1] + hx) | (g[:, 1] < y[0] - hy)
               | (g[:, 1] > y[-1] + hy))
        total += g.shape[0]
        outside += int(out.sum())
        inside += int(np.sum((bn.outcome[r, c] == code) & ~out))
    return {"steps": total, "fraction": inside / total if total else float("nan"),
            "outside": outside / total if total else float("nan")}


# --- claims ----------------------------------------------------------------------------------

def _fmt_goals(goals) -> str:
    return "{" + ", ".join(str(g) for g in goals) + "}" if goals else "none"


def genome_claims(an: GenomeAnalyses) -> list[Claim]:
    """The per-genome claims of paper section 3.2, judged on the analyses ``an``."""
    p, top = an.params, an.params.topology
    claims: list[Claim] = []
    levels = top.has_levels
    no_levels = "not defined: the fully connected network has no bottleneck neurons"

    # 3.2 / Fig. 3: motor neurons much faster than BNs and TNs
    motor = p.tau[list(top.motor)]
    slow_idx = list(top.bottleneck) + list(top.task)
    slow = p.tau[slow_idx]
    holds = bool(motor.max() * 2 <= slow.min())
    claims.append(Claim(
        "motor_fast", "3.2, Fig. 3",
        "The motor neurons' time constants are much faster than those of the TNs and BNs.",
        "largest motor tau at most half the smallest BN/TN tau",
        holds,
        "tau motor L, R = " + ", ".join(f"{v:.1f}" for v in motor) + "; " + ", ".join(
            f"{top.neuron_label(i)} = {p.tau[i]:.1f}" for i in slow_idx),
        {"tau": {top.neuron_label(i): float(p.tau[i]) for i in range(top.n_neurons)}}))

    # 3.2 / Fig. 3: BN activity correlates with left / right turns
    if levels:
        goal_traces = [t for t in an.session_traces if t.outcome > 0] or an.session_traces
        ta = turn_activity(goal_traces, top.bottleneck)
        r = [v for v in ta["r"] if np.isfinite(v)]
        best = max((abs(v) for v in r), default=float("nan"))
        ok = None if not (ta["n_left"] and ta["n_right"]) else bool(best >= 0.5)
        meas = (f"{ta['n_left']} left and {ta['n_right']} right exits; correlation of BN A with "
                f"the side: BN1 r = {ta['r'][0]:+.2f}, BN2 r = {ta['r'][1]:+.2f}")
        if ta["n_left"] and ta["n_right"]:
            meas += (f"; mean A left/right: BN1 "
                     f"{ta['mean_left'][0]:.2f}/{ta['mean_right'][0]:.2f}"
                     f", BN2 {ta['mean_left'][1]:.2f}/{ta['mean_right'][1]:.2f}")
        else:
            meas += " (both sides are needed to test this)"
        claims.append(Claim(
            "bn_turns", "3.2, Fig. 3",
            "The BN activation profiles correlate with right and left turns.",
            f"|point-biserial r| >= 0.5 for at least one BN, between its mean A over the "
            f"{TURN_WINDOW_STEPS} steps up to each junction exit and the exit's side, over the "
            "goal-reaching sessions (noise off)", ok, meas, ta))
    else:
        claims.append(Claim("bn_turns", "3.2, Fig. 3",
                            "The BN activation profiles correlate with right and left turns.",
                            "", None, no_levels))

    # 3.2.1 / Fig. 4: three regions
    text4 = ("With the upper level cut and the BNs clamped, the BN plane divides into left-turn, "
             "right-turn and collision regions: the lower level alone turns and avoids walls.")
    if levels and an.bn_map is not None:
        cnt = an.bn_map.counts()
        ok = bool(cnt["L"] and cnt["R"] and cnt["C"])
        claims.append(Claim(
            "bn_regions", "3.2.1, Fig. 4", text4,
            "the clamp map has at least one L, one R and one collision cell", ok,
            f"{an.bn_map.grid}x{an.bn_map.grid} map: L {cnt['L']}, R {cnt['R']}, collision "
            f"{cnt['C']}, neither {cnt['-']} cells", cnt))
        # 3.2.1: evolved BN states stay out of the collision region
        inr = bn_states_in_region(an.bn_map, an.session_traces, top.bottleneck, BN_COLLISION)
        collided = [row["session"] for row in an.sessions if row["intact"] == -1]
        ok = bool(not collided and inr["fraction"] <= 0.05)
        claims.append(Claim(
            "bn_avoid_collision_region", "3.2.1, Fig. 4",
            "Collisions do not occur during the evolved controller's movements since its BN "
            "activities stay out of the collision region.",
            "no session's trial collides and at most 5% of their steps have the BN state in a "
            "collision cell of the clamp map (nearest cell)", ok,
            f"sessions colliding: {collided or 'none'}; {100 * inr['fraction']:.1f}% of "
            f"{inr['steps']} steps in collision cells, {100 * inr['outside']:.1f}% outside the "
            "map's window", {**inr, "collided_sessions": collided}))
    else:
        claims.append(Claim("bn_regions", "3.2.1, Fig. 4", text4, "", None, no_levels))
        claims.append(Claim("bn_avoid_collision_region", "3.2.1, Fig. 4",
                            "Collisions do not occur during the evolved controller's movements "
                            "since its BN activities stay out of the collision region.", "", None,
                            no_levels))

    # 3.2.2 / Fig. 5: cut lower level, traces largely unaffected
    text5 = ("Cutting the weights between the BNs and the lower level leaves the TN and BN "
             "activity profiles largely unaffected: the upper level exerts open-loop top-down "
             "control.")
    if levels and an.cut_lower is not None:
        c = an.cut_lower
        ok = bool(c.mean_corr_gamma >= 0.9 and c.rms_act_all <= 0.1)
        claims.append(Claim(
            "cut_lower_similar", "3.2.2, Fig. 5", text5,
            "mean over BN1, BN2, TN1, TN2 of the correlation of gamma >= 0.9 and the RMS "
            "difference of A <= 0.1, over the intact trial's steps", ok,
            f"session {c.session}, {c.steps} steps: mean correlation of gamma "
            f"{c.mean_corr_gamma:.3f} (" + ", ".join(
                f"{lab} {v:.2f}" for lab, v in zip(c.labels, c.corr_gamma)) +
            f"), RMS difference of A {c.rms_act_all:.3f}; the cut robot itself: "
            f"{c.cut.outcome_name} at step {c.cut.steps}",
            {"mean_corr_gamma": c.mean_corr_gamma, "rms_act": c.rms_act_all,
             "corr_gamma": c.corr_gamma.tolist(), "session": c.session}))
    else:
        claims.append(Claim("cut_lower_similar", "3.2.2, Fig. 5", text5, "", None, no_levels))

    # 3.2.2 / Fig. 6: the map yields the evolved goals
    m = an.tn_map
    evolved = sorted({row["intact"] for row in an.sessions if row["intact"] > 0})
    found = m.goals_found
    extra = sorted(set(found) - set(evolved))
    missing = sorted(set(evolved) - set(found))
    claims.append(Claim(
        "tn_map_goals", "3.2.2, Fig. 6",
        "The TN initial-state map yields the sequences found from the 12 evolved TN states "
        "(in some runs it finds additional goals).",
        "every goal reached from the 12 evolved pairs is reached from some cell of the map",
        (not missing) if evolved else None,
        f"{m.grid}x{m.grid} map: goals {_fmt_goals(found)}; evolved sessions: "
        f"{_fmt_goals(evolved)}; only in the map: {_fmt_goals(extra)}; missing from the map: "
        f"{_fmt_goals(missing)}", {"map": found, "evolved": evolved, "extra": extra,
                                   "missing": missing}))

    # 3.2.2 / Fig. 6: clustering by first turn, then hierarchically
    cl = map_clusters(m.outcome, m.goal_sequences())
    if cl:
        d1 = cl[0]
        ok = bool(d1["classes"] >= 2 and d1["in_largest_region"] >= 0.8
                  and d1["neighbour_agreement"] > d1["chance_agreement"])
        if d1["classes"] < 2:
            ok = None
        claims.append(Claim(
            "tn_first_turn_clusters", "3.2.2, Fig. 6",
            "The TN initial-state space is grossly clustered by the first turn of the sequence.",
            "both first turns occur; >= 80% of goal cells lie in the largest region of their "
            "first turn; neighbours agree on the first turn more often than chance", ok,
            f"first-turn regions: {d1['regions']} for {d1['classes']} first turns; "
            f"{100 * d1['in_largest_region']:.0f}% of goal cells in their largest region; "
            f"neighbour agreement {d1['neighbour_agreement']:.2f} vs chance "
            f"{d1['chance_agreement']:.2f}", {"depths": cl}))
        above = all(r["neighbour_agreement"] > r["chance_agreement"] for r in cl)
        sizes = [r["mean_region_cells"] for r in cl]
        shrinking = all(a > b for a, b in zip(sizes, sizes[1:]))
        ok = bool(above and shrinking) if len(cl) >= 2 and cl[-1]["classes"] >= 2 else None
        claims.append(Claim(
            "tn_hierarchy", "3.2.2, Fig. 6",
            "Each first-turn cluster divides into topologically ordered sub-clusters by the "
            "second turn, and those by the third: sensitivity to the TN state grows with the "
            "sequence's length.",
            "at every depth neighbours agree on the prefix more often than chance, and the mean "
            "region size shrinks strictly with depth", ok,
            "; ".join(f"depth {r['depth']}: {r['regions']} regions of {r['mean_region_cells']:.1f} "
                      f"cells, agreement {r['neighbour_agreement']:.2f} vs chance "
                      f"{r['chance_agreement']:.2f}" for r in cl), {"depths": cl}))
    else:
        for key, text in (("tn_first_turn_clusters", "The TN initial-state space is grossly "
                           "clustered by the first turn of the sequence."),
                          ("tn_hierarchy", "Sub-clusters by second and third turn.")):
            claims.append(Claim(key, "3.2.2, Fig. 6", text, "needs goal cells in the map", False,
                                "no cell of the map reaches a goal"))
    return claims


def population_claims(genomes: list[NetworkParams]) -> tuple[dict, list[Claim]]:
    """Section 3.2.3 / 3.2.4 (Fig. 7) across the given genomes: (time constants, claims)."""
    tc = time_constants(genomes)
    claims: list[Claim] = []
    b = tc.get("bottleneck")
    if b is not None:
        med = {r: b["by_role"][r]["median"] for r in ("motor", "BN", "TN")}
        claims.append(Claim(
            "tau_order", "3.2.3, Fig. 7",
            "Motor neurons evolve small time constants (median 1), BNs larger (41), TNs the "
            "largest (52).",
            "median tau over the bottleneck genomes: motor < BN < TN", bool(
                med["motor"] < med["BN"] < med["TN"]),
            f"{len(b['tau'])} bottleneck genome(s): median tau motor {med['motor']:.1f}, BN "
            f"{med['BN']:.1f}, TN {med['TN']:.1f} (paper: 1, 41, 52)", med))
    for kind, d in sorted(tc.items()):
        t = d["tn_vs_motor"]
        if t["n"] < 3 or t["p"] is None:
            ok, meas = None, (f"{t['n']} {kind} genome(s): a paired t-test needs at least 3 "
                              f"(mean TN - motor tau {t['mean_difference']:+.1f})")
        else:
            ok = bool(t["p"] < 0.02 and t["mean_difference"] > 0)
            meas = (f"{t['n']} {kind} genomes: mean TN - motor tau {t['mean_difference']:+.1f}, "
                    f"t = {t['t']:.2f}, p = {t['p']:.3g}")
        claims.append(Claim(
            f"tn_slower_than_motor_{kind}", "3.2.3, Fig. 7",
            f"TNs have significantly larger time constants than output neurons ({kind} "
            "network; paired t-test, p << 0.02).",
            "paired two-tailed t-test over genomes of mean TN tau vs mean motor tau: p < 0.02, "
            "TN larger", ok, meas, t))
        role_means = {r: v["mean"] for r, v in d["by_role"].items()}
        top_role = max(role_means, key=role_means.get)
        claims.append(Claim(
            f"tn_largest_{kind}", "3.2.3, Fig. 7",
            f"TNs tend to have the largest time constants of the network ({kind}).",
            "of the neuron roles, the TNs have the largest mean tau over the genomes",
            top_role == "TN",
            "mean tau per role: " + ", ".join(f"{r} {v:.1f}" for r, v in role_means.items())
            + f"; the single largest tau is a TN's in {100 * d['tn_largest']:.0f}% of "
            f"{len(d['tau'])} {kind} genome(s)",
            {"role_means": role_means, "fraction_largest_is_tn": d["tn_largest"]}))
    f = tc.get("full")
    if f is not None:
        tau = np.array(f["tau"])
        tn = tau[:, [i for i, r in enumerate(f["roles"]) if r == "task"]].mean(axis=1)
        mo = tau[:, [i for i, r in enumerate(f["roles"]) if r == "motor"]].mean(axis=1)
        claims.append(Claim(
            "full_shares_timescales", "3.2.4",
            "The fully connected networks share the bottleneck network's fast output and slow "
            "task neuron time scales.",
            "in every fully connected genome the mean TN tau exceeds the mean motor tau",
            bool(np.all(tn > mo)),
            f"{int(np.sum(tn > mo))} of {tn.size} fully connected genome(s): mean TN tau "
            + ", ".join(f"{a:.1f}" for a in tn) + " vs motor " + ", ".join(
                f"{a:.1f}" for a in mo), {"tn": tn.tolist(), "motor": mo.tolist()}))
    return tc, claims
