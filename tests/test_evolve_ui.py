"""Evolution and the genome library from the page, in a real headless Chromium.

``ctrnn-lab serve`` runs as a subprocess with a data folder of the test's. From the page: start
a 3-generation evolution, watch 3 points arrive on the fitness curve (server-sent events),
replay the best while it runs, save the champion, find it in the library, replay it; upload a
good and a malformed genome file; the conditions three levels were studied under; what the
save button says it saves, and one count of generations (from 1) in the status, the plot, the
best replayed and the library.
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
    # generations counted from 1, as the status counts them: "generation 3 of 3", points 1-3
    assert "done, generation 3 of 3" in pg.text_content("#evo-status")
    assert pts["x"] == [1, 2, 3]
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
    # gen. 3: the champion is the best of the 3rd (last) generation, as the status said
    assert cells[1:3] == ["saved", "bottleneck"] and cells[4:6] == ["7", "3"], cells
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


def test_a_seed_or_generations_the_page_cannot_carry_exactly_starts_nothing(page):
    """The seed and generations fields are checked before a request is sent, as the trial's
    seed is: a seed past 2^53 (it would be sent rounded), an empty one (it would be sent as
    0), a fraction, or generations out of range: the reason under the form, no run started."""
    pg = page.page
    runs_before = page.api.get("/api/evolution/runs").json()["runs"]
    limits = page.state()["limits"]
    lo, hi = limits["seed"][0], min(limits["seed"][1], 2 ** 53 - 1)  # what a page carries
    cases = [("9007199254740993", "3", f"the seed must be within [{lo}, {hi}]"),
             ("", "3", "the seed must be a number"),
             ("1.5", "3", "the seed must be a whole number"),
             ("-1", "3", "the seed must be within"),
             ("1", "", "generations must be a number"),
             ("1", str(limits["generations"][1] + 1), "generations must be within")]
    for seed, generations, words in cases:
        pg.fill("#evo-seed", seed)
        pg.fill("#evo-generations", generations)
        pg.click("#evo-start")
        wait_js(pg, f"document.getElementById('evo-message').textContent.includes({words!r})")
    assert page.api.get("/api/evolution/runs").json()["runs"] == runs_before
    page.assert_clean()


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
    # a file the engine did not evolve: its generation as it stands, and the page says that
    # how it counts is not known
    assert cells[1:3] == ["saved", "full"] and cells[4:6] == ["12", "3"], cells
    title = row.locator("td").nth(5).get_attribute("title")
    assert "as the file gives it (source test)" in title and "not known" in title, title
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
    assert "uploaded-good deleted" in pg.text_content("#lib-message")
    page.assert_clean(expected_refusals=1)


def test_the_network_menu_offers_every_kind_the_engine_evolves(page):
    from engine.network import NETWORK_KINDS, NETWORK_LABELS

    pg = page.page
    wait_js(pg, "document.getElementById('evo-network').options.length > 0")
    options = pg.eval_on_selector_all("#evo-network option",
                                      "os => os.map((o) => [o.value, o.textContent])")
    assert options == [[k, NETWORK_LABELS[k]] for k in NETWORK_KINDS]


def conditions_field(pg):
    return pg.eval_on_selector("#evo-set", "e => e.value")


def conditions_hint(pg):
    return pg.evaluate("(() => { const h = document.getElementById('evo-set-hint');"
                       " return h && !h.hidden ? h.textContent : ''; })()")


def test_three_levels_get_the_maze_they_were_studied_on(page, server):
    from engine.network import NETWORK_LABELS

    pg = page.page
    # the menu names the kind, not a maze the run would not run on
    wait_js(pg, "document.getElementById('evo-network').options.length > 0")
    label = pg.eval_on_selector("#evo-network option[value='three-level']", "o => o.textContent")
    assert label == NETWORK_LABELS["three-level"] and "maze" not in label, label
    # picked with no depth in the conditions: depth=4, visible, with the hint beside it
    pg.fill("#evo-set", "")
    pg.select_option("#evo-network", "three-level")
    assert conditions_field(pg) == "depth=4"
    assert conditions_hint(pg) == "three levels were studied on the 16-goal maze (depth=4)"
    # another kind: the page takes back the depth=4 it added, and the hint
    pg.select_option("#evo-network", "bottleneck")
    assert conditions_field(pg) == "" and conditions_hint(pg) == ""
    # added to what the user typed, and taken back to exactly that
    pg.fill("#evo-set", "slip=0.1")
    pg.select_option("#evo-network", "three-level")
    assert conditions_field(pg) == "slip=0.1 depth=4"
    pg.select_option("#evo-network", "full")
    assert conditions_field(pg) == "slip=0.1"
    # edited after the page added it: the user's, left as it is
    pg.select_option("#evo-network", "three-level")
    pg.fill("#evo-set", "slip=0.1 depth=4 dt_ms=64")
    pg.select_option("#evo-network", "full")
    assert conditions_field(pg) == "slip=0.1 depth=4 dt_ms=64"
    # a depth the user set is never overridden (the hint still says what was studied)
    pg.fill("#evo-set", "depth=3")
    pg.select_option("#evo-network", "three-level")
    assert conditions_field(pg) == "depth=3" and "depth=4" in conditions_hint(pg)
    pg.select_option("#evo-network", "bottleneck")
    assert conditions_field(pg) == "depth=3"
    # a run started as the page leaves it runs on the 16-goal maze
    pg.fill("#evo-set", "")
    pg.select_option("#evo-network", "three-level")
    pg.fill("#evo-seed", "4")
    pg.fill("#evo-generations", "1")
    runs_before = {r["run"] for r in page.api.get("/api/evolution/runs").json()["runs"]}
    pg.click("#evo-start")
    run = page.wait(lambda: (e := page.api.get("/api/evolution").json())["run"] not in runs_before
                    and e["run"], what="the three-level run")
    config = json.loads((server.data_dir / "runs" / run / "config.json").read_text())
    assert config["network"] == "three-level" and config["conditions"]["depth"] == 4, config
    wait_js(pg, "document.getElementById('evo-status').textContent.includes('done')")
    page.assert_clean()


@pytest.fixture(scope="module")
def fresh_server(tmp_path_factory):
    """A lab that has never evolved anything (its own data folder)."""
    genome_dir = make_genomes(tmp_path_factory.mktemp("fresh-genomes"))
    with serving(genome_dir, tmp_path_factory, genome="rand-b") as lab:
        yield lab


def test_the_save_button_says_what_it_saves_and_generations_count_from_1(browser,
                                                                         fresh_server):
    page = WatchedPage(browser, fresh_server.url).goto()
    try:
        pg = page.page
        save = pg.locator("#evo-save")
        # no run: nothing to save, and no "best so far" of a run that does not exist
        wait_js(pg, "document.getElementById('evo-status').textContent === 'no evolution yet'")
        assert save.is_disabled() and save.text_content() == "save champion"
        pg.select_option("#evo-network", "bottleneck")
        pg.fill("#evo-seed", "9")
        pg.fill("#evo-generations", "40")
        pg.click("#evo-start")
        # while it runs: its newest best
        wait_js(pg, "document.getElementById('evo-plot').data[0].x.length >= 1"
                    " && !document.getElementById('evo-save').disabled")
        assert save.text_content() == "save best so far"
        pg.click("#evo-cancel")
        wait_js(pg, "document.getElementById('evo-status').textContent.includes('cancelled')")
        evo = page.api.get("/api/evolution").json()
        n, run = evo["generation"], evo["run"]
        assert evo["status"] == "cancelled" and 1 <= n < 40, evo
        assert not (fresh_server.data_dir / "runs" / run / "champion.json").exists()
        # cancelled: no champion; the best of the last finished generation, counted from 1
        wait_js(pg, f"document.getElementById('evo-status').textContent"
                    f".includes('cancelled, generation {n} of 40')")
        assert save.text_content() == f"save best of generation {n} (cancelled)"
        wait_js(pg, f"document.getElementById('evo-plot').data[0].x.length === {n}")
        assert plot_points(page)["x"] == list(range(1, n + 1))  # the plot ends at n
        # replay best: the best of generation n (the engine's index n - 1 in its name)
        pg.click("#evo-replay")
        page.wait(lambda: page.state()["genome"]["name"] == f"run:{run}:{n - 1}",
                  what="the best of the last generation in the lab")
        wait_js(pg, "document.getElementById('evo-message').textContent === "
                    f"'replaying run:{run}:{n - 1} (best of generation {n}), session 1'")
        wait_js(pg, f"document.getElementById('genome').value === 'run:{run}:{n - 1}'")
        shown = pg.eval_on_selector("#genome", "s => s.options[s.selectedIndex].textContent")
        assert shown == f"run:{run}:{n - 1} (best of generation {n})", shown
        wait_js(pg, "document.getElementById('graph-title').textContent.startsWith("
                    f"'run:{run}:{n - 1} (best of generation {n}): ')")  # the network panel
        # saved without a name: named and listed as generation n
        pg.click("#evo-save")
        wait_js(pg, "document.getElementById('evo-message').textContent === "
                    f"'saved to the library as {run}-gen{n}'")
        row = pg.locator(f"#lib-table tr[data-name='{run}-gen{n}']")
        page.wait(lambda: row.count(), what="the saved best's row")
        cells = row.locator("td").all_text_contents()
        assert cells[1:3] == ["saved", "bottleneck"] and cells[4:6] == ["9", str(n)], cells
        saved = load_genome(fresh_server.data_dir / "genomes" / f"{run}-gen{n}.json")
        assert saved.origin["generation"] == n - 1  # the file keeps the engine's index
        page.assert_clean()
    finally:
        page.close()
