"""Plotly figures of a replication study (pure functions of ``runs.json`` / ``summary.json``)."""

from __future__ import annotations

import plotly.graph_objects as go
from plotly.subplots import make_subplots

from app.figures import HTML_PLOT_CONFIG
from engine.network import topology

COLOURS = {"bottleneck": "#1f77b4", "full": "#d62728", "full11": "#ff7f0e",
           "masked": "#2ca02c", "three-level": "#9467bd"}
LABELS = {"bottleneck": "bottleneck (11)", "full": "fully connected (9)",
          "full11": "fully connected (11)", "masked": "evolvable connections (11)",
          "three-level": "three levels"}


def _kinds(runs: list[dict]) -> list[str]:
    """The network kinds of a study's runs, in the engine's order."""
    from engine.network import NETWORK_KINDS

    present = {r["kind"] for r in runs}
    return [k for k in NETWORK_KINDS if k in present] or ["bottleneck", "full"]


def _label(kind: str) -> str:
    return LABELS.get(kind, kind)


def _colour(kind: str) -> str:
    return COLOURS.get(kind, "#7f7f7f")


def goals_per_run(summary: dict) -> go.Figure:
    """Bars of each run's champion goals (re-evaluated mean), per network kind."""
    fig = go.Figure()
    for kind, k in summary["kinds"].items():
        fig.add_trace(go.Bar(x=k["seeds"], y=k["goals_reevaluated"]["values"], name=_label(kind),
                             marker_color=_colour(kind)))
    fig.update_layout(title="Goals per run (champion re-evaluated 10x), "
                            f"{summary['condition_label']}",
                      xaxis_title="run seed", yaxis_title="goals reached (mean of 10)",
                      barmode="group",
                      yaxis_range=[0, 2 ** summary["conditions"].get("depth", 3)])
    return fig


def fitness_curves(runs: list[dict]) -> go.Figure:
    """Every run's best fitness per generation, one panel per network kind."""
    kinds = _kinds(runs)
    fig = make_subplots(rows=1, cols=len(kinds), subplot_titles=[_label(k) for k in kinds],
                        shared_yaxes=True)
    for col, kind in enumerate(kinds, start=1):
        for r in (r for r in runs if r["kind"] == kind):
            fig.add_trace(go.Scatter(y=r["best_fitness"], mode="lines", name=f"{kind} {r['seed']}",
                                     line=dict(color=_colour(kind), width=1), opacity=0.6,
                                     showlegend=False), row=1, col=col)
    fig.update_layout(title="Best fitness per generation, every run")
    fig.update_xaxes(title_text="generation")
    fig.update_yaxes(title_text="best F = F_OA + F_goal", col=1)
    return fig


def tau_per_neuron(runs: list[dict]) -> go.Figure:
    """Fig. 7 look: mean +- sd of tau per neuron across runs, one panel per network."""
    import numpy as np

    kinds = _kinds(runs)
    fig = make_subplots(rows=1, cols=len(kinds), subplot_titles=[_label(k) for k in kinds],
                        shared_yaxes=True)
    for col, kind in enumerate(kinds, start=1):
        taus = np.array([r["tau"] for r in runs if r["kind"] == kind])
        if taus.size == 0:
            continue
        top = topology(kind)
        x = [f"{i + 1}: {top.neuron_label(i)}" for i in range(top.n_neurons)]
        fig.add_trace(go.Scatter(x=x, y=taus.mean(0), error_y=dict(array=taus.std(0)),
                                 mode="markers", marker=dict(symbol="square", size=10,
                                                             color=_colour(kind)),
                                 name=_label(kind)), row=1, col=col)
        fig.add_trace(go.Scatter(x=x, y=np.median(taus, 0), mode="markers",
                                 marker=dict(symbol="x", size=8, color="black"),
                                 name="median", showlegend=col == 1), row=1, col=col)
    fig.update_layout(title="Evolved time constants per neuron (paper Fig. 7): mean ± sd, "
                            "x = median")
    fig.update_yaxes(title_text="tau (steps)", range=[0, 72], col=1)
    return fig


def tn_dimension_per_champion(dims: dict) -> go.Figure:
    """MODEL.md section 11 across a study: every champion's TN-map boundary dimension over the
    whole range (left) and at the fine scales (right), per network kind, each with twice its
    error, the kind's median (a black bar), and D = 1, a smooth boundary. ``dims`` is
    ``engine.study_dimension.estimated_champions``; a kind's label in each panel says how many
    champions it draws there (a champion without a fit at those scales is not drawn) and how
    many of its champions are estimated."""
    import math
    import statistics

    from engine.network import NETWORK_KINDS
    from engine.tn_dimension import FINE_EPS

    kinds = [k for k in NETWORK_KINDS if dims.get(k, {}).get("estimates")]
    fig = make_subplots(rows=1, cols=2, shared_yaxes=True,
                        subplot_titles=("whole range (every fitted level)",
                                        f"fine scales (eps <= {FINE_EPS:g})"))
    panels = (("boundary_dimension", "alpha_se"), ("boundary_dimension_fine", "alpha_fine_se"))
    for col, (value, error) in enumerate(panels, start=1):
        ticks = []
        for i, kind in enumerate(kinds):
            est = dims[kind]["estimates"]
            rows = [(n, r[value], r[error]) for n, r in sorted(est.items())
                    if r[value] is not None and math.isfinite(r[value])]
            ticks.append(f"{_label(kind)}<br>{len(rows)} fitted<br>{len(est)} of "
                         f"{dims[kind]['champions']} estimated")
            if not rows:
                continue
            spread = [i + 0.5 * (j / max(len(rows) - 1, 1) - 0.5) for j in range(len(rows))]
            fig.add_trace(go.Scatter(
                x=spread, y=[d for _, d, _ in rows], mode="markers", name=_label(kind),
                legendgroup=kind, showlegend=col == 1,
                marker=dict(color=_colour(kind), size=7),
                error_y=dict(type="data", array=[2 * e for _, _, e in rows],
                             color=_colour(kind), thickness=1),
                text=[f"{n}: D = {d:.3f} ± {2 * e:.3f} (2 se)" for n, d, e in rows],
                hoverinfo="text"), row=1, col=col)
            med = statistics.median(d for _, d, _ in rows)
            fig.add_trace(go.Scatter(x=[i - 0.3, i + 0.3], y=[med, med], mode="lines",
                                     line=dict(color="black", width=3), name="median",
                                     legendgroup="median", showlegend=col == 1 and i == 0,
                                     hoverinfo="text", text=f"median {med:.3f}"),
                          row=1, col=col)
        fig.add_hline(y=1.0, line=dict(color="#555", dash="dot"), row=1, col=col)
        fig.update_xaxes(tickvals=list(range(len(kinds))), ticktext=ticks,
                         tickangle=0, range=[-0.6, len(kinds) - 0.4], row=1, col=col)
    fig.update_yaxes(title_text="boundary dimension D = 2 - alpha (dotted: D = 1, smooth)",
                     col=1)
    fig.update_layout(title="TN-map boundary dimension per champion (noise off, 6 levels), "
                            "error bars twice the estimate's error")
    return fig


def study_html(summary: dict, runs: list[dict], dimension: dict | None = None) -> str:
    """One self-contained page (plotly.js inlined once) with the study's figures; with
    ``dimension`` (``engine.study_dimension.estimated_champions``) holding any estimate, the
    champions' TN-map boundary dimensions too."""
    figs = [goals_per_run(summary), fitness_curves(runs), tau_per_neuron(runs)]
    if dimension and any(k.get("estimates") for k in dimension.values()):
        figs.append(tn_dimension_per_champion(dimension))
    parts = [figs[0].to_html(full_html=False, include_plotlyjs=True, config=HTML_PLOT_CONFIG)]
    parts += [f.to_html(full_html=False, include_plotlyjs=False, config=HTML_PLOT_CONFIG)
              for f in figs[1:]]
    return ("<!doctype html><html><head><meta charset='utf-8'><title>ctrnn-lab study: "
            f"{summary['condition_label']}</title></head><body>" + "".join(parts) +
            "</body></html>\n")
