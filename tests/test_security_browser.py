"""The lab's defences in a real headless Chromium (issue 13 items 1 and 2).

- **Another origin cannot drive the lab.** A page served by a second local HTTP server (another
  host name and port) sends every kind of state-changing request a page can send without
  asking: no-cors fetch POSTs with ``text/plain`` and form bodies, an upload, body-less POSTs
  (reset, play, cancel, save), a form posted into a frame, and the CORS requests (JSON,
  DELETE) whose preflight the lab never grants, and the lab's own page opened on a shared
  link inside an invisible frame (whose requests would carry the lab's Origin): the lab
  refuses to be framed. Nothing changes in the lab.
- **DNS rebinding is refused.** Chromium resolves another name to 127.0.0.1 (as a rebound DNS
  name would) and opens the lab by that name: the lab answers 400 to every request.
- **The token.** A lab with a token works from the address it prints (``?token=``), which the
  page keeps for its tab and takes out of the address bar; without it the page says why.
- **No data becomes markup.** Markup (``<img src=x onerror=...>``, ``<script>``) is planted in
  every metadata field of a genome (shipped and uploaded), in a shipped genome's file name, in
  the reason a genome is unusable, in a run's config, and in the page's URL parameters. The
  page shows each as text: no script runs, no element is injected.
"""

import json
import shutil
import subprocess
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import httpx
import numpy as np
import pytest

from lab_browser import CHROMIUM, CHROMIUM_ARGS, WatchedPage
from lab_server import ROOT, free_port, make_genomes, port_open, serve_command
from lab_wait import wait_js, wait_until

pytestmark = pytest.mark.browser

TOKEN = "the-browser-tests-token-0123456789"
# each payload, if it ever ran, would raise window.__pwned; each names where it was planted
PAYLOADS = {}


def short_xss(where: str) -> str:
    """A payload short enough for a name field (a genome's name: at most 113 characters)."""
    return f"<img src=x onerror=window.__pwned={where!r}>"


def xss(where: str) -> str:
    text = (f'<img src=x onerror="window.__pwned=(window.__pwned||[]).concat([{where!r}])">'
            f'<script>window.__pwned=(window.__pwned||[]).concat([{where!r}])</script>{where}')
    PAYLOADS[where] = text
    return text


# Records every element added to the document (the page's own two scripts and its frame are
# in its HTML); runs before any script of the page.
WATCH = """
window.__injected = [];
new MutationObserver((records) => {
  for (const r of records) for (const n of r.addedNodes) {
    if (n.nodeType !== 1) continue;
    for (const e of [n, ...n.querySelectorAll('*')]) {
      const tag = e.tagName.toLowerCase();
      const own = (tag === 'script' && ['/vendor/plotly.min.js', '/static/lab.js']
                   .includes(e.getAttribute('src'))) || (tag === 'iframe' && e.id === 'scene');
      const handler = [...e.attributes].some((a) => a.name.startsWith('on'));
      if ((['img', 'script', 'iframe', 'object', 'embed'].includes(tag) && !own) || handler) {
        window.__injected.push(e.outerHTML.slice(0, 200));
      }
    }
  }
}).observe(document, {childList: true, subtree: true});
"""


def marked_genome(seed: int, where: str) -> dict:
    from engine.genome import random_population
    from engine.genome_file import Genome

    bits = random_population("bottleneck", 1, np.random.default_rng(seed))[0]
    origin = {"source": xss(f"{where}.origin.source"),
              "shipped_from": xss(f"{where}.origin.shipped_from"),
              xss(f"{where}.origin-key")[:90]: 1,
              "note": [xss(f"{where}.origin.note[0]"),
                       {"deep": xss(f"{where}.origin.note[1].deep")}],
              "seed": 3, "generation": 7, "goals": 2, "fitness": 1.5, "motor_noise": True}
    result = {"label": xss(f"{where}.result.label"), "goals_reevaluated_mean": 2.5,
              "goals_reevaluated": [2, 3]}
    return Genome("bottleneck", bits, origin=origin, result=result).to_dict()


class Lab:
    """``ctrnn-lab serve`` on free ports, with extra arguments."""

    def __init__(self, genome_dir, data_dir, log, *extra):
        self.port = free_port()
        self.log = open(log, "w")
        self.proc = subprocess.Popen(
            [*serve_command(), "serve", "--port", str(self.port), "--viser-port",
             str(free_port()), "--genome-dir", str(genome_dir), "--genome", "rand-b",
             "--data-dir", str(data_dir), "--worker-threads", "1", *extra],
            cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT)
        self.url = f"http://127.0.0.1:{self.port}"
        headers = {"x-lab-token": TOKEN} if "--token" in extra else {}
        self.api = httpx.Client(base_url=self.url, timeout=30, headers=headers)
        wait_until(self._ready, what="the lab to start", every=0.2)

    def _ready(self):
        if self.proc.poll() is not None:
            raise AssertionError(f"serve exited with {self.proc.returncode}")
        return port_open(self.port) and self.api.get("/api/scene").is_success

    def stop(self):
        self.api.close()
        self.proc.terminate()
        try:
            rc = self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(10)
        self.log.close()
        return rc


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """A genome folder and a data folder with markup in every place the page shows."""
    genome_dir = make_genomes(tmp_path_factory.mktemp("shipped"))
    (genome_dir / "marked.json").write_text(json.dumps(marked_genome(5, "shipped")))
    # a file name the library lists as a genome's name (short enough to be loaded by name)
    shutil.copy(genome_dir / "rand-f.json", genome_dir / f"{short_xss('shipped-file-name')}.json")
    unusable = marked_genome(6, "unusable")
    unusable["network"] = xss("unusable.network")
    (genome_dir / "unusable.json").write_text(json.dumps(unusable))
    data_dir = tmp_path_factory.mktemp("data")
    run = data_dir / "runs" / "bottleneck-s1-20250101-000000"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({
        "network": xss("run.config.network"), "generations": 2, "seed": 1, "population": 8,
        "conditions": {}, "model_version": xss("run.config.model_version")}))
    odd = data_dir / "runs" / xss("run-folder-name").replace("/", "")[:200]
    odd.mkdir()
    (odd / "config.json").write_text((run / "config.json").read_text())
    return genome_dir, data_dir


@pytest.fixture(scope="module")
def lab(planted, tmp_path_factory):
    genome_dir, data_dir = planted
    lab = Lab(genome_dir, data_dir, tmp_path_factory.mktemp("log") / "serve.log")
    yield lab
    assert lab.stop() == 0


def lab_state(lab) -> dict:
    s = lab.api.get("/api/state").json()
    return {"trial": s["trial"]["id"], "setup": s["trial"]["setup"],
            "controls": s["controls"], "genome": s["genome"]["name"],
            "library": sorted(g["name"] for g in lab.api.get("/api/library").json()["genomes"]),
            "evolution": lab.api.get("/api/evolution").json().get("status"),
            "jobs": len(lab.api.get("/api/jobs").json()["jobs"])}


# --- another origin ------------------------------------------------------------------------------

ATTACK = """<!doctype html><html><body>
<iframe name="sink"></iframe>
<iframe id="framed" style="opacity: 0.01"></iframe>
<form id="f" method="POST" target="sink" enctype="text/plain">
<input name='{"session": 7, "x' value='": 1}'></form>
<script>
const LAB = %(lab)r;
const genome = %(genome)s;
const plain = {"Content-Type": "text/plain"};
async function attack() {
  const tries = [
    ["/api/reset", {method: "POST", mode: "no-cors"}],
    ["/api/play", {method: "POST", mode: "no-cors"}],
    ["/api/pause", {method: "POST", mode: "no-cors"}],
    ["/api/evolution/save", {method: "POST", mode: "no-cors"}],
    ["/api/evolution/cancel", {method: "POST", mode: "no-cors"}],
    ["/api/jobs/1/cancel", {method: "POST", mode: "no-cors"}],
    ["/api/trial", {method: "POST", mode: "no-cors", headers: plain,
                    body: JSON.stringify({session: 9, play: true})}],
    ["/api/controls", {method: "POST", mode: "no-cors", headers: plain,
                       body: JSON.stringify({seed: 4242, sensor_noise: true})}],
    ["/api/genome", {method: "POST", mode: "no-cors",
                     body: new URLSearchParams({name: "rand-f"})}],
    ["/api/library?filename=evil.json", {method: "POST", mode: "no-cors", headers: plain,
                                         body: JSON.stringify(genome)}],
    ["/api/library?filename=evil2.json", {method: "POST", mode: "no-cors",
                                          body: new Blob([JSON.stringify(genome)])}],
    ["/api/maps/tn", {method: "POST", mode: "no-cors", headers: plain, body: "{}"}],
    ["/api/evolution", {method: "POST", mode: "no-cors", headers: plain,
                        body: JSON.stringify({network: "bottleneck", generations: 1})}],
    ["/api/trial", {method: "POST", headers: {"Content-Type": "application/json"},
                    body: JSON.stringify({session: 9})}],
    ["/api/library/rand-b", {method: "DELETE"}],
  ];
  const outcomes = [];
  for (const [path, opts] of tries) {
    try { const r = await fetch(LAB + path, opts); outcomes.push([path, r.type, r.status]); }
    catch (e) { outcomes.push([path, "error", String(e)]); }
  }
  const f = document.getElementById("f");
  f.action = LAB + "/api/trial";
  f.submit();
  // the lab's own page in an invisible frame, opened on a shared link: its requests would carry
  // the lab's Origin, so the lab must refuse to be framed at all
  const framed = document.getElementById("framed");
  const loaded = new Promise((ok) => framed.addEventListener("load", ok, {once: true}));
  framed.src = LAB + "/?genome=rand-f&session=3&tnwin=-10,10,-10,9.99&tngrid=31";
  await loaded;
  await new Promise((ok) => setTimeout(ok, 4000));  // what the framed page would have done
  let reached = "no";
  try { reached = String(framed.contentWindow.location.href); } catch (e) { reached = "cross"; }
  window.__framed = reached;
  window.__outcomes = outcomes;
  window.__done = true;
}
attack();
</script></body></html>"""


@pytest.fixture(scope="module")
def attacker(lab, planted):
    """A second local HTTP server (localhost, another port) whose page attacks the lab."""
    genome = (planted[0] / "rand-f.json").read_text()
    page = (ATTACK % {"lab": lab.url, "genome": genome}).encode()

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200)
            self.send_header("content-type", "text/html")
            self.send_header("content-length", str(len(page)))
            self.end_headers()
            self.wfile.write(page)

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    yield f"http://localhost:{server.server_address[1]}/attack.html"
    server.shutdown()
    server.server_close()


def test_a_page_of_another_origin_changes_nothing(browser, lab, attacker):
    lab.api.post("/api/pause")
    before = lab_state(lab)
    context = browser.new_context()
    try:
        page = context.new_page()
        page.goto(attacker)
        wait_js(page, "window.__done === true", what="the attacking page to finish")
        outcomes = page.evaluate("window.__outcomes")
        # the CORS requests never get an answer the page may read
        assert all(kind in ("opaque", "error") for _, kind, _ in outcomes), outcomes
    finally:
        context.close()
    assert lab_state(lab) == before
    saved = Path(lab.api.get("/api/library").json()["saved_folder"])
    assert not any(p.name.startswith("evil") for p in saved.iterdir())


def lab_log(lab) -> str:
    lab.log.flush()
    return open(lab.log.name).read()


def test_dns_rebinding_reaches_nothing(browser, lab):
    """Chromium resolves rebound.test to 127.0.0.1 (as a rebound DNS name would)."""
    b = browser.browser_type.launch(
        executable_path=CHROMIUM,
        args=[*CHROMIUM_ARGS, "--host-resolver-rules=MAP rebound.test 127.0.0.1"])
    try:
        page = b.new_page()
        before = lab_state(lab)
        r = page.goto(f"http://rebound.test:{lab.port}/")
        assert r.status == 400 and "Host" in page.content()
        status = page.evaluate(f"""async () => {{
            const r = await fetch("http://rebound.test:{lab.port}/api/reset", {{method: "POST"}});
            return r.status; }}""")
        assert status == 400
        api = page.evaluate(f"""async () => (await fetch(
            "http://rebound.test:{lab.port}/api/state")).status""")
        assert api == 400
        assert lab_state(lab) == before
    finally:
        b.close()


# --- the token --------------------------------------------------------------------------------

def test_a_lab_with_a_token_works_from_its_address_and_says_why_without(browser, planted,
                                                                         tmp_path):
    genome_dir, _ = planted
    lab = Lab(genome_dir, tmp_path / "data", tmp_path / "serve.log", "--token", TOKEN)
    try:
        assert f"/?token={TOKEN}" in lab_log(lab)
        page = WatchedPage(browser, lab.url)
        statuses = []
        page.page.on("response", lambda r: statuses.append((r.url, r.status)))
        try:
            page.goto(f"{lab.url}/?token={TOKEN}")
            wait_js(page.page, "document.getElementById('genome-info').textContent"
                               ".includes('network')")
            assert "token" not in page.page.url  # out of the address bar
            assert page.page.evaluate("sessionStorage.getItem('ctrnn-lab-token')") == TOKEN
            page.page.reload()  # the tab keeps it
            wait_js(page.page, "document.getElementById('genome-info').textContent"
                               ".includes('network')")
            # The event stream opens beside the genome fetch, not before it: wait for its
            # answer (whatever it is), then ask that every answer was a 200.
            events = wait_until(
                lambda: [s for u, s in statuses if "/api/evolution/events" in u],
                what="the evolution event stream's response",
                sleep=lambda s: page.page.wait_for_timeout(1000 * s))
            assert all(s == 200 for s in events), statuses
            assert not [s for u, s in statuses if "/api/" in u and s == 403], statuses
        finally:
            page.close()
        bare = browser.new_context()
        try:
            p = bare.new_page()
            p.goto(lab.url + "/")
            wait_js(p, "document.getElementById('message').textContent.includes('token')")
        finally:
            bare.close()
    finally:
        assert lab.stop() == 0


# --- no data becomes markup --------------------------------------------------------------------

def test_markup_in_every_field_and_name_reaches_the_page_as_text(browser, lab, planted):
    uploaded = json.dumps(marked_genome(7, "uploaded"))
    r = lab.api.post("/api/library", params={"filename": "up-marked.json"},
                     content=uploaded.encode(), headers={"content-type": "application/json"})
    assert r.status_code == 201, r.text
    page = WatchedPage(browser, lab.url)
    try:
        page.context.add_init_script(WATCH)
        page.goto()
        body = lambda: page.page.evaluate("document.body.innerText")  # noqa: E731
        # the shipped genome whose file name is markup: listed, named as text
        wait_js(page.page, "document.body.innerText.includes('shipped-file-name')")
        assert "<img src=x" in body()
        reason = page.page.locator("#lib-table tr[data-name='unusable'] td[title]")
        assert "unusable.network" in reason.get_attribute("title")  # the reason, as text
        assert page.page.locator("#genome option", has_text="shipped-file-name").count() == 1
        # load every marked genome (the lab shows its metadata), then a run's (markup config)
        for name in ("marked", "up-marked"):
            page.api.post("/api/genome", json={"name": name})
            wait_js(page.page, f"document.getElementById('genome').value === {name!r}")
        markup_name = next(g["name"] for g in page.api.get("/api/library").json()["genomes"]
                           if "shipped-file-name" in g["name"])
        page.api.post("/api/genome", json={"name": markup_name})
        wait_js(page.page, "document.getElementById('genome').value.includes('<img')")
        evo = page.api.get("/api/evolution").json()
        assert evo["run"] == "bottleneck-s1-20250101-000000"  # the odd folder is not a run
        wait_js(page.page, "document.body.innerText.includes('run.config.network')")
        # markup in the URL: an unknown genome, and a malformed parameter
        for query in (f"genome={short_xss('url.genome')}&session=1",
                      f"genome=rand-b&session={xss('url.session')}",
                      f"genome=rand-b&tn={xss('url.tn')}"):
            page.page.goto(f"{lab.url}/?{httpx.QueryParams(query)}")
            wait_js(page.page, "(m => m.includes('cannot be opened') && m.includes('<img src=x'))"
                               "(document.getElementById('message').textContent)")
        page.page.goto(lab.url + "/")
        wait_js(page.page, "document.querySelectorAll('#lib-table tbody tr').length > 3")
        page.page.wait_for_timeout(1500)  # a few polls and renders more
        assert page.page.evaluate("window.__pwned === undefined"), page.page.evaluate(
            "window.__pwned")
        assert page.page.evaluate("window.__injected") == []
        assert page.page.evaluate(
            "document.querySelectorAll('img, [onerror], [onload]').length") == 0
    finally:
        page.close()
        lab.api.delete("/api/library/up-marked")
        lab.api.post("/api/genome", json={"name": "rand-b"})
