"""The worker is supervised: kill it (SIGKILL, as the out-of-memory killer does) and the server
stays up, says so, starts another, and the lab keeps working; a running evolution resumes from
its last checkpoint and ends with the champion of a run never interrupted.

``ctrnn-lab serve`` runs as a subprocess (a real worker process to kill, real HTTP for the
event stream); the uninterrupted run comes from ``engine.evolution.EvolutionRun`` directly.
"""

import json
import os
import signal
import threading

import httpx
import numpy as np
import psutil
import pytest

from engine.evolution import EvolutionRun, RunConfig
from engine.genome_file import load_genome
from lab_server import LabServer, make_genomes
from lab_wait import wait_until

GENERATIONS = 4
SEED = 3


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    er = EvolutionRun(RunConfig("bottleneck", GENERATIONS, SEED),
                      tmp_path_factory.mktemp("uninterrupted"), threads=1)
    er.run()
    return {"history": er.history, "champion": load_genome(er.dir / "champion.json")}


@pytest.fixture(scope="module")
def server(tmp_path_factory, reference):
    genome_dir = make_genomes(tmp_path_factory.mktemp("sup-genomes"))
    lab = LabServer(genome_dir, log=tmp_path_factory.mktemp("log") / "serve.log").wait_ready()
    yield lab
    assert lab.stop() == 0, lab.log_text()


@pytest.fixture
def api(server):
    with httpx.Client(base_url=server.url, timeout=10) as c:
        yield c


def wait_for(predicate, what="condition"):
    return wait_until(predicate, what=what, every=0.05)


def kill_worker(api, server) -> int:
    pid = api.get("/api/state").json()["worker"]["pid"]
    proc = psutil.Process(pid)
    assert proc.ppid() == server.proc.pid, "the worker is the server's own child"
    os.kill(pid, signal.SIGKILL)
    return pid


def follow_events(url, seen):
    """Read the evolution's event stream (real HTTP, as a browser's EventSource does) until
    the snapshot of a finished run."""
    with httpx.Client(timeout=httpx.Timeout(10, read=120)) as c:
        with c.stream("GET", url + "/api/evolution/events") as r:
            kind = None
            for line in r.iter_lines():
                if line.startswith("event: "):
                    kind = line[7:]
                elif line.startswith("data: "):
                    d = json.loads(line[6:])
                    seen.append((kind, d))
                    if kind == "snapshot" and d["state"]["status"] == "done":
                        return


def strip_seconds(history):
    return [{k: v for k, v in h.items() if k != "seconds"} for h in history]


@pytest.mark.slow
def test_sigkill_during_an_evolution_resumes_to_the_same_champion(server, api, reference):
    seen = []
    reader = threading.Thread(target=follow_events, args=(server.url, seen), daemon=True)
    reader.start()
    r = api.post("/api/evolution", json={"network": "bottleneck", "seed": SEED,
                                         "generations": GENERATIONS})
    assert r.status_code == 202, r.text
    run = r.json()["run"]
    wait_for(lambda: api.get("/api/evolution").json()["generation"] >= 1, what="generation 1")
    old_pid = kill_worker(api, server)
    # the server answers all the while the worker is replaced
    def replaced():
        s = api.get("/api/state")
        assert s.status_code == 200 and api.get("/api/trial").status_code == 200
        w = s.json()["worker"]
        return w if w["alive"] and w["pid"] not in (None, old_pid) else None
    w = wait_for(replaced, what="a new worker")
    assert w["restarts"] == 1
    death = w["last_death"]
    assert death["pid"] == old_pid and "SIGKILL" in death["reason"]
    assert {"kind": "evolve", "outcome": "resumed"}.items() <= death["jobs"][0].items(), death
    assert not psutil.pid_exists(old_pid) or \
        psutil.Process(old_pid).status() == psutil.STATUS_ZOMBIE
    s = wait_for(lambda: (s := api.get("/api/evolution").json())["status"] in ("done", "failed")
                 and s, what="the resumed evolution")
    assert s["status"] == "done" and s["run"] == run, s
    assert any("resumes from its last checkpoint" in n["text"] for n in s["notes"]), s["notes"]
    assert strip_seconds(s["history"]) == strip_seconds(reference["history"])
    champion = load_genome(server.data_dir / "runs" / run / "champion.json")
    assert np.array_equal(champion.bits, reference["champion"].bits)
    assert champion.result["goals_reevaluated"] == \
        reference["champion"].result["goals_reevaluated"]
    # the event stream told the page: generations, the worker's death, the final snapshot
    reader.join(30)
    assert not reader.is_alive(), "the event stream did not bring the final snapshot"
    kinds = [k for k, _ in seen]
    assert kinds[0] == "snapshot" and kinds.count("generation") >= GENERATIONS - 1
    assert any(k == "status" and "died" in d.get("note", "") for k, d in seen)


@pytest.mark.slow
def test_a_map_whose_worker_dies_fails_with_the_reason_and_the_next_one_works(server, api):
    job = api.post("/api/maps/tn", json={"grid": 201}).json()
    wait_for(lambda: api.get(f"/api/jobs/{job['id']}").json()["status"] == "running",
             what="the map to run")
    restarts = api.get("/api/state").json()["worker"]["restarts"]
    old_pid = kill_worker(api, server)
    j = wait_for(lambda: (j := api.get(f"/api/jobs/{job['id']}").json())["status"] != "running"
                 and j, what="the map to fail")
    assert j["status"] == "failed" and "died while it ran this job" in j["error"], j
    assert "SIGKILL" in j["error"]
    w = wait_for(lambda: (w := api.get("/api/state").json()["worker"])["alive"]
                 and w["pid"] != old_pid and w, what="a new worker")
    assert w["restarts"] == restarts + 1
    job2 = api.post("/api/maps/tn", json={"grid": 3}).json()
    done = wait_for(lambda: (d := api.get(f"/api/jobs/{job2['id']}").json())["status"]
                    in ("done", "failed") and d, what="the next map")
    assert done["status"] == "done", done
    assert api.get("/api/maps/tn").json()["grid"] == 3
