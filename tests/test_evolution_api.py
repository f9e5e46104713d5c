"""Evolution from the HTTP API (in the worker), and the trial start that a shared URL uses.

The champion an evolution ends with is compared with ``engine.evolution.EvolutionRun`` run
directly: cancelling and resuming through the API must not change a bit of it.
"""

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.server import LabConfig, create_app
from engine.evolution import EvolutionRun, RunConfig
from engine.genome_file import load_genome
from lab_server import make_genomes
from lab_wait import wait_until

GENERATIONS = 3


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def client(tmp_path_factory, data_dir):
    genome_dir = make_genomes(tmp_path_factory.mktemp("genomes"))
    app = create_app(LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0,
                               worker_threads=1, data_dir=data_dir))
    with TestClient(app, base_url="http://127.0.0.1") as c:
        assert c.app.state.worker.ready.wait(60), "the worker process did not start"
        yield c


def wait_evolution(client, statuses=("done", "failed", "cancelled"), what=None):
    def there():
        s = client.get("/api/evolution").json()
        return s if (what(s) if what else s["status"] in statuses) else None
    return wait_until(there, what="the evolution", every=0.05,
                      detail=lambda: str(client.get("/api/evolution").json()))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run, straight from the engine: seed 5, 3 generations."""
    er = EvolutionRun(RunConfig("bottleneck", GENERATIONS, 5), tmp_path_factory.mktemp("ref"),
                      threads=1)
    result = er.run()
    return {"history": er.history, "result": result,
            "champion": load_genome(er.dir / "champion.json")}


def strip_seconds(history):
    return [{k: v for k, v in h.items() if k != "seconds"} for h in history]


@pytest.mark.slow
def test_evolve_cancel_resume_ends_with_the_uninterrupted_champion(client, data_dir, reference):
    r = client.post("/api/evolution", json={"network": "bottleneck", "seed": 5,
                                            "generations": GENERATIONS})
    assert r.status_code == 202, r.text
    run = r.json()["run"]
    # one at a time: a second start is refused and names the running one
    r2 = client.post("/api/evolution", json={"network": "full", "seed": 1, "generations": 2})
    assert r2.status_code == 409
    assert run in r2.json()["error"] and "one evolution runs at a time" in r2.json()["error"]
    s = wait_evolution(client, what=lambda s: s["generation"] >= 1)
    # the best so far can be replayed while evolution goes on
    r = client.post("/api/evolution/replay", json={})
    assert r.status_code == 200, r.text
    assert r.json()["genome"]["name"].startswith(f"run:{run}:")
    assert r.json()["trial"]["status"] in ("playing", "done")
    c = client.post("/api/evolution/cancel")
    assert c.status_code == 200 and c.json()["status"] in ("cancelling", "cancelled")
    s = wait_evolution(client)
    assert s["status"] == "cancelled", s
    done_at_cancel = s["generation"]
    assert 1 <= done_at_cancel <= GENERATIONS
    if done_at_cancel < GENERATIONS:
        assert not (data_dir / "runs" / run / "champion.json").exists()
    assert client.post("/api/evolution/cancel").status_code == 409  # nothing runs now
    r = client.post("/api/evolution/resume", json={"run": run})
    assert r.status_code == 202, r.text
    s = wait_evolution(client)
    assert s["status"] == "done", s
    assert strip_seconds(s["history"]) == strip_seconds(reference["history"])
    champion = load_genome(data_dir / "runs" / run / "champion.json")
    assert np.array_equal(champion.bits, reference["champion"].bits)
    assert s["result"]["goals_reevaluated"] == reference["result"]["goals_reevaluated"]
    # a finished run does not resume
    r = client.post("/api/evolution/resume", json={"run": run})
    assert r.status_code == 409 and "finished" in r.json()["error"]
    # the event stream's snapshot holds the whole curve
    text = client.get("/api/evolution/events", params={"follow": "false"}).text
    assert text.startswith("id: ") and "event: snapshot" in text
    snap = json.loads(text.split("data: ", 1)[1])
    assert len(snap["state"]["history"]) == GENERATIONS and snap["state"]["status"] == "done"
    # save the champion into the library, then load it
    r = client.post("/api/evolution/save", json={"name": "my-champion"})
    assert r.status_code == 201, r.text
    e = r.json()
    assert e["source"] == "saved" and e["seed"] == 5 and e["generation"] == GENERATIONS - 1
    # the file keeps the engine's 0-based index; the library also says it in the page's
    # count (from 1): the champion is the best of the last, GENERATIONS-th generation
    assert e["generations_done"] == GENERATIONS
    assert e["goals_reevaluated_mean"] == reference["result"]["goals_reevaluated_mean"]
    saved = load_genome(data_dir / "genomes" / "my-champion.json")
    assert np.array_equal(saved.bits, reference["champion"].bits)
    assert client.post("/api/evolution/save", json={"name": "my-champion"}).status_code == 409
    r = client.post("/api/evolution/save", json={"generation": 0})
    # the engine's generation 0 is the page's generation 1, and the default name says so
    assert r.status_code == 201 and r.json()["name"] == f"{run}-gen1"
    assert r.json()["generation"] == 0 and r.json()["generations_done"] == 1
    assert client.post("/api/genome", json={"name": "my-champion"}).status_code == 200
    runs = client.get("/api/evolution/runs").json()["runs"]
    assert runs[0]["run"] == run and runs[0]["finished"] and runs[0]["generations_done"] == 3
    client.post("/api/genome", json={"name": "rand-b"})


@pytest.mark.slow
def test_a_map_asked_for_during_an_evolution_runs_between_two_generations(client, data_dir,
                                                                          reference):
    r = client.post("/api/evolution", json={"network": "bottleneck", "seed": 5,
                                            "generations": GENERATIONS})
    assert r.status_code == 202, r.text
    run = r.json()["run"]
    wait_evolution(client, what=lambda s: s["generation"] >= 1)
    job = client.post("/api/maps/tn", json={"grid": 4}).json()
    j = wait_until(lambda: (j := client.get(f"/api/jobs/{job['id']}").json())["status"]
                   in ("done", "failed") and j, what="the map", every=0.05)
    assert j["status"] == "done", j
    s = client.get("/api/evolution").json()
    assert s["status"] in ("queued", "running"), s  # the map did not wait for the run's end
    assert s["generation"] < GENERATIONS
    s = wait_evolution(client)
    assert s["status"] == "done"
    # the map in between changed nothing of the run
    assert strip_seconds(s["history"]) == strip_seconds(reference["history"])
    champion = load_genome(data_dir / "runs" / run / "champion.json")
    assert np.array_equal(champion.bits, reference["champion"].bits)


@pytest.mark.slow
def test_a_run_stopped_with_the_server_resumes_after_a_restart(tmp_path, reference):
    genome_dir = make_genomes(tmp_path / "genomes") if (tmp_path / "genomes").mkdir() is None \
        else None
    config = LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0, worker_threads=1,
                       data_dir=tmp_path / "data")
    with TestClient(create_app(config), base_url="http://127.0.0.1") as c:
        assert c.app.state.worker.ready.wait(60)
        run = c.post("/api/evolution", json={"network": "bottleneck", "seed": 5,
                                             "generations": GENERATIONS}).json()["run"]
        wait_evolution(c, what=lambda s: s["generation"] >= 1)
    # the server stopped mid-run; a new one shows the run, stopped, and resumes it
    with TestClient(create_app(config), base_url="http://127.0.0.1") as c:
        s = c.get("/api/evolution").json()
        assert s["run"] == run and s["status"] == "stopped" and 1 <= s["generation"]
        assert c.post("/api/evolution/replay", json={}).status_code == 200
        assert c.post("/api/evolution/resume", json={}).status_code == 202
        s = wait_evolution(c)
        assert s["status"] == "done", s
        assert strip_seconds(s["history"]) == strip_seconds(reference["history"])
    champion = load_genome(tmp_path / "data" / "runs" / run / "champion.json")
    assert np.array_equal(champion.bits, reference["champion"].bits)


def test_a_run_with_a_bad_config_or_checkpoint_is_listed_with_its_error_and_never_used(
        tmp_path):
    """A run folder whose config.json is no run config, whose checkpoint's history is not
    generation reports (checksum recomputed, so only its shape is wrong), or whose checkpoint
    is another run's (whole and valid, of another seed), is listed with why;
    the newest is shown as failed with why and no history, and each is refused on resume with
    the state unchanged: the page keeps working, and a good run resumes."""
    import os
    import shutil

    from engine.evolution import _body_hash
    from engine.genome_file import MODEL_VERSION

    runs = tmp_path / "data" / "runs"
    good = runs / "bottleneck-s5-good"
    EvolutionRun(RunConfig("bottleneck", 2, 5, population=8), good, threads=1).step()
    bad_config = runs / "bottleneck-s5-badconfig"
    shutil.copytree(good, bad_config)
    (bad_config / "config.json").write_text(json.dumps(
        {"network": "bottleneck", "generations": -1, "model_version": MODEL_VERSION}))
    bad_history = {}
    for name, history in (("objects", [{}]), ("numbers", [1])):
        folder = runs / f"bottleneck-s5-bad{name}"
        shutil.copytree(good, folder)
        d = json.loads((folder / "checkpoint.json").read_text())
        d["body"]["history"] = history
        d["sha256"] = _body_hash(d["body"])
        (folder / "checkpoint.json").write_text(json.dumps(d))
        bad_history[name] = folder
    # a whole, valid checkpoint of another run (another seed) in a run's folder
    other = tmp_path / "other"
    EvolutionRun(RunConfig("bottleneck", 2, 6, population=8), other, threads=1).step()
    foreign = runs / "bottleneck-s5-foreign"
    shutil.copytree(good, foreign)
    shutil.copy(other / "checkpoint.json", foreign / "checkpoint.json")
    for i, folder in enumerate([good, bad_config, foreign, *bad_history.values()]):
        os.utime(folder, (1e9 + i, 1e9 + i))  # the bad ones are the newest
    genome_dir = tmp_path / "genomes"
    genome_dir.mkdir()
    make_genomes(genome_dir)
    config = LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0, worker_threads=1,
                       data_dir=tmp_path / "data")
    with TestClient(create_app(config), base_url="http://127.0.0.1") as c:
        assert c.app.state.worker.ready.wait(60)
        assert c.get("/api/state").status_code == 200
        shown = c.get("/api/evolution").json()
        newest = bad_history["numbers"].name
        assert shown["run"] == newest and shown["status"] == "failed", shown
        assert shown["history"] == [] and shown["best"] is None
        assert "is not generation 0's report" in shown["error"]
        listed = {r["run"]: r for r in c.get("/api/evolution/runs").json()["runs"]}
        assert "error" not in listed[good.name]
        assert "bad run config" in listed[bad_config.name]["error"]
        for folder in bad_history.values():
            assert "is not generation 0's report" in listed[folder.name]["error"]
        assert "belongs to another run config" in listed[foreign.name]["error"]
        for folder in (bad_config, foreign, *bad_history.values()):
            before = (folder / "checkpoint.json").read_bytes()
            r = c.post("/api/evolution/resume", json={"run": folder.name})
            assert r.status_code == 422 and "cannot resume" in r.json()["error"], r.text
            assert (folder / "checkpoint.json").read_bytes() == before
            assert c.get("/api/evolution").json() == shown
        assert c.post("/api/evolution/resume", json={}).status_code == 422  # the one shown
        assert c.get("/api/evolution").json() == shown
        assert c.post("/api/evolution/resume", json={"run": good.name}).status_code == 202
        assert wait_evolution(c)["status"] == "done"


@pytest.mark.parametrize("body,status,words", [
    ({"network": "recurrent"}, 422, ["network"]),
    ({"generations": 0}, 422, ["generations must be at least 1"]),
    ({"seed": -1}, 422, ["seed must be a non-negative"]),
    ({"set": ["slip=2"]}, 422, ["slip"]),
    ({"set": ["nonsense=1"]}, 422, ["unknown condition"]),
    # each length within range, the maze they make folds onto itself: refused before a run
    # folder is made (it was a run that failed in the worker and listed as resumable)
    ({"set": ["segment_lengths_mm=10000,10000,10000,10000"]}, 422, ["maze corridors"]),
    ({"population": 8}, 422, ["population", "Extra inputs"]),
])
def test_bad_evolution_requests_say_why(client, body, status, words):
    before = client.get("/api/evolution").json()
    runs = client.get("/api/evolution/runs").json()
    r = client.post("/api/evolution", json={"generations": 2, **body})
    assert r.status_code == status, r.text
    for w in words:
        assert w in r.json()["error"], (w, r.json())
    assert client.get("/api/evolution").json()["run"] == before["run"]
    assert client.get("/api/evolution/runs").json() == runs  # no run folder appears


def test_the_library_counts_an_evolved_genomes_generation_from_1(client, root):
    """``generation`` is the file's own (the engine's 0-based index); ``generations_done``
    counts from 1, as the page does, where the file says the engine evolved it, and is None
    where nothing says how the file counts."""
    shipped = json.loads((root / "genomes" / "bottleneck-best.json").read_text())
    assert shipped["origin"]["source"] == "evolve" and shipped["origin"]["generation"] == 199
    cases = {"gen-evolved": ({"source": "evolve", "seed": 3, "generation": 199}, 200),
             "gen-unknown": ({"source": "test", "seed": 3, "generation": 3}, None),
             "gen-none": ({"source": "evolve", "seed": 3}, None)}
    try:
        for name, (origin, done) in cases.items():
            r = client.post(f"/api/library?filename={name}.json",
                            json={**shipped, "origin": origin})
            assert r.status_code == 201, r.text
            e = r.json()
            assert e["generation"] == origin.get("generation") and e["generations_done"] == done
        listed = {g["name"]: g for g in client.get("/api/library").json()["genomes"]}
        assert {n: listed[n]["generations_done"] for n in cases} == {
            n: done for n, (_, done) in cases.items()}
    finally:
        for name in cases:
            client.delete(f"/api/library/{name}")


def test_picking_from_runs_that_do_not_exist(client):
    assert client.post("/api/evolution/replay", json={"run": "nope"}).status_code == 404
    assert client.post("/api/evolution/replay", json={"run": "../x"}).status_code == 400
    assert client.post("/api/evolution/resume", json={"run": "nope"}).status_code == 404
    r = client.get("/api/library/run:nope:0/file")
    assert r.status_code == 404 and "no evolution run 'nope'" in r.json()["error"], r.text
    # a name given to replay is refused, not dropped (it is save's)
    r = client.post("/api/evolution/replay", json={"name": "mine"})
    assert r.status_code == 422 and "name is save's" in r.json()["error"], r.text


# --- the trial start of a shared URL ---------------------------------------------------------

def run_to_end(client):
    client.post("/api/controls", json={"speed": "max"})
    if client.get("/api/trial").json()["status"] == "paused":
        client.post("/api/play")
    t = wait_until(lambda: (t := client.get("/api/trial").json())["status"] == "done" and t,
                   what="the trial's end")
    client.post("/api/controls", json={"speed": 1})
    return t


def test_a_scheduled_cut_equals_the_same_cut_made_live(client):
    """A shared URL replays cuts and clamps at the steps they were made: the trial is the
    same, step for step, as the one where a user made them by hand."""
    client.post("/api/genome", json={"name": "rand-b"})
    base = {"session": 3, "play": False, "sensor_noise": True, "motor_noise": True, "seed": 9}
    client.post("/api/trial", json=base)
    client.post("/api/step", json={"steps": 4})
    client.post("/api/lesion", json={"cut_lower": True})
    client.post("/api/step", json={"steps": 3})
    client.post("/api/clamp", json={"bn": [1.5, -2.0]})
    live = run_to_end(client)
    live_trace = client.get("/api/trace").json()
    sched = live["replay_schedule"]
    assert sched == [{"step": 4, "kind": "lesion", "cut_upper": False, "cut_lower": True},
                     {"step": 7, "kind": "clamp", "bn": [1.5, -2.0]}]
    # elsewhere, then back through one request (as the page does with a URL)
    client.post("/api/genome", json={"name": "rand-f"})
    client.post("/api/controls", json={"sensor_noise": False, "motor_noise": False, "seed": 0})
    r = client.post("/api/trial", json={**base, "genome": "rand-b", "schedule": sched,
                                        "origin": "url", "bn_clamp": None})
    assert r.status_code == 200, r.text
    again = run_to_end(client)
    trace = client.get("/api/trace").json()
    assert again["setup"]["schedule"] == sched and again["replay_schedule"] == sched
    assert again["result"]["steps"] == live["result"]["steps"]
    assert again["result"]["outcome_name"] == live["result"]["outcome_name"]
    assert trace["pose"] == live_trace["pose"] and trace["gamma"] == live_trace["gamma"]
    s = client.get("/api/state").json()["controls"]
    assert (s["sensor_noise"], s["motor_noise"], s["seed"]) == (True, True, 9)


def test_a_refused_shared_trial_changes_nothing(client):
    client.post("/api/genome", json={"name": "rand-b"})
    before = client.get("/api/state").json()
    for body, words in (({"genome": "rand-f", "bn_clamp": [1, 1]}, "no levels"),
                        ({"genome": "rand-f", "session": 99}, "session must be"),
                        ({"genome": "missing"}, "no genome named"),
                        ({"schedule": [{"step": -1, "kind": "lesion"}]}, "step must be"),
                        ({"schedule": [{"step": 3, "kind": "teleport"}]}, "kind must be"),
                        ({"seed": -4, "genome": "rand-f"}, "seed must be")):
        r = client.post("/api/trial", json=body)
        assert 400 <= r.status_code < 500 and words in r.json()["error"], (body, r.text)
        after = client.get("/api/state").json()
        assert after["genome"]["name"] == "rand-b" and after["trial"]["id"] == \
            before["trial"]["id"] and after["controls"] == before["controls"], body
