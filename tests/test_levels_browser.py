"""The lab page on the networks of MODEL.md section 10, in Debian's headless Chromium: the
network panel draws the loaded genome's graph (roles, enabled connections, the separator, the
graph measures), and the level controls are built from the bottlenecks the genome has: a
three-level genome cuts either bottleneck and clamps either BN pair while the robot runs (and
its link brings the same trial back), a masked genome with an emerged bottleneck is cut like the
bottleneck network, one without has its controls off with the engine's reason.

``ctrnn-lab serve`` runs as a subprocess on free ports, on random genomes
(``lab_server.make_genomes``, ``make_level_genomes``); what the page did is read back through
the API, the lab's own record.
"""

import pytest

from lab_browser import WatchedPage
from lab_server import LADDER, make_genomes, make_level_genomes, serving
from lab_wait import wait_js, wait_until

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    genome_dir = make_level_genomes(make_genomes(tmp_path_factory.mktemp("level-genomes")))
    with serving(genome_dir, tmp_path_factory, genome="three-a") as lab:
        yield lab


@pytest.fixture
def page(browser, server):
    p = WatchedPage(browser, server.url)
    p.api.post("/api/controls", json={"speed": 1, "sensor_noise": False, "motor_noise": False})
    p.api.post("/api/clamp", json={"bn": None})
    p.api.post("/api/lesion", json={"cut_upper": False, "cut_lower": False,
                                    "cut_bottlenecks": []})
    yield p
    p.close()


def trial(p):
    return p.api.get("/api/trial").json()


def graph_of(p, name):
    """Wait until the network panel draws genome ``name``; its nodes and edges as drawn."""
    wait_js(p.page, f"document.getElementById('graph').dataset.genome === {name!r}")
    return p.page.evaluate("""() => ({
        nodes: [...document.querySelectorAll('#graph g.neuron')].map((g) => ({
            index: Number(g.dataset.index), role: g.dataset.role,
            separator: g.classList.contains('separator'),
            label: g.querySelectorAll('text')[1].textContent})),
        edges: [...document.querySelectorAll('#graph g.edges path')].map((e) =>
            [Number(e.dataset.i), Number(e.dataset.j), e.dataset.sign]),
        measures: [...document.querySelectorAll('#graph-measures li')].map((li) =>
            li.textContent)})""")


def select_genome(p, name):
    p.page.select_option("#genome", name)
    p.wait(lambda: p.state()["genome"]["name"] == name, what=f"genome {name}")


def test_a_three_level_genome_cuts_either_bottleneck_and_clamps_either_pair(page, server):
    p = page
    p.goto()
    select_genome(p, "three-a")
    g = graph_of(p, "three-a")
    assert len(g["edges"]) == 113 and len(g["nodes"]) == 15
    roles = {n["index"]: n["role"] for n in g["nodes"]}
    assert [roles[i] for i in (7, 8, 9, 10)] == ["middle", "middle", "bottleneck2",
                                                 "bottleneck2"]
    assert [n["index"] for n in g["nodes"] if n["separator"]] == [5, 6]
    text = "\n".join(g["measures"])
    assert "connections: 113 (the three-level topology's)" in text
    assert "separator (TNs | motors): 2 neurons: BN1 (5), BN2 (6); also 9, 10" in text
    assert "two-neuron separator: yes" in text and "modularity Q = " in text
    # the level controls: both bottlenecks' cuts, and the clamp's pair
    wait_js(p.page, "document.getElementById('cut-b1-below') !== null")
    assert p.page.is_enabled("#cut-b0-above") and p.page.is_enabled("#cut-b1-below")
    assert "BN3-BN4 from above" in p.page.text_content("#cut-upper-name")
    assert "BN1-BN2 from below" in p.page.text_content("#cut-lower-name")
    assert p.page.is_visible("#clamp-pair")
    assert p.page.eval_on_selector_all("#clamp-pair option", "os => os.map((o) => o.text)") \
        == ["BN1-BN2", "BN3-BN4"]
    # the robot runs; cut BN3-BN4 from the middle level while it does
    p.page.select_option("#session", "1")
    t = p.wait(lambda: (t := trial(p))["step"] >= 20 and t, what="step 20")
    assert t["status"] == "playing"
    p.page.check("#cut-b1-below")
    t2 = p.wait(lambda: (t := trial(p))["lesion"].get("cut_bottlenecks") and t, what="the cut")
    assert t2["id"] == t["id"] and t2["lesion"]["cut_bottlenecks"] == [[1, "below"]]
    (ev,) = [e for e in t2["live_events"] if e["kind"] == "lesion"]
    assert ev["step"] >= t["step"] and ev["cut_bottlenecks"] == [[1, "below"]]
    assert p.page.is_checked("#cut-b1-below") and not p.page.is_checked("#cut-b0-above")
    wait_js(p.page, f"location.search.includes('events={ev['step']}:cut:bn34-below')")
    # then clamp the second pair
    p.page.select_option("#clamp-pair", "1")
    wait_js(p.page, "document.getElementById('bn1-name').textContent === 'BN3'")
    p.page.check("#clamp")
    t3 = p.wait(lambda: (t := trial(p))["bn_clamp"] is not None and t, what="the clamp")
    assert t3["id"] == t["id"] and t3["clamp_bottleneck"] == 1
    (cl,) = [e for e in t3["live_events"] if e["kind"] == "clamp"]
    assert cl["bottleneck"] == 1
    # the activity panel draws the middle level and the second pair, and marks the cut
    wait_js(p.page, "document.getElementById('activity').data"
                    " && document.getElementById('activity').data.some((d) => d.name === 'BN3')")
    names = p.page.evaluate("document.getElementById('activity').data.map((d) => d.name)")
    assert {"TN1", "BN1", "BN3", "BN4", "middle 1", "middle 2"} <= set(names)
    wait_js(p.page, "document.getElementById('activity').layout.annotations.some("
                    "(a) => a.text === 'cut BN3-BN4 from below')")
    # the page's address brings the same trial back in a fresh browser
    p.api.post("/api/controls", json={"speed": "max"})
    done = p.wait(lambda: (t := trial(p))["status"] == "done" and t, what="the trial's end")
    trace = p.api.get("/api/trace").json()
    query = p.wait(lambda: ":cut:bn34-below;" in (u := p.page.url) and ":clamp:" in u
                   and u.split(":clamp:")[1].split("&")[0].endswith("@bn34")
                   and f"seed={done['setup']['seed']}" in u and u, what="the address")
    p.assert_clean()
    p.api.post("/api/controls", json={"speed": 1})
    p.api.post("/api/genome", json={"name": "rand-f"})
    fresh = WatchedPage(p.page.context.browser, server.url)
    try:
        fresh.goto(query)
        again = fresh.wait(lambda: (t := trial(fresh))["setup"]["origin"] == "url" and t,
                           what="the shared trial")
        assert fresh.state()["genome"]["name"] == "three-a"
        fresh.api.post("/api/controls", json={"speed": "max"})
        again = wait_until(lambda: (t := trial(fresh))["status"] == "done" and t,
                           what="the shared trial's end")
        assert again["replay_schedule"] == done["replay_schedule"]
        assert again["result"]["steps"] == done["result"]["steps"]
        assert fresh.api.get("/api/trace").json()["gamma"] == trace["gamma"]
        fresh.assert_clean()
    finally:
        fresh.api.post("/api/controls", json={"speed": 1})
        fresh.close()


def test_a_masked_genome_shows_its_emerged_graph_and_its_levels_work(page):
    p = page
    p.goto()
    select_genome(p, "masked-bn")
    g = graph_of(p, "masked-bn")
    assert sorted((i, j) for i, j, _ in g["edges"]) == sorted(set(LADDER))
    assert all(s in "+-0" for _, _, s in g["edges"])
    by = {n["index"]: n for n in g["nodes"]}
    assert [i for i, n in by.items() if n["separator"]] == [2, 4]
    assert (by[2]["role"], by[2]["label"]) == ("bottleneck", "BN1")
    assert [by[i]["role"] for i in (0, 1, 3, 8, 9, 10)] == ["motor", "motor", "upper", "upper",
                                                            "task", "task"]
    assert [by[i]["role"] for i in (5, 6, 7)] == ["hidden"] * 3
    text = "\n".join(g["measures"])
    assert f"connections: {len(set(LADDER))} enabled of 121 (its enable bits)" in text
    assert "emerged bottleneck: yes" in text
    assert "BN1 (2), BN2 (4); also 3, 8" in text
    null = p.api.get("/api/genome/graph").json()["null"]
    assert (f"against 200 random graphs of {len(set(LADDER))} connections (seed 0): their mean "
            f"Q {null['modularity_mean']:.3f}, p = {null['modularity_p']:.3f}") in text
    # the level controls work on the emerged pair: one bottleneck, the two-level controls
    wait_js(p.page, "!document.getElementById('levels').disabled"
                    " && !document.querySelector('#bottleneck-cuts input')")
    assert not p.page.is_visible("#clamp-pair")
    assert p.page.text_content("#cut-lower-name") == "cut lower level"
    p.page.select_option("#session", "1")
    t = p.wait(lambda: (t := trial(p))["step"] >= 10 and t, what="step 10")
    p.page.check("#cut-lower")
    t2 = p.wait(lambda: (t := trial(p))["lesion"]["cut_lower"] and t, what="the cut")
    assert t2["id"] == t["id"] and [e["kind"] for e in t2["live_events"]] == ["lesion"]
    p.page.uncheck("#cut-lower")
    p.wait(lambda: not p.state()["controls"]["cut_lower"], what="the cut restored")
    # without a two-neuron separator: no levels, the engine's reason on the page
    select_genome(p, "masked-all")
    g = graph_of(p, "masked-all")
    assert len(g["edges"]) == 121 and not any(n["separator"] for n in g["nodes"])
    text = "\n".join(g["measures"])
    assert "emerged bottleneck: no" in text
    assert "separator (TNs | motors): none: a TN and a motor are joined directly" in text
    assert "level controls off:" in text and "no two-neuron separator" in text
    wait_js(p.page, "document.getElementById('levels').disabled")
    assert "no two-neuron separator" in p.page.text_content("#levels-reason")
    assert p.page.is_visible("#levels-reason")
    assert p.page.is_disabled("#cut-lower") and p.page.is_disabled("#clamp")
    # and back to a three-level genome: its controls again
    select_genome(p, "three-a")
    wait_js(p.page, "document.getElementById('cut-b0-above') !== null"
                    " && !document.getElementById('levels').disabled")
    graph_of(p, "three-a")
    p.assert_clean()


def test_the_graphs_numbers_are_tables_for_the_keyboard(page):
    """What pointing at a neuron or an arrow shows (an SVG tooltip, out of a keyboard's and
    a screen reader's reach) is in two tables under the graph, row for row the genome's."""
    p = page
    p.goto()
    select_genome(p, "three-a")
    graph_of(p, "three-a")
    g = p.api.get("/api/genome/graph").json()
    p.page.focus("#graph-numbers summary")
    p.page.keyboard.press("Enter")
    wait_js(p.page, "document.getElementById('graph-numbers').open")
    assert p.page.is_visible("#graph-edges")
    neurons = p.page.eval_on_selector_all(
        "#graph-neurons tbody tr", "rs => rs.map((r) => [...r.cells].map((c) => c.textContent))")
    assert [int(r[0]) for r in neurons] == [n["index"] for n in g["neurons"]]
    assert [r[1] for r in neurons] == [n["label"] for n in g["neurons"]]
    assert [r[3] for r in neurons] == [f"{n['tau']:.1f}" for n in g["neurons"]]
    assert [r[2].endswith(", in the separator") for r in neurons] == \
        [n["index"] in g["measures"]["separator"]["first"] for n in g["neurons"]]
    edges = p.page.eval_on_selector_all(
        "#graph-edges tbody tr", "rs => rs.map((r) => [...r.cells].map((c) => c.textContent))")
    assert len(edges) == len(g["connections"]) == 113
    label = {n["index"]: n["label"] for n in g["neurons"]}
    assert edges == [[f"{label[i]} ({i})", f"{label[j]} ({j})", f"{w:+.3f}"]
                     for i, j, w in g["connections"]]
    # the tooltip of each arrow says the same weight as its row
    titles = p.page.eval_on_selector_all("#graph g.edges path title",
                                         "ts => ts.map((t) => t.textContent)")
    assert [t.split(" = ")[1] for t in titles] == [e[2] for e in edges]
    p.assert_clean()
