"""Figure builders (app.figures), the HTML report (app.report) and ``ctrnn-lab report``."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from app import figures as F
from app.report import build_report
from engine import analysis as A
from engine.conditions import Conditions
from engine.genome import random_population
from engine.genome_file import Genome, load_genome, save_genome
from engine.maze import build_maze
from engine.network import topology
from engine.trial import TrialResult
from lab_wait import TIMEOUT_S

CHAMPION = "genomes/bottleneck-best.json"
BROWSER_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def full_genome(tmp_path_factory):
    bits = random_population("full", 1, np.random.default_rng(2))[0]
    path = tmp_path_factory.mktemp("g") / "random-full.json"
    save_genome(Genome("full", bits, Conditions()), path)
    return load_genome(path)


@pytest.fixture(scope="module")
def report(champion, full_genome):
    return build_report([champion, full_genome], tn_grid=11, bn_grid=11)


# --- figures: pure functions of the results ---------------------------------------------------

def hand_tn_map():
    outcome = np.array([[1, 1, 8], [-1, 0, 8]])
    seq = [["LLL", "LLL", "RRR"], ["L", "", "RRR"]]
    return A.TnMap(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0]), (0, 2, 0, 1), outcome,
                   np.zeros((2, 3), int), seq)


def test_tn_map_figure_labels_cells_with_goals_and_legend_with_sequences():
    tm = hand_tn_map()
    tm.x, tm.y = np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0])
    fig = F.tn_map_figure(tm, points=np.array([[0.5, 0.5]]))
    heat = fig.data[0]
    assert np.asarray(heat.text).tolist() == [["1", "1", "8"], ["", "", "8"]]
    assert np.asarray(heat.z).tolist() == (tm.outcome + 1).tolist()
    names = [t.name for t in fig.data]
    assert "1: LLL" in names and "8: RRR" in names and "collision" in names
    assert "timeout" in names and "evolved TN pairs" in names
    # the first turn parts goal 1 from goal 8: one thick line between columns 1 and 2
    first = [t for t in fig.data if t.name == "first turn differs"]
    assert len(first) == 1 and list(first[0].x[:2]) == [1.5, 1.5]


def test_a_16_goal_tn_map_writes_one_character_a_cell():
    """Goals 10-16 are a-g in their cells (two digits overflow a 21 x 21 map's cells), as in
    ``ctrnn-lab tn-map``'s text, and the legend names both."""
    outcome = np.array([[9, 10, 16], [-1, 0, 12]])
    seq = [["LLRR", "RLLL", "RRRR"], ["L", "", "RLRR"]]
    tm = A.TnMap(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0]), (0, 2, 0, 1), outcome,
                 np.zeros((2, 3), int), seq)
    fig = F.tn_map_figure(tm, n_goals=16)
    assert np.asarray(fig.data[0].text).tolist() == [["9", "a", "g"], ["", "", "c"]]
    names = [t.name for t in fig.data]
    assert {"9: LLRR", "10 (a): RLLL", "12 (c): RLRR", "16 (g): RRRR"} <= set(names)


def test_bn_map_figure_has_the_three_regions_of_fig_4():
    out = np.array([[A.BN_LEFT, A.BN_RIGHT], [A.BN_COLLISION, A.BN_NONE]])
    bn = A.BnMap(np.array([-1.0, 1.0]), np.array([-1.0, 1.0]), (-1, 1, -1, 1), out,
                 np.ones((2, 2), int), 1)
    fig = F.bn_map_figure(bn, {"session 1": (np.array([0, 0.5]), np.array([0, 0.2]))})
    assert np.asarray(fig.data[0].z).tolist() == [[1, 2], [0, 3]]
    names = [t.name for t in fig.data]
    for name in ("left turn (P1)", "right turn (P2)", "collision", "session 1"):
        assert name in names
    colours = {t.name: t.marker.color for t in fig.data[1:5]}
    assert colours["left turn (P1)"] != colours["right turn (P2)"] != colours["collision"]


def test_trace_figure_marks_the_turn_times(champion):
    tr = A.trace_trial(champion.params, champion.conditions,
                       session=A.pick_session(champion.params, champion.conditions))
    turns = [e for e in tr.trace.events if e["kind"] == "turn"]
    assert turns, "a goal-reaching trial turns"
    fig = F.trace_figure(tr, champion.params.topology)
    arrows = [a for a in fig.layout.annotations if a.text in ("L", "R")]
    # the x axis counts steps from 1; events carry the 0-based index of their step
    assert [(a.x, a.text) for a in arrows] == [(e["step"] + 1, e["side"]) for e in turns]
    lines = {s.x0 for s in fig.layout.shapes}
    assert {e["step"] + 1 for e in turns} <= lines
    names = [t.name for t in fig.data]
    assert names[:4] == ["TN1", "TN2", "BN1", "BN2"] and "motor L" in names and "IR 7" in names
    assert np.array_equal(fig.data[0].y, tr.trace.act[:, 9])


def test_trace_figure_draws_both_bn_pairs_of_a_three_level_network():
    from engine.genome import decode

    bits = random_population("three-level", 1, np.random.default_rng(5))[0]
    params = decode("three-level", bits)
    tr = A.trace_trial(params, Conditions(depth=4), session=1)
    names = [t.name for t in F.trace_figure(tr, params.topology).data]
    assert names[:6] == ["TN1", "TN2", "BN1", "BN2", "BN3", "BN4"]
    assert "motor L" in names and "middle 1" not in names


def test_other_figures_build(champion):
    p, cond = champion.params, champion.conditions
    c = A.cut_lower_comparison(p, cond, session=A.pick_session(p, cond))
    fig = F.cut_lower_figure(c)
    assert f"{c.mean_corr_gamma:.3f}" in fig.layout.title.text
    assert np.array_equal(fig.data[1].y, c.cut_act[:, 0])
    tc = A.time_constants([p, p])
    fig = F.time_constants_figure(tc)
    assert list(fig.data[-1].y) == pytest.approx(tc["bottleneck"]["mean"])
    fig = F.maze_figure(build_maze(cond), {"s": c.intact.trace.pose})
    assert [t.name for t in fig.data][-2] == "s"
    with pytest.raises(ValueError, match="trace=True"):
        F.trace_figure(TrialResult(0, 1, "", [], 0.0, "", None), topology("bottleneck"))


def test_figures_compute_no_science():
    src = open(F.__file__).read()
    for forbidden in ("run_trial", "tn_map(", "bn_clamp_map(", "corrcoef", "run_trials"):
        assert forbidden not in src


# --- the report ------------------------------------------------------------------------------

def test_report_is_self_contained(report):
    page = report.html
    assert page.startswith("<!doctype html>")
    assert "<script src" not in page.lower() and "<link" not in page.lower()
    # bottleneck: trace, paths, BN map, cut lower, TN map; full: trace, paths, TN map; Fig. 7
    assert page_figures(page) == 9 and page.count("Plotly.newPlot") >= 9
    assert len(page) > 3_000_000  # plotly.js is inlined
    # no figure offers plotly.js 4's "Share chart" upload to Plotly's cloud
    assert page.count('"showSendToCloud": false') == page.count("Plotly.newPlot(")


def test_report_states_every_claim_and_its_verdict(report, champion):
    page = report.html
    data = json.loads(re.search(r"id='claims-data'>(.*?)</script>", page).group(1))
    champ = data[champion.name]
    for key, holds in champ.items():
        assert f"data-claim='{key}'" in page
    for cl in report.claims[champion.name]:
        word = {True: "holds", False: "does not hold", None: "not testable"}[cl.holds]
        row = re.search(rf"<tr data-claim='{cl.key}'>.*?</tr>", page).group(0)
        assert f">{word}</td>" in row
    # the fully connected genome's level claims are reported as not testable, not hidden
    full = data["random-full"]
    assert full["bn_regions"] is None and full["cut_lower_similar"] is None
    assert "not defined for a fully connected network" in page
    assert "Time constants across genomes" in page


def test_report_sections_have_the_figures(report):
    page = report.html
    for title in ("Trace (Fig. 3)", "BN clamp map (Fig. 4)", "Lower level cut (Fig. 5)",
                  "TN initial-state map (Fig. 6)", "Fig. 7"):
        assert title in page
    assert page.count("class='sessions'") == 2
    # captions name the paper's figure the heading names, never a numbering of their own
    assert not re.search(r"Figure \d+\.", page)
    for k in "34567":
        assert f"As the paper&#x27;s Fig. {k}: " in page, k


def test_words_say_one_goal_and_all_four_bn_outcomes():
    assert (F.plural(1, "goal"), F.plural(0, "goal"), F.plural(3, "goal")) == (
        "1 goal", "0 goals", "3 goals")
    tm = A.TnMap(np.array([0.0]), np.array([0.0]), (-1, 1, -1, 1), np.array([[5]]),
                 np.ones((1, 1), int), [["RLL"]])
    assert F.tn_map_figure(tm).layout.title.text.endswith(": 1 goal")
    out = np.array([[A.BN_LEFT, A.BN_RIGHT], [A.BN_COLLISION, A.BN_NONE]])
    bn = A.BnMap(np.array([-1.0, 1.0]), np.array([-1.0, 1.0]), (-1, 1, -1, 1), out,
                 np.ones((2, 2), int), 1)
    fig = F.bn_map_figure(bn)
    assert fig.layout.title.text.endswith("L 1, R 1, collision 1, neither 1")
    assert [t.name for t in fig.data[1:5]] == ["collision", "left turn (P1)", "right turn (P2)",
                                               "neither (no turn, no collision)"]


@pytest.mark.slow
def test_cli_report(root, champion, tmp_path):
    out = tmp_path / "report.html"
    r = subprocess.run([sys.executable, "-m", "app.cli", "report", CHAMPION, "--out", str(out),
                        "--grid", "5", "--bn-grid", "5", "--json"], cwd=root,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    claims = json.loads(r.stdout)
    assert {c["key"] for c in claims[champion.name]} >= {"bn_regions", "cut_lower_similar"}
    assert out.read_text().startswith("<!doctype html>")
    r = subprocess.run([sys.executable, "-m", "app.cli", "report", CHAMPION, "--out",
                        str(tmp_path / "nowhere" / "r.html")], cwd=root, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr


@pytest.mark.browser
def test_report_opens_in_chromium_offline(report, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    path = tmp_path / "report.html"
    path.write_text(report.html)
    errors, requests = [], []
    with playwright.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=BROWSER_ARGS)
        try:
            page = browser.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(path.as_uri())
            page.wait_for_load_state("load")
            page.wait_for_function(
                "document.querySelectorAll('.js-plotly-plot').length >= 9 && "
                "[...document.querySelectorAll('.js-plotly-plot')].every("
                "d => d.querySelector('.main-svg'))", timeout=1000 * TIMEOUT_S)
            n_plots = page.evaluate("document.querySelectorAll('.js-plotly-plot').length")
            heat = page.evaluate("document.querySelectorAll('.heatmaplayer image, "
                                 ".heatmaplayer .hm').length")
        finally:
            browser.close()
    assert errors == []
    assert requests == [path.as_uri()]
    assert n_plots == page_figures(report.html)
    assert heat >= 3  # two TN maps and one BN map drawn


def page_figures(page: str) -> int:
    return len(re.findall(r"<div class='fig'>", page))
