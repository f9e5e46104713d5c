"""The lab's HTTP API through FastAPI's TestClient: every endpoint, good and bad input.

One app (lab state, viser scene, replay loop, worker process) serves the whole module, on a
genome folder of its own: two random genomes (one per network kind) and a malformed file.
Results are checked against the engine run directly, so the API cannot drift from it.
"""

import math
import os
import re
import threading

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.server import LabConfig, create_app
from engine.analysis import MAX_GRID, bn_clamp_map, tn_map
from engine.constants import TN0_RANGE
from engine.evaluate import evaluate_population
from engine.genome_file import load_genome
from engine.seeds import TAG_REEVALUATION
from engine.trial import Lesion, LiveTrial
from lab_client import assert_error, lab_client
from lab_server import make_genomes
from lab_wait import wait_until


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    return make_genomes(tmp_path_factory.mktemp("genomes"))


@pytest.fixture(scope="module")
def client(genome_dir, tmp_path_factory):
    with lab_client(genome_dir, "rand-b", tmp_path_factory.mktemp("data")) as c:
        yield c


@pytest.fixture
def lab(client):
    """A clean slate per test: genome rand-b, 1x, noise off, nothing cut or clamped."""
    assert client.post("/api/genome", json={"name": "rand-b"}).status_code == 200
    assert client.post("/api/controls", json={"speed": 1, "sensor_noise": False,
                                              "motor_noise": False, "seed": 0}).status_code == 200
    return client


def params_of(genome_dir, name="rand-b"):
    g = load_genome(genome_dir / f"{name}.json")
    return g.params, g.conditions


def wait_job(client, job_id):
    return wait_until(lambda: (job := client.get(f"/api/jobs/{job_id}").json())["status"]
                      in ("done", "failed", "cancelled") and job, what=f"job {job_id}",
                      every=0.05)


def wait_done(client):
    return wait_until(lambda: (t := client.get("/api/trial").json())["status"] == "done" and t,
                      what="the trial's end")


def wait_running(client, job_id):
    wait_until(lambda: client.get(f"/api/jobs/{job_id}").json()["status"] != "queued",
               what=f"job {job_id} to start")


# --- reading ------------------------------------------------------------------------------

def test_state_lists_genome_controls_trial_and_limits(lab):
    s = lab.get("/api/state").json()
    assert s["genome"]["name"] == "rand-b" and s["genome"]["network"] == "bottleneck"
    assert len(s["genome"]["sessions"]) == 12
    assert [n["label"] for n in s["genome"]["neurons"]][-2:] == ["TN1", "TN2"]
    assert s["limits"]["tn0"] == list(TN0_RANGE) and s["limits"]["bn_clamp"] == [-10, 10]
    assert s["lesion_unavailable"] is None
    assert s["trial"]["status"] == "paused" and s["trial"]["step"] == 0
    assert s["trial"]["pose"] == {"x_mm": 0.0, "y_mm": 0.0, "heading_rad": math.pi / 2}
    assert s["worker"]["alive"] and s["scene"]["port"] > 0


def test_genomes_lists_usable_and_broken_files(lab, genome_dir):
    d = lab.get("/api/genomes").json()
    by_name = {g["name"]: g for g in d["genomes"]}
    assert set(by_name) == {"rand-b", "rand-f", "broken"}
    assert by_name["rand-b"]["usable"] and by_name["rand-b"]["has_levels"]
    assert by_name["rand-f"]["usable"] and not by_name["rand-f"]["has_levels"]
    assert not by_name["broken"]["usable"] and "not valid JSON" in by_name["broken"]["error"]
    assert d["current"] == "rand-b"


def test_openapi_documents_every_endpoint(client):
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/api/state", "/api/genomes", "/api/genome", "/api/controls", "/api/trial",
              "/api/play", "/api/pause", "/api/step", "/api/reset", "/api/lesion",
              "/api/clamp", "/api/trace", "/api/history", "/api/scene", "/api/maps/tn",
              "/api/maps/bn", "/api/maps/{kind}", "/api/maps/{kind}/figure", "/api/batch",
              "/api/jobs", "/api/jobs/{job_id}", "/api/jobs/{job_id}/cancel"):
        assert p in paths, p
    assert client.get("/docs").status_code == 200


def test_page_and_plotly_are_served_locally(client):
    page = client.get("/")
    assert page.status_code == 200 and "/vendor/plotly.min.js" in page.text
    assert "cdn" not in page.text.lower()
    js = client.get("/vendor/plotly.min.js")
    assert js.status_code == 200 and "plotly.js v" in js.text[:200]
    assert client.get("/static/lab.js").status_code == 200


IMPORT_RE = re.compile(r'^import \{([^}]*)\} from "\./([a-z]+\.js)";$', re.M)
EXPORT_RE = re.compile(r"^export (?:async )?(?:function|const|let) ([A-Za-z_$][\w$]*)", re.M)


def test_the_page_is_es_modules_with_no_ranges_of_its_own(client, root):
    """One module script (the rest are its imports); every imported name is exported by the
    module it comes from and served; no field of the page carries a range of its own (they
    come from /api/state's limits)."""
    page = client.get("/").text
    scripts = re.findall(r"<script[^>]*>", page)
    assert scripts == ['<script src="/vendor/plotly.min.js">',
                       '<script type="module" src="/static/lab.js">']
    assert not re.search(r"\b(min|max)=", page)
    assert re.search(r'<select id="speed"></select>', page)
    seen, todo = set(), ["lab.js"]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        text = client.get(f"/static/{name}").text
        assert "use strict" not in text
        # no globals shared through window (a property named window, j.window, is no global)
        assert not re.search(r"(?<![\w.$])window\.(?!Plotly\b)", text), name
        for names, source in IMPORT_RE.findall(text):
            exported = set(EXPORT_RE.findall((root / "static" / source).read_text()))
            wanted = {n.strip() for n in names.split(",")}
            assert wanted <= exported, (name, source, wanted - exported)
            todo.append(source)
    assert seen == {p.name for p in (root / "static").glob("*.js")}  # every module is used


def test_limits_are_the_engine_tables(lab):
    from app.limits import MAX_GENERATIONS, MAX_REPEATS, PAGE_GRID_RANGE
    from engine.conditions import CONDITION_TABLE
    from engine.constants import BN_CLAMP_RANGE, MAX_STEPS
    from engine.genome import genome_table

    lim = lab.get("/api/state").json()["limits"]
    tn0 = genome_table("bottleneck").field("tn0")
    assert lim["tn0"] == [tn0.lo, tn0.hi] and lim["sessions"] == tn0.shape[0]
    assert lim["bn_clamp"] == list(BN_CLAMP_RANGE) and lim["max_steps"] == MAX_STEPS
    assert lim["grid"] == [1, MAX_GRID] and lim["page_grid"] == list(PAGE_GRID_RANGE)
    assert lim["generations"] == [1, MAX_GENERATIONS] and lim["repeats"] == [1, MAX_REPEATS]
    assert lim["seed"] == [0, 2 ** 63 - 1] and lim["speeds"][0] == lim["speed"][0]
    assert set(lim["conditions"]) == {f.name for f in CONDITION_TABLE}
    # the request schemas hold the same bounds (OpenAPI), and refuse just outside them
    schemas = lab.get("/openapi.json").json()["components"]["schemas"]
    grid = schemas["MapRequest"]["properties"]["grid"]
    assert (grid["minimum"], grid["maximum"]) == (1, MAX_GRID)
    pair = schemas["ClampRequest"]["properties"]["bn"]["anyOf"][0]["prefixItems"][0]
    assert (pair["minimum"], pair["maximum"]) == tuple(BN_CLAMP_RANGE)
    assert lab.post("/api/trial", json={"tn0": [tn0.hi, tn0.lo], "play": False}).status_code \
        == 200
    assert lab.post("/api/trial", json={"tn0": [tn0.hi + 1e-9, 0]}).status_code == 422


# --- trials ---------------------------------------------------------------------------------

def test_step_reset_and_replay_match_the_engine(lab, genome_dir):
    params, cond = params_of(genome_dir)
    r = lab.post("/api/trial", json={"session": 3, "play": False})
    assert r.status_code == 200 and r.json()["status"] == "paused"
    first = r.json()["id"]
    t = lab.post("/api/step", json={"steps": 25}).json()
    ref = LiveTrial(params, cond, session=3)
    ref.advance(25)
    assert t["step"] == 25
    assert (t["pose"]["x_mm"], t["pose"]["y_mm"], t["pose"]["heading_rad"]) == ref.pose
    t = lab.post("/api/step").json()  # default: one step
    assert t["step"] == 26
    again = lab.post("/api/reset").json()
    assert again["id"] != first and again["step"] == 0 and again["setup"]["session"] == 3
    t = lab.post("/api/step", json={"steps": 25}).json()
    assert (t["pose"]["x_mm"], t["pose"]["y_mm"], t["pose"]["heading_rad"]) == ref.pose


# pacing (play follows the clock, pause stops, speed): tests/test_lab_state.py, on the lab's
# injectable clock


def test_as_fast_as_possible_finishes_and_records_the_outcome(lab, genome_dir):
    params, cond = params_of(genome_dir)
    lab.post("/api/controls", json={"speed": "max"})
    assert lab.get("/api/state").json()["controls"]["speed"] == "max"
    lab.post("/api/trial", json={"tn0": [2.5, -4.0]})
    res = wait_done(lab)["result"]
    ref = LiveTrial(params, cond, tn0=(2.5, -4.0)).run()
    assert (res["outcome"], res["steps"], res["sequence"]) == (ref.outcome, ref.steps,
                                                               ref.sequence)
    assert res["outcome_name"] == ref.outcome_name
    assert lab.get("/api/trace").json()["events"] == ref.trace.events  # turns, P1/P2, end
    hist = lab.get("/api/history").json()["trials"]
    assert hist[-1]["trial_id"] == res["trial_id"] and hist[-1]["setup"]["tn0"] == [2.5, -4.0]
    r = lab.post("/api/play")
    assert_error(r, 409, "has ended")


def test_cut_lower_takes_effect_at_the_next_step(lab, genome_dir):
    params, cond = params_of(genome_dir)
    lab.post("/api/trial", json={"session": 2, "play": False})
    lab.post("/api/step", json={"steps": 40})
    t = lab.post("/api/lesion", json={"cut_lower": True}).json()
    assert t["lesion"] == {"cut_upper": False, "cut_lower": True}
    assert t["live_events"] == [{"step": 40, "kind": "lesion", "cut_upper": False,
                                 "cut_lower": True}]
    t = lab.post("/api/step", json={"steps": 60}).json()
    ref = LiveTrial(params, cond, session=2)
    ref.advance(40)
    ref.set_lesion(Lesion(cut_lower=True))
    ref.advance(60)
    intact = LiveTrial(params, cond, session=2)
    intact.advance(100)
    assert (t["pose"]["x_mm"], t["pose"]["y_mm"]) == ref.pose[:2]
    assert ref.pose != intact.pose  # the cut changed the trial
    tr = lab.get("/api/trace", params={"since": 0}).json()
    bn = [n["index"] for n in tr["neurons"] if n["role"] == "bottleneck"]
    np.testing.assert_array_equal(np.array(tr["gamma"])[:, bn], ref.tr_gamma[:100, bn])
    lab.post("/api/lesion", json={"cut_lower": False})
    assert lab.get("/api/trial").json()["lesion"]["cut_lower"] is False


def test_clamp_holds_the_bns_from_the_next_step_and_releases(lab):
    lab.post("/api/trial", json={"session": 1, "play": False})
    lab.post("/api/step", json={"steps": 5})
    t = lab.post("/api/clamp", json={"bn": [3.0, -2.5]}).json()
    assert t["bn_clamp"] == [3.0, -2.5]
    lab.post("/api/step", json={"steps": 5})
    tr = lab.get("/api/trace", params={"since": 0}).json()
    bn = [n["index"] for n in tr["neurons"] if n["role"] == "bottleneck"]
    g = np.array(tr["gamma"])[:, bn]
    assert not np.allclose(g[:5], [3.0, -2.5])
    np.testing.assert_array_equal(g[5:], np.tile([3.0, -2.5], (5, 1)))
    assert lab.post("/api/clamp", json={"bn": None}).json()["bn_clamp"] is None
    lab.post("/api/step", json={"steps": 3})
    g = np.array(lab.get("/api/trace", params={"since": 10}).json()["gamma"])[:, bn]
    assert not np.allclose(g, [3.0, -2.5])


def test_bn_map_style_trial_stops_at_a_checkpoint_or_collides(lab, genome_dir):
    lab.post("/api/controls", json={"speed": "max"})
    t = lab.post("/api/trial", json={"bn_clamp": [10.0, -10.0], "cut_upper": True,
                                     "stop_at_checkpoint": True, "origin": "bn-map"}).json()
    assert t["setup"]["cut_upper"] and t["setup"]["bn_clamp"] == [10.0, -10.0]
    t = wait_done(lab)
    params, cond = params_of(genome_dir)
    ref = bn_clamp_map(params, 1, (9.0, 11.0, -11.0, -9.0), cond)  # the one cell (10, -10)
    label = ref.labels()[0][0]
    res = t["result"]
    got = {"collision": "C", "checkpoint": res["p_first"]}.get(res["outcome_name"], "-")
    assert got == label


def test_trace_since_and_trial_id(lab):
    lab.post("/api/trial", json={"session": 4, "play": False})
    lab.post("/api/step", json={"steps": 20})
    full = lab.get("/api/trace").json()
    part = lab.get("/api/trace", params={"since": 15}).json()
    assert full["upto"] == 20 and len(full["act"]) == 20 and len(full["inputs"]) == 20
    assert part["since"] == 15 and part["act"] == full["act"][15:]
    assert lab.get("/api/trace", params={"since": 99}).json()["act"] == []
    assert set(full["colours"]) == {"neurons", "sensors"}
    r = lab.get("/api/trace", params={"trial_id": full["trial_id"] + 1000})
    assert_error(r, 404, "not the current trial")


def test_scene_reports_frames(lab):
    before = lab.get("/api/scene").json()["frames"]
    trial_id = lab.post("/api/trial", json={"session": 1, "play": True}).json()["id"]
    s = wait_until(lambda: (s := lab.get("/api/scene").json())["last_frame"] and
                   s["last_frame"]["trial_id"] == trial_id and s, what="a frame of the trial")
    assert s["frames"] > before and s["last_frame"]["trial_id"] == \
        lab.get("/api/trial").json()["id"]


# --- maps and batches ---------------------------------------------------------------------

def test_tn_map_in_the_worker_equals_the_engine(lab, genome_dir):
    params, cond = params_of(genome_dir)
    r = lab.post("/api/maps/tn", json={"grid": 5, "window": [-4, 4, -2, 6]})
    assert r.status_code == 202 and r.json()["status"] in ("queued", "running")
    job = wait_job(lab, r.json()["id"])
    assert job["status"] == "done", job
    entry = lab.get("/api/maps/tn").json()
    ref = tn_map(params, 5, (-4, 4, -2, 6), cond)
    assert entry["map"]["outcome"] == ref.outcome.tolist()
    assert entry["map"]["sequence"] == ref.sequence
    fig = lab.get("/api/maps/tn/figure").json()["figure"]
    assert fig["data"][0]["type"] == "heatmap"
    assert lab.get("/api/state").json()["maps"]["tn"]["job"] == job["id"]


def test_bn_map_in_the_worker_equals_the_engine(lab, genome_dir):
    params, cond = params_of(genome_dir)
    job = wait_job(lab, lab.post("/api/maps/bn", json={"grid": 4}).json()["id"])
    assert job["status"] == "done", job
    entry = lab.get("/api/maps/bn").json()
    assert entry["map"]["outcome"] == bn_clamp_map(params, 4, conditions=cond).labels()


def test_a_map_of_another_genome_is_not_shown_for_this_one(lab):
    job = wait_job(lab, lab.post("/api/maps/tn", json={"grid": 3}).json()["id"])
    assert job["status"] == "done"
    lab.post("/api/genome", json={"name": "rand-f"})
    assert_error(lab.get("/api/maps/tn"), 404, "no TN map yet", "rand-f")


def test_the_map_asked_for_last_is_the_one_shown(lab):
    """A map asked for earlier that finishes later (a zoom still computing when *zoom out*
    showed a kept map) is kept but does not replace the map asked for since."""
    small = wait_job(lab, lab.post("/api/maps/tn", json={"grid": 4}).json()["id"])
    assert small["status"] == "done"
    r = lab.post("/api/maps/tn", json={"grid": 41, "window": [-5, 5, -5, 5]})
    assert r.status_code == 202, r.text
    again = lab.post("/api/maps/tn", json={"grid": 4})  # kept: shown at once
    assert again.status_code == 200 and again.json()["cached"]
    assert wait_job(lab, r.json()["id"])["status"] == "done"
    shown = lab.get("/api/maps/tn").json()
    assert (shown["job"], shown["grid"]) == (small["id"], 4)
    assert lab.get("/api/state").json()["maps"]["tn"]["job"] == small["id"]
    # the later map was kept: asked for again, it is shown at once
    kept = lab.post("/api/maps/tn", json={"grid": 41, "window": [-5, 5, -5, 5]})
    assert kept.status_code == 200 and kept.json()["id"] == r.json()["id"]
    assert lab.get("/api/maps/tn").json()["grid"] == 41


def test_cancel_a_running_map(lab):
    r = lab.post("/api/maps/tn", json={"grid": 301})
    job_id = r.json()["id"]
    wait_running(lab, job_id)
    c = lab.post(f"/api/jobs/{job_id}/cancel")
    assert c.status_code == 200
    job = wait_job(lab, job_id)
    assert job["status"] == "cancelled"
    assert any(j["id"] == job_id for j in lab.get("/api/jobs").json()["jobs"])


def test_batch_reevaluates_with_fresh_noise(lab, genome_dir):
    g = load_genome(genome_dir / "rand-b.json")
    job = wait_job(lab, lab.post("/api/batch", json={"repeats": 2, "seed": 7}).json()["id"])
    assert job["status"] == "done", job
    res = job["result"]
    for r in (0, 1):
        ev = evaluate_population(g.network, g.bits[None, :], g.conditions, run_seed=7,
                                 generation=r, seed_tag=TAG_REEVALUATION, threads=1)
        assert res["repeats"][r]["trial_goals"] == ev.trial_goals[0].tolist()
        assert res["repeats"][r]["fitness"] == pytest.approx(float(ev.fitness[0]))
    assert res["mean_goals_reached"] == np.mean([x["goals_reached"] for x in res["repeats"]])


def test_api_answers_while_the_worker_computes(lab):
    """Every answer below comes while the map computes in the worker process (each says so
    itself). How fast they come is a speed figure, for ``ctrnn-lab bench``, not a test."""
    job = lab.post("/api/maps/tn", json={"grid": 101}).json()
    wait_running(lab, job["id"])
    for _ in range(30):
        r = lab.get("/api/state")
        assert r.status_code == 200
        mine = [j for j in r.json()["worker"]["jobs"] if j["id"] == job["id"]]
        assert mine and mine[0]["status"] == "running", mine
    running = lab.get(f"/api/jobs/{job['id']}").json()["status"]
    lab.post(f"/api/jobs/{job['id']}/cancel")
    assert running == "running"  # the answers above came while the map was computing
    assert lab.app.state.worker.pid != os.getpid()


# --- bad input: 4xx with a message, never a 500, and the lab keeps working -------------------

BAD = [
    ("post", "/api/genome", {"name": "no-such-genome"}, 404, ["no genome named", "rand-b"]),
    ("post", "/api/genome", {"name": "../rand-b"}, 404, ["no genome named"]),
    ("post", "/api/genome", {"name": "broken"}, 422, ["cannot be used", "not valid JSON"]),
    ("post", "/api/genome", {}, 422, ["name", "required"]),
    ("post", "/api/trial", {"tn0": [10.5, 0]}, 422, ["TN initial states", "outside [-10, 10]"]),
    ("post", "/api/trial", {"tn0": [0, -11]}, 422, ["second value", "outside"]),
    ("post", "/api/trial", {"tn0": [0, 1, 2]}, 422, ["tn0"]),
    ("post", "/api/trial", {"tn0": ["a", 1]}, 422, ["tn0"]),
    ("post", "/api/trial", {"session": 0}, 422, ["session must be an integer 1-12"]),
    ("post", "/api/trial", {"session": 13}, 422, ["1-12"]),
    ("post", "/api/trial", {"session": 2, "tn0": [0, 0]}, 422, ["not both"]),
    ("post", "/api/trial", {"bn_clamp": [0, 10.01]}, 422, ["BN clamp", "outside [-10, 10]"]),
    ("post", "/api/trial", {"speed": 2}, 422, ["speed", "extra"]),
    ("post", "/api/clamp", {"bn": [-20, 0]}, 422, ["BN clamp", "first value"]),
    ("post", "/api/clamp", {}, 422, ["bn", "required"]),
    ("post", "/api/controls", {"speed": 0.1}, 422, ["speed", "outside [0.25, 32]"]),
    ("post", "/api/controls", {"speed": 64}, 422, ["outside"]),
    ("post", "/api/controls", {"speed": "fast"}, 422, ["speed"]),
    ("post", "/api/controls", {"speed": None}, 422, ["speed"]),
    ("post", "/api/controls", {"seed": -1}, 422, ["seed"]),
    ("post", "/api/controls", {"tn0": [0, 99]}, 422, ["outside"]),
    ("post", "/api/step", {"steps": 0}, 422, ["steps must be an integer 1-2000"]),
    ("post", "/api/step", {"steps": 5000}, 422, ["1-2000"]),
    ("post", "/api/maps/tn", {"grid": MAX_GRID + 1}, 422, ["grid", f"1-{MAX_GRID}"]),
    ("post", "/api/maps/tn", {"grid": 0}, 422, ["grid"]),
    ("post", "/api/maps/tn", {"grid": 5, "window": [1, 1, 0, 2]}, 422, ["empty window"]),
    ("post", "/api/maps/tn", {"grid": 2, "window": [-1e308, 1e308, 0, 1]}, 422,
     ["window too wide"]),
    ("post", "/api/maps/bn", {"grid": 2, "window": [-1e308, 1e308, 0, 1]}, 422,
     ["window too wide"]),
    # a cell outside the range its trial starts in could be shown, never replayed
    ("post", "/api/maps/tn", {"grid": 5, "window": [20, 30, 20, 30]}, 422,
     ["within the TN range [-10, 10]"]),
    ("post", "/api/maps/tn", {"grid": 2, "window": [0, 1e308, -1e308, 1]}, 422,
     ["within the TN range"]),
    ("post", "/api/maps/tn", {"grid": 2, "window": [-10, 10, -10.5, 10]}, 422,
     ["within the TN range"]),
    ("post", "/api/maps/bn", {"grid": 5, "window": [20, 30, 20, 30]}, 422,
     ["within the BN clamp range [-10, 10]"]),
    ("post", "/api/maps/tn", {"grid": 5, "seed": -3}, 422, ["seed"]),
    ("post", "/api/maps/bn", {"grid": 5, "session": 40}, 422, ["session"]),
    ("post", "/api/batch", {"repeats": 0}, 422, ["repeats"]),
    ("post", "/api/batch", {"repeats": 1000}, 422, ["repeats"]),
    ("get", "/api/jobs/987654", None, 404, ["no job 987654"]),
    ("post", "/api/jobs/987654/cancel", None, 404, ["no job"]),
    ("get", "/api/maps/xy", None, 422, ["kind"]),
    ("get", "/api/trace?since=-1", None, 422, ["since"]),
]


@pytest.mark.parametrize("method,path,body,status,words", BAD,
                         ids=[f"{m} {p} {b}" for m, p, b, _, _ in BAD])
def test_bad_input_is_a_4xx_with_a_message(lab, method, path, body, status, words):
    before = lab.get("/api/state").json()
    r = getattr(lab, method)(path, json=body) if body is not None else getattr(lab, method)(path)
    assert_error(r, status, *words)
    after = lab.get("/api/state").json()
    assert after["genome"]["name"] == before["genome"]["name"]
    assert after["trial"]["id"] == before["trial"]["id"]
    assert lab.post("/api/step", json={"steps": 2}).status_code in (200, 409)



def test_a_refusal_reads_as_the_labs_own_sentence(lab):
    """A validator's message reaches the user as written: without pydantic's "Value error, "
    and, for a check of the whole body (its message names its fields), without "body: "."""
    r = lab.post("/api/trial", json={"session": 2, "tn0": [0, 0]})  # a model-wide check
    message = r.json()["error"]
    assert r.status_code == 422 and "not both" in message
    assert "Value error" not in message and not message.startswith("body")
    r = lab.post("/api/trial", json={"tn0": [10.5, 0]})  # a field's own check
    message = r.json()["error"]
    assert message.startswith("tn0: ") and "Value error" not in message, message
    r = lab.post("/api/controls", json={"speed": "fast"})  # neither member of the union:
    message = r.json()["error"]  # one sentence, not one per member tagged with its type
    assert message == ("speed: speed must be a number or 'max' (as fast as possible), got "
                       "'fast'"), message

def test_malformed_json_body(lab):
    for path in ("/api/trial", "/api/clamp", "/api/maps/tn"):
        r = lab.post(path, content=b'{"tn0": [1, 2', headers={"content-type": "application/json"})
        assert_error(r, 422, "not valid JSON")
    r = lab.post("/api/trial", content=b"[1, 2]", headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["error"]
    assert lab.post("/api/trial", json={"session": 1}).status_code == 200


def test_not_a_finite_number(lab):
    r = lab.post("/api/trial", content=b'{"tn0": [NaN, 1]}',
                 headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["error"]
    assert lab.get("/api/state").status_code == 200


def test_lesions_and_clamps_on_a_fully_connected_genome(lab):
    s = lab.post("/api/genome", json={"name": "rand-f"}).json()
    assert s["genome"]["network"] == "full" and not s["genome"]["has_levels"]
    assert "no levels" in s["lesion_unavailable"]
    assert_error(lab.post("/api/lesion", json={"cut_lower": True}), 409, "rand-f", "no levels")
    assert_error(lab.post("/api/lesion", json={"cut_upper": True}), 409, "no levels")
    assert_error(lab.post("/api/clamp", json={"bn": [1, 1]}), 409, "clamping the BNs")
    assert_error(lab.post("/api/trial", json={"session": 1, "cut_upper": True}), 409, "no levels")
    assert_error(lab.post("/api/trial", json={"bn_clamp": [0, 0]}), 409, "clamping")
    assert_error(lab.post("/api/maps/bn", json={"grid": 5}), 409, "BN clamp map")
    # restoring (False) and releasing (null) are harmless; the trial still runs
    assert lab.post("/api/lesion", json={"cut_lower": False}).status_code == 200
    assert lab.post("/api/clamp", json={"bn": None}).status_code == 200
    t = lab.post("/api/trial", json={"session": 1, "play": False}).json()
    assert lab.post("/api/step", json={"steps": 3}).json()["step"] == 3
    assert t["lesion"] == {"cut_upper": False, "cut_lower": False}


def test_an_absent_or_unusable_preferred_genome_falls_back(genome_dir, tmp_path):
    for preferred, why in (("bottleneck-best", "no genome named 'bottleneck-best'"),
                           ("broken", "genome 'broken' cannot be used")):
        app = create_app(LabConfig(genome_dir=genome_dir, genome=preferred, viser_port=0,
                                   worker=False, data_dir=tmp_path))
        with TestClient(app, base_url="http://127.0.0.1") as c:
            s = c.get("/api/state").json()
            assert s["genome"]["name"] == "rand-b"  # the first usable one
            assert why in s["note"] and "first usable genome instead" in s["note"]


def test_no_genome_loaded(tmp_path):
    app = create_app(LabConfig(genome_dir=tmp_path, viser_port=0, worker=False,
                               data_dir=tmp_path / "data"))
    with TestClient(app, base_url="http://127.0.0.1") as c:
        s = c.get("/api/state").json()
        assert s["genome"] is None and s["trial"] is None
        assert_error(c.post("/api/trial", json={"session": 1}), 409, "no genome is loaded")
        assert_error(c.post("/api/play"), 409, "no genome")
        assert_error(c.get("/api/trace"), 409, "no genome")
        assert_error(c.post("/api/maps/tn", json={"grid": 3}), 422, "worker is not running")


# --- several clients at once ------------------------------------------------------------------

def test_concurrent_clients_cannot_corrupt_the_lab(lab):
    errors = []

    def hammer(k):
        try:
            for i in range(15):
                calls = [("post", "/api/trial", {"session": 1 + (k + i) % 12, "play": i % 2 == 0}),
                         ("post", "/api/step", {"steps": 3}), ("get", "/api/state", None),
                         ("post", "/api/lesion", {"cut_lower": i % 2 == 1}),
                         ("post", "/api/clamp", {"bn": [k - 1.5, 0.5]} if i % 3 else {"bn": None}),
                         ("get", "/api/trace", None), ("post", "/api/controls", {"speed": 8})]
                m, p, b = calls[(k + i) % len(calls)]
                r = lab.get(p) if m == "get" else lab.post(p, json=b)
                if r.status_code >= 500 or r.status_code not in (200, 409):
                    errors.append((p, b, r.status_code, r.text))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(repr(e))

    threads = [threading.Thread(target=hammer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors[:3]
    lab.post("/api/pause")
    t = lab.get("/api/trial").json()
    tr = lab.get("/api/trace").json()
    assert tr["trial_id"] == t["id"]
    assert len(tr["act"]) == tr["upto"] <= t["step"]
    assert lab.post("/api/trial", json={"session": 1, "play": False}).status_code == 200
    assert lab.post("/api/step", json={"steps": 4}).json()["step"] == 4
    assert lab.app.state.replay.errors == 0
