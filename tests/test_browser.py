"""The lab page in a real headless Chromium (Debian's, never a downloaded one).

``ctrnn-lab serve`` runs as a subprocess on free ports. The page must load with no console
error and no request leaving 127.0.0.1; the viser scene must connect; clicking the maps must
replay trials in the server (checked through the API, the lab's own record). No test here
bounds a time: the speed figures (click-to-first-frame latency, scene frames per second at 1x,
measured from the browser's side: the viser websocket frames Chromium receives) are
``ctrnn-lab bench --lab`` (app/bench/bench_lab.py; tests/test_bench.py runs it). The README's
screenshots are taken by tests/test_lab_tour.py, from a lab on the shipped genomes only.
"""

import shutil
import time
import uuid
from urllib.parse import urlsplit

import httpx
import pytest

from app.bench.bench_lab import SETTLED_JS  # the page answers timers on time
from lab_browser import hover_cell
from lab_server import ROOT, make_genomes, serving
from lab_wait import wait_js, wait_until

pytestmark = pytest.mark.browser

SHIPPED = ROOT / "genomes" / "bottleneck-best.json"



@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    d = make_genomes(tmp_path_factory.mktemp("browser-genomes"))
    if SHIPPED.exists():  # the shipped champion shows the paper's behaviour best
        shutil.copy(SHIPPED, d / SHIPPED.name)
    return d


@pytest.fixture(scope="module")
def server(genome_dir, tmp_path_factory):
    genome = "bottleneck-best" if (genome_dir / "bottleneck-best.json").exists() else "rand-b"
    with serving(genome_dir, tmp_path_factory, genome=genome) as lab:
        lab.genome = genome
        yield lab


class Page:
    """A page of the lab with its console, errors, requests and viser websocket frames."""

    def __init__(self, browser, server):
        self.server = server
        self.api = httpx.Client(base_url=server.url, timeout=10)
        self.api.post("/api/genome", json={"name": server.genome})  # a fresh paused trial
        self.api.post("/api/controls", json={"speed": 1, "sensor_noise": False,
                                             "motor_noise": False})
        self.page = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.console, self.errors, self.requests, self.ws_frames = [], [], [], []
        self.page.on("console", lambda m: self.console.append((m.type, m.text)))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("websocket", self._websocket)

    def _websocket(self, ws):
        if f":{self.server.viser_port}" in ws.url:
            ws.on("framereceived", lambda _payload: self.ws_frames.append(time.perf_counter()))

    def open(self):
        self.page.goto(self.server.url + "/")
        self.wait(lambda: "viewer" in self.page.text_content("#scene-status"),
                  what="the 3-D scene to connect")
        self.wait_settled()
        return self

    def wait_settled(self) -> None:
        """Wait until the page answers timers on time: without a GPU, Chromium renders the
        scene in software and its first frames (shader compiles) hold the page for seconds;
        a hover or a measurement then would meet the software renderer, not the lab."""
        self.wait(lambda: self.page.evaluate(SETTLED_JS) < 150, what="the page to settle")

    def state(self):
        return self.api.get("/api/state").json()

    def trial(self):
        return self.api.get("/api/trial").json()

    def pump(self, seconds: float) -> None:
        """Let time pass while Playwright delivers events (a plain sleep would hold them back
        and stamp them all late)."""
        self.page.wait_for_timeout(1000 * seconds)

    def wait(self, predicate, what="condition"):
        """``lab_wait.wait_until``, pumping the page's events meanwhile."""
        return wait_until(predicate, what=what, every=0.005, sleep=self.pump,
                          detail=lambda: f"page errors {self.errors[-5:]}, "
                                         f"console {self.console[-5:]}")

    def compute_map(self, kind, grid):
        """The page's map of ``grid`` x ``grid`` (the whole window): computed, or shown again
        where the server keeps it (maps are kept per genome), and drawn."""
        self.page.fill(f"#{kind}-grid", str(grid))
        self.page.click(f"#{kind}-compute")
        m = self.wait(lambda: (m := self.state()["maps"].get(kind)) and m["grid"] == grid
                      and m["window"] == [-10, 10, -10, 10] and m, what=f"the {kind} map")
        wait_js(self.page, f"(() => {{ const g = document.getElementById('{kind}-map');"
                           f" return g.dataset.job === '{m['job']}' && g.data"
                           " && g.data[0].type === 'heatmap'; })()")
        return self.api.get(f"/api/maps/{kind}").json()["map"]

    def hover_cell(self, kind, x, y):
        """Move the mouse onto a map cell until plotly hovers it; plotly reports a click on the
        point it last hovered, so a click is preceded by a hover, as a hand does."""
        return hover_cell(self.page, kind, x, y)

    def click_cell(self, kind, x, y):
        self.page.mouse.click(*self.hover_cell(kind, x, y))

    def close(self):
        self.page.close()
        self.api.close()

    def assert_clean(self):
        assert not self.errors, self.errors
        errors = [text for kind, text in self.console if kind == "error"]
        assert not errors, errors
        hosts = {urlsplit(u).hostname for u in self.requests
                 if not u.startswith(("data:", "blob:"))}
        assert hosts == {"127.0.0.1"}, hosts


@pytest.fixture
def lab(browser, server):
    p = Page(browser, server)
    yield p
    p.close()


def _finished(page):
    t = page.trial()
    return t if t["status"] == "done" else None


def test_page_loads_clean_and_the_scene_connects(lab):
    lab.open()
    assert lab.state()["scene"]["clients"] >= 1
    frame = lab.page.frame_locator("#scene")
    lab.wait(lambda: frame.locator("canvas").count() > 0, what="the scene's canvas")
    # the library and the genome panel fill from their own fetches, beside the scene's
    lab.wait(lambda: lab.page.locator("#genome option").count() >= 3, what="the genome list")
    wait_js(lab.page, "document.getElementById('genome-info').textContent.includes('network')")
    # every range of the page is the server's (/api/state's limits, the engine's tables)
    limits = lab.state()["limits"]
    got = lab.page.evaluate("""() => Object.fromEntries(
        ["tn1", "tn2", "bn1", "bn2", "tn-grid", "bn-grid", "evo-generations"].map(
            (id) => [id, [Number(document.getElementById(id).min),
                          Number(document.getElementById(id).max)]]))""")
    assert got == {"tn1": limits["tn0"], "tn2": limits["tn0"], "bn1": limits["bn_clamp"],
                   "bn2": limits["bn_clamp"], "tn-grid": limits["page_grid"],
                   "bn-grid": limits["page_grid"], "evo-generations": limits["generations"]}
    speeds = lab.page.eval_on_selector_all("#speed option", "os => os.map((o) => o.value)")
    assert speeds == [f"{v:g}" for v in limits["speeds"]] + ["max"]
    lab.pump(0.5)
    lab.assert_clean()


def _click_and_time(lab, x, y):
    """Click TN map point (x, y); seconds from the click to the first scene frame the browser
    receives, and the new trial."""
    lab.api.post("/api/pause")
    before = lab.trial()["id"]
    lab.pump(0.3)  # paused: no scene frames now
    px, py = lab.hover_cell("tn", x, y)
    lab.ws_frames.clear()
    t_click = time.perf_counter()
    lab.page.mouse.click(px, py)
    t = lab.wait(lambda: (t := lab.trial())["id"] != before and t, what="a new trial")
    lab.wait(lambda: lab.ws_frames, what="a scene frame")
    return lab.ws_frames[0] - t_click, t_click, t


def _cells_that_drive_furthest(m):
    """Map cells, those that reach a goal first, then by how long their trial lasts."""
    return sorted(((r, c) for r in range(m["grid"]) for c in range(m["grid"])),
                  key=lambda rc: (m["outcome"][rc[0]][rc[1]] > 0, m["steps"][rc[0]][rc[1]]),
                  reverse=True)


def test_a_tn_map_click_drives_the_robot_and_fills_the_trace(lab):
    lab.open()
    m = lab.compute_map("tn", 11)
    r, c = _cells_that_drive_furthest(m)[0]
    x, y = m["x"][c], m["y"][r]
    _, _, t = _click_and_time(lab, x, y)
    assert t["setup"]["origin"] == "tn-map"
    assert t["setup"]["tn0"] == pytest.approx([x, y])
    # the robot moves: its pose, read back from the server, changes while it plays, and the
    # scene receives frames of it
    p0 = lab.trial()["pose"]
    frames = len(lab.ws_frames)
    t1 = lab.wait(lambda: (t1 := lab.trial())["pose"] != p0 and t1["step"] > 0 and t1,
                  what="the robot to move")
    lab.wait(lambda: len(lab.ws_frames) > frames, what="more scene frames")
    # the activity panel fills with the trace as it happens
    wait_js(lab.page, "document.getElementById('activity').data[0].x.length > 0")
    n = lab.page.evaluate("document.getElementById('activity').data[0].x.length")
    lab.wait(lambda: lab.page.evaluate("document.getElementById('activity').data[0].x.length")
             > n, what="the trace to grow")
    assert lab.trial()["id"] == t1["id"]
    assert t1["status"] == "playing"  # the cell that drives furthest: it runs on for long
    lab.assert_clean()


def test_quick_clicks_on_the_tn_map_replay_every_cell(lab):
    """Cells clicked within plotly's double-click delay (500 ms) are one replay each, not a
    double click (whose relayout swallowed the click after it; CI caught it)."""
    lab.open()
    m = lab.compute_map("tn", 11)
    lab.api.post("/api/pause")
    before = lab.trial()["id"]
    # the map has no double-click window at all, so no pace of clicking (a fast hand, a slow
    # machine) can make two clicks one
    ctx = lab.page.evaluate("(() => { const c = document.getElementById('tn-map')._context;"
                            " return [c.doubleClick, c.doubleClickDelay]; })()")
    assert ctx == [False, 0]
    cells = [(m["x"][c], m["y"][r]) for r, c in ((3, 2), (8, 7), (1, 4), (6, 9), (9, 1))]
    for x, y in cells:  # one after the other, as quickly as the browser takes them
        lab.click_cell("tn", x, y)
    (x, y) = cells[-1]
    n = len(cells)
    t = lab.wait(lambda: (t := lab.trial())["id"] >= before + n and t, what=f"{n} new trials")
    assert t["id"] == before + n and t["setup"]["tn0"] == pytest.approx([x, y])
    lab.assert_clean()


def _cursor(lab, kind):
    got = lab.page.get_attribute(f"#{kind}-map", "data-cursor")
    return tuple(int(v) for v in got.split(",")) if got else None


def test_the_keyboard_reaches_every_tn_map_cell_and_replays_it(lab):
    """Tab reaches the TN map; the arrow keys move a cell cursor (up: the next TN2 row, Shift:
    ten cells, never past the edge), the readout says what the cell holds, and Enter replays
    exactly that cell's trial, as a click does."""
    lab.open()
    m = lab.compute_map("tn", 11)
    lab.api.post("/api/pause")
    before = lab.trial()["id"]
    lab.page.focus("#tn-compute")
    lab.page.keyboard.press("Tab")  # the zoom-out button is hidden: next is the map
    assert lab.page.evaluate("document.activeElement.id") == "tn-map"
    wait_js(lab.page, "document.getElementById('tn-map').dataset.cursor === '5,5'")

    def readout(r, c):
        o = m["outcome"][r][c]
        name = f"goal {o}" if o > 0 else ("timeout" if o == 0 else "collision")
        return (f"TN1 {m['x'][c]:.2f}, TN2 {m['y'][r]:.2f}: {name} {m['sequence'][r][c]}"
                .rstrip() + "; Enter replays it")

    assert lab.page.text_content("#tn-cursor") == readout(5, 5)
    for key in ("ArrowRight", "ArrowRight", "ArrowUp"):
        lab.page.keyboard.press(key)
    assert _cursor(lab, "tn") == (6, 7)
    assert lab.page.text_content("#tn-cursor") == readout(6, 7)
    shapes = lab.page.evaluate("document.getElementById('tn-map').layout.shapes"
                               ".filter((s) => s.name === 'keyboard cell').length")
    assert shapes == 1
    lab.page.keyboard.press("Enter")
    t = lab.wait(lambda: (t := lab.trial())["id"] > before and t, what="the keyboard's trial")
    assert t["setup"]["origin"] == "tn-map"
    assert t["setup"]["tn0"] == [m["x"][7], m["y"][6]]  # the cell's very values
    assert t["setup"]["sensor_noise"] is False and t["setup"]["motor_noise"] is False
    wait_js(lab.page, f"(() => {{ const c = document.getElementById('tn-map').dataset.clicked"
                      f".split(',').map(Number); return c[0] === {m['x'][7]!r}"
                      f" && c[1] === {m['y'][6]!r}; }})()")
    # Shift moves ten cells and stops at the edge; the page does not scroll under the map
    scroll = lab.page.evaluate("window.scrollY")
    lab.page.keyboard.press("Shift+ArrowLeft")
    lab.page.keyboard.press("Shift+ArrowDown")
    lab.page.keyboard.press("ArrowDown")
    assert _cursor(lab, "tn") == (0, 0)
    lab.page.keyboard.press("Shift+ArrowUp")
    lab.page.keyboard.press("Shift+ArrowRight")
    lab.page.keyboard.press("ArrowRight")
    assert _cursor(lab, "tn") == (10, 10)
    assert lab.page.evaluate("window.scrollY") == scroll
    assert lab.trial()["id"] == t["id"]  # moving the cursor replays nothing
    # leaving the map takes the cursor and its readout away; the clicked cell stays marked
    lab.page.keyboard.press("Tab")
    wait_js(lab.page, "document.getElementById('tn-cursor').textContent === ''")
    names = lab.page.evaluate("document.getElementById('tn-map').layout.shapes"
                              ".map((s) => s.name).filter(Boolean)")
    assert "keyboard cell" not in names and "clicked cell" in names
    lab.assert_clean()


def test_a_mouse_click_on_a_map_shows_no_keyboard_cursor(lab):
    """A click focuses the map too; its user sees the clicked cell (the last one clicked
    only: the outlines of cells clicked before piled up), not a keyboard cursor, and the
    arrow keys then go on from the cell clicked."""
    lab.open()
    m = lab.compute_map("tn", 11)
    lab.api.post("/api/pause")
    before = lab.trial()["id"]
    lab.click_cell("tn", m["x"][8], m["y"][1])
    lab.click_cell("tn", m["x"][2], m["y"][3])
    lab.wait(lambda: lab.trial()["id"] >= before + 2, what="the clicked trials")
    wait_js(lab.page, "document.getElementById('tn-map').dataset.cursor === '3,2'")
    assert lab.page.evaluate("document.activeElement.id") == "tn-map"
    assert lab.page.text_content("#tn-cursor") == ""
    marked = lab.page.evaluate("document.getElementById('tn-map').layout.shapes"
                               ".filter((s) => s.name).map((s) => [s.name, s.x0 + s.x1])")
    assert marked == [["clicked cell", pytest.approx(2 * m["x"][2])]]
    lab.page.keyboard.press("ArrowRight")
    assert _cursor(lab, "tn") == (3, 3)
    assert lab.page.text_content("#tn-cursor").startswith(f"TN1 {m['x'][3]:.2f}, ")
    lab.assert_clean()


def test_the_keyboard_runs_a_bn_map_cell(lab):
    lab.open()
    if lab.state()["lesion_unavailable"]:
        pytest.fail("the browser tests need a bottleneck genome")
    m = lab.compute_map("bn", 9)
    lab.api.post("/api/pause")
    before = lab.trial()["id"]
    lab.page.focus("#bn-map")
    lab.page.keyboard.press("ArrowLeft")  # from the middle cell
    assert _cursor(lab, "bn") == (4, 3)
    assert lab.page.text_content("#bn-cursor").startswith(
        f"BN1 {m['x'][3]:.2f}, BN2 {m['y'][4]:.2f}: ")
    lab.page.keyboard.press(" ")
    t = lab.wait(lambda: (t := lab.trial())["id"] > before and t, what="the keyboard's run")
    assert t["setup"]["origin"] == "bn-map" and t["setup"]["session"] == 1
    assert t["setup"]["bn_clamp"] == [m["x"][3], m["y"][4]] and t["setup"]["cut_upper"]
    lab.assert_clean()


def test_arrow_keys_on_a_menu_choose_and_enter_acts(lab):
    """The arrow keys of a closed menu change its value at each press; on the session menu
    each press started a trial, on the genome menu each loaded a genome. They choose now:
    Enter acts on the choice, Escape goes back to the value the menu had."""
    lab.open()
    lab.api.post("/api/pause")
    before = lab.trial()["id"]
    genome = lab.state()["genome"]["name"]
    lab.page.focus("#session")
    start = lab.page.input_value("#session")
    for _ in range(3):
        lab.page.keyboard.press("ArrowDown")
    chosen = lab.page.input_value("#session")
    assert chosen != start
    lab.pump(1.0)  # state polls come and go: the choice stays and nothing has started
    assert lab.trial()["id"] == before and lab.page.input_value("#session") == chosen
    lab.page.keyboard.press("Enter")
    t = lab.wait(lambda: (t := lab.trial())["id"] > before and t, what="the chosen session")
    assert t["setup"]["session"] == int(chosen)
    lab.pump(0.5)
    assert lab.trial()["id"] == t["id"]  # one trial for the three presses and the Enter
    # the genome menu: browsing loads nothing, Escape puts the menu back
    lab.page.focus("#genome")
    lab.page.keyboard.press("ArrowDown")
    lab.page.keyboard.press("ArrowDown")
    assert lab.page.input_value("#genome") != genome
    lab.pump(1.0)
    assert lab.state()["genome"]["name"] == genome
    lab.page.keyboard.press("Escape")
    assert lab.page.input_value("#genome") == genome
    lab.page.focus("#reset")  # leaving the menu after Escape loads nothing either
    lab.pump(0.5)
    assert lab.state()["genome"]["name"] == genome
    # a pick with the mouse acts at once, the session chosen before with the keys included
    # (the menu once remembered that choice and took the same pick again for no change)
    lab.api.post("/api/trial", json={"tn0": [0.5, 0.5]})
    lab.wait(lambda: lab.page.input_value("#session") == "", what="the menu at (sliders)")
    before = lab.trial()["id"]
    lab.page.select_option("#session", chosen)
    t = lab.wait(lambda: (t := lab.trial())["id"] > before and t, what="the session picked")
    assert t["setup"]["session"] == int(chosen)
    lab.assert_clean()


def test_a_job_cancel_button_keeps_the_keyboard_focus_while_the_job_runs(lab):
    """The job list was rebuilt at each progress step, which took the focus off the cancel
    button to the top of the page; rows are updated in place now, and when the button goes
    (the job cancelled) the focus stays in the jobs panel."""
    lab.open()
    r = lab.api.post("/api/maps/tn", json={"grid": 201, "window": [-9.9, 9.9, -9.9, 9.9]})
    job = r.json()["id"]
    sel = f"#jobs li[data-job='{job}'] .job-cancel"
    lab.wait(lambda: lab.page.locator(sel).count(), what="the job's cancel button")
    lab.page.focus(sel)
    shown = lab.page.evaluate("document.getElementById('jobs').dataset.shown")
    lab.wait(lambda: lab.page.evaluate("document.getElementById('jobs').dataset.shown")
             != shown, what="the job list to change (progress)")
    lab.pump(1.0)
    assert lab.page.evaluate("document.activeElement.closest('li') &&"
                             " document.activeElement.closest('li').dataset.job") == str(job)
    assert lab.page.get_attribute(sel, "aria-label").startswith(f"cancel job {job}, TN map")
    lab.page.keyboard.press("Enter")
    lab.wait(lambda: lab.api.get(f"/api/jobs/{job}").json()["status"] == "cancelled",
             what="the job cancelled")
    lab.wait(lambda: not lab.page.locator(sel).count(), what="the button to go")
    lab.pump(0.6)
    where = lab.page.evaluate("document.activeElement.closest('.panel') &&"
                              " document.activeElement.closest('.panel').id")
    assert where == "jobs-panel"
    lab.assert_clean()


def test_a_screen_reader_hears_a_trial_start_and_end_not_every_step(lab):
    """The scene's readout was a live region rewritten at every poll (16 announcements in 5
    s of play); one status says a trial's start and its end now."""
    lab.open()
    lab.api.post("/api/controls", json={"speed": 4})
    assert lab.page.get_attribute("#scene-readout", "aria-live") is None
    lab.page.evaluate("""() => { window.__spoken = {};
        for (const el of document.querySelectorAll('[aria-live], [role=status]')) {
          const key = el.id || el.className;
          new MutationObserver(() => { window.__spoken[key] = (window.__spoken[key] || 0) + 1; })
            .observe(el, {childList: true, characterData: true, subtree: true}); } }""")
    lab.api.post("/api/trial", json={"session": 1, "play": True})
    lab.wait(lambda: lab.trial()["step"] > 50, what="the trial to play on")
    lab.pump(2.0)
    spoken = lab.page.evaluate("window.__spoken")
    assert spoken.get("trial-status", 0) <= 2, spoken  # (a new trial; playing)
    assert all(n <= 3 for n in spoken.values()), spoken
    t = lab.trial()
    assert lab.page.text_content("#trial-status") == f"trial {t['id']}: playing"
    lab.api.post("/api/trial/finish")
    lab.wait(lambda: lab.page.text_content("#trial-status").startswith(
        f"trial {t['id']}: ") and "step" in lab.page.text_content("#trial-status"),
        what="the trial's end said")
    lab.api.post("/api/controls", json={"speed": 1})
    lab.assert_clean()


def test_no_plot_offers_to_upload_its_data_to_plotlys_cloud(lab):
    """plotly.js 4 puts a "Share chart" button in every mode bar by default; it sends the
    figure's data to cloud.plotly.com."""
    lab.open()
    lab.compute_map("tn", 5)
    for plot in ("tn-map", "activity"):
        wait_js(lab.page, f"document.getElementById('{plot}')._context !== undefined")
        assert lab.page.evaluate(
            f"document.getElementById('{plot}')._context.showSendToCloud") is False
    assert lab.page.locator(".modebar-btn[data-title^='Share']").count() == 0
    lab.assert_clean()


def test_text_on_the_page_has_aa_contrast(lab):
    """Text of every kind the page writes, against what it stands on: WCAG AA, 4.5:1."""
    lab.open()
    ratios = lab.page.evaluate("""() => {
      const rgb = (c) => c.match(/[\\d.]+/g).slice(0, 3).map(Number);
      const lum = (c) => { const [r, g, b] = rgb(c).map((v) => { v /= 255;
          return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; });
        return 0.2126 * r + 0.7152 * g + 0.0722 * b; };
      const ratio = (a, b) => { const [x, y] = [lum(a), lum(b)].sort((p, q) => q - p);
        return (x + 0.05) / (y + 0.05); };
      const bg = (el) => { for (let e = el; e; e = e.parentElement) {
          const c = getComputedStyle(e).backgroundColor;
          if (c && !c.endsWith(', 0)') && c !== 'transparent') return c; }
        return 'rgb(255, 255, 255)'; };
      const out = {};
      const probe = (key, parent, make) => { const el = make(); parent.append(el);
        const cs = getComputedStyle(el); out[key] = ratio(cs.color, bg(el)); el.remove(); };
      const panel = document.getElementById('controls');
      const tag = (t, cls, attrs = {}) => () => { const e = document.createElement(t);
        e.className = cls; e.textContent = 'text';
        for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v); return e; };
      for (const cls of ['muted', 'field-error', 'message', 'message ok', 'readout-inline'])
        probe(cls, panel, tag('span', cls));
      for (const st of ['none', 'playing', 'goal', 'collision', 'timeout', 'checkpoint'])
        probe('outcome ' + st, document.querySelector('header'),
              tag('span', 'outcome', {'data-status': st}));
      const tbody = document.querySelector('#lib-table tbody');
      probe('unusable row', tbody, () => { const tr = document.createElement('tr');
        tr.className = 'unusable'; const td = document.createElement('td');
        td.textContent = 'unusable'; tr.append(td); return tr; });
      return out; }""")
    low = {k: round(v, 2) for k, v in ratios.items() if v < 4.5}
    assert not low, low
    lab.assert_clean()


def test_the_bn_map_is_no_tab_stop_for_a_network_without_levels(lab):
    lab.open()
    lab.api.post("/api/genome", json={"name": "rand-f"})
    lab.wait(lambda: lab.state()["genome"]["name"] == "rand-f", what="the full network")
    wait_js(lab.page, "document.getElementById('bn-map').tabIndex === -1"
                      " && document.getElementById('tn-map').tabIndex === 0")
    lab.assert_clean()


def test_new_noise_off_for_a_reason_the_keyboard_can_reach(lab):
    """*new noise* is off while the trial runs without noise. A disabled button is no tab
    stop and its reason was a tooltip; it stays a tab stop now, says it is unavailable and
    why, and a press gives the reason and starts nothing."""
    lab.open()
    lab.api.post("/api/controls", json={"sensor_noise": False, "motor_noise": False})
    lab.api.post("/api/trial", json={"session": 2, "play": False})
    lab.wait(lambda: lab.page.get_attribute("#new-noise", "aria-disabled") == "true",
             what="new noise off")
    before = lab.trial()["id"]
    lab.page.focus("#seed")
    lab.page.keyboard.press("Tab")
    assert lab.page.evaluate("document.activeElement.id") == "new-noise"
    why = lab.page.evaluate("""() => { const b = document.getElementById('new-noise');
        return document.getElementById(b.getAttribute('aria-describedby')).textContent; }""")
    assert why.startswith("this trial runs without noise")
    lab.page.keyboard.press("Enter")
    lab.wait(lambda: lab.page.text_content("#noise-error") == why, what="the reason said")
    lab.pump(0.5)
    assert lab.trial()["id"] == before
    lab.api.post("/api/controls", json={"sensor_noise": True, "motor_noise": True})
    lab.api.post("/api/trial", json={"session": 2, "play": False})
    lab.wait(lambda: lab.page.get_attribute("#new-noise", "aria-disabled") == "false",
             what="new noise on")
    seeded = lab.trial()
    lab.page.focus("#new-noise")
    lab.page.keyboard.press("Enter")
    t = lab.wait(lambda: (t := lab.trial())["id"] > seeded["id"] and t, what="new noise")
    assert t["setup"]["seed"] != seeded["setup"]["seed"]
    assert t["setup"]["session"] == 2
    lab.api.post("/api/controls", json={"sensor_noise": False, "motor_noise": False})
    lab.assert_clean()


def test_the_keyboard_steps_through_the_activity_trace(lab):
    """Pointing at the trace (a ghost in the scene, every neuron's value in plotly's hover
    label) needed a pointer. The trace is one tab stop now: the arrow keys move a step
    cursor that marks the same pose in the scene and reads out the same values."""
    lab.open()
    lab.api.post("/api/controls", json={"sensor_noise": False, "motor_noise": False})
    lab.api.post("/api/trial", json={"session": 1, "play": False})
    lab.api.post("/api/trial/finish")
    t = lab.wait(lambda: (t := lab.trial())["status"] == "done" and t, what="the trial's end")
    n = t["result"]["steps"]
    tr = lab.api.get("/api/trace").json()
    lab.wait(lambda: lab.page.evaluate(
        "(document.getElementById('activity').data || [{x: []}])[0].x.length") == n,
        what="the whole trace drawn")
    lab.page.focus("#activity")
    lab.page.keyboard.press("Home")
    lab.wait(lambda: lab.page.text_content("#trace-cursor").startswith(f"step 0 of {n}: the start"),
             what="step 0")
    for _ in range(3):
        lab.page.keyboard.press("ArrowRight")
    lab.page.keyboard.press("Shift+ArrowRight")  # ten more: step 13
    text = lab.wait(lambda: (x := lab.page.text_content("#trace-cursor")).startswith(
        f"step 13 of {n}: ") and x, what="step 13")
    tn1 = next(nr["index"] for nr in tr["neurons"] if nr["label"] == "TN1")
    m1 = next(nr for nr in tr["neurons"] if nr["role"] == "motor")
    assert f"TN1 {tr['act'][12][tn1]:.2f}" in text
    assert f"{m1['label']} {tr['act'][12][m1['index']]:.2f}" in text
    assert "; IR " + " ".join(f"{v:.2f}" for v in tr["inputs"][12]) in text
    # the scene marks that step's pose, as pointing at it does
    m = lab.wait(lambda: (m := lab.api.get("/api/scene").json()["marker"])
                 and m["label"].startswith("step 13") and m, what="the scene's mark")
    assert [m["pose"]["x_mm"], m["pose"]["y_mm"]] == tr["pose"][12][:2]
    lab.wait(lambda: lab.page.text_content("#trace-readout").startswith("step 13:"),
             what="the pose read out")
    line = lab.page.evaluate("""() => document.getElementById('activity').layout.shapes
        .filter((s) => s.name === 'keyboard step').map((s) => s.x0)""")
    assert line == [13]
    lab.page.keyboard.press("End")
    lab.wait(lambda: lab.page.text_content("#trace-cursor").startswith(f"step {n} of {n}: "),
             what="the last step")
    lab.page.keyboard.press("PageDown")
    lab.wait(lambda: lab.page.text_content("#trace-cursor").startswith(
        f"step {max(n - 100, 0)} of {n}: "), what="a hundred back")
    lab.assert_clean()


def test_cut_lower_level_mid_trial_reaches_the_running_trial(lab):
    lab.open()
    if lab.state()["lesion_unavailable"]:
        pytest.fail("the browser tests need a bottleneck genome")
    lab.page.select_option("#session", "1")
    t = lab.wait(lambda: (t := lab.trial())["step"] >= 30 and t, what="step 30")
    assert t["status"] == "playing" and not t["lesion"]["cut_lower"]
    lab.page.check("#cut-lower")
    t2 = lab.wait(lambda: (t := lab.trial())["lesion"]["cut_lower"] and t, what="the cut")
    assert t2["id"] == t["id"]  # the same running trial, not a new one
    ev = [e for e in t2["live_events"] if e["kind"] == "lesion"]
    assert len(ev) == 1 and ev[0]["cut_lower"] and ev[0]["step"] >= t["step"]
    lab.pump(0.5)
    t3 = lab.trial()
    assert t3["id"] == t["id"] and (t3["step"] > ev[0]["step"] or t3["status"] == "done")
    assert lab.page.is_checked("#cut-lower")
    lab.page.uncheck("#cut-lower")
    lab.wait(lambda: not lab.state()["controls"]["cut_lower"], what="the cut restored")
    t4 = lab.trial()
    # a trial that ended (a cut robot may crash) keeps the lesion it ran with
    assert t4["lesion"]["cut_lower"] == (t4["status"] == "done")
    lab.assert_clean()


def test_arrow_keys_on_a_clamp_slider_are_one_clamp_change(lab):
    """Fifteen presses of an arrow key on BN1's slider while the clamp holds a running trial
    reach the trial as one clamp change (they were fifteen, each in the trace's labels, the
    trial list and the address), at the value the keys left."""
    lab.open()
    lab.api.post("/api/controls", json={"speed": 0.25})
    lab.page.select_option("#session", "1")
    lab.wait(lambda: lab.trial()["status"] == "playing", what="the trial to play")
    lab.page.check("#clamp")
    lab.wait(lambda: any(e["kind"] == "clamp" for e in lab.trial()["live_events"]),
             what="the clamp")
    lab.page.focus("#bn1")
    for _ in range(15):
        lab.page.keyboard.press("ArrowRight")
    want = float(lab.page.input_value("#bn1"))
    lab.wait(lambda: (t := lab.trial())["bn_clamp"] is not None
             and t["bn_clamp"][0] == pytest.approx(want), what="the keys' clamp")
    lab.pump(1.0)  # nothing more follows
    clamps = [e for e in lab.trial()["live_events"] if e["kind"] == "clamp"]
    assert len(clamps) == 2, clamps  # the tick, then the keys' one change
    lab.page.uncheck("#clamp")
    lab.api.post("/api/controls", json={"speed": 1})
    lab.assert_clean()


def test_clamping_the_bns_gives_the_outcome_the_bn_map_shows(lab):
    lab.open()
    m = lab.compute_map("bn", 9)
    labels = {}
    for r, row in enumerate(m["outcome"]):
        for c, v in enumerate(row):
            labels.setdefault(v, (m["x"][c], m["y"][r]))
    # two cells the map gives different outcomes: a left and a right turn where it has both
    kinds = [k for k in ("L", "R") if k in labels] or sorted(labels)
    if len(kinds) < 2:
        kinds = sorted(labels)
    assert len(kinds) >= 2, f"the BN map shows one outcome only: {m['counts']}"
    lab.page.select_option("#speed", "max")
    lab.wait(lambda: lab.state()["controls"]["speed"] == "max", what="speed max")
    seen = {}
    for k in kinds[:2]:
        x, y = labels[k]
        before = lab.trial()["id"]
        lab.click_cell("bn", x, y)
        t = lab.wait(lambda: (t := _finished(lab)) and t["id"] != before and t,
                     what="the clamped trial")
        assert t["setup"]["bn_clamp"] == pytest.approx([x, y]) and t["setup"]["cut_upper"]
        res = t["result"]
        got = {"collision": "C", "checkpoint": res["p_first"]}.get(res["outcome_name"], "-")
        assert got == k, (x, y, res)
        seen[k] = res["outcome_name"] + res["p_first"]
    assert len(set(seen.values())) == 2
    # the page shows the outcome
    t = lab.trial()
    # (a trial still playing reads 'trial N: playing, step K': wait for its finished form)
    wait_js(lab.page, f"(e => e.startsWith('trial {t['id']}:') && e.endsWith("
                      f"'(step {t['result']['steps']})'))"
                      "(document.getElementById('outcome').textContent)")
    text = lab.page.text_content("#outcome")
    assert (f"P{1 if k == 'L' else 2}" in text) if k in "LR" else (t["result"]["outcome_name"]
                                                                   in text), text
    lab.assert_clean()


def test_two_tabs_share_one_lab(lab, browser, server):
    lab.open()
    other = Page(browser, server).open()
    try:
        lab.page.select_option("#session", "2")
        t = lab.wait(lambda: (t := lab.trial())["setup"]["session"] == 2 and t, what="session 2")
        wait_js(other.page,
                f"document.getElementById('outcome').textContent.startsWith('trial {t['id']}')")
        other.page.click("#pause")
        lab.wait(lambda: lab.trial()["status"] == "paused", what="paused by the other tab")
        wait_js(lab.page, "document.getElementById('outcome').textContent.includes('paused')")
    finally:
        other.close()
    lab.assert_clean()


def test_lesion_controls_are_disabled_for_a_fully_connected_genome(lab):
    lab.open()
    lab.page.select_option("#genome", "rand-f")
    wait_js(lab.page, "document.getElementById('levels').disabled")
    reason = lab.page.text_content("#levels-reason")
    assert "no levels" in reason and lab.page.is_visible("#levels-reason")
    assert lab.page.is_disabled("#cut-lower") and lab.page.is_disabled("#clamp")
    lab.page.select_option("#genome", lab.server.genome)
    wait_js(lab.page, "!document.getElementById('levels').disabled")
    lab.assert_clean()



def test_a_genome_switched_by_a_script_mid_read_shows_its_maps_and_no_error(lab):
    """Another tab or a script switches the genome just as the page reads the figure of the
    map the state named: that read answers 404 (the new genome has no map yet). The page says
    nothing of it (the next poll makes it good) and draws the new genome's map. The switch is
    made to land inside the read by holding the request until it is done."""
    lab.open()
    pg = lab.page
    first = lab.wait(lambda: lab.state()["maps"].get("tn"), what="the first genome's map")
    wait_js(pg, f"document.getElementById('tn-map').dataset.job === '{first['job']}'")
    # the genome switched to has no map yet, whatever ran before in this server (maps are
    # kept per genome): a copy under a name of its own
    fresh = f"fresh-{uuid.uuid4().hex[:8]}"
    r = lab.api.post(f"/api/library?filename={fresh}.json",
                     content=lab.api.get("/api/library/rand-f/file").content,
                     headers={"Content-Type": "application/json"})
    assert r.status_code == 201, r.text
    held = []

    def switch_then_answer(route):
        if not held:
            held.append(route.request.url)
            assert lab.api.post("/api/genome", json={"name": fresh}).is_success
        route.continue_()

    pg.route("**/api/maps/tn/figure", switch_then_answer)
    try:
        r = lab.api.post("/api/maps/tn", json={"grid": 7})  # a new map: the page reads it
        assert r.status_code == 202, r.text
        lab.wait(lambda: held, what="the page's read of the new map")
        m = lab.wait(lambda: (m := lab.state()["maps"].get("tn")) and m["genome"] == fresh
                     and m, what="the new genome's map")
        wait_js(pg, f"document.getElementById('tn-map').dataset.job === '{m['job']}'")
    finally:
        pg.unroute("**/api/maps/tn/figure")
    assert pg.text_content("#message") == "", pg.text_content("#message")
    assert not lab.errors, lab.errors
    refused = [t for k, t in lab.console if k == "error"]
    assert len(refused) == 1 and "status of 404" in refused[0], refused  # the read met it
