"""The lab's speed from a user's side (``ctrnn-lab bench --lab``): the real server, the real
browser.

``ctrnn-lab serve`` starts in a subprocess on free ports with the shipped genomes and a
temporary data folder, as a user runs it. Then:

- ``api_latency``: 60 GETs (``/api/state``, ``/api/trial``, ``/api/scene`` in turn) while the
  worker computes a 101 x 101 TN map and a trial replays at 1x. ``api_median_ms`` (target
  <= 20 ms) and ``api_max_ms``; ``map_running_throughout`` says every answer came while the map
  was computing (else the figure measured an idle server).
- ``browser_figures``: in Debian's headless Chromium (Playwright, never a downloaded browser),
  a click on a cell of the page's 11 x 11 TN map to the first viser scene frame the browser
  receives, three cells (``click_to_frame_ms``; target: their median <= 300 ms), and the scene
  frames per second the browser receives during the third cell's 1x replay (``scene_fps_1x``;
  target >= 30). The cells are those that drive furthest (a goal, then the longest trial), so
  the replay runs on while it is counted.

The tests run these same functions on a test's server and check what they report, never how
long anything took (``tests/test_serve.py``, ``tests/test_browser.py``).
"""

from __future__ import annotations

import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Debian's Chromium (the only browser the project uses) and the flags it runs headless with
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]

LAB_TARGETS = {
    "api_median_ms": "<= 20 ms",
    "click_to_frame_median_ms": "<= 300 ms",
    "scene_fps_1x": ">= 30",
}

#: The longest gap (ms) between 20 timer ticks of 25 ms: without a GPU, Chromium renders the
#: scene in software and its first frames (shader compiles) hold the page for seconds.
SETTLED_JS = """() => new Promise(done => { let last = performance.now(), worst = 0, n = 0;
  const tick = () => { const now = performance.now(); worst = Math.max(worst, now - last);
    last = now; if (++n < 20) setTimeout(tick, 25); else done(worst); };
  setTimeout(tick, 25); })"""

TIMEOUT_S = 180.0


class LabBenchError(RuntimeError):
    """The lab could not be measured (it did not start, a page never drew): the reason."""


def _wait(predicate, what: str, sleep=time.sleep, every: float = 0.02,
          timeout: float = TIMEOUT_S):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise LabBenchError(f"timed out after {timeout:g} s waiting for {what}")
        sleep(every)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LabProcess:
    """``ctrnn-lab serve`` in a subprocess of this checkout's Python, on free ports; ``url``
    and ``viser_port`` (the port viser really took) once ``wait_ready`` returns."""

    def __init__(self, genome_dir, data_dir, log_path, *, genome: str | None = None):
        self.port = _free_port()
        args = [sys.executable, "-m", "app.cli", "serve", "--port", str(self.port),
                "--viser-port", str(_free_port()), "--genome-dir", str(genome_dir),
                "--data-dir", str(data_dir), "--worker-threads", "1"]
        if genome:
            args += ["--genome", genome]
        self.log_path = Path(log_path)
        self._log = open(self.log_path, "w")
        root = Path(__file__).resolve().parents[2]
        self.proc = subprocess.Popen(args, cwd=root, stdout=self._log,
                                     stderr=subprocess.STDOUT)
        self.url = f"http://127.0.0.1:{self.port}"
        self.viser_port: int | None = None

    def _ready(self) -> bool:
        import httpx

        if self.proc.poll() is not None:
            raise LabBenchError(f"ctrnn-lab serve exited with {self.proc.returncode}: "
                                f"{self.log_path.read_text()[-2000:]}")
        try:
            scene = httpx.get(f"{self.url}/api/scene", timeout=10).json()
            if httpx.get(f"http://127.0.0.1:{scene['port']}/", timeout=10).is_success:
                self.viser_port = int(scene["port"])
                return True
        except (httpx.HTTPError, ValueError, KeyError):
            pass
        return False

    def wait_ready(self) -> "LabProcess":
        """Wait until both the API and viser's own server answer (a LabBenchError if the
        process exits first, with the end of its log)."""
        _wait(self._ready, "ctrnn-lab serve to come up", every=0.1)
        return self

    def stop(self) -> int:
        """Stop the server (SIGTERM, then SIGKILL after 10 s); its exit status."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


def api_latency(url: str, samples: int = 60, grid: int = 101) -> dict:
    """``samples`` GETs while the worker computes a ``grid`` x ``grid`` TN map and a trial
    replays at 1x: their durations (ms) and the map job's state after them."""
    import httpx

    with httpx.Client(base_url=url, timeout=10) as c:
        c.post("/api/controls", json={"speed": 1})
        c.post("/api/trial", json={"session": 1, "play": True})  # the replay loop runs too
        job = c.post("/api/maps/tn", json={"grid": grid}).json()
        if "id" not in job:
            raise LabBenchError(f"the lab refused a {grid} x {grid} map: {job}")
        _wait(lambda: c.get(f"/api/jobs/{job['id']}").json()["status"] == "running",
              f"the {grid} x {grid} map to start")
        times = []
        for k in range(samples):
            path = ("/api/state", "/api/trial", "/api/scene")[k % 3]
            t = time.perf_counter()
            r = c.get(path)
            times.append(time.perf_counter() - t)
            if r.status_code != 200:
                raise LabBenchError(f"GET {path} answered {r.status_code}")
            time.sleep(0.01)
        status = c.get(f"/api/jobs/{job['id']}").json()
        c.post(f"/api/jobs/{job['id']}/cancel")
    ms = [1000 * t for t in times]
    return {"api_samples": len(ms), "api_median_ms": statistics.median(ms),
            "api_max_ms": max(ms), "map_grid": grid,
            "map_running_throughout": status["status"] == "running",
            "map_done": status.get("done"), "map_total": status.get("total")}


class _ScenePage:
    """A lab page in ``browser`` that stamps every viser websocket frame it receives."""

    def __init__(self, browser, url: str, viser_port: int):
        self.page = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.frames: list[float] = []
        self.errors: list[str] = []
        self.viser_port = viser_port
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("websocket", self._websocket)
        self.page.goto(url + "/")

    def _websocket(self, ws) -> None:
        if f":{self.viser_port}" in ws.url:  # the scene's socket, not the page's own
            ws.on("framereceived", lambda _payload: self.frames.append(time.perf_counter()))

    def pump(self, seconds: float) -> None:
        """Let time pass while Playwright delivers the page's events (a plain sleep would hold
        them back and stamp them late)."""
        self.page.wait_for_timeout(1000 * seconds)

    def wait(self, predicate, what: str):
        return _wait(predicate, what, sleep=self.pump, every=0.005)

    def wait_js(self, expression: str, what: str):
        probe = f"() => {{ try {{ return ({expression}) || null; }} catch (e) {{ return null; }} }}"
        return self.wait(lambda: self.page.evaluate(probe), what)

    def hover_cell(self, x: float, y: float) -> tuple[float, float]:
        """Move the mouse onto TN-map point (x, y), from plotly's own axis transforms, and wait
        until plotly reports it hovered (a click goes to the point last hovered)."""
        px, py = self.page.evaluate(
            """([x, y]) => { const gd = document.getElementById('tn-map');
                 const xa = gd._fullLayout.xaxis, ya = gd._fullLayout.yaxis;
                 const r = gd.getBoundingClientRect();
                 return [r.left + xa._offset + xa.l2p(x), r.top + ya._offset + ya.l2p(y)]; }""",
            [x, y])
        self.page.mouse.move(px, py)
        self.wait_js(f"(() => {{ const h = document.getElementById('tn-map')._hoverdata;"
                     f" return h && h.length && Math.abs(h[0].x - {x}) < 1e-6"
                     f" && Math.abs(h[0].y - {y}) < 1e-6; }})()", "plotly's hover on the cell")
        return px, py


def browser_figures(browser, url: str, viser_port: int, *, clicks: int = 3,
                    grid: int = 11) -> dict:
    """Click-to-first-frame latencies of ``clicks`` TN-map cells and the scene frames per
    second during a 1x replay, measured in Playwright's ``browser`` on the lab at ``url``."""
    import httpx

    api = httpx.Client(base_url=url, timeout=10)
    page = None
    try:
        genome = api.get("/api/state").json()["genome"]["name"]
        api.post("/api/genome", json={"name": genome})  # a fresh paused trial
        api.post("/api/controls", json={"speed": 1, "sensor_noise": False,
                                        "motor_noise": False})
        page = _ScenePage(browser, url, viser_port)
        page.wait(lambda: "viewer" in (page.page.text_content("#scene-status") or ""),
                  "the 3-D scene to connect")
        page.wait(lambda: page.page.evaluate(SETTLED_JS) < 150, "the page to settle")
        page.page.fill("#tn-grid", str(grid))
        page.page.click("#tn-compute")
        m = page.wait(lambda: (m := api.get("/api/state").json()["maps"].get("tn"))
                      and m["grid"] == grid and m, "the TN map")
        page.wait_js(f"(() => {{ const g = document.getElementById('tn-map');"
                     f" return g.dataset.job === '{m['job']}' && g.data"
                     " && g.data[0].type === 'heatmap'; })()", "the TN map drawn")
        tn = api.get("/api/maps/tn").json()["map"]
        # the cells that drive furthest (a goal first, then the longest trial); the last one
        # clicked is the furthest, so that its replay runs on while frames are counted
        cells = sorted(((r, c) for r in range(grid) for c in range(grid)),
                       key=lambda rc: (tn["outcome"][rc[0]][rc[1]] > 0,
                                       tn["steps"][rc[0]][rc[1]]), reverse=True)[:clicks]
        latencies, t_click = [], 0.0
        for r, c in reversed(cells):
            api.post("/api/pause")
            before = api.get("/api/trial").json()["id"]
            page.pump(0.3)  # paused: no scene frames now
            px, py = page.hover_cell(tn["x"][c], tn["y"][r])
            page.frames.clear()
            t_click = time.perf_counter()
            page.page.mouse.click(px, py)
            page.wait(lambda: api.get("/api/trial").json()["id"] != before, "a new trial")
            page.wait(lambda: page.frames, "a scene frame")
            latencies.append(page.frames[0] - t_click)
        page.pump(2.2)
        trial = api.get("/api/trial").json()
        window = [f for f in page.frames if t_click + 0.2 <= f <= t_click + 2.2]
        if page.errors:
            raise LabBenchError(f"the page raised: {page.errors[:3]}")
        return {"click_to_frame_ms": [1000 * v for v in latencies],
                "click_to_frame_median_ms": 1000 * statistics.median(latencies),
                "scene_fps_1x": len(window) / 2.0,
                "frames_counted": len(window),
                "replay_status_after": trial["status"],
                "server_fps_last_second": api.get("/api/state").json()["scene"]
                ["fps_last_second"]}
    finally:
        if page is not None:
            page.page.close()
        api.close()


def browser_missing(chromium: str = CHROMIUM) -> str | None:
    """Why the browser figures cannot be measured here, or None."""
    import importlib.util

    if importlib.util.find_spec("playwright") is None:
        return "Playwright is not installed (pip install -e '.[test]')"
    if not Path(chromium).exists():
        return f"{chromium} is missing (apt-get install -y chromium)"
    return None


def run_lab_bench(genome_dir, *, chromium: str = CHROMIUM, say=None) -> dict:
    """Start the lab on ``genome_dir`` and measure both: the report's ``lab`` section."""
    say = say or (lambda msg: None)
    out: dict = {"targets": LAB_TARGETS, "genome_dir": str(genome_dir)}
    with tempfile.TemporaryDirectory(prefix="ctrnn-lab-bench-") as tmp:
        lab = LabProcess(genome_dir, Path(tmp) / "data", Path(tmp) / "serve.log")
        try:
            say("lab: starting ctrnn-lab serve")
            lab.wait_ready()
            say("lab: API latency while a 101 x 101 TN map computes")
            out.update(api_latency(lab.url))
            why = browser_missing(chromium)
            if why:
                out["browser_skipped"] = why
                say(f"lab: no browser figures: {why}")
            else:
                from playwright.sync_api import sync_playwright

                say("lab: click-to-frame latency and scene frames/s in Chromium")
                with sync_playwright() as p:
                    b = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
                    try:
                        out.update(browser_figures(b, lab.url, lab.viser_port))
                    finally:
                        b.close()
        finally:
            rc = lab.stop()
        out["serve_exit_status"] = rc
    return out


def format_lab(lab: dict) -> list[str]:
    """The lab figures as lines beside their targets."""
    lines = ["", "lab (ctrnn-lab serve + Chromium)",
             f"  API median / max while a {lab['map_grid']} x {lab['map_grid']} map computes: "
             f"{lab['api_median_ms']:.1f} / {lab['api_max_ms']:.1f} ms "
             f"(target {LAB_TARGETS['api_median_ms']})"
             + ("" if lab["map_running_throughout"] else "; the map finished meanwhile: "
                "an idle server was measured")]
    if "browser_skipped" in lab:
        lines.append(f"  browser figures skipped: {lab['browser_skipped']}")
    else:
        lines += ["  click on a TN cell -> first scene frame: "
                  + ", ".join(f"{v:.0f}" for v in lab["click_to_frame_ms"])
                  + f" ms; median {lab['click_to_frame_median_ms']:.0f} ms "
                  f"(target {LAB_TARGETS['click_to_frame_median_ms']})",
                  f"  scene frames/s received during a 1x replay: {lab['scene_fps_1x']:.0f} "
                  f"(target {LAB_TARGETS['scene_fps_1x']}; the replay was "
                  f"{lab['replay_status_after']} after it)"]
    return lines


if __name__ == "__main__":  # python -m app.bench.bench_lab [GENOME_DIR]
    import json

    from app.resources import shipped_genomes_dir

    d = sys.argv[1] if len(sys.argv) > 1 else shipped_genomes_dir()
    print(json.dumps(run_lab_bench(d, say=lambda m: print(m, file=sys.stderr)), indent=1))
