"""Figure builders: pure functions from the engine's analysis results to plotly figures.

They look like the paper's figures (Paine & Tani 2005): the traces of Fig. 3 with the turn
times marked, the three regions of the BN clamp map (Fig. 4: left grey, right white, collision
black), the cut-lower comparison (Fig. 5), the TN map labelled with goal numbers and a legend
of their turn sequences (Fig. 6), and the time constants per neuron with mean +- one standard
deviation (Fig. 7). They compute no science: every number drawn comes from ``engine.analysis``.
"""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.colors import qualitative
from plotly.subplots import make_subplots

from engine.analysis import (
    BN_COLLISION,
    BN_LEFT,
    BN_NONE,
    BN_RIGHT,
    BnMap,
    CutLowerComparison,
    TnMap,
)
from engine.maze import GOAL_CHARS, MazeSpec, goal_char
from engine.network import Topology
from engine.tn_dimension import UncertaintyExponent
from engine.trial import TrialResult

# The plotly configuration of every figure the project writes into a page of its own (report,
# study pages): no plotly logo, and no "Share chart" button (plotly.js 4 shows one by default,
# and it uploads the figure's data to Plotly's cloud: nothing of the lab leaves the machine).
HTML_PLOT_CONFIG = {"displaylogo": False, "responsive": True, "showSendToCloud": False}

# one colour per neuron label, the same in every figure
NEURON_COLOURS = {"TN1": "#d62728", "TN2": "#ff7f0e", "BN1": "#1f77b4", "BN2": "#17becf",
                  "motor L": "#2ca02c", "motor R": "#9467bd",
                  # three-level's second BN pair and middle level (MODEL.md section 10)
                  "BN3": "#8c564b", "BN4": "#e377c2", "middle 1": "#7f7f7f",
                  "middle 2": "#bcbd22"}
SENSOR_COLOURS = qualitative.Dark2
# goal g gets GOAL_COLOURS[g - 1]: Set3's 12 for goals 1-12 (all of the 8-goal maze's), then
# four more for the 16-goal maze (depth=4), each at least as far from every other colour, and
# from the collision, timeout and background greys, as Set3's closest pair (CIELAB distance
# >= 18): 16 distinct colours, one per goal of the largest maze (depth <= 4)
GOAL_COLOURS = list(qualitative.Set3) + ["#FE88B1", "#A0A05E", "#4FB3BF", "#C8A27A"]
COLLISION_COLOUR = "#222222"
TIMEOUT_COLOUR = "#ffffff"
BN_MAP_COLOURS = {BN_COLLISION: ("collision", "#000000"), BN_LEFT: ("left turn (P1)", "#9a9a9a"),
                  BN_RIGHT: ("right turn (P2)", "#ffffff"),
                  BN_NONE: ("neither (no turn, no collision)", "#f2d16b")}
MAX_LABELLED_GRID = 41  # goal numbers are written into cells up to this grid size

_LAYOUT = dict(template="plotly_white", font=dict(size=12), margin=dict(l=60, r=20, t=60, b=50))


def plural(n: int, word: str, many: str | None = None) -> str:
    """``n`` and ``word``, in the plural unless ``n`` is 1 ("1 goal", "3 goals")."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def outcome_label(outcome_name: str, goal: int, p_first: str = "") -> str:
    """A trial's outcome as one short label: "goal 5", "collision", "timeout", "P1 (L)"."""
    if goal > 0:
        return f"goal {goal}"
    if outcome_name == "checkpoint":
        return "P1 (L)" if p_first == "L" else "P2 (R)"
    return outcome_name


def repeat_summary(rows: list[dict]) -> dict:
    """What N repeats of one trial reached: trials per outcome label (goals in order, then the
    others), and how many reached a goal (a BN-map trial: a checkpoint)."""
    counts: dict[str, int] = {}
    for r in rows:
        label = outcome_label(r["outcome_name"], r["goal"], r.get("p_first", ""))
        counts[label] = counts.get(label, 0) + 1

    def order(label):
        return (0, int(label.split()[1])) if label.startswith("goal ") else (1, label)

    success = sum(1 for r in rows if r["goal"] > 0 or r["outcome_name"] == "checkpoint")
    return {"counts": {k: counts[k] for k in sorted(counts, key=order)}, "n": len(rows),
            "success": success, "success_rate": success / len(rows) if rows else 0.0}


def session_bn_paths(params, conditions) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The (BN1, BN2) gamma paths of the intact, noise-free sessions that reach a goal, as
    the report draws them over the BN clamp map (name -> (BN1 gammas, BN2 gammas))."""
    from engine.analysis import trace_trial

    top = params.topology
    if not top.has_levels:
        return {}
    bn = list(top.bottleneck)
    out = {}
    for k in range(params.tn0.shape[0]):
        t = trace_trial(params, conditions, session=k + 1)
        if t.outcome > 0:
            out[f"session {k + 1}: goal {t.outcome}"] = (t.trace.gamma[:, bn[0]],
                                                         t.trace.gamma[:, bn[1]])
    return out


def _discrete_colourscale(colours: list[str]) -> list:
    """A colourscale that maps the integers 0..K-1 (zmin -0.5, zmax K-0.5) to ``colours``."""
    k = len(colours)
    scale = []
    for i, c in enumerate(colours):
        scale += [[i / k, c], [(i + 1) / k, c]]
    return scale


def _legend_square(name: str, colour: str, group: str | None = None) -> go.Scatter:
    return go.Scatter(x=[None], y=[None], mode="markers", name=name, legendgroup=group,
                      marker=dict(symbol="square", size=12, color=colour,
                                  line=dict(color="#555", width=1)))


def _turns(result: TrialResult):
    return [e for e in (result.trace.events if result.trace else []) if e["kind"] == "turn"]


def _mark_turns(fig: go.Figure, result: TrialResult, rows: int) -> None:
    """Dotted line at each junction exit through every row; an arrow with L / R on the top.

    Events carry the 0-based index of the step they happened in; the x axis counts steps from 1.
    """
    for e in _turns(result):
        fig.add_vline(x=e["step"] + 1, line=dict(color="#888", dash="dot", width=1))
        fig.add_annotation(x=e["step"] + 1, y=1.0, yref="y domain", text=e["side"],
                           showarrow=True, arrowhead=2, ax=0, ay=-22, row=1, col=1,
                           font=dict(size=13, color="#333"))
    end = [e for e in (result.trace.events if result.trace else [])
           if e["kind"] in ("goal", "collision")]
    for e in end:
        label = f"goal {e['goal']}" if e["kind"] == "goal" else "collision"
        fig.add_vline(x=e["step"] + 1, line=dict(color="#c00", width=1.5))
        fig.add_annotation(x=e["step"] + 1, y=1.0, yref="y domain", text=label, showarrow=False,
                           xanchor="right", yanchor="top",
                           font=dict(color="#c00"), row=rows, col=1)


def trace_figure(result: TrialResult, top: Topology, title: str = "") -> go.Figure:
    """Paper Fig. 3: top, activity A of the TNs and BNs; middle, the motor neurons; bottom,
    the IR sensor inputs; turn times marked by arrows."""
    tr = result.trace
    if tr is None:
        raise ValueError("trace_figure needs a trial run with trace=True")
    steps = np.arange(1, tr.gamma.shape[0] + 1)
    # the TNs and the BNs, with a three-level network's second pair (BN3-BN4) too
    slow = list(top.task) + list(top.bottleneck)
    slow += [i for b in top.bottlenecks for i in b.neurons if i not in slow]
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        row_heights=[0.4, 0.3, 0.3],
                        subplot_titles=("task and bottleneck neurons", "motor neurons",
                                        "IR sensor inputs"))
    for i in slow:
        lab = top.neuron_label(i)
        fig.add_trace(go.Scatter(x=steps, y=tr.act[:, i], name=lab, mode="lines",
                                 line=dict(color=NEURON_COLOURS.get(lab), width=1.6)), 1, 1)
    for i in top.motor:
        lab = top.neuron_label(i)
        fig.add_trace(go.Scatter(x=steps, y=tr.act[:, i], name=lab, mode="lines",
                                 line=dict(color=NEURON_COLOURS.get(lab), width=1)), 2, 1)
    for k in range(tr.inputs.shape[1]):
        fig.add_trace(go.Scatter(x=steps, y=tr.inputs[:, k], name=f"IR {k}", mode="lines",
                                 legendgroup="sensors",
                                 line=dict(color=SENSOR_COLOURS[k % len(SENSOR_COLOURS)],
                                           width=1)), 3, 1)
    _mark_turns(fig, result, 3)
    for r in (1, 2, 3):
        fig.update_yaxes(range=[-0.02, 1.05], row=r, col=1)
    fig.update_yaxes(title_text="A", row=1, col=1)
    fig.update_yaxes(title_text="A", row=2, col=1)
    fig.update_yaxes(title_text="I", row=3, col=1)
    fig.update_xaxes(title_text="time step", row=3, col=1)
    seq = result.sequence or "no turns"
    fig.update_layout(**_LAYOUT, height=640,
                      title=title or f"Trace: {result.outcome_name}, {seq}, {result.steps} steps")
    return fig


def maze_figure(maze: MazeSpec, paths: dict[str, np.ndarray] | None = None,
                title: str = "Maze") -> go.Figure:
    """The maze walls, goal numbers and each given path (pose arrays (T, >=2), x and y in mm)."""
    xs, ys = [], []
    for x0, y0, x1, y1 in maze.walls:
        xs += [x0, x1, None]
        ys += [y0, y1, None]
    fig = go.Figure(go.Scatter(x=xs, y=ys, mode="lines", line=dict(color="#333", width=2),
                               name="walls", hoverinfo="skip"))
    fig.add_trace(go.Scatter(x=[g.centre[0] for g in maze.goals],
                             y=[g.centre[1] for g in maze.goals], mode="text",
                             text=[f"{g.number}" for g in maze.goals],
                             hovertext=[f"goal {g.number}: {g.sequence}" for g in maze.goals],
                             textfont=dict(size=16, color="#555"), name="goals"))
    for k, (name, pose) in enumerate((paths or {}).items()):
        pose = np.asarray(pose)
        fig.add_trace(go.Scatter(x=pose[:, 0], y=pose[:, 1], mode="lines", name=name,
                                 line=dict(width=2, color=qualitative.D3[k % 10])))
    fig.add_trace(go.Scatter(x=[maze.home[0]], y=[maze.home[1]], mode="markers", name="home",
                             marker=dict(symbol="triangle-up", size=12, color="#000")))
    fig.update_xaxes(title_text="x (mm)", scaleanchor="y", scaleratio=1)
    fig.update_yaxes(title_text="y (mm)")
    fig.update_layout(**_LAYOUT, height=520, title=title)
    return fig


def _half_cell(values: np.ndarray) -> float:
    return float(values[1] - values[0]) / 2 if len(values) > 1 else 0.5


def _map_axes(fig: go.Figure, xtitle: str, ytitle: str, box) -> None:
    """Square cells over exactly the map's window (the plot area shrinks, not the range)."""
    common = dict(showgrid=False, zeroline=False, constrain="domain", ticks="outside")
    fig.update_xaxes(title_text=xtitle, range=[box[0], box[1]], **common)
    fig.update_yaxes(title_text=ytitle, range=[box[2], box[3]], scaleanchor="x", scaleratio=1,
                     **common)


def _sequence_boundaries(tm: TnMap) -> list[go.Scatter]:
    """Paper Fig. 6's lines between neighbouring goal cells whose sequences part at the first
    (thick), second (solid) or third and later turn (dashed)."""
    seqs = np.array(tm.sequence, dtype=object)
    goal = tm.outcome > 0
    nr, nc = tm.outcome.shape
    hx, hy = _half_cell(tm.x), _half_cell(tm.y)
    segs = {1: ([], []), 2: ([], []), 3: ([], [])}

    def parting(a: str, b: str) -> int:
        for k, (p, q) in enumerate(zip(a, b), start=1):
            if p != q:
                return min(k, 3)
        return 0

    for r in range(nr):
        for c in range(nc):
            if not goal[r, c]:
                continue
            if c + 1 < nc and goal[r, c + 1]:
                d = parting(seqs[r, c], seqs[r, c + 1])
                if d:
                    xm = tm.x[c] + hx
                    segs[d][0].extend([xm, xm, None])
                    segs[d][1].extend([tm.y[r] - hy, tm.y[r] + hy, None])
            if r + 1 < nr and goal[r + 1, c]:
                d = parting(seqs[r, c], seqs[r + 1, c])
                if d:
                    ym = tm.y[r] + hy
                    segs[d][0].extend([tm.x[c] - hx, tm.x[c] + hx, None])
                    segs[d][1].extend([ym, ym, None])
    later = "third turn differs" if max((len(q) for q in seqs[goal]), default=0) <= 3 \
        else "third or fourth turn differs"  # the 16-goal maze's fourth turn: dashed too
    style = {1: ("first turn differs", dict(width=3.5)),
             2: ("second turn differs", dict(width=1.8)),
             3: (later, dict(width=1, dash="dash"))}
    return [go.Scatter(x=segs[d][0], y=segs[d][1], mode="lines", name=style[d][0],
                       line=dict(color="#000", **style[d][1]), hoverinfo="skip")
            for d in (1, 2, 3) if segs[d][0]]


def bn_map_figure(bn: BnMap, paths: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                  title: str = "") -> go.Figure:
    """Paper Fig. 4: the BN clamp map, left (grey), right (white), collision (black), neither
    (yellow); optionally the (BN1, BN2) gamma paths of intact trials drawn over it."""
    order = [BN_COLLISION, BN_LEFT, BN_RIGHT, BN_NONE]
    index = {c: i for i, c in enumerate(order)}
    z = np.vectorize(index.get)(bn.outcome)
    names = np.vectorize(lambda c: BN_MAP_COLOURS[c][0])(bn.outcome)
    fig = go.Figure(go.Heatmap(
        x=bn.x, y=bn.y, z=z, zmin=-0.5, zmax=len(order) - 0.5, showscale=False, xgap=1, ygap=1,
        colorscale=_discrete_colourscale([BN_MAP_COLOURS[c][1] for c in order]),
        customdata=np.dstack([names, bn.steps]), name="clamp map",
        hovertemplate="BN1 %{x:.2f}, BN2 %{y:.2f}: %{customdata[0]} "
                      "(step %{customdata[1]})<extra></extra>"))
    for c in order:
        fig.add_trace(_legend_square(BN_MAP_COLOURS[c][0], BN_MAP_COLOURS[c][1]))
    for k, (name, (px, py)) in enumerate((paths or {}).items()):
        fig.add_trace(go.Scatter(x=px, y=py, mode="lines", name=name, opacity=0.8,
                                 line=dict(width=1.5, color=qualitative.D3[k % 10])))
    x0, x1, y0, y1 = bn.window
    hx, hy = _half_cell(bn.x), _half_cell(bn.y)
    _map_axes(fig, "BN1 clamped gamma", "BN2 clamped gamma", (x0 - hx, x1 + hx, y0 - hy, y1 + hy))
    cnt = bn.counts()
    fig.update_layout(**_LAYOUT, height=560, plot_bgcolor="#cccccc",
                      title=title or (f"BN clamp map, upper level cut ({bn.grid}x{bn.grid}): "
                                      f"L {cnt['L']}, R {cnt['R']}, collision {cnt['C']}, "
                                      f"neither {cnt['-']}"))
    return fig


def goal_legend(goal: int, sequence: str) -> str:
    """Goal ``goal``'s entry in a TN map's legend: its number (and the character its cells
    show, where that is a letter) and its turn sequence: "6: RLR", "10 (a): RLLR"."""
    shown = f"{goal}" if goal_char(goal) == str(goal) else f"{goal} ({goal_char(goal)})"
    return f"{shown}: {sequence}"


def tn_map_figure(tm: TnMap, points: np.ndarray | None = None, title: str = "",
                  boundaries: bool = True, n_goals: int | None = None) -> go.Figure:
    """Paper Fig. 6: the goal reached from each (TN1, TN2) initial state, cells labelled with
    the goal number, the legend naming each goal's turn sequence; ``points`` (the evolved TN
    pairs) marked with crosses; lines part the sequences by the turn where they first differ.
    The colour scale holds one colour per goal of the maze, ``n_goals`` (the maze's
    ``n_goals``; without it: 8, or 16 where the goals' sequences have four turns, depth=4),
    at least 8."""
    seqs = tm.goal_sequences()
    goals = sorted(seqs)
    if n_goals is None:
        n_goals = 2 ** max((len(v) for v in seqs.values()), default=3)
    n_goal_colours = max([8, n_goals] + goals)
    colours = [COLLISION_COLOUR, TIMEOUT_COLOUR] + [
        GOAL_COLOURS[(g - 1) % len(GOAL_COLOURS)] for g in range(1, n_goal_colours + 1)]
    z = tm.outcome + 1  # collision -1 -> 0, timeout 0 -> 1, goal g -> g + 1
    chars = np.array([""] + list(GOAL_CHARS), dtype=object)
    text = chars[np.clip(tm.outcome, 0, len(GOAL_CHARS))]
    label = np.where(tm.outcome > 0, np.char.add("goal ", tm.outcome.astype(str)),
                     np.where(tm.outcome == 0, "timeout", "collision"))
    seq = np.array(tm.sequence, dtype=object)
    heat = dict(x=tm.x, y=tm.y, z=z, zmin=-0.5, zmax=len(colours) - 0.5, showscale=False,
                colorscale=_discrete_colourscale(colours), name="TN map",
                customdata=np.dstack([label, seq]),
                hovertemplate="TN1 %{x:.2f}, TN2 %{y:.2f}: %{customdata[0]} "
                              "%{customdata[1]}<extra></extra>")
    if tm.grid <= MAX_LABELLED_GRID:
        heat.update(text=text, texttemplate="%{text}", textfont=dict(size=10, color="#222"),
                    xgap=1, ygap=1)
    fig = go.Figure(go.Heatmap(**heat))
    for g in goals:
        fig.add_trace(_legend_square(goal_legend(g, seqs[g]),
                                     GOAL_COLOURS[(g - 1) % len(GOAL_COLOURS)]))
    if np.any(tm.outcome == -1):
        fig.add_trace(_legend_square("collision", COLLISION_COLOUR))
    if np.any(tm.outcome == 0):
        fig.add_trace(_legend_square("timeout", TIMEOUT_COLOUR))
    if boundaries and tm.grid <= MAX_LABELLED_GRID:
        for trace in _sequence_boundaries(tm):
            fig.add_trace(trace)
    if points is not None:
        pts = np.asarray(points)
        fig.add_trace(go.Scatter(x=pts[:, 0], y=pts[:, 1], mode="markers+text",
                                 name="evolved TN pairs",
                                 text=[str(k + 1) for k in range(len(pts))],
                                 textposition="top right", textfont=dict(size=9),
                                 marker=dict(symbol="x", size=9, color="#000")))
    x0, x1, y0, y1 = tm.window
    hx, hy = _half_cell(tm.x), _half_cell(tm.y)
    _map_axes(fig, "TN1 initial gamma", "TN2 initial gamma", (x0 - hx, x1 + hx, y0 - hy, y1 + hy))
    fig.update_layout(**_LAYOUT, height=600, plot_bgcolor="#cccccc",
                      title=title or (f"TN initial-state map ({tm.grid}x{tm.grid}): "
                                      f"{plural(len(tm.goals_found), 'goal')}"))
    return fig


def tn_dimension_figure(ex: UncertaintyExponent, title: str = "") -> go.Figure:
    """The TN map's uncertainty exponent (MODEL.md section 11): log10 of the uncertain
    fraction f against log10 eps per level, with the levels' error bars (the binomial error of
    f on the log scale), the fitted levels filled and the others hollow, and the least-squares
    line over the fitted levels (its slope is alpha). A level with no uncertain point has no
    logarithm and is left out (the caption counts it)."""
    eps = np.asarray(ex.eps, dtype=float)
    f = np.asarray(ex.fraction_uncertain, dtype=float)
    se = np.asarray(ex.log10_fraction_se, dtype=float)
    fitted = np.asarray(ex.fitted, dtype=bool)
    drawn = f > 0
    x, y = np.log10(eps[drawn]), np.log10(f[drawn])
    hover = [f"eps {e:.2g}: f {v:.3g} ({u} of {n} points uncertain)"
             for e, v, u, n in zip(eps[drawn], f[drawn], np.asarray(ex.n_uncertain)[drawn],
                                   np.asarray(ex.n_points)[drawn])]
    fig = go.Figure()
    for which, name, marker in (
            (fitted[drawn], "fitted level", dict(color="#1f77b4", size=8)),
            (~fitted[drawn], f"level under {ex.min_fit_uncertain} uncertain points",
             dict(color="#fff", size=8, line=dict(color="#1f77b4", width=1.5)))):
        if not which.any():
            continue
        fig.add_trace(go.Scatter(
            x=x[which], y=y[which], mode="markers", name=name, marker=marker,
            error_y=dict(type="data", array=se[drawn][which], color="#1f77b4", thickness=1),
            text=[h for h, w in zip(hover, which) if w], hoverinfo="text"))
    if ex.has_fit:
        xs = np.log10(eps[fitted])
        xl = np.array([xs.min(), xs.max()])
        fig.add_trace(go.Scatter(x=xl, y=ex.intercept + ex.alpha * xl, mode="lines",
                                 name=f"slope alpha = {ex.alpha:.3f}", hoverinfo="skip",
                                 line=dict(color="#d62728", width=2)))
    missing = int((~drawn).sum())
    fig.update_xaxes(title_text="log10 eps")
    fig.update_yaxes(title_text="log10 f (uncertain)")
    fig.update_layout(**_LAYOUT, height=260, showlegend=True,
                      title=title or ("uncertain fraction f against eps"
                                      + (f" ({plural(missing, 'level')} with f = 0 not drawn)"
                                         if missing else "")))
    return fig


def cut_lower_figure(c: CutLowerComparison, title: str = "") -> go.Figure:
    """Paper Fig. 5 against Fig. 3 top: BN and TN activity of the intact trial (top) and with
    the BN-lower weights cut (bottom), over the intact trial's steps."""
    steps = np.arange(1, c.steps + 1)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        subplot_titles=("intact network",
                                        "lower level cut (BN-lower weights zero)"))
    for q, lab in enumerate(c.labels):
        col = NEURON_COLOURS.get(lab)
        fig.add_trace(go.Scatter(x=steps, y=c.intact_act[:, q], name=lab, legendgroup=lab,
                                 mode="lines", line=dict(color=col, width=1.6)), 1, 1)
        fig.add_trace(go.Scatter(x=steps, y=c.cut_act[:, q], name=f"{lab} (cut)",
                                 legendgroup=lab, showlegend=False, mode="lines",
                                 line=dict(color=col, width=1.6)), 2, 1)
    _mark_turns(fig, c.intact, 1)
    if c.cut.steps < c.steps:
        fig.add_vline(x=c.cut.steps, line=dict(color="#c00", dash="dash"), row=2, col=1)
        fig.add_annotation(x=c.cut.steps, y=1.0, yref="y domain",
                           text=f"cut robot: {c.cut.outcome_name}", showarrow=False,
                           xanchor="left", yanchor="top", font=dict(color="#c00"), row=2, col=1)
    for r in (1, 2):
        fig.update_yaxes(title_text="A", range=[-0.02, 1.05], row=r, col=1)
    fig.update_xaxes(title_text="time step", row=2, col=1)
    fig.update_layout(**_LAYOUT, height=560, title=title or (
        f"Cut lower level: mean correlation of gamma {c.mean_corr_gamma:.3f}, "
        f"RMS difference of A {c.rms_act_all:.3f}"))
    return fig


def time_constants_figure(tc: dict, title: str = "Time constants per neuron") -> go.Figure:
    """Paper Fig. 7: per network kind, each genome's tau per neuron (dots) and the mean across
    genomes (squares) with +- one standard deviation."""
    kinds = list(tc)
    fig = make_subplots(rows=1, cols=len(kinds), subplot_titles=[
        f"{k} ({len(tc[k]['tau'])} genome{'s' if len(tc[k]['tau']) != 1 else ''})"
        for k in kinds])
    for col, kind in enumerate(kinds, start=1):
        d = tc[kind]
        n = len(d["mean"])
        nodes = list(range(1, n + 1))
        tau = np.array(d["tau"])
        for g in range(tau.shape[0]):
            fig.add_trace(go.Scatter(x=nodes, y=tau[g], mode="markers", showlegend=False,
                                     marker=dict(size=5, color="#aaa"),
                                     hovertemplate=f"genome {g + 1}, node %{{x}}: tau %{{y:.1f}}"
                                                   "<extra></extra>"), 1, col)
        fig.add_trace(go.Scatter(x=nodes, y=d["mean"], mode="markers", name=f"{kind} mean",
                                 error_y=dict(type="data", array=d["std"], visible=True),
                                 marker=dict(symbol="square", size=10, color="#1f77b4"),
                                 customdata=d["labels"],
                                 hovertemplate="node %{x} (%{customdata}): mean tau %{y:.1f}"
                                               "<extra></extra>"), 1, col)
        fig.update_xaxes(tickmode="array", tickvals=nodes,
                         ticktext=[f"{i}<br>{lab}" for i, lab in zip(nodes, d["labels"])],
                         title_text="node", tickangle=0, tickfont=dict(size=9), row=1, col=col)
        fig.update_yaxes(title_text="tau (steps)", range=[0, 72], row=1, col=col)
    fig.update_layout(**_LAYOUT, height=460, title=title, showlegend=False)
    return fig
