"""Shareable state in a real headless Chromium: the lab's trial -> the page's URL -> a fresh
browser (a new profile) opening that URL -> the same trial, step for step.

The first page sets the trial up through its own controls (noise toggles, session menu, TN
sliders, the level cut made while the trial runs); the lab is then moved elsewhere, and the
fresh page must bring the trial back: the same setup, the same cuts at the same steps, and the
same outcome and per-step record (pose and neuron states).
"""

import shutil
from urllib.parse import parse_qs, urlsplit

import httpx
import pytest

from lab_browser import WatchedPage
from lab_server import ROOT, make_genomes, serving
from lab_wait import wait_js, wait_until

pytestmark = pytest.mark.browser
SHIPPED = ROOT / "genomes" / "bottleneck-best.json"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    genome_dir = make_genomes(tmp_path_factory.mktemp("url-genomes"))
    genome = "rand-b"
    if SHIPPED.exists():  # a genome that drives far: its trials are long and reach goals
        shutil.copy(SHIPPED, genome_dir / SHIPPED.name)
        genome = SHIPPED.stem
    with serving(genome_dir, tmp_path_factory, genome=genome) as lab:
        lab.genome = genome
        yield lab


def finish(page):
    """Run the current trial to its end as fast as possible; its status and trace."""
    page.api.post("/api/controls", json={"speed": "max"})
    if page.api.get("/api/trial").json()["status"] == "paused":
        page.api.post("/api/play")
    t = wait_until(lambda: (t := page.api.get("/api/trial").json())["status"] == "done" and t,
                   what="the trial's end")
    page.api.post("/api/controls", json={"speed": 1})
    return t, page.api.get("/api/trace").json()


def move_the_lab_elsewhere(server):
    with httpx.Client(base_url=server.url, timeout=10) as api:
        api.post("/api/controls", json={"sensor_noise": False, "motor_noise": False, "seed": 0})
        assert api.post("/api/genome", json={"name": "rand-f"}).status_code == 200


def open_fresh_and_compare(browser, server, url, setup, trial, trace):
    fresh = WatchedPage(browser, server.url)
    try:
        assert fresh.state()["genome"]["name"] == "rand-f"  # the lab is elsewhere now
        fresh.goto(url)
        fresh.wait(lambda: (t := fresh.api.get("/api/trial").json())["setup"]["origin"]
                       == "url" and t, what="the shared trial")
        assert fresh.state()["genome"]["name"] == server.genome
        again, again_trace = finish(fresh)
        mine = {k: v for k, v in again["setup"].items() if k not in ("origin", "schedule")}
        theirs = {k: v for k, v in setup.items() if k not in ("origin", "schedule")}
        assert mine == theirs
        assert again["replay_schedule"] == trial["replay_schedule"]
        for k in ("outcome_name", "goal", "sequence", "steps", "p_first"):
            assert again["result"][k] == trial["result"][k], k
        assert again_trace["pose"] == trace["pose"]
        assert again_trace["gamma"] == trace["gamma"]
        # and the fresh page's own URL says the same
        query = "?" + urlsplit(url).query
        wait_js(fresh.page, f"location.search === {query!r}")
        fresh.assert_clean()
    finally:
        fresh.close()


def test_session_noise_seed_and_a_live_cut_round_trip(browser, server):
    first = WatchedPage(browser, server.url).goto()
    try:
        pg = first.page
        first.api.post("/api/genome", json={"name": server.genome})
        first.api.post("/api/controls", json={"seed": 41, "speed": 1})
        pg.check("#sensor-noise")
        pg.check("#motor-noise")
        first.wait(lambda: first.state()["controls"]["motor_noise"], what="noise on")
        pg.select_option("#session", "3")
        first.wait(lambda: first.api.get("/api/trial").json()["step"] >= 25, what="step 25")
        pg.check("#cut-lower")  # cut while the trial runs
        t = first.wait(lambda: (t := first.api.get("/api/trial").json())["live_events"] and t,
                       what="the live cut")
        cut_step = t["live_events"][0]["step"]
        wait_js(pg, "location.search.includes('events=')")
        url = pg.url
        q = parse_qs(urlsplit(url).query)
        assert q["genome"] == [server.genome] and q["session"] == ["3"]
        assert q["noise"] == ["sensor,motor"] and q["seed"] == ["41"]
        assert q["events"] == [f"{cut_step}:cut:lower"]
        trial, trace = finish(first)
        setup = trial["setup"]
        assert (setup["session"], setup["sensor_noise"], setup["motor_noise"], setup["seed"]) \
            == (3, True, True, 41)
        first.assert_clean()
    finally:
        first.close()
    move_the_lab_elsewhere(server)
    open_fresh_and_compare(browser, server, url, setup, trial, trace)


def test_tn_pair_bn_clamp_and_upper_cut_round_trip(browser, server):
    first = WatchedPage(browser, server.url).goto()
    try:
        pg = first.page
        first.api.post("/api/controls", json={"sensor_noise": False, "motor_noise": False})
        first.api.post("/api/genome", json={"name": server.genome})
        # a BN-map style trial (clamped, upper level cut, ends at P1 / P2) ...
        first.api.post("/api/trial", json={"tn0": [2.3, -7.1], "bn_clamp": [-3.3, 4.2],
                                           "cut_upper": True, "cut_lower": False,
                                           "stop_at_checkpoint": True,
                                           "play": False, "origin": "bn-map"})
        wait_js(pg, "location.search.includes('clamp=-3.3,4.2')")
        q = parse_qs(urlsplit(pg.url).query)
        assert q["tn"] == ["2.3,-7.1"] and q["cut"] == ["upper"] and q["stop"] == ["checkpoint"]
        assert q["noise"] == ["off"]
        # ... whose clamp and cut are its own: set them as the lab's levels (the controls) ...
        first.api.post("/api/lesion", json={"cut_upper": True})
        first.api.post("/api/clamp", json={"bn": [-3.3, 4.2]})
        # ... then a trial from the TN sliders, with a clamp changed while it runs
        pg.fill("#tn1", "1.7")
        pg.dispatch_event("#tn1", "change")
        first.wait(lambda: first.state()["controls"]["tn0"][0] == 1.7, what="the TN slider")
        pg.click("#run-tn")
        first.wait(lambda: first.api.get("/api/trial").json()["step"] >= 10, what="step 10")
        first.api.post("/api/pause")
        pg.fill("#bn1", "0.5")
        pg.dispatch_event("#bn1", "change")  # the clamp holds: its new value from this step
        t = first.wait(lambda: (t := first.api.get("/api/trial").json())["live_events"] and t,
                       what="the clamp change")
        step = t["live_events"][0]["step"]
        wait_js(pg, f"location.search.includes('events={step}:clamp:0.5,4.2')")
        url = pg.url
        trial, trace = finish(first)
        setup = trial["setup"]
        assert setup["tn0"] == [1.7, -7.1] and setup["bn_clamp"] == [-3.3, 4.2]
        assert setup["session"] is None and setup["cut_upper"] and not setup["cut_lower"]
        first.assert_clean()
    finally:
        first.close()
    move_the_lab_elsewhere(server)
    open_fresh_and_compare(browser, server, url, setup, trial, trace)


def test_a_bad_link_says_why_and_leaves_the_lab_alone(browser, server):
    page = WatchedPage(browser, server.url)
    try:
        before = page.state()
        page.goto(server.url + "/?genome=no-such-genome&session=2&noise=off&seed=1")
        wait_js(page.page, "document.getElementById('message').textContent"
                           ".includes('cannot be opened')")
        assert "no genome named 'no-such-genome'" in page.page.text_content("#message")
        after = page.state()
        assert after["genome"]["name"] == before["genome"]["name"]
        assert after["trial"]["id"] == before["trial"]["id"]
        page.goto(server.url + "/?genome=rand-b&tn=1,nope")
        wait_js(page.page, "document.getElementById('message').textContent"
                           ".includes('tn must be two numbers')")
        assert page.state()["trial"]["id"] == before["trial"]["id"]
        # a window or grid the page's own controls could not ask for starts no map
        jobs = len(page.api.get("/api/jobs").json()["jobs"])
        for query, why in (("tnwin=-10,10,-10,9.99&tngrid=1001", "a whole number 2-201"),
                           ("tnwin=20,30,20,30", "within [-10, 10]"),
                           ("tnwin=0,1e308,-1e308,1&tngrid=5", "within [-10, 10]"),
                           # with a trial, whose start must not clear the window's message
                           (f"genome={server.genome}&session=2&tnwin=0,50,0,5",
                            "within [-10, 10]")):
            page.goto(server.url + "/?" + query)
            wait_js(page.page, "document.getElementById('message').textContent"
                               f".includes({why!r})")
            page.page.wait_for_timeout(1000)
            assert "TN map window cannot be shown" in page.page.text_content("#message")
        assert len(page.api.get("/api/jobs").json()["jobs"]) == jobs
        assert page.state()["trial"]["setup"]["session"] == 2  # the link's trial did start
        page.assert_clean(expected_refusals=1)
    finally:
        page.close()
