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

from . import claim_checks as C
from .analysis import (
    BN_COLLISION,
    BN_LEFT,
    BN_RIGHT,
    BnMap,
    CutLowerComparison,
    Progress,
    TnMap,
    bn_clamp_map,
    cut_lower_comparison,
    lesion_outcomes,
    pick_session,
    time_constants,
    tn_map,
    tn_points,
    trace_trial,
)
from .conditions import Conditions
from .network import NetworkParams, topology
from .trial import Lesion, TrialResult

TURN_WINDOW_STEPS = 20  # BN activity "at a turn": mean over the 20 steps before the exit
TN_NULL_MAPS = 999  # null maps of the TN-map ordering test
INTERFERENCE_SENSOR_NOISE = 0.1  # sensor noise of the interference measure
INTERFERENCE_SEED = 7  # its fixed seed
#: Seed of the 12 sessions run with the upper level cut, the BNs free and the evaluation's
#: noise on (lower_level_alone): noise-free they would be one trial 12 times, since with the
#: upper level cut the sessions' TN states cannot reach the lower level.
LOWER_ALONE_SEED = 11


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
    #: the clamp map's BN clamps, each trial run to its end (a goal, a collision or the step
    #: limit) instead of stopping at P1 / P2: the set of clamps of lower_level_alone
    clamp_whole: BnMap | None = None
    #: outcomes of the 12 sessions with the upper level cut, the BNs free and the evaluation's
    #: sensor and motor noise on (seed LOWER_ALONE_SEED)
    free_noisy: list[int] = field(default_factory=list)
    cut_lower: CutLowerComparison | None = None  # of the shown session (Fig. 5)
    cut_lower_sessions: list[CutLowerComparison] = field(default_factory=list)  # goal sessions
    tn_independence: list[float] = field(default_factory=list)  # per session (interference)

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
        an.clamp_whole = bn_clamp_map(params, bn_grid, conditions=cond, threads=threads,
                                      stop_at_checkpoint=False)
        free = lesion_outcomes(params, Lesion(cut_upper=True), cond, sensor_noise=True,
                               motor_noise=True, seed=LOWER_ALONE_SEED, threads=threads)
        an.free_noisy = [int(o) for o in free.outcome]
        an.cut_lower = cut_lower_comparison(params, cond, session=shown)
        an.cut_lower_sessions = [an.cut_lower if row["session"] == shown else
                                 cut_lower_comparison(params, cond, session=row["session"])
                                 for row in rows if row["intact"] > 0]
    an.tn_independence = [tn_independence(params, cond, k + 1) for k in range(len(rows))]
    return an


# --- measurements the claims read ----------------------------------------------------------

def bn_states_in_region(bn: BnMap, traces: list[TrialResult], neurons, code: int) -> dict:
    """Of all steps of the given trials: how many there are, how many have their (BN1, BN2)
    gamma inside the map's window (its cells' extent), and how many of those fall in a cell
    with ``code`` (nearest cell)."""
    x, y = bn.x, bn.y
    hx = (x[-1] - x[0]) / (2 * (x.size - 1)) if x.size > 1 else 0.0
    hy = (y[-1] - y[0]) / (2 * (y.size - 1)) if y.size > 1 else 0.0
    total = inside = in_code = 0
    for tr in traces:
        g = tr.trace.gamma[:, list(neurons)]
        c = np.abs(g[:, 0:1] - x[None, :]).argmin(axis=1)
        r = np.abs(g[:, 1:2] - y[None, :]).argmin(axis=1)
        out = ((g[:, 0] < x[0] - hx) | (g[:, 0] > x[-1] + hx) | (g[:, 1] < y[0] - hy)
               | (g[:, 1] > y[-1] + hy))
        total += g.shape[0]
        inside += int((~out).sum())
        in_code += int(np.sum((bn.outcome[r, c] == code) & ~out))
    return {"steps": total, "inside": inside, "in_code": in_code}


# --- claims ----------------------------------------------------------------------------------

def _fmt_goals(goals) -> str:
    return "{" + ", ".join(str(g) for g in goals) + "}" if goals else "none"


def _p(v) -> str:
    return "n/a" if v is None else f"{v:.3g}"


def bn_turn_values(traces: list[TrialResult], neurons, junction_levels: dict[int, int],
                   window: int = TURN_WINDOW_STEPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per junction exit of the given trials: the mean activity A of ``neurons`` over the
    ``window`` steps before the exit (the exit step excluded), its side (R = 1) and the
    junction's level."""
    values, sides, levels = [], [], []
    for tr in traces:
        if tr.trace is None:
            continue
        for j, side, step in tr.exits:
            lo = max(0, step - window)
            if step <= lo:
                continue
            values.append(tr.trace.act[lo:step, list(neurons)].mean(axis=0))
            sides.append(1.0 if side == "R" else 0.0)
            levels.append(junction_levels.get(int(j), 0))
    return (np.array(values).reshape(-1, len(neurons)), np.array(sides), np.array(levels))


def distinct_sequences(traces: list[TrialResult]) -> list[TrialResult]:
    """The trials with distinct junction-exit sequences, the first of each (noise-free trials
    that make the same turns run nearly the same trace: pooling them would count one turn
    several times)."""
    seen, out = set(), []
    for tr in traces:
        key = "".join(side for _j, side, _step in tr.exits)
        if key not in seen:
            seen.add(key)
            out.append(tr)
    return out


def tn_independence(params: NetworkParams, conditions: Conditions, session: int,
                    noise: float = INTERFERENCE_SENSOR_NOISE,
                    seed: int = INTERFERENCE_SEED) -> float:
    """Interference (MODEL.md section 9): the mean over the TNs of the correlation of their
    gamma traces in a noise-free session with the same session under ``noise`` sensor noise
    (fixed seed, motor noise off), up to the noise-free trial's first junction exit."""
    from .analysis import _correlation

    top = params.topology
    clean = trace_trial(params, conditions, session=session)
    noisy = trace_trial(params, conditions.with_overrides({"sensor_noise": noise}),
                        session=session, sensor_noise=True, seed=seed)
    end = clean.exits[0][2] + 1 if clean.exits else clean.steps
    end = min(end, clean.steps, noisy.steps)
    if end < 3:
        return float("nan")
    tn = list(top.task)
    return float(np.mean([_correlation(clean.trace.gamma[:end, i], noisy.trace.gamma[:end, i])
                          for i in tn]))


def genome_claims(an: GenomeAnalyses) -> list[Claim]:
    """The per-genome claims of paper section 3, each judged with its null (MODEL.md section 9)."""
    from .maze import build_maze

    p, top = an.params, an.params.topology
    claims: list[Claim] = []
    levels = top.has_levels
    no_levels = f"not defined: the {top.kind} network has no bottleneck neurons"

    # 3.2 / Fig. 3: motor neurons much faster than BNs and TNs
    motor = p.tau[list(top.motor)]
    slow_idx = list(top.bottleneck) + list(top.task)
    slow = p.tau[slow_idx]
    holds = C.motor_fast(motor, slow)["holds"]
    claims.append(Claim(
        "motor_fast", "3.2, Fig. 3",
        "The motor neurons' time constants are much faster than those of the TNs and BNs.",
        "largest motor tau at most half the smallest BN/TN tau",
        holds,
        "tau motor L, R = " + ", ".join(f"{v:.1f}" for v in motor) + "; " + ", ".join(
            f"{top.neuron_label(i)} = {p.tau[i]:.1f}" for i in slow_idx),
        {"tau": {top.neuron_label(i): float(p.tau[i]) for i in range(top.n_neurons)}}))
    ts = C.genome_tn_slower(p.tau[list(top.task)], motor)
    claims.append(Claim(
        "tn_slower_than_motor", "3.2.3, Fig. 7",
        "The TNs have larger time constants than the output neurons.",
        "mean TN tau > mean motor tau (equal: does not hold)", ts["holds"],
        f"mean tau TN {ts['tn']:.1f}, motor {ts['motor']:.1f}",
        {"tn": ts["tn"], "motor": ts["motor"]}))

    # 3.2 / Fig. 3: BN activity correlates with left / right turns
    text_turns = "The BN activation profiles correlate with right and left turns."
    if levels:
        maze = build_maze(an.conditions)
        jl = {j.index: j.level for j in maze.junctions}
        distinct = distinct_sequences(an.session_traces)
        v, sides, lv = bn_turn_values(distinct, top.bottleneck, jl)
        c = C.bn_turn_correlation(v, sides, lv)
        c["sessions"] = len(distinct)
        pooled = c["pooled"]
        meas = (f"{c['left']} left and {c['right']} right turns over the {len(distinct)} of "
                f"{len(an.session_traces)} noise-free sessions with distinct turn sequences; "
                + ", ".join(f"{top.neuron_label(i)} r = "
                            + ("n/a" if q["r"] is None else
                               f"{q['r']:+.2f} (p {_p(q['p'])}, x{len(pooled)} "
                               f"{_p(q.get('p_bonferroni'))})")
                            for i, q in zip(top.bottleneck, pooled)))
        per = "; ".join(f"level {k}: " + ", ".join(
            "n/a" if q["r"] is None else f"{q['r']:+.2f}" for q in rows)
            for k, rows in c["per_level"].items())
        claims.append(Claim(
            "bn_turns", "3.2, Fig. 3", text_turns,
            f"a BN's mean A over the {TURN_WINDOW_STEPS} steps before each junction turn "
            "correlates with the side: |r| >= 0.5 and p < 0.01 Bonferroni-corrected over the "
            "BNs, over the pooled turns of the sessions with distinct turn sequences (two "
            "sessions that make the same turns repeat nearly the same trace; per junction "
            "level reported too)", c["holds"],
            meas + (f"; per level {per}" if per else ""), c))
    else:
        claims.append(Claim("bn_turns", "3.2, Fig. 3", text_turns, "", None, no_levels))

    # 3.2.1 / Fig. 4: three connected regions; the lower level alone avoids walls
    text4 = ("With the upper level cut and the BNs clamped, the BN plane divides into a left-turn, "
             "a right-turn and a collision region.")
    text_alone = ("With the upper level cut, the lower level alone avoids walls: the BN map's "
                  "clamped trials and the free BNs rarely collide.")
    text_avoid = ("Collisions do not occur during the evolved controller's movements since its "
                  "BN activities stay out of the collision region.")
    if levels and an.bn_map is not None:
        bm = an.bn_map
        reg = C.bn_map_regions(bm.outcome, BN_LEFT, BN_RIGHT, BN_COLLISION)
        claims.append(Claim(
            "bn_regions", "3.2.1, Fig. 4", text4,
            "L and R each have one 4-connected region with >= 80 % of their cells and >= 5 % of "
            "the map; collisions cover >= 1 % of the map (a map with the same counts scattered "
            "at random fails)", reg["holds"],
            f"{bm.grid}x{bm.grid} map: L {reg['L']['cells']} cells in {reg['L']['regions']} "
            f"region(s), largest {reg['L']['largest_region']}; R {reg['R']['cells']} in "
            f"{reg['R']['regions']}, largest {reg['R']['largest_region']}; collision "
            f"{reg['collision']['cells']} ({100 * reg['collision']['share_of_map']:.1f} %)", reg))
        alone = C.lower_level_alone(
            an.clamp_whole.outcome == BN_COLLISION if an.clamp_whole is not None else [],
            an.free_noisy)
        claims.append(Claim(
            "lower_level_alone", "3.2.1", text_alone,
            "with the upper level cut: at most 20 % of the trials with the BNs clamped to the "
            "clamp map's cells collide, each run to its end (a goal, a collision or the step "
            "limit), and with the BNs free and the evaluation's noise on at least 10 of the "
            "12 sessions run without collision", alone["holds"],
            (f"{100 * alone['clamp_collision_share']:.0f} % of {alone['clamp_trials']} "
             f"clamped whole trials collide; {alone['free_sessions_without_collision']} of "
             f"{alone['free_sessions']} noisy free sessions without collision")
            if alone["holds"] is not None else "not measured", alone))
        inr = bn_states_in_region(bm, an.session_traces, top.bottleneck, BN_COLLISION)
        collided = [row["session"] for row in an.sessions if row["intact"] == -1]
        av = C.bn_avoid_collision(inr["in_code"], inr["inside"], inr["steps"],
                                  reg["collision"]["share_of_map"], collided)
        frac = ("n/a" if not inr["inside"] else f"{100 * av['fraction']:.1f}%")
        claims.append(Claim(
            "bn_avoid_collision_region", "3.2.1, Fig. 4", text_avoid,
            "no session's trial collides, and of the steps whose BN state lies inside the "
            "clamp map's window at most 5 % and at most half the map's collision share are in "
            "a collision cell (nearest cell); not testable when the map has no collision "
            "region (< 1 % of cells) or fewer than half of the steps lie inside the window",
            av["holds"],
            f"sessions colliding: {collided or 'none'}; {frac} of the {inr['inside']} steps "
            f"inside the window in collision cells (map: "
            f"{100 * av['map_collision_share']:.1f}%); {100 * (1 - av['inside_share']):.1f}% "
            f"of {inr['steps']} steps outside the window"
            + (f"; {av['reason']}" if av.get("reason") else ""), av))
    else:
        claims.append(Claim("bn_regions", "3.2.1, Fig. 4", text4, "", None, no_levels))
        claims.append(Claim("lower_level_alone", "3.2.1", text_alone, "", None, no_levels))
        claims.append(Claim("bn_avoid_collision_region", "3.2.1, Fig. 4", text_avoid, "", None,
                            no_levels))

    # 3.2.2 / Fig. 5: cut lower level, traces largely unaffected, over goal sessions
    text5 = ("Cutting the weights between the BNs and the lower level leaves the TN and BN "
             "activity profiles largely unaffected: the upper level exerts open-loop top-down "
             "control.")
    if levels and an.cut_lower_sessions:
        cs = an.cut_lower_sessions
        sim = C.cut_lower_similarity([c.mean_corr_gamma for c in cs],
                                     [c.rms_act_all for c in cs])
        claims.append(Claim(
            "cut_lower_similar", "3.2.2, Fig. 5", text5,
            "per goal-reaching session: mean over BN1, BN2, TN1, TN2 of the correlation of "
            "gamma >= 0.9 and the RMS difference of A <= 0.1 over the intact trial's steps; "
            "holds if it holds for most sessions", sim["holds"],
            f"{sim['similar']} of {sim['sessions']} goal-reaching sessions similar; mean "
            "correlation per session " + ", ".join(f"{c.session}: {c.mean_corr_gamma:.2f}"
                                                   for c in cs),
            {**sim, "mean_corr_gamma": [c.mean_corr_gamma for c in cs],
             "rms_act": [c.rms_act_all for c in cs], "sessions_tested": [c.session for c in cs]}))
    elif levels:
        claims.append(Claim("cut_lower_similar", "3.2.2, Fig. 5", text5, "needs a goal-reaching "
                            "session", None, "no session reaches a goal"))
    else:
        claims.append(Claim("cut_lower_similar", "3.2.2, Fig. 5", text5, "", None, no_levels))

    # 3.2.2 / Fig. 6: the map yields the evolved goals
    m = an.tn_map
    tg = C.tn_map_goals(m.goals_found, [row["intact"] for row in an.sessions
                                        if row["intact"] > 0])
    claims.append(Claim(
        "tn_map_goals", "3.2.2, Fig. 6",
        "The TN initial-state map yields the sequences found from the 12 evolved TN states "
        "(in some runs it finds additional goals).",
        "every goal reached from the 12 evolved pairs is reached from some cell of the map "
        "(a weak check: a 21 x 21 map usually holds them all)", tg["holds"],
        f"{m.grid}x{m.grid} map: goals {_fmt_goals(tg['map'])}; evolved sessions: "
        f"{_fmt_goals(tg['evolved'])}; only in the map: {_fmt_goals(tg['extra'])}; missing "
        f"from the map: {_fmt_goals(tg['missing'])}",
        {k: tg[k] for k in ("map", "evolved", "extra", "missing")}))

    # 3.2.2 / Fig. 6: ordered by first turn, then by second, against a permutation null
    order = C.tn_map_ordering(m.outcome, m.goal_sequences(), n_null=TN_NULL_MAPS)

    def order_text(r):
        if "null_median" not in r:
            return f"{r.get('regions', 0)} regions; {r.get('reason', '')}"
        return (f"{r['regions']} regions vs null median {r['null_median']:.0f} (5 % quantile "
                f"{r['null_q05']:.0f}); {100 * r['fraction_of_null_with_more']:.1f} % of "
                f"{TN_NULL_MAPS} null maps have more, p = {_p(r['p'])}"
                + (f"; {r['reason']}" if r.get("reason") else ""))

    null_text = (f"fewer 4-connected regions than {TN_NULL_MAPS} null maps that keep every "
                 "cell's goal region and permute the goals' sequences, permutation p (the "
                 "real map counted among them) < 0.05")
    claims.append(Claim(
        "tn_first_turn_order", "3.2.2, Fig. 6",
        "The TN initial-state space is grossly clustered by the first turn of the sequence.",
        "first-turn classes have " + null_text, order["first_turn"]["holds"],
        order_text(order["first_turn"]), order["first_turn"]))
    claims.append(Claim(
        "tn_second_turn_order", "3.2.2, Fig. 6",
        "Each first-turn cluster divides into topologically ordered sub-clusters by the second "
        "turn.", "within each first-turn class, second-turn classes have " + null_text
        + " (permuted within the class)", order["second_turn"]["holds"],
        order_text(order["second_turn"]), order["second_turn"]))
    claims.append(Claim(
        "tn_hierarchy", "3.2.2, Fig. 6",
        "The map is ordered hierarchically: by the first turn and, within it, by the second.",
        "first-turn plus second-turn regions: " + null_text + " (over all goals)",
        order["hierarchy"]["holds"], order_text(order["hierarchy"]), order["hierarchy"]))

    # 3.2.4: interference, measured here (judged over a study)
    ind = an.tn_independence
    finite = [v for v in ind if np.isfinite(v)]
    claims.append(Claim(
        "tn_independence", "3.2.4",
        "Measure for the interference claim (judged per study, bottleneck against full): how "
        "little sensor noise disturbs the TNs before the first junction.",
        "reported, not judged per genome", None,
        f"mean TN gamma correlation, noise-free vs {INTERFERENCE_SENSOR_NOISE:.0%} sensor "
        f"noise, up to the first junction: {np.mean(finite):.3f} over {len(finite)} sessions"
        if finite else "no session long enough",
        {"per_session": ind, "mean": float(np.mean(finite)) if finite else float("nan")}))
    return claims


def population_claims(genomes: list[NetworkParams],
                      independence: dict[str, list[float]] | None = None
                      ) -> tuple[dict, list[Claim]]:
    """Sections 3.2.3 / 3.2.4 (Fig. 7) across the given genomes: (time constants, claims).

    Time constants are judged against the unselected gene (uniform over the 32 levels, median
    35.5); ``independence`` (kind -> per-genome TN independence, in pairing order) adds the
    interference claim when both the bottleneck and the full kind are given."""
    tc = time_constants(genomes)
    claims: list[Claim] = []
    b = tc.get("bottleneck")
    if b is not None:
        med = {r: b["by_role"][r]["median"] for r in ("motor", "BN", "TN")}
        tau = np.array(b["tau"])
        top = topology("bottleneck")
        claims.append(Claim(
            "tau_order", "3.2.3, Fig. 7",
            "Motor neurons evolve small time constants (median 1), BNs larger (41), TNs the "
            "largest (52): the order.",
            "median tau over the bottleneck genomes: motor < BN < TN (the order only; see "
            "the claims against the unselected gene for selection)",
            C.tau_order(med)["holds"],
            f"{len(b['tau'])} bottleneck genome(s): median tau motor {med['motor']:.1f}, BN "
            f"{med['BN']:.1f}, TN {med['TN']:.1f} (paper: 1, 41, 52)", med))
        for key, role, idx, side, paper in (
                ("tau_motor_selected_fast", "motor", top.motor, "fast", 1),
                ("tau_bn_selected_slow", "BN", top.bottleneck, "slow", 41),
                ("tau_tn_selected_slow", "TN", top.task, "slow", 52)):
            r = C.tau_against_unselected(tau[:, list(idx)], side)
            claims.append(Claim(
                key, "3.2.3, Fig. 7",
                f"The {role} time constants are selected {side} (paper median {paper}).",
                f"per genome the mean tau of its {len(idx)} {role} neurons; two-sided "
                f"Mann-Whitney test of those means against the mean of {len(idx)} unselected "
                f"genes (each uniform over the 32 levels, median 35.5): p < 0.05 and the "
                f"median {'below' if side == 'fast' else 'above'} 35.5", r["holds"],
                f"{r['n']} genomes, median of their mean {role} tau {r['median']:.1f}, "
                f"p = {_p(r['p'])}", r))
        mm = C.motor_memoryless(tau[:, list(top.motor)])
        claims.append(Claim(
            "motor_memoryless", "3.2.3, Fig. 7",
            "Motor neurons are memoryless: median time constant 1.",
            f"median motor tau <= {C.MEMORYLESS_TAU:.2f} (the grid's second level)",
            mm["holds"], f"median motor tau {mm['median']:.1f}", mm))
    for kind, d in sorted(tc.items()):
        top = topology(kind)
        tau = np.array(d["tau"])
        t = C.tn_slower_than_motor(tau[:, list(top.task)].mean(axis=1),
                                   tau[:, list(top.motor)].mean(axis=1))
        meas = (f"{t['n']} {kind} genome(s): mean TN - motor tau {t['mean_difference']:+.1f}"
                + (f", t = {t['t']:.2f}, p = {t['p']:.3g}" if t["p"] is not None else
                   " (a paired t-test needs at least 3 genomes that differ)"))
        claims.append(Claim(
            f"tn_slower_than_motor_{kind}", "3.2.3, Fig. 7",
            f"TNs have significantly larger time constants than output neurons ({kind} "
            "network; paired t-test, p << 0.02).",
            "paired two-tailed t-test over genomes of mean TN tau vs mean motor tau: p < 0.02, "
            "TN larger", t["holds"], meas, t))
        lg = C.tn_largest(tau, top.task)
        claims.append(Claim(
            f"tn_largest_{kind}", "3.2.3, Fig. 7",
            f"TNs tend to have the largest time constants of the network ({kind}).",
            f"the single largest tau is a TN's (ties: neither) in more genomes than chance "
            f"({len(top.task)}/{top.n_neurons} per genome): one-sided binomial test p < 0.05",
            lg["holds"],
            f"largest tau is a TN's in {lg['count']} of {lg['genomes']} {kind} genome(s) "
            f"(chance {100 * lg['chance']:.0f} %, {lg['ties']} tied), p = {_p(lg['p'])}", lg))
    if independence and "bottleneck" in independence and "full" in independence:
        r = C.interference(independence["bottleneck"], independence["full"])
        claims.append(Claim(
            "interference", "3.2.4",
            "Separating the levels protects the task neurons from sensory interference: the "
            "bottleneck network's TNs are more independent of sensor noise.",
            "per run the mean TN independence over sessions; bottleneck > full, paired "
            "Wilcoxon over runs, p < 0.05", r["holds"],
            f"{r['n']} pairs: bottleneck {r['mean_a']:.3f}, full {r['mean_b']:.3f}, "
            f"p = {_p(r['p'])}", r))
    return tc, claims
