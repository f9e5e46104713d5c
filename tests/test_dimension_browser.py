"""The TN map's boundary dimension and a 16-goal TN map in the page, in a real headless
Chromium (Debian's, never a downloaded one), with ``ctrnn-lab serve`` as a subprocess.

The control under the TN map computes the dimension of the window the map shows (the window
of the page's address), and the readout gives alpha with its error, the dimension, the points
and the settings, beside a plot of the fitted line; a field out of range is refused beside it
before anything is sent. A 16-goal genome's map names each goal's 4-turn sequence in its
legend and hover, and a click replays the cell. Settings are small (100 points per level).
"""

import shutil

import pytest

from app.figures import goal_legend
from engine.genome_file import Genome, load_genome, save_genome
from lab_browser import WatchedPage, hover_cell
from lab_server import ROOT, make_genomes, serving
from lab_wait import wait_js

pytestmark = pytest.mark.browser

CHAMPION = ROOT / "genomes" / "bottleneck-best.json"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = make_genomes(tmp_path_factory.mktemp("genomes"))
    shutil.copy(CHAMPION, folder / CHAMPION.name)
    g = load_genome(CHAMPION)
    save_genome(Genome(g.network, g.bits, g.conditions.with_overrides({"depth": 4})),
                folder / "champion-depth4.json")
    with serving(folder, tmp_path_factory, genome="bottleneck-best") as lab:
        yield lab


@pytest.fixture
def page(browser, server):
    p = WatchedPage(browser, server.url)
    yield p
    p.close()


def map_drawn(page, window, grid):
    """Wait until the TN map of ``window`` at ``grid`` is the lab's and drawn; its job."""
    m = page.wait(lambda: (m := page.state()["maps"].get("tn")) and m["window"] == window
                  and m["grid"] == grid and m, what=f"the TN map of {window}")
    wait_js(page.page, f"document.getElementById('tn-map').dataset.job === '{m['job']}'")
    return m


def test_the_control_computes_the_dimension_of_the_window_shown(page):
    page.goto(page.url + "/?genome=bottleneck-best&tnwin=0,5,0,5&tngrid=11")
    map_drawn(page, [0, 5, 0, 5], 11)
    pg = page.page
    # the field's range is the server's, and a value out of it is refused before it is sent
    lim = page.state()["limits"]
    assert pg.evaluate("(() => { const e = document.getElementById('tn-dim-points');"
                       " return [Number(e.min), Number(e.max), Number(e.value)]; })()") == \
        [*lim["dimension_points"], lim["dimension_points_default"]]
    jobs = len(page.api.get("/api/jobs").json()["jobs"])
    pg.fill("#tn-dim-points", "5")
    pg.click("#tn-dim-compute")
    wait_js(pg, "document.getElementById('tn-dim-error').textContent.includes('points per level')")
    assert len(page.api.get("/api/jobs").json()["jobs"]) == jobs
    # the control, with a small setting: the job is the window shown, and the readout comes
    pg.fill("#tn-dim-points", "100")
    pg.click("#tn-dim-compute")
    job = page.wait(lambda: next((j for j in page.state()["worker"]["jobs"]
                                  if j["kind"] == "tn_dimension"), None), what="the job")
    assert job["window"] == [0, 5, 0, 5] and job["max_points"] == 100
    assert job["genome"] == "bottleneck-best" and job["levels"] == 6
    wait_js(pg, "document.getElementById('tn-dim-readout').dataset.alpha")
    res = page.api.get(f"/api/jobs/{job['id']}").json()["result"]
    text = pg.text_content("#tn-dim-readout")
    n = max(res["n_points"])
    assert f"{n} points drawn, one sequence for all levels" in text
    assert "at most 100 per level" in text and "default 200,000" in text
    assert "TN1 0..5, TN2 0..5" in text
    if res["alpha"] is None:
        assert "no fit" in text
    else:
        assert f"alpha = {res['alpha']:.3f} \u00B1 {res['alpha_se']:.3f}" in text
        assert f"2 \u2212 alpha = {res['boundary_dimension']:.3f}" in text
    if res["n_fitted_fine"] >= 2:  # the fine scales, read alone (MODEL.md section 11)
        assert f"dimension {res['boundary_dimension_fine']:.3f}" in text
    else:
        assert f"fine scales (eps \u2264 1e-4 of the width): {res['n_fitted_fine']} level" in text
    assert pg.is_visible("#tn-dim-plot")
    traces = pg.evaluate("document.getElementById('tn-dim-plot').data.map((t) => t.name)")
    assert "fitted level" in traces
    # the readout is text, never markup
    assert pg.evaluate("document.querySelectorAll('#tn-dim-readout *:not(div)').length") == 0
    # the same again: the kept result, at once, no new job
    jobs = len(page.api.get("/api/jobs").json()["jobs"])
    pg.click("#tn-dim-compute")
    pg.wait_for_timeout(500)
    assert len(page.api.get("/api/jobs").json()["jobs"]) == jobs
    assert pg.text_content("#tn-dim-readout") == text
    page.assert_clean(expected_refusals=0)


def test_a_16_goal_map_names_its_4_turn_sequences_and_a_click_replays_the_cell(page):
    page.goto(page.url + "/?genome=champion-depth4")
    m = map_drawn(page, [-10, 10, -10, 10], 21)
    pg = page.page
    tn = page.api.get("/api/maps/tn").json()["map"]
    assert max(tn["goals_found"]) > 8
    legend = pg.evaluate("document.getElementById('tn-map').data.map((t) => t.name)")
    for g, s in tn["goal_sequences"].items():
        assert goal_legend(int(g), s) in legend and len(s) == 4  # JSON keys are text
    r, c = next((r, c) for r in range(21) for c in range(21) if tn["outcome"][r][c] > 8)
    x, y = tn["x"][c], tn["y"][r]
    px, py = hover_cell(pg, "tn", x, y)
    goal, seq = tn["outcome"][r][c], tn["sequence"][r][c]
    wait_js(pg, "(() => { const h = document.querySelector('#tn-map .hovertext');"
                f" return h && h.textContent.includes('goal {goal} {seq}'); }})()")
    before = page.api.get("/api/trial").json()["id"]
    pg.mouse.click(px, py)
    t = page.wait(lambda: (t := page.api.get("/api/trial").json())["id"] != before and t,
                  what="the cell's trial")
    assert t["setup"]["origin"] == "tn-map" and t["setup"]["tn0"] == pytest.approx([x, y])
    page.api.post("/api/trial/finish")
    res = page.api.get("/api/trial").json()["result"]
    assert (res["goal"], res["sequence"], res["steps"]) == (goal, seq, tn["steps"][r][c])
    assert m["genome"] == "champion-depth4"
    page.assert_clean()
