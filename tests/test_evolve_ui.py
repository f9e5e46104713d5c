"""Evolution and the genome library from the page, in a real headless Chromium.

``ctrnn-lab serve`` runs as a subprocess with a data folder of the test's. From the page: start
a 3-generation evolution, watch 3 points arrive on the fitness curve (server-sent events),
replay the best while it runs, save the champion, find it in the library, replay it; upload a
good and a malformed genome file.
"""

import json

import numpy as np
import pytest

from engine.genome import random_population
from engine.genome_file import Genome, load_genome
from lab_browser import WatchedPage
from lab_server import make_genomes, serving
from lab_wait import wait_js

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    genome_dir = make_genomes(tmp_path_factory.mktemp("ui-genomes"))
    with serving(genome_dir, tmp_path_factory, genome="rand-b") as lab:
        yield lab


@pytest.fixture
def page(browser, server):
    p = WatchedPage(browser, server.url).goto()
    yield p
    p.close()


def plot_points(page):
    return page.page.evaluate("(() => { const d = document.getElementById('evo-plot').data;"
                              " return d ? {x: d[0].x, best: d[0].y, mean: d[1].y,"
                              " goals: d[2].y} : null; })()")


def test_evolve_from_the_page_save_the_champion_and_replay_it(page, server):
    pg = page.page
    pg.select_option("#evo-network", "bottleneck")
    pg.fill("#evo-seed", "7")
    pg.fill("#evo-generations", "3")
    pg.click("#evo-start")
    # the first generation's point, then the best so far replayed while the run goes on
    wait_js(pg, "document.getElementById('evo-plot').data[0].x.length >= 1")
    run = page.api.get("/api/evolution").json()["run"]
    pg.click("#evo-replay")
    s = page.wait(lambda: (s := page.state())["genome"]["name"].startswith(f"run:{run}:") and s,
                  what="the best so far in the lab")
    assert s["trial"]["setup"]["session"] == 1
    # three points on the curve, the run's own numbers
    wait_js(pg, "document.getElementById('evo-plot').data[0].x.length === 3")
    wait_js(pg, "document.getElementById('evo-status').textContent.includes('done')")
    evo = page.api.get("/api/evolution").json()
    pts = plot_points(page)
    assert pts["x"] == [0, 1, 2]
    assert pts["best"] == [h["best_fitness"] for h in evo["history"]]
    assert pts["mean"] == [h["mean_fitness"] for h in evo["history"]]
    assert pts["goals"] == [h["best_goals"] for h in evo["history"]]
    assert "champion re-evaluated" in pg.text_content("#evo-status")
    assert pg.text_content("#evo-save") == "save champion"
    # save it, find it in the library with its metadata, replay it
    pg.fill("#evo-name", "ui-champion")
    pg.click("#evo-save")
    row = pg.locator("#lib-table tr[data-name='ui-champion']")
    page.wait(lambda: row.count(), what="the champion's row")
    cells = row.locator("td").all_text_contents()
    assert cells[1:3] == ["saved", "bottleneck"] and cells[4:6] == ["7", "2"], cells
    # (the row may come first: the server tells the page 'saved' before it answers the save)
    wait_js(pg, "document.getElementById('evo-message').textContent"
                ".includes('saved to the library as ui-champion')")
    champion = load_genome(server.data_dir / "runs" / run / "champion.json")
    saved = load_genome(server.data_dir / "genomes" / "ui-champion.json")
    assert np.array_equal(saved.bits, champion.bits)
    before = page.state()["trial"]["id"]
    row.locator("button.lib-load").click()
    s = page.wait(lambda: (s := page.state())["genome"]["name"] == "ui-champion"
                  and s["trial"]["id"] != before and s, what="the champion in the lab")
    assert s["trial"]["status"] in ("playing", "done") and s["trial"]["setup"]["session"] == 1
    page.wait(lambda: page.state()["trial"]["step"] > 0, what="the champion to drive")
    wait_js(pg, "document.getElementById('genome').value === 'ui-champion'")
    # the menu follows the library's poll and the URL the state's: each in its own time
    wait_js(pg, "new URLSearchParams(location.search).get('genome') === 'ui-champion'")
    page.assert_clean()  # (docs/lab-evolve.png: tests/test_lab_tour.py, the shipped genomes)


def test_evolve_under_other_conditions_from_the_page(page, server):
    pg = page.page
    runs_before = len(page.api.get("/api/evolution/runs").json()["runs"])
    # a value out of range: the server's one-line reason, and no run started
    pg.fill("#evo-generations", "1")
    pg.fill("#evo-set", "slip=7")
    pg.click("#evo-start")
    wait_js(pg, "document.getElementById('evo-message').textContent.includes('slip')")
    assert len(page.api.get("/api/evolution/runs").json()["runs"]) == runs_before
    # two conditions, as on the command line: the run records them and the page says so
    pg.fill("#evo-set", "slip=0.1, dt_ms=64")
    pg.click("#evo-start")
    wait_js(pg, "document.getElementById('evo-status').textContent.includes('done')"
                " && document.getElementById('evo-status').textContent"
                ".includes('slip=0.1')")
    evo = page.api.get("/api/evolution").json()
    assert evo["config"]["conditions"]["slip"] == 0.1
    assert evo["config"]["conditions"]["dt_ms"] == 64.0
    assert set(evo["conditions"].split(",")) == {"dt_ms=64", "slip=0.1"}
    champion = load_genome(server.data_dir / "runs" / evo["run"] / "champion.json")
    assert champion.conditions.slip == 0.1 and champion.conditions.dt_ms == 64.0
    page.assert_clean(expected_refusals=1)


def test_upload_from_the_page_good_and_malformed(page, tmp_path):
    pg = page.page
    # the project's folder of genome files is "shipped" (a study's folder would say "study")
    wait_js(pg, "document.getElementById('lib-folder').textContent.startsWith('shipped: ')")
    good = tmp_path / "uploaded-good.json"
    g = Genome("full", random_population("full", 1, np.random.default_rng(4))[0],
               origin={"source": "test", "seed": 12, "generation": 3})
    good.write_text(json.dumps(g.to_dict()))
    pg.set_input_files("#lib-file", str(good))
    pg.click("#lib-upload")
    row = pg.locator("#lib-table tr[data-name='uploaded-good']")
    page.wait(lambda: row.count(), what="the uploaded genome's row")
    # (the library's own poll may draw the row before the upload's answer writes the message)
    wait_js(pg, "document.getElementById('lib-message').textContent"
                ".includes('added to the library as uploaded-good')")
    cells = row.locator("td").all_text_contents()
    assert cells[1:3] == ["saved", "full"] and cells[4:6] == ["12", "3"], cells
    bad = tmp_path / "uploaded-bad.json"
    bad.write_text('{"format": "ctrnn-lab-genome", ')
    rows_before = pg.locator("#lib-table tbody tr").count()
    pg.set_input_files("#lib-file", str(bad))
    pg.click("#lib-upload")
    wait_js(pg, "document.getElementById('lib-message').textContent"
                ".includes('refused')")
    msg = pg.text_content("#lib-message")
    assert "uploaded-bad.json refused" in msg and "not valid JSON" in msg, msg
    assert "refused: refused" not in msg, msg  # said once
    assert pg.locator("#lib-table tbody tr").count() == rows_before
    assert pg.locator("#lib-table tr[data-name='uploaded-bad']").count() == 0
    # delete the good one; shipped rows cannot be deleted
    assert pg.locator("#lib-table tr[data-name='rand-b'] button.lib-delete").is_disabled()
    asked = []
    pg.once("dialog", lambda d: (asked.append(d.message), d.accept()))  # it asks first
    row.locator("button.lib-delete").click()
    page.wait(lambda: not pg.locator("#lib-table tr[data-name='uploaded-good']").count(),
              what="the deleted genome's row to go")
    assert asked and "uploaded-good" in asked[0]
    page.assert_clean(expected_refusals=1)


def test_the_network_menu_offers_every_kind_the_engine_evolves(page):
    from engine.network import NETWORK_KINDS, NETWORK_LABELS

    pg = page.page
    wait_js(pg, "document.getElementById('evo-network').options.length > 0")
    options = pg.eval_on_selector_all("#evo-network option",
                                      "os => os.map((o) => [o.value, o.textContent])")
    assert options == [[k, NETWORK_LABELS[k]] for k in NETWORK_KINDS]
