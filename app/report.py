"""The analysis report: one self-contained HTML page for one or more genomes.

For each genome: the claims of paper section 3.2 judged on it (``engine.claims``: holds, does
not hold, or not testable, with the measured figure), the 12 sessions intact and with either
level cut, and the figures of sections 3.2-3.2.2 (trace, BN clamp map, cut lower level, TN
map); across all genomes the time constants of section 3.2.3. plotly.js comes from the
installed plotly package and is inlined once, so the page opens offline and requests nothing
beyond itself.
"""

from __future__ import annotations

import html
import json
import time
from dataclasses import dataclass

import numpy as np
import plotly.io as pio
import plotly.offline

from app import figures as F
from engine.analysis import Progress
from engine.claims import Claim, GenomeAnalyses, analyse_genome, genome_claims, population_claims
from engine.constants import MODEL_VERSION
from engine.genome_file import Genome
from engine.maze import build_maze

_CSS = """
body { font-family: system-ui, sans-serif; margin: 0 auto; max-width: 1150px; padding: 1em 2em;
       color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 2px solid #ccc; padding-bottom: .2em;
       margin-top: 2em; } h3 { margin-top: 1.5em; }
table { border-collapse: collapse; margin: .5em 0 1em; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .5em; vertical-align: top; text-align: left; }
th { background: #f3f3f3; }
td.holds { background: #e3f4e3; } td.fails { background: #f9dede; }
td.untested { background: #eee; }
.note { color: #555; font-size: .9em; } .fig { margin: 1em 0; }
code { background: #f3f3f3; padding: 0 .2em; }
.wide { overflow-x: auto; }
table.summary th { writing-mode: vertical-rl; transform: rotate(180deg); }
table.summary th:nth-child(-n+4) { writing-mode: horizontal-tb; transform: none; }
"""

VERDICT = {True: ("holds", "holds"), False: ("does not hold", "fails"),
           None: ("not testable", "untested")}


def _e(text) -> str:
    return html.escape(str(text))


def _outcome(o: int, seq: str, steps: int) -> str:
    if o > 0:
        return f"goal {o} {seq} ({steps})"
    name = {0: "timeout", -1: "collision"}.get(o, str(o))
    return f"{name}{' ' + seq if seq else ''} ({steps})"


def _claims_table(claims: list[Claim]) -> str:
    rows = ["<tr><th>section</th><th>the paper says</th><th>judged here by</th><th>verdict</th>"
            "<th>measured</th></tr>"]
    for c in claims:
        word, cls = VERDICT[c.holds]
        rows.append(f"<tr data-claim='{_e(c.key)}'><td>{_e(c.section)}</td><td>{_e(c.text)}</td>"
                    f"<td>{_e(c.criterion)}</td><td class='{cls}'>{word}</td>"
                    f"<td>{_e(c.measured)}</td></tr>")
    return "<table class='claims'>" + "".join(rows) + "</table>"


def _sessions_table(an: GenomeAnalyses) -> str:
    levels = an.has_levels
    head = "<tr><th>session</th><th>TN1(0)</th><th>TN2(0)</th><th>intact</th>"
    head += "<th>upper level cut</th><th>lower level cut</th></tr>" if levels else "</tr>"
    rows = [head]
    for r in an.sessions:
        cells = [str(r["session"]), f"{r['tn0'][0]:+.2f}", f"{r['tn0'][1]:+.2f}",
                 _outcome(r["intact"], r["intact_sequence"], r["intact_steps"])]
        if levels:
            for key in ("cut_upper", "cut_lower"):
                cells.append(_outcome(r[key], r[key + "_sequence"], r[key + "_steps"]))
        rows.append("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in cells) + "</tr>")
    return "<table class='sessions'>" + "".join(rows) + "</table>"


class _Figures:
    """Figure divs with their captions; plotly.js itself is inlined once in the page head.

    A caption names the paper's figure it re-draws ("As the paper's Fig. 3"), never a number
    of its own: the headings already use the paper's numbers, and a second numbering beside
    them (Figure 1 under "Fig. 3") would say two things."""

    def __init__(self):
        self.count = 0

    def __call__(self, fig, caption: str, paper: str | None = None) -> str:
        self.count += 1
        div = pio.to_html(fig, include_plotlyjs=False, full_html=False, config=F.HTML_PLOT_CONFIG,
                          div_id=f"fig{self.count}", default_height=f"{fig.layout.height}px")
        lead = f"As the paper's Fig. {paper}: " if paper else ""
        return f"<div class='fig'>{div}<p class='note'>{_e(lead + caption)}</p></div>"


def _genome_section(an: GenomeAnalyses, claims: list[Claim], figs: _Figures, anchor: str) -> str:
    p, top = an.params, an.params.topology
    out = [f"<h2 id='{anchor}'>{_e(an.name)}: {_e(p.kind)} network</h2>"]
    goals = sorted({r["intact"] for r in an.sessions if r["intact"] > 0})
    out.append(f"<p>Goals reached from the 12 evolved TN pairs (noise off): {len(goals)} "
               f"{_e(goals)}. TN map: {F.plural(len(an.tn_map.goals_found), 'goal')} "
               f"{_e(an.tn_map.goals_found)}.</p>")
    out.append("<h3>Claims of section 3.2</h3>" + _claims_table(claims))
    out.append("<h3>Sessions</h3><p class='note'>One trial per session from home, noise off; "
               "outcome, turn sequence (a goal's own path, otherwise the junction exits) and "
               "steps.</p>" + _sessions_table(an))
    out.append(f"<h3>Trace (Fig. 3): session {an.shown_session}</h3>")
    out.append(figs(F.trace_figure(an.trace, top, title=(
        f"Session {an.shown_session}: {an.trace.outcome_name} {an.trace.sequence}, "
        f"{an.trace.steps} steps")),
        "Activity A of the task and bottleneck neurons (top), the motor neurons (middle) and "
        "the IR inputs (bottom); dotted lines and arrows mark the junction exits (turns).", "3"))
    paths = {f"session {k + 1}: {t.outcome_name}": t.trace.pose
             for k, t in enumerate(an.session_traces)}
    out.append(figs(F.maze_figure(build_maze(an.conditions), paths,
                                  title="Paths of the 12 sessions (noise off)"),
                    "The maze with goal numbers and the path of each session's trial."))
    if an.bn_map is not None:
        bn = list(top.bottleneck)
        bpaths = {f"session {k + 1}": (t.trace.gamma[:, bn[0]], t.trace.gamma[:, bn[1]])
                  for k, t in enumerate(an.session_traces) if t.outcome > 0}
        out.append("<h3>BN clamp map (Fig. 4)</h3>")
        out.append(figs(F.bn_map_figure(an.bn_map, bpaths),
                        "Upper level cut, both BN gammas held at the cell's values for the whole "
                        "trial, which ends at P1 (left) or P2 (right), or collides, or neither "
                        "(2000 steps without either). Lines: the BN gammas of the intact "
                        "goal-reaching sessions.", "4"))
        c = an.cut_lower
        out.append("<h3>Lower level cut (Fig. 5)</h3>")
        out.append(figs(F.cut_lower_figure(c),
                        f"Session {c.session}: BN and TN activity, intact (top) and with every "
                        "weight between the BNs and the lower level zeroed (bottom), run on for "
                        f"the intact trial's {c.steps} steps. Correlation of gamma per neuron: "
                        + ", ".join(f"{lab} {v:.3f}" for lab, v in zip(c.labels, c.corr_gamma))
                        + "; RMS difference of A: " + ", ".join(
                            f"{lab} {v:.3f}" for lab, v in zip(c.labels, c.rms_act)) + ".", "5"))
    else:
        out.append("<p class='note'>BN clamp map and cut-level comparisons: not defined for a "
                   "fully connected network (it has no levels).</p>")
    tm = an.tn_map
    out.append("<h3>TN initial-state map (Fig. 6)</h3>")
    out.append(figs(F.tn_map_figure(tm, p.tn0),
                    f"Goal reached from each (TN1, TN2) initial gamma on a {tm.grid}x{tm.grid} "
                    f"grid over {list(tm.window)}, noise off; crosses: the 12 evolved pairs.",
                    "6"))
    return "\n".join(out)


@dataclass
class Report:
    """The offline report: its HTML page, the analyses and claims behind it, its duration."""
    html: str
    analyses: list[GenomeAnalyses]
    claims: dict[str, list[Claim]]  # genome name -> claims; "" -> the population claims
    seconds: float


def build_report(genomes: list[Genome], *, tn_grid: int = 21, bn_grid: int = 21,
                 threads: int | None = None, progress: Progress | None = None) -> Report:
    """Analyse ``genomes`` and build one self-contained page with every analysis and claim."""
    t0 = time.perf_counter()
    if not genomes:
        raise ValueError("a report needs at least one genome")
    names = []
    for k, g in enumerate(genomes):
        base = g.name or f"genome {k + 1}"
        names.append(base if base not in names else f"{base} ({k + 1})")
    analyses, claims = [], {}
    for g, name in zip(genomes, names):
        an = analyse_genome(g.params, g.conditions, name=name, tn_grid=tn_grid, bn_grid=bn_grid,
                            threads=threads, progress=progress)
        analyses.append(an)
        claims[name] = genome_claims(an)
    tc, pop = population_claims([g.params for g in genomes])
    claims[""] = pop

    figs = _Figures()
    body = [f"<h1>ctrnn-lab analysis report</h1><p>Paine &amp; Tani (2005), section 3.2, "
            f"re-measured on {len(genomes)} genome(s). Model {_e(MODEL_VERSION)}. Every "
            "trial runs with noise off (reproducible). A claim is judged by the criterion "
            "given next to it; one that does not hold is reported as such.</p>"]
    body.append("<h2>Summary</h2><div class='wide'><table class='summary'><tr><th>genome</th>"
                "<th>network</th>"
                "<th>origin</th><th>conditions</th>" + "".join(
                    f"<th>{_e(c.key)}</th>" for c in claims[names[0]]) + "</tr>")
    for k, (g, name) in enumerate(zip(genomes, names)):
        origin = ", ".join(f"{a}={b:.4g}" if isinstance(b, float) else f"{a}={b}"
                           for a, b in g.origin.items()) or "-"
        cells = "".join(f"<td class='{VERDICT[c.holds][1]}'>{VERDICT[c.holds][0]}</td>"
                        for c in claims[name])
        body.append(f"<tr><td><a href='#g{k + 1}'>{_e(name)}</a></td><td>{_e(g.network)}</td>"
                    f"<td>{_e(origin)}</td><td>{_e(g.conditions.label())}</td>{cells}</tr>")
    body.append("</table></div>")
    for k, (an, name) in enumerate(zip(analyses, names)):
        body.append(_genome_section(an, claims[name], figs, f"g{k + 1}"))
    body.append("<h2>Time constants across genomes (Fig. 7, sections 3.2.3-3.2.4)</h2>")
    body.append(_claims_table(pop))
    body.append(figs(F.time_constants_figure(tc),
                     "tau of each neuron: grey dots per genome, squares the mean across genomes "
                     "with +- one standard deviation.", "7"))
    summary = {name: {c.key: c.holds for c in cl} for name, cl in claims.items()}
    body.append("<script type='application/json' id='claims-data'>"
                + json.dumps(summary).replace("</", "<\\/") + "</script>")
    js = plotly.offline.get_plotlyjs().replace("</script", "<\\/script")
    page = ("<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            "<title>ctrnn-lab report</title>"
            f"<style>{_CSS}</style><script type='text/javascript'>{js}</script></head><body>"
            + "\n".join(body) + "</body></html>\n")
    return Report(page, analyses, claims, time.perf_counter() - t0)


def claims_json(report: Report) -> dict:
    """Every claim's verdict and measured figure, per genome ("population": all genomes)."""
    return {name or "population": [c.to_dict() for c in cl] for name, cl in report.claims.items()}


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)
