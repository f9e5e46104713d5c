"""The lab's trial tools through the HTTP API, in-process: one-off levels of a map cell, fresh
noise seeds, the same trial with new noise, to the end, the scene's mark of a step, repeat x N
in the worker, maps kept per genome and shown on arrival, and the offline API docs.

Every trial here is compared with the engine's own trial of the same setup (``engine.live``),
step for step where it matters: the lab adds no arithmetic of its own.
"""

import re
import shutil
from dataclasses import replace
from functools import partial

import pytest

from app.lab.lab import FRESH_SEED_RANGE
from engine.constants import MAX_STEPS
from engine.genome_file import load_genome
from engine.live import ScheduledTrial, TrialSetup
from lab_client import lab_client
from lab_server import ROOT, make_genomes
from lab_wait import wait_until

SHIPPED = ROOT / "genomes" / "bottleneck-best.json"


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    d = make_genomes(tmp_path_factory.mktemp("genomes"))
    shutil.copy(SHIPPED, d / SHIPPED.name)
    return d


@pytest.fixture(scope="module")
def client(genome_dir, tmp_path_factory):
    with lab_client(genome_dir, "bottleneck-best", tmp_path_factory.mktemp("data")) as c:
        yield c


@pytest.fixture
def lab(client):
    """The shipped champion, 1x, noise off, levels intact."""
    assert client.post("/api/genome", json={"name": "bottleneck-best"}).status_code == 200
    client.post("/api/controls", json={"speed": 1, "sensor_noise": False, "motor_noise": False})
    client.post("/api/lesion", json={"cut_upper": False, "cut_lower": False})
    client.post("/api/clamp", json={"bn": None})
    return client


def champion():
    g = load_genome(SHIPPED)
    return g.params, g.conditions


def run_to_end(client):
    client.post("/api/trial/finish")
    t = client.get("/api/trial").json()
    assert t["status"] == "done"
    return t, client.get("/api/trace").json()


def engine_trial(setup: TrialSetup):
    params, cond = champion()
    t = ScheduledTrial(params, cond, setup)
    t.advance_to(MAX_STEPS)
    return t


def wait_job(client, job_id):
    return wait_until(lambda: (j := client.get(f"/api/jobs/{job_id}").json())["status"]
                      in ("done", "failed", "cancelled") and j, what=f"job {job_id}")


def test_a_bn_map_cell_is_one_clamped_cut_trial_and_the_next_runs_intact(lab):
    t = lab.post("/api/trial", json={"session": 1, "bn_clamp": [-7.0, 5.0], "cut_upper": True,
                                     "cut_lower": False, "stop_at_checkpoint": True,
                                     "origin": "bn-map", "play": False}).json()
    assert t["bn_clamp"] == [-7.0, 5.0] and t["lesion"]["cut_upper"]
    s = lab.get("/api/state").json()
    # the trial has its levels; the lab's (the next trial's) are untouched
    assert s["trial"]["bn_clamp"] == [-7.0, 5.0] and s["trial"]["lesion"]["cut_upper"]
    assert s["controls"]["bn_clamp"] is None and not s["controls"]["cut_upper"]
    run_to_end(lab)
    for body in ({"session": 5, "origin": "session"}, {"tn0": [5.0, 2.0], "origin": "tn-map"}):
        t = lab.post("/api/trial", json={**body, "play": False}).json()
        su = t["setup"]
        assert su["bn_clamp"] is None and not su["cut_upper"] and not su["cut_lower"], body
        done, trace = run_to_end(lab)
        ref = engine_trial(TrialSetup(tuple(su["tn0"]), su["session"], seed=su["seed"]))
        assert done["result"]["steps"] == ref.steps and trace["pose"] == \
            ref.record().pose.tolist()
    # levels set through the controls are the standing ones: the next trial has them
    lab.post("/api/lesion", json={"cut_lower": True})
    t = lab.post("/api/trial", json={"session": 2, "play": False}).json()
    assert t["setup"]["cut_lower"] and t["lesion"]["cut_lower"]


def test_a_trial_without_a_seed_draws_a_fresh_one_and_a_seed_set_is_used_once(lab):
    lab.post("/api/controls", json={"sensor_noise": True, "motor_noise": True})
    seeds = [lab.post("/api/trial", json={"session": 3, "play": False}).json()["setup"]["seed"]
             for _ in range(3)]
    assert len(set(seeds)) == 3
    assert all(FRESH_SEED_RANGE[0] <= s < FRESH_SEED_RANGE[1] for s in seeds)
    assert FRESH_SEED_RANGE[1] <= 2 ** 53  # a JavaScript number (the page, a URL) is exact
    lab.post("/api/controls", json={"seed": 41})
    assert lab.get("/api/state").json()["controls"]["next_seed"] == 41
    assert lab.post("/api/trial", json={"session": 3, "play": False}).json()["setup"]["seed"] \
        == 41
    s = lab.get("/api/state").json()["controls"]
    assert s["next_seed"] is None and s["seed"] == 41  # shown: the current trial's
    assert lab.post("/api/trial", json={"session": 3}).json()["setup"]["seed"] != 41


def test_again_reruns_the_setup_with_new_noise_and_a_given_seed_replays_exactly(lab):
    lab.post("/api/controls", json={"sensor_noise": True, "motor_noise": True})
    first = lab.post("/api/trial", json={"session": 4, "play": False}).json()
    lab.post("/api/step", json={"steps": 30})
    lab.post("/api/lesion", json={"cut_lower": True})  # a live cut at step 30
    a, a_trace = run_to_end(lab)
    b = lab.post("/api/trial/again", json={"play": False}).json()
    assert b["id"] != first["id"] and b["setup"]["seed"] != a["setup"]["seed"]
    for key in ("tn0", "session", "sensor_noise", "motor_noise", "cut_upper"):
        assert b["setup"][key] == a["setup"][key], key
    assert b["setup"]["schedule"] == a["replay_schedule"]  # the cut, at its step
    b_done, b_trace = run_to_end(lab)
    assert b_trace["pose"] != a_trace["pose"]  # other noise
    c = lab.post("/api/trial/again", json={"seed": a["setup"]["seed"], "play": False}).json()
    assert c["setup"]["seed"] == a["setup"]["seed"]
    c_done, c_trace = run_to_end(lab)
    assert c_trace["pose"] == a_trace["pose"] and c_trace["gamma"] == a_trace["gamma"]
    assert c_done["result"]["steps"] == a["result"]["steps"]


def test_to_the_end_and_the_scene_mark_of_a_step(lab):
    params, cond = champion()
    lab.post("/api/trial", json={"session": 1, "play": False})
    r = lab.post("/api/scene/marker", json={"step": 50}).json()
    assert r["step"] == 0  # nothing shown beyond the step the trial stands at
    t, trace = run_to_end(lab)
    ref = engine_trial(TrialSetup(tuple(params.tn0[0]), 1))
    assert t["result"]["steps"] == ref.steps and t["step"] == ref.steps
    r = lab.post("/api/scene/marker", json={"step": 50}).json()
    pose = ref.record().pose[49]
    assert r["step"] == 50 and (r["pose"]["x_mm"], r["pose"]["y_mm"]) == tuple(pose[:2])
    assert lab.get("/api/scene").json()["marker"]["label"] == "step 50"
    assert lab.post("/api/scene/marker", json={"step": None}).json()["step"] is None
    assert lab.get("/api/scene").json()["marker"] is None
    assert lab.post("/api/trial/finish").status_code == 409  # it has ended
    assert lab.post("/api/scene/marker", json={"step": -1}).status_code == 422
    # the mark belongs to its trial: the next trial's first frame removes it, whichever page
    # (or none) drew it
    lab.post("/api/scene/marker", json={"step": 20})
    assert lab.get("/api/scene").json()["marker"]["label"] == "step 20"
    lab.post("/api/trial", json={"session": 2, "play": False})
    wait_until(lambda: lab.get("/api/scene").json()["marker"] is None,
               what="the next trial to remove the mark")


def test_repeat_runs_the_setup_per_seed_in_the_worker_exactly_as_the_lab(lab):
    params, cond = champion()
    lab.post("/api/trial", json={"session": 6, "play": False})  # noise off: repeats turn it on
    lab.post("/api/step", json={"steps": 20})
    lab.post("/api/lesion", json={"cut_upper": True})  # a live cut: repeated at its step
    job = lab.post("/api/repeat", json={"repeats": 4})
    assert job.status_code == 202
    j = wait_job(lab, job.json()["id"])
    assert j["status"] == "done", j
    r = j["result"]
    su = r["setup"]
    assert su["sensor_noise"] and su["motor_noise"] and su["session"] == 6
    assert su["schedule"] == [{"step": 20, "kind": "lesion", "cut_upper": True,
                               "cut_lower": False}]
    assert len({row["seed"] for row in r["repeats"]}) == 4 and r["n"] == 4
    base = TrialSetup(**su)
    for row in r["repeats"]:
        ref = engine_trial(replace(base, seed=row["seed"])).result()
        assert (row["outcome"], row["steps"], row["sequence"]) == (ref.outcome, ref.steps,
                                                                   ref.sequence)
    assert sum(r["counts"].values()) == 4
    assert r["success"] == sum(row["goal"] > 0 for row in r["repeats"])
    assert r["success_rate"] == pytest.approx(r["success"] / 4)
    assert lab.post("/api/repeat", json={"repeats": 101}).status_code == 422


def upload_genome(lab, name: str, data: bytes) -> None:
    """Upload ``data`` to the library as ``name`` (201)."""
    r = lab.post("/api/library", params={"filename": f"{name}.json"}, content=data,
                 headers={"content-type": "application/json"})
    assert r.status_code == 201, r.text


def test_the_maps_on_arrival_are_the_loaded_genomes_even_under_a_reused_name(lab, genome_dir):
    """A saved genome's maps are being computed when it is deleted and another genome is
    uploaded and loaded under its name: the maps the new one opens with are its own jobs, not
    the old genome's (whose results are not shown for it), and they are shown once done."""
    files = {n: (genome_dir / f"{n}.json").read_bytes() for n in ("rand-b", "bottleneck-best")}
    upload = partial(upload_genome, lab)

    upload("reused", files["rand-b"])
    assert lab.post("/api/genome", json={"name": "reused"}).status_code == 200
    old = lab.post("/api/maps/defaults").json()["maps"]
    assert lab.delete("/api/library/reused").status_code in (200, 204)
    upload("reused", files["bottleneck-best"])
    assert lab.post("/api/genome", json={"name": "reused"}).status_code == 200
    new = lab.post("/api/maps/defaults").json()["maps"]
    assert [m["kind"] for m in new] == [m["kind"] for m in old] == ["tn_map", "bn_map"]
    assert not {m["id"] for m in new} & {m["id"] for m in old}
    try:
        for m in new:
            if not m.get("cached"):
                assert wait_job(lab, m["id"])["status"] == "done"
        for kind in ("tn", "bn"):
            assert lab.get(f"/api/maps/{kind}").status_code == 200
    finally:
        for m in old:
            wait_job(lab, m["id"])
        lab.delete("/api/library/reused")


def test_a_repeats_seed_is_replayed_only_under_the_genome_it_ran_on(lab, genome_dir):
    """A repeat records the fingerprint of its genome; a trial that names a fingerprint runs
    only under that genome: not under another genome uploaded under the same name."""
    files = {n: (genome_dir / f"{n}.json").read_bytes() for n in ("rand-b", "bottleneck-best")}
    upload = partial(upload_genome, lab)

    upload("swap", files["bottleneck-best"])
    try:
        assert lab.post("/api/genome", json={"name": "swap"}).status_code == 200
        mine = lab.get("/api/state").json()["genome"]["fingerprint"]
        job = wait_job(lab, lab.post("/api/repeat", json={"repeats": 2}).json()["id"])
        assert job["status"] == "done" and job["genome_fingerprint"] == mine
        seed = job["result"]["repeats"][0]["seed"]
        ok = lab.post("/api/trial", json={"session": 1, "seed": seed, "origin": "repeat",
                                          "genome_fingerprint": mine, "play": False})
        assert ok.status_code == 200, ok.text
        assert lab.delete("/api/library/swap").status_code in (200, 204)
        upload("swap", files["rand-b"])  # another genome under the name
        before = lab.get("/api/state").json()
        r = lab.post("/api/trial", json={"genome": "swap", "session": 1, "seed": seed,
                                         "origin": "repeat", "genome_fingerprint": mine})
        assert r.status_code == 409 and "not the genome this trial was made with" in r.text
        after = lab.get("/api/state").json()
        assert after["trial"]["id"] == before["trial"]["id"]
        assert after["genome"]["fingerprint"] == mine  # the loaded one stays as it was
        assert lab.post("/api/genome", json={"name": "swap"}).status_code == 200
        r = lab.post("/api/trial", json={"session": 1, "seed": seed, "origin": "repeat",
                                         "genome_fingerprint": mine})
        assert r.status_code == 409
        assert lab.post("/api/trial", json={"genome_fingerprint": "x" * 40}).status_code == 422
    finally:
        lab.post("/api/genome", json={"name": "bottleneck-best"})
        lab.delete("/api/library/swap")


def test_maps_on_arrival_are_kept_per_genome_and_zoom_is_a_window(lab, genome_dir):
    first = lab.post("/api/maps/defaults").json()["maps"]
    assert [m["kind"] for m in first] == ["tn_map", "bn_map"]
    for m in first:
        if not m.get("cached"):
            assert wait_job(lab, m["id"])["status"] == "done"
    s = lab.get("/api/state").json()
    assert s["maps"]["tn"]["grid"] == 21 and s["maps"]["bn"]["grid"] == 21
    fig = lab.get("/api/maps/bn/figure").json()["figure"]
    names = [t.get("name", "") for t in fig["data"]]
    assert any(n.startswith("session ") for n in names)  # the sessions' BN paths
    # a zoomed window of the TN map, at the map's grid
    win = [0.0, 5.0, 0.0, 5.0]
    z = lab.post("/api/maps/tn", json={"grid": 21, "window": win})
    assert z.status_code == 202
    assert wait_job(lab, z.json()["id"])["status"] == "done"
    m = lab.get("/api/maps/tn").json()
    assert m["window"] == win and m["map"]["x"][0] == 0.0 and m["map"]["x"][-1] == 5.0
    # a fully connected genome: a TN map only
    lab.post("/api/genome", json={"name": "rand-f"})
    only = lab.post("/api/maps/defaults").json()["maps"]
    assert [x["kind"] for x in only] == ["tn_map"]
    assert lab.post("/api/maps/bn", json={"grid": 5}).status_code == 409
    # back: the maps of the champion are there again, the zoomed TN map still shown
    lab.post("/api/genome", json={"name": "bottleneck-best"})
    s = lab.get("/api/state").json()
    assert s["maps"]["tn"]["window"] == win and s["maps"]["bn"]["grid"] == 21
    # zoom out: the whole window again, from the kept map
    again = lab.post("/api/maps/tn", json={"grid": 21})
    assert again.status_code == 200 and again.json()["cached"]
    assert lab.get("/api/state").json()["maps"]["tn"]["window"] == [-10, 10, -10, 10]


def test_the_api_docs_load_nothing_from_another_host(client):
    page = client.get("/docs")
    assert page.status_code == 200
    urls = re.findall(r"""(?:src|href)=["']([^"']+)["']|url:\\s*["']([^"']+)["']""", page.text)
    urls = [a or b for a, b in urls]
    assert urls and all(u.startswith("/") for u in urls), urls
    for u in urls:
        if u.startswith("/vendor/"):
            assert client.get(u).status_code == 200, u
    redoc = client.get("/redoc").text
    assert "cdn." not in redoc and "fonts.googleapis" not in redoc
    assert "/vendor/docs/redoc.standalone.js" in redoc
