"""The lab as its users meet it (issue 12), in a real headless Chromium (Debian's).

``ctrnn-lab serve`` runs on the shipped genomes only, as a user starts it (the data folder is
the test's, laid out as the default one under a home folder). One page is opened and used as a
user would, test after test: the maps ready on arrival, a BN-map click that is one clamped trial
and a TN-map click that replays the hovered cell, noise that can be varied and repeated, zoom as
recomputation, the trace linked to the scene, the job queue and the fields' limits, exact TN
values, any window size, the API docs offline, and the words; the README's screenshots last.
Every check reads the lab's own record through the API as well as the page. No test bounds a
time (the click latency is the benchmark in tests/test_browser.py).
"""

from __future__ import annotations

import json
import re
from urllib.parse import parse_qs, urlsplit

import pytest

from engine.genome_file import load_genome
from engine.trial import LiveTrial
from lab_browser import WatchedPage, cell_pixel
from lab_browser import hover_cell as hover_map_cell
from lab_server import ROOT, LabServer
from lab_wait import wait_js

pytestmark = pytest.mark.browser

GENOMES = ROOT / "genomes"
WHOLE = [-10, 10, -10, 10]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("home") / ".local" / "share" / "ctrnn-lab"
    lab = LabServer(GENOMES, data_dir=data,
                    log=tmp_path_factory.mktemp("log") / "serve.log").wait_ready()
    yield lab
    assert lab.stop() == 0, lab.log_text()


@pytest.fixture(scope="module")
def user(browser, server):
    """One page, opened once and used test after test, as a user would."""
    p = WatchedPage(browser, server.url)
    p.refusals = 0  # 4xx answers a test provokes on purpose
    p.goto()
    yield p
    p.close()


def api_post(user, path, body=None):
    r = user.api.post(path, json=body)
    assert r.is_success, (path, r.status_code, r.text)
    return r.json()


def trial(user):
    return user.api.get("/api/trial").json()


def finish(user):
    """The current trial to its end (the page's *to the end*); its status and trace."""
    if trial(user)["status"] != "done":
        user.page.click("#finish")
    t = user.wait(lambda: (t := trial(user))["status"] == "done" and t, what="the trial's end")
    return t, user.api.get("/api/trace").json()


def hover_cell(pg, kind, x, y):
    """Move the mouse onto a map cell as a hand does; its pixel and what the cell says."""
    px, py = hover_map_cell(pg, kind, x, y)
    said = pg.evaluate(f"document.getElementById('{kind}-map')._hoverdata[0].customdata")
    return px, py, said


def clicked_cell(pg, kind):
    """The cell the page marks as clicked on a map, (x, y)."""
    text = pg.evaluate(f"document.getElementById('{kind}-map').dataset.clicked")
    return [float(v) for v in text.split(",")] if text else None


def drawn_map(user, kind):
    """The map the page draws: the lab's shown one, once the page has drawn it."""
    m = user.wait(lambda: user.state()["maps"].get(kind), what=f"a {kind} map")
    wait_js(user.page, f"document.getElementById('{kind}-map').dataset.job === '{m['job']}'")
    return user.api.get(f"/api/maps/{kind}").json()


def test_ready_on_arrival_both_maps_and_session_1_with_a_hint(user, server):
    pg = user.page
    # the maps of the genome the lab opens with were computed at start: drawn, 21 x 21
    for kind in ("tn", "bn"):
        m = drawn_map(user, kind)
        assert m["grid"] == 21 and m["window"] == WHOLE and m["genome"] == "bottleneck-best"
    s = user.state()
    t = s["trial"]
    assert t["status"] == "paused" and t["step"] == 0 and t["setup"]["session"] == 1
    assert pg.is_visible("#hint")
    assert "Session 1 is ready" in pg.text_content("#hint")
    assert "play" in pg.text_content("#hint")
    # the start said how long the kernels took; the queue shows the two maps done
    assert re.search(r"kernels (loaded|compiled) in \d+\.\d s", server.log_text())
    jobs = pg.text_content("#jobs")
    assert "TN map 21\u00D721" in jobs and "BN map 21\u00D721" in jobs and "done" in jobs
    assert "running 0" not in pg.text_content("body")
    api_post(user, "/api/play")
    user.wait(lambda: not pg.is_visible("#hint"), what="the hint to go once it plays")
    user.assert_clean(user.refusals)


@pytest.mark.slow
def test_a_first_start_says_it_compiles_and_the_page_says_so_too(browser, tmp_path):
    """An empty numba cache (a first start): ``serve`` says it compiles and how long it took,
    and the page calls the worker's first job "compiling kernels", never "running 0 %"."""
    lab = LabServer(GENOMES, data_dir=tmp_path / "data", log=tmp_path / "serve.log",
                    env={"NUMBA_CACHE_DIR": str(tmp_path / "empty-numba-cache")}).wait_ready()
    try:
        log = lab.log_text()
        assert "compiling the simulation kernels (first start only" in log
        assert re.search(r"kernels compiled in \d+\.\d s", log)
        page = WatchedPage(browser, lab.url).goto()
        try:
            assert page.state()["kernels"]["cached"] is False
            said = page.page.evaluate(
                "import('/static/jobs.js').then((m) => m.jobStatusText("
                "{status: 'running', done: 0, total: 441}, {cached: false, worker_ready: false}))")
            assert said == "compiling kernels (first start only)"
            seen = set()

            def drawn():
                seen.add(page.page.text_content("#tn-job"))
                return page.page.evaluate("document.getElementById('tn-map').dataset.job")
            page.wait(drawn, what="the first TN map")
            assert not any("running 0" in t for t in seen), seen
            assert page.state()["kernels"]["worker_ready"]
            page.assert_clean()
        finally:
            page.close()
    finally:
        assert lab.stop() == 0, lab.log_text()


def test_a_bn_map_click_is_one_clamped_trial_and_a_tn_map_click_replays_the_cell(user):
    pg = user.page
    bn = drawn_map(user, "bn")["map"]
    # a cell whose clamped trial turns (L or R): it runs for a while, then ends at P1 / P2
    cells = [(r, c) for r in range(21) for c in range(21) if bn["outcome"][r][c] in "LR"]
    r, c = max(cells, key=lambda rc: bn["steps"][rc[0]][rc[1]])
    x, y = bn["x"][c], bn["y"][r]
    api_post(user, "/api/controls", {"speed": 1})
    before = trial(user)["id"]
    px, py, _ = hover_cell(pg, "bn", x, y)
    pg.mouse.click(px, py)
    t = user.wait(lambda: (t := trial(user))["id"] != before and t, what="the clamped trial")
    assert t["setup"]["origin"] == "bn-map" and t["setup"]["bn_clamp"] == [x, y]
    assert t["setup"]["cut_upper"] and t["setup"]["stop_at_checkpoint"]
    # while it runs the controls say so: clamped, upper level cut, for this trial only
    api_post(user, "/api/pause")  # (paused, it has not ended: it runs on with play)
    assert trial(user)["status"] == "paused"
    wait_js(pg, "!document.getElementById('levels-oneoff').hidden")
    assert "This trial only" in pg.text_content("#levels-oneoff")
    assert pg.is_checked("#clamp") and pg.is_checked("#cut-upper")
    assert user.state()["controls"]["bn_clamp"] is None  # the lab's own levels: untouched
    done, _ = finish(user)
    assert done["result"]["outcome_name"] == "checkpoint"
    assert done["result"]["p_first"] == bn["outcome"][r][c]
    assert clicked_cell(pg, "bn") == [x, y]  # the clicked cell stays marked
    # the noise controls are on; a TN-map cell still replays the noise-free trial it shows
    pg.check("#sensor-noise")
    pg.check("#motor-noise")
    user.wait(lambda: user.state()["controls"]["motor_noise"], what="noise on")
    tn = drawn_map(user, "tn")["map"]
    goal_cells = [(r, c) for r in range(21) for c in range(21) if tn["outcome"][r][c] > 0]
    r, c = goal_cells[len(goal_cells) // 2]
    x, y = tn["x"][c], tn["y"][r]
    px, py, said = hover_cell(pg, "tn", x, y)
    before = trial(user)["id"]
    pg.mouse.click(px, py)
    t = user.wait(lambda: (t := trial(user))["id"] != before and t, what="the cell's trial")
    su = t["setup"]
    assert su["origin"] == "tn-map" and su["tn0"] == [x, y]
    assert su["bn_clamp"] is None and not su["cut_upper"] and not su["cut_lower"]
    assert not su["sensor_noise"] and not su["motor_noise"]
    done, _ = finish(user)
    res = done["result"]
    assert said == [f"goal {res['goal']}", res["sequence"]]  # what the hovered cell said
    assert res["steps"] == tn["steps"][r][c]
    assert clicked_cell(pg, "tn") == [x, y]
    shapes = pg.evaluate("document.getElementById('tn-map').layout.shapes")
    assert any(s.get("name") == "clicked cell" and s["x0"] < x < s["x1"] and s["y0"] < y < s["y1"]
               for s in shapes)
    assert user.state()["controls"]["sensor_noise"]  # the controls kept the user's noise
    # and the next session runs intact (with the noise the controls ask for)
    pg.select_option("#session", "2")
    t = user.wait(lambda: (t := trial(user))["setup"]["origin"] == "session" and t,
                  what="session 2")
    assert t["setup"]["bn_clamp"] is None and not t["setup"]["cut_upper"]
    assert t["setup"]["sensor_noise"] and t["setup"]["motor_noise"]
    pg.uncheck("#sensor-noise")
    pg.uncheck("#motor-noise")
    user.wait(lambda: not user.state()["controls"]["motor_noise"], what="noise off")
    user.assert_clean(user.refusals)


def test_noise_seeds_new_noise_repeat_and_a_shared_link(user, browser, server):
    pg = user.page
    t0 = trial(user)
    if not (t0["setup"]["sensor_noise"] or t0["setup"]["motor_noise"]):
        # a trial without noise: another seed would give the same trial
        wait_js(pg, "document.getElementById('new-noise').ariaDisabled === 'true'")
    pg.check("#sensor-noise")
    pg.check("#motor-noise")
    user.wait(lambda: user.state()["controls"]["motor_noise"], what="noise on")
    pg.select_option("#session", "3")
    t1 = user.wait(lambda: (t := trial(user))["setup"]["session"] == 3
                   and t["setup"]["sensor_noise"] and t, what="session 3 with noise")
    seed1 = t1["setup"]["seed"]
    wait_js(pg, f"document.getElementById('seed').value === '{seed1}'")  # shown
    wait_js(pg, "document.getElementById('new-noise').ariaDisabled === 'false'")
    pg.click("#new-noise")
    t2 = user.wait(lambda: (t := trial(user))["id"] != t1["id"] and t, what="new noise")
    assert t2["setup"]["seed"] != seed1
    assert {k: v for k, v in t2["setup"].items() if k != "seed"} == \
        {k: v for k, v in t1["setup"].items() if k != "seed"}
    # a seed typed in: the same setup with that noise, step for step the first trial (a
    # seed out of range is refused beside the field, with the range)
    a, a_trace = finish(user)
    for text, why in (("9223372036854775808", "within [0, 9007199254740991]"),
                      ("1e30", "within [0, 9007199254740991], not 1e30"),
                      ("2.5", "the seed must be a whole number")):
        pg.fill("#seed", text)
        pg.dispatch_event("#seed", "change")
        wait_js(pg, f"document.getElementById('noise-error').textContent.includes({why!r})")
    assert trial(user)["id"] == t2["id"]  # nothing was sent
    pg.fill("#seed", str(seed1))
    pg.dispatch_event("#seed", "change")
    t3 = user.wait(lambda: (t := trial(user))["id"] != t2["id"] and t, what="the typed seed")
    assert t3["setup"]["seed"] == seed1
    b, b_trace = finish(user)
    again = LiveTrial(load_genome(GENOMES / "bottleneck-best.json").params,
                      load_genome(GENOMES / "bottleneck-best.json").conditions, session=3,
                      sensor_noise=True, motor_noise=True, seed=seed1).run()
    assert b["result"]["steps"] == again.steps
    assert b_trace["pose"] == again.trace.pose.tolist()
    assert a_trace["pose"] != b_trace["pose"]  # another seed, another trial
    # the URL keeps the seed: a fresh browser replays the trial step for step
    wait_js(pg, f"location.search.includes('seed={seed1}')")
    url = pg.url
    assert parse_qs(urlsplit(url).query)["seed"] == [str(seed1)]
    # repeat x N: N noisy trials of this setup in the worker, counted
    pg.fill("#repeat-n", "6")
    pg.click("#repeat")
    wait_js(pg, "document.getElementById('repeat-summary').textContent.includes('repeats of')")
    summary = pg.text_content("#repeat-summary")
    bars = pg.evaluate("document.getElementById('repeat-plot').data[0]")
    assert sum(bars["y"]) == 6 and "%" in summary and "session 3" in summary
    assert summary.startswith("6 repeats of bottleneck-best, "), summary
    job = [j for j in user.state()["worker"]["jobs"] if j["kind"] == "repeat"][-1]
    result = user.api.get(f"/api/jobs/{job['id']}").json()["result"]
    assert dict(zip(bars["x"], bars["y"])) == result["counts"]
    assert f"{result['success']} of 6" in summary
    fresh = WatchedPage(browser, server.url)
    try:
        api_post(user, "/api/trial", {"session": 1, "play": False})  # the lab elsewhere
        fresh.goto(url)
        fresh.wait(lambda: (t := trial(fresh))["setup"]["origin"] == "url" and t,
                   what="the shared trial")
        c, c_trace = finish(fresh)
        assert c["setup"]["seed"] == seed1 and c_trace["pose"] == b_trace["pose"]
        # the fresh page draws the worker's latest repeat too, naming its genome
        wait_js(fresh.page, "(document.getElementById('repeat-plot').data || []).length > 0")
        drawn = fresh.page.evaluate("document.getElementById('repeat-plot').data[0]")
        assert dict(zip(drawn["x"], drawn["y"])) == result["counts"]
        assert fresh.page.text_content("#repeat-summary") == summary
        fresh.assert_clean()
    finally:
        fresh.close()
    pg.uncheck("#sensor-noise")
    pg.uncheck("#motor-noise")
    user.wait(lambda: not user.state()["controls"]["motor_noise"], what="noise off")
    # a click on a bar replays one of its trials (its seed, its noise) for that trial only:
    # the noise controls, the next trial's, stay off, and the page says how this one differs
    label = bars["x"][0]
    pg.locator("#repeat-plot").scroll_into_view_if_needed()

    def hover_bar():  # as a hand does: onto the bar, until plotly hovers it
        box = pg.locator("#repeat-plot .point path").first.bounding_box()
        px, py = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        pg.mouse.move(px + 1, py)
        pg.mouse.move(px, py)
        pg.wait_for_timeout(100)
        hovered = pg.evaluate("(document.getElementById('repeat-plot')._hoverdata || [{}])[0].x")
        return hovered == label and (px, py)

    pg.mouse.click(*user.wait(hover_bar, what="the first bar hovered"))
    t4 = user.wait(lambda: (t := trial(user))["setup"]["origin"] == "repeat" and t,
                   what="the bar's trial")
    of_bar = [r["seed"] for r in result["repeats"]
              if (f"goal {r['goal']}" if r["goal"] > 0 else r["outcome_name"]) == label]
    assert t4["setup"]["seed"] in of_bar and t4["setup"]["session"] == 3
    assert t4["setup"]["sensor_noise"] and t4["setup"]["motor_noise"]
    c = user.state()["controls"]
    assert not c["sensor_noise"] and not c["motor_noise"]
    wait_js(pg, "!document.getElementById('noise-oneoff').hidden")
    assert pg.text_content("#noise-oneoff") == (
        "This trial only (a repeat's trial): sensor noise on, motor noise on. The next trial "
        "runs with the noise set here.")
    assert not pg.is_checked("#sensor-noise") and not pg.is_checked("#motor-noise")
    finish(user)
    wait_js(pg, "document.getElementById('noise-oneoff').hidden")
    # the same from the keyboard: each outcome has a button under the bars
    buttons = pg.locator("#repeat-replays button")
    assert buttons.all_text_contents() == [f"replay one: {x}" for x in bars["x"]]
    last = bars["x"][-1]
    buttons.nth(len(bars["x"]) - 1).focus()
    pg.keyboard.press("Enter")
    t5 = user.wait(lambda: (t := trial(user))["id"] != t4["id"]
                   and t["setup"]["origin"] == "repeat" and t, what="the button's trial")
    assert t5["setup"]["seed"] in [r["seed"] for r in result["repeats"]
                                   if (f"goal {r['goal']}" if r["goal"] > 0
                                       else r["outcome_name"]) == last]
    finish(user)
    # under another genome a bar replays nothing (its seed is of the champion's repeats): the
    # page says which genome they ran on
    pg.select_option("#genome", "full-best")
    user.wait(lambda: user.state()["genome"]["name"] == "full-best", what="full-best")
    before = trial(user)["setup"]
    pg.locator("#repeat-plot").scroll_into_view_if_needed()  # the panels above changed
    pg.mouse.click(*user.wait(hover_bar, what="the first bar hovered again"))
    wait_js(pg, "document.getElementById('noise-error').textContent.length > 0")
    assert pg.text_content("#noise-error") == (
        "these repeats ran on bottleneck-best: load it to replay one")
    pg.wait_for_timeout(500)
    assert trial(user)["setup"] == before
    pg.select_option("#genome", "bottleneck-best")
    user.wait(lambda: user.state()["genome"]["name"] == "bottleneck-best", what="back")
    user.assert_clean(user.refusals)


def test_a_rectangle_on_the_tn_map_recomputes_that_window_and_zoom_out(user):
    pg = user.page
    before = drawn_map(user, "tn")
    # a map computed elsewhere (a script, another tab) is drawn with its grid in the field,
    # so that the next *compute* means the map seen; the kept one back, its grid back
    for grid in (25, before["grid"]):
        api_post(user, "/api/maps/tn", {"grid": grid, "sensor_noise": False,
                                        "motor_noise": False})
        user.wait(lambda: user.state()["maps"]["tn"]["grid"] == grid, what=f"the {grid} map")
        drawn_map(user, "tn")
        assert pg.input_value("#tn-grid") == str(grid)
    assert drawn_map(user, "tn")["job"] == before["job"]  # kept, not computed again
    pg.fill("#tn-grid", "31")  # typed, not computed: the zoom still takes the map's grid
    a = cell_pixel(pg, "tn", 0, 0)
    b = cell_pixel(pg, "tn", 5, 5)
    pg.mouse.move(*a)
    pg.mouse.down()
    pg.mouse.move((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    pg.mouse.move(*b)
    pg.mouse.up()
    m = user.wait(lambda: (m := user.state()["maps"]["tn"])["job"] != before["job"] and m,
                  what="the window's map")
    x0, x1, y0, y1 = m["window"]
    assert m["grid"] == before["grid"]  # at the map's grid
    wait_js(pg, f"document.getElementById('tn-grid').value === '{m['grid']}'")
    assert x0 == pytest.approx(0, abs=0.6) and x1 == pytest.approx(5, abs=0.6)
    assert y0 == pytest.approx(0, abs=0.6) and y1 == pytest.approx(5, abs=0.6)
    zoomed = drawn_map(user, "tn")["map"]
    assert zoomed["x"][0] == x0 and zoomed["x"][-1] == x1 and len(zoomed["x"]) == m["grid"]
    # a click on the zoomed map marks that one cell, half a cell each way
    px, py, _ = hover_cell(pg, "tn", zoomed["x"][3], zoomed["y"][4])
    pg.mouse.click(px, py)
    user.wait(lambda: clicked_cell(pg, "tn") == [zoomed["x"][3], zoomed["y"][4]],
              what="the cell marked")
    shape = pg.evaluate("document.getElementById('tn-map').layout.shapes"
                        ".find((s) => s.name === 'clicked cell')")
    assert shape["x1"] - shape["x0"] == pytest.approx((x1 - x0) / (m["grid"] - 1))
    assert shape["y1"] - shape["y0"] == pytest.approx((y1 - y0) / (m["grid"] - 1))
    # the window is in the URL, and there is a way back out
    wait_js(pg, "location.search.includes('tnwin=')")
    q = parse_qs(urlsplit(pg.url).query)
    assert [float(v) for v in q["tnwin"][0].split(",")] == m["window"] and q["tngrid"] == ["21"]
    assert pg.is_visible("#tn-zoom-out")
    pg.click("#tn-zoom-out")
    back = user.wait(lambda: (m := user.state()["maps"]["tn"])["window"] == WHOLE and m,
                     what="the whole window")
    assert back["job"] == before["job"]  # the map kept, not computed again
    wait_js(pg, "!location.search.includes('tnwin=')")
    # the BN map draws the sessions' BN paths over its four regions, named in the legend
    fig = pg.evaluate("document.getElementById('bn-map').data.map((t) => t.name)")
    for name in ("left turn (P1)", "right turn (P2)", "collision",
                 "neither (no turn, no collision)"):
        assert name in fig
    assert sum(1 for n in fig if n.startswith("session ")) >= 3
    user.assert_clean(user.refusals)


def _re_exits(g, pair) -> bool:
    exits = LiveTrial(g.params, g.conditions, tn0=pair, record=False).run().exits
    return len({j for j, _, _ in exits}) < len(exits)


def _marks(pg):
    return pg.evaluate(
        "(document.getElementById('activity').layout.annotations || []).map((a) => a.text)")


def test_pointing_at_the_trace_marks_the_pose_and_marks_name_what_happened(user):
    pg = user.page
    # a TN pair whose robot re-exits a junction after a U-turn (found by the engine)
    g = load_genome(GENOMES / "bottleneck-best.json")
    pair = next((a, b) for a in range(-10, 11) for b in range(-10, 11)
                if _re_exits(g, (float(a), float(b))))
    api_post(user, "/api/trial", {"tn0": list(pair), "origin": "controls", "play": False})
    done, _ = finish(user)
    texts = user.wait(lambda: (a := _marks(pg)) and any(t.startswith("goal") for t in a) and a,
                      what="the trace's marks")
    assert any("re-exit after U-turn" in t for t in texts), texts
    # a live cut and its undoing, named by level and action
    api_post(user, "/api/trial", {"session": 1, "origin": "session", "play": False})
    api_post(user, "/api/step", {"steps": 40})
    pg.check("#cut-lower")
    user.wait(lambda: trial(user)["live_events"], what="the cut")
    api_post(user, "/api/step", {"steps": 20})
    pg.uncheck("#cut-lower")
    user.wait(lambda: len(trial(user)["live_events"]) == 2, what="the cut undone")
    done, tr = finish(user)
    texts = user.wait(lambda: (a := _marks(pg)) and "uncut lower" in a and a,
                      what="the cut's marks")
    assert "cut lower" in texts
    wait_js(pg, "document.getElementById('log').textContent.includes('@60: uncut lower')")
    assert "@40: cut lower" in pg.text_content("#log")
    # each row names its trial by its id: no second number beside it
    assert pg.evaluate("getComputedStyle(document.querySelector('#log li')).listStyleType") \
        == "none"
    # pointing at step k of the trace: the step, and the robot's pose then in the scene
    k = min(300, done["result"]["steps"] - 1)

    def point():  # along the trace to step k, as a hand does (where the plot is now)
        pg.locator("#activity").scroll_into_view_if_needed()
        at = pg.evaluate("""(k) => { const gd = document.getElementById('activity');
            const xa = gd._fullLayout.xaxis, ya = gd._fullLayout.yaxis;
            const r = gd.getBoundingClientRect();
            return [r.left + xa._offset + xa.l2p(k), r.top + ya._offset + ya.l2p(0.5)]; }""",
                         k)
        pg.mouse.move(at[0] - 40, at[1])
        pg.mouse.move(*at, steps=8)

    def settled():  # the page names the step the scene marks, the one pointed at
        m = user.api.get("/api/scene").json()["marker"]
        if (m and pg.text_content("#trace-readout").startswith(m["label"] + ":")
                and abs(int(m["label"].split()[1]) - k) <= 2):
            return m
        # not there yet, or the plot moved under the pointer since it was measured (a panel
        # above it resized, a scroll bar came or went): point again, where the plot is now
        point()
        return None
    marked = user.wait(settled, what=f"step {k} (within 2) named and marked in the scene")
    step = int(marked["label"].split()[1])
    assert abs(step - k) <= 2
    assert [marked["pose"]["x_mm"], marked["pose"]["y_mm"]] == tr["pose"][step - 1][:2]
    user.assert_clean(user.refusals)


def test_jobs_limits_errors_disabled_controls_and_deleting_the_loaded_genome(user):
    pg = user.page
    kept = {k: drawn_map(user, k)["job"] for k in ("tn", "bn")}  # the champion's maps
    n_jobs = len(user.state()["worker"]["jobs"])
    # limits in the fields: refused beside the field, nothing sent
    pg.fill("#tn-grid", "500")
    pg.click("#tn-compute")
    wait_js(pg, "document.getElementById('tn-error').textContent.includes('within [2, 201]')")
    assert pg.text_content("#message") == ""
    pg.fill("#repeat-n", "0")
    pg.click("#repeat")
    wait_js(pg, "document.getElementById('noise-error').textContent.includes('repeats')")
    pg.fill("#tn1-num", "10.5")
    pg.click("#run-tn")
    wait_js(pg, "document.getElementById('tnpair-error').textContent.includes('TN1')")
    assert len(user.state()["worker"]["jobs"]) == n_jobs
    # a reason stays until its field is edited: then it goes, and only its own
    assert "invalid" in pg.get_attribute("#repeat-n", "class")
    pg.fill("#repeat-n", "20")
    wait_js(pg, "document.getElementById('noise-error').textContent === ''")
    assert "invalid" not in pg.get_attribute("#repeat-n", "class")
    assert "TN1" in pg.text_content("#tnpair-error")
    assert "within [2, 201]" in pg.text_content("#tn-error")
    # and the refused value stays in its field while the page polls: a poll reads the speed
    # set here back into its menu, and leaves the 10.5 the user typed
    api_post(user, "/api/controls", {"speed": 2})
    wait_js(pg, "document.getElementById('speed').value === '2'")
    assert pg.input_value("#tn1-num") == "10.5" and "TN1" in pg.text_content("#tnpair-error")
    api_post(user, "/api/controls", {"speed": 1})
    wait_js(pg, "document.getElementById('speed').value === '1'")
    pg.fill("#tn1-num", "-6.129032258")
    wait_js(pg, "document.getElementById('tnpair-error').textContent === ''")
    # a long job in the queue, with its progress, cancelled from the queue
    pg.fill("#tn-grid", "201")
    pg.click("#tn-compute")
    wait_js(pg, "document.getElementById('tn-error').textContent === ''")
    item = pg.locator("#jobs li", has_text="TN map 201")
    user.wait(lambda: item.count() and item.locator("button.job-cancel").count(),
              what="the job in the queue")
    job_id = int(item.get_attribute("data-job"))
    item.locator("button.job-cancel").click()
    user.wait(lambda: user.api.get(f"/api/jobs/{job_id}").json()["status"] == "cancelled",
              what="the job cancelled")
    wait_js(pg, f"document.querySelector('#jobs li[data-job=\"{job_id}\"]')"
                ".dataset.status === 'cancelled'")
    pg.fill("#tn-grid", "21")
    # a fully connected genome: no BN map, no levels, each with the reason
    pg.select_option("#genome", "full-best")
    user.wait(lambda: user.state()["genome"]["name"] == "full-best", what="full-best")
    wait_js(pg, "document.getElementById('bn-compute').disabled")
    assert "no levels" in pg.text_content("#bn-reason") and pg.is_visible("#bn-reason")
    assert pg.is_disabled("#clamp") and "no levels" in pg.text_content("#levels-reason")
    full_tn = drawn_map(user, "tn")  # its TN map, computed on arrival
    assert full_tn["genome"] == "full-best" and not user.state()["maps"].get("bn")
    # the server's refusal of a BN map for it is shown beside the BN map's controls (asked
    # through the page's own code: its button is disabled)
    pg.evaluate("import('/static/maps.js').then((m) => m.computeMap('bn'))")
    user.refusals += 1
    wait_js(pg, "document.getElementById('bn-error').textContent.includes('no levels')")
    # maps are kept per genome: back to the champion, its maps at once, none computed again
    pg.select_option("#genome", "bottleneck-best")
    user.wait(lambda: user.state()["genome"]["name"] == "bottleneck-best", what="back")
    for kind in ("tn", "bn"):
        assert drawn_map(user, kind)["job"] == kept[kind]
    pg.select_option("#genome", "full-best")
    # the switch first: until it lands, the lab still shows the champion's map (the full
    # suite met that race once)
    user.wait(lambda: user.state()["genome"]["name"] == "full-best", what="full-best again")
    assert drawn_map(user, "tn")["job"] == full_tn["job"]
    # deleting the loaded genome asks first, then moves the lab and the URL to the default
    data = (GENOMES / "full-best.json").read_bytes()
    r = user.api.post("/api/library?filename=my-copy.json", content=data,
                      headers={"Content-Type": "application/json"})
    assert r.status_code == 201, r.text
    row = pg.locator("#lib-table tr[data-name='my-copy']")
    user.wait(lambda: row.count(), what="the uploaded copy")
    row.locator("button.lib-load").click()
    user.wait(lambda: user.state()["genome"]["name"] == "my-copy", what="the copy loaded")
    wait_js(pg, "location.search.includes('genome=my-copy')")
    asked = []
    pg.once("dialog", lambda d: (asked.append(d.message), d.dismiss()))
    row.locator("button.lib-delete").click()
    user.wait(lambda: asked, what="the question")
    assert "my-copy" in asked[0] and "bottleneck-best" in asked[0]
    assert row.count() and user.state()["genome"]["name"] == "my-copy"  # kept: it said no
    pg.once("dialog", lambda d: (asked.append(d.message), d.accept()))
    row.locator("button.lib-delete").click()
    user.wait(lambda: user.state()["genome"]["name"] == "bottleneck-best", what="the default")
    wait_js(pg, "location.search.includes('genome=bottleneck-best')")
    user.wait(lambda: not row.count(), what="the copy's row to go")
    user.assert_clean(user.refusals)


def test_exact_tn_values_run_from_sliders_reproduces_a_session(user):
    pg = user.page
    api_post(user, "/api/controls", {"sensor_noise": False, "motor_noise": False})
    pg.select_option("#session", "3")
    t = user.wait(lambda: (t := trial(user))["setup"]["session"] == 3 and t, what="session 3")
    pair = t["setup"]["tn0"]
    wait_js(pg, f"Number(document.getElementById('tn1-num').value) === {pair[0]!r}"
                f" && Number(document.getElementById('tn2-num').value) === {pair[1]!r}")
    session, session_trace = finish(user)
    pg.click("#run-tn")
    t2 = user.wait(lambda: (t := trial(user))["id"] != session["id"] and t,
                   what="the trial from the sliders")
    assert t2["setup"]["session"] is None and t2["setup"]["tn0"] == pair
    again, again_trace = finish(user)
    assert again["result"]["steps"] == session["result"]["steps"]
    assert again_trace["pose"] == session_trace["pose"]
    assert again_trace["gamma"] == session_trace["gamma"]
    user.assert_clean(user.refusals)


def _no_sideways_scroll(pg):
    return pg.evaluate("document.documentElement.scrollWidth <= "
                       "document.documentElement.clientWidth")


def test_any_window_no_sideways_scroll_no_panel_over_the_maze_and_to_the_end(user):
    pg = user.page
    for width, height in ((1280, 760), (900, 760)):
        pg.set_viewport_size({"width": width, "height": height})
        user.wait(lambda: _no_sideways_scroll(pg), what=f"no sideways scroll at {width} px")
        # wide enough for viser's desktop layout, whose control panel is docked off the maze
        # as a narrow rail at the scene's right edge (its narrow layout lays it over the maze)
        box = pg.locator("#scene").bounding_box()
        assert box["width"] > 576
        rail = pg.frame_locator("#scene").get_by_text("Control panel")
        user.wait(lambda: rail.count(), what="viser's panel rail")
        r = rail.first.bounding_box()
        assert r["width"] < 60 and r["x"] > box["x"] + box["width"] - 80, (r, box)
    pg.set_viewport_size({"width": 1400, "height": 1100})
    # a clamped BN cell whose robot gets nowhere: to the end at once, the scene says how
    bn = drawn_map(user, "bn")["map"]
    r, c = next((r, c) for r in range(21) for c in range(21) if bn["outcome"][r][c] == "-")
    api_post(user, "/api/controls", {"speed": 1})
    px, py, _ = hover_cell(pg, "bn", bn["x"][c], bn["y"][r])
    pg.mouse.click(px, py)
    t = user.wait(lambda: (t := trial(user))["setup"]["origin"] == "bn-map"
                  and t["setup"]["bn_clamp"] == [bn["x"][c], bn["y"][r]] and t,
                  what="the still trial")
    wait_js(pg, f"document.getElementById('scene-readout').textContent"
                f".startsWith('trial {t['id']}: step')")
    pg.click("#finish")
    done = user.wait(lambda: (t := trial(user))["status"] == "done" and t, what="to the end")
    assert done["result"]["outcome_name"] == "timeout" and done["result"]["steps"] == 2000
    # (it dithers at the first junction: its exits are named, L R L R ...)
    readout = "document.getElementById('scene-readout').textContent"
    wait_js(pg, f"{readout}.startsWith('trial {t['id']}: timeout')"
                f" && {readout}.endsWith(', step 2000')")
    assert pg.is_disabled("#finish")
    user.assert_clean(user.refusals)


def test_the_api_docs_render_offline(browser, server):
    docs = WatchedPage(browser, server.url)
    try:
        docs.page.goto(server.url + "/docs")
        wait_js(docs.page, "document.querySelectorAll('.swagger-ui .opblock').length > 20")
        assert "/api/trial" in docs.page.text_content(".swagger-ui")
        docs.assert_clean()  # and no request went to another host
        assert all(u.startswith((server.url, "data:", "blob:")) for u in docs.requests), \
            docs.requests
    finally:
        docs.close()


def test_words_speeds_and_the_readme_screenshots(user, screenshot_dir):
    """The words the page says, then docs/lab.png, docs/lab-scene.png and docs/lab-evolve.png
    from this lab on the shipped genomes (into docs/ with CTRNN_LAB_SCREENSHOTS=docs)."""
    pg = user.page
    s = user.state()
    dt = s["genome"]["dt_ms"]
    assert pg.text_content("#speed-note") == (f"1x = real time: one {dt:g} ms control step per "
                                              f"{dt:g} ms (this genome's dt_ms)")
    body = pg.text_content("body")
    assert not re.search(r"\b1 goals\b", body) and "refused: refused" not in body
    assert "upper lower cut" not in body
    # the evolution panel, with a short run evolved from the page
    pg.fill("#evo-generations", "3")
    pg.fill("#evo-seed", "2")
    pg.click("#evo-start")
    wait_js(pg, "document.getElementById('evo-status').textContent.includes('done')")
    # the tour: the champion's last session played to its end, the maps and its trace
    api_post(user, "/api/controls", {"speed": 8})
    before = trial(user)["id"]
    pg.select_option("#session", str(s["genome"]["sessions"][-1]["session"]))
    # the session's own trial (a new one), played to its end: not the one before it
    user.wait(lambda: (t := trial(user))["id"] != before and t["status"] == "done",
              what="the session's replay to finish")
    user.page.wait_for_timeout(1000)  # the trace panel catches up
    frame = pg.frame_locator("#scene")
    frame.locator("body").evaluate(
        "b => { const s = document.createElement('style');"
        " s.textContent = '.mantine-Notifications-root { display: none !important; }';"
        " b.appendChild(s); }")
    pg.evaluate("window.scrollTo(0, 0)")
    user.page.wait_for_timeout(500)
    pg.screenshot(path=str(screenshot_dir / "lab.png"), full_page=True)
    pg.locator("#scene").screenshot(path=str(screenshot_dir / "lab-scene.png"))
    a = pg.locator("#evolve-panel").bounding_box()
    b = pg.locator("#library-panel").bounding_box()
    scroll_y = pg.evaluate("window.scrollY")
    top = min(a["y"], b["y"]) + scroll_y
    bottom = max(a["y"] + a["height"], b["y"] + b["height"]) + scroll_y
    pg.screenshot(path=str(screenshot_dir / "lab-evolve.png"), full_page=True,
                  clip={"x": a["x"], "y": top, "width": b["x"] + b["width"] - a["x"],
                        "height": bottom - top})
    for name in ("lab.png", "lab-scene.png", "lab-evolve.png"):
        assert (screenshot_dir / name).stat().st_size > 20_000
    # what they show is the shipped state: the shipped genomes, no temporary folder (the
    # clone's own path is allowed: CI may clone under /tmp)
    shown = pg.text_content("body").replace(str(ROOT), "<repository>")
    assert "<repository>" in shown  # the shipped folder is named, and it is the clone's
    assert "/tmp" not in shown and "pytest" not in shown, re.findall(r"/tmp\S*", shown)
    names = json.loads(pg.evaluate(
        "JSON.stringify([...document.querySelectorAll('#lib-table tbody tr')]"
        ".map((r) => r.dataset.name))"))
    assert set(names) == {p.stem for p in GENOMES.glob("*.json")}
    # each champion's goals out of its own maze's (the 16-goal maze for three-level)
    for name, goals in (("bottleneck-best", 8), ("three-level-best", 16)):
        mean = load_genome(GENOMES / f"{name}.json").result["goals_reevaluated_mean"]
        cell = pg.locator(f"#lib-table tr[data-name='{name}'] td").nth(3)
        assert cell.text_content() == f"{mean} of {goals}", cell.text_content()
        assert "mean of 10" in cell.get_attribute("title")
    user.assert_clean(user.refusals)
