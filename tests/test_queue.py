"""A bounded, visible queue (issue 13 item 5): at most ``MAX_QUEUED_JOBS`` jobs wait (then 429
with the reason); an identical map request already queued or running is answered with that
job; ``/api/queue`` lists queued and running jobs, and each can be cancelled.

The job table's rules are checked on a ``Worker`` whose process is a stand-in (no process: the
table decides before anything is sent); the HTTP side with the lab's real worker, its queue
made short so that a test fills it with few jobs.
"""

import queue
from types import SimpleNamespace

import pytest

from app.errors import QueueFull
from app.limits import MAX_QUEUED_JOBS
from app.worker import BatchJob, TnMapJob, Worker
from app.worker.protocol import Cancelled, Result, Started, Submit
from lab_client import lab_client
from lab_server import make_genomes
from lab_wait import wait_until


def table_only_worker() -> Worker:
    """A Worker whose process is a stand-in: submit / cancel go to an in-process queue."""
    w = Worker(1, supervise=False)
    w._current = SimpleNamespace(requests=queue.Queue(), closing=False,
                                 process=SimpleNamespace(is_alive=lambda: True, pid=1))
    return w


def a_map(seed=0, grid=3):
    return TnMapJob({"genome": "g"}, "g", grid, (-10, 10, -10, 10), seed=seed)


def test_the_queue_takes_at_most_max_queued_jobs_then_429():
    w = table_only_worker()
    for k in range(MAX_QUEUED_JOBS):
        w.submit(a_map(seed=k), {})
    with pytest.raises(QueueFull) as e:
        w.submit(a_map(seed=99), {})
    assert e.value.status == 429 and f"({MAX_QUEUED_JOBS})" in e.value.message
    assert len(w.queue()["queued"]) == MAX_QUEUED_JOBS
    sent = [w._current.requests.get_nowait() for _ in range(MAX_QUEUED_JOBS)]
    assert all(isinstance(m, Submit) for m in sent) and w._current.requests.empty()
    # a running job does not wait: one more may queue; a cancelled one frees its place
    w._reply(w._current, Started(1))
    w.submit(a_map(seed=100), {})
    with pytest.raises(QueueFull):
        w.submit(a_map(seed=101), {})
    w.cancel(2)
    w._reply(w._current, Cancelled(2))
    w.submit(a_map(seed=101), {})
    q = w.queue()
    assert [j["id"] for j in q["running"]] == [1]
    assert len(q["queued"]) == MAX_QUEUED_JOBS and 2 not in [j["id"] for j in q["queued"]]
    assert q["max_queued"] == MAX_QUEUED_JOBS


def test_an_identical_request_queued_or_running_is_answered_with_that_job():
    w = table_only_worker()
    first = w.submit(a_map(seed=1), {"what": "map"}, key=("tn", 1))
    again = w.submit(a_map(seed=1), {"what": "map"}, key=("tn", 1))
    assert again["id"] == first["id"] and again["existing"] is True
    other = w.submit(a_map(seed=2), {}, key=("tn", 2))
    assert other["id"] != first["id"]
    w._reply(w._current, Started(first["id"]))
    assert w.submit(a_map(seed=1), {}, key=("tn", 1))["id"] == first["id"]  # running
    w._reply(w._current, Result(first["id"], {"map": {}, "figure": {}}))
    fresh = w.submit(a_map(seed=1), {}, key=("tn", 1))  # done: a new request is a new job
    assert fresh["id"] not in (first["id"], other["id"]) and "existing" not in fresh
    w.cancel(fresh["id"])  # cancelling: not the answer to the next identical request
    assert w.submit(a_map(seed=1), {}, key=("tn", 1))["id"] != fresh["id"]
    # without a key (a batch) nothing is merged
    b = BatchJob({"genome": "g"}, "g", 2)
    assert w.submit(b, {})["id"] != w.submit(b, {})["id"]
    # the identical answer needs no room in a full queue
    w2 = table_only_worker()
    keep = w2.submit(a_map(seed=0), {}, key="k")
    for k in range(1, MAX_QUEUED_JOBS):
        w2.submit(a_map(seed=k), {})
    assert w2.submit(a_map(seed=0), {}, key="k")["id"] == keep["id"]


def test_recent_lists_every_waiting_job_and_the_last_finished_ones():
    w = table_only_worker()
    ids = [w.submit(a_map(seed=k), {})["id"] for k in range(12)]
    for i in ids[:8]:
        w._reply(w._current, Started(i))
        w._reply(w._current, Result(i, {}))
    shown = [j["id"] for j in w.recent(5)]
    assert shown == ids[3:]  # the last 5 finished, then the 4 still queued


# --- over HTTP, with the real worker ---------------------------------------------------------

@pytest.fixture(scope="module")
def client(tmp_path_factory):
    genome_dir = make_genomes(tmp_path_factory.mktemp("shipped"))
    with lab_client(genome_dir, "rand-b", tmp_path_factory.mktemp("data")) as c:
        yield c


@pytest.mark.slow
def test_the_queue_over_http_bounded_merged_listed_and_cancellable(client):
    worker = client.app.state.worker
    worker.max_queued = 3
    try:
        big = client.post("/api/maps/tn", json={"grid": 201, "seed": 1})
        assert big.status_code == 202, big.text
        wait_until(lambda: client.get(f"/api/jobs/{big.json()['id']}").json()["status"]
                   == "running", what="the big map to run")
        again = client.post("/api/maps/tn", json={"grid": 201, "seed": 1})
        assert again.status_code == 202 and again.json()["id"] == big.json()["id"]
        assert again.json()["existing"] is True
        waiting = [client.post("/api/maps/tn", json={"grid": 5, "seed": s}) for s in (2, 3, 4)]
        assert [r.status_code for r in waiting] == [202, 202, 202]
        assert client.post("/api/maps/tn", json={"grid": 5, "seed": 2}).json()["id"] == \
            waiting[0].json()["id"]  # identical: answered, not refused
        full = client.post("/api/maps/bn", json={"grid": 5})
        assert full.status_code == 429 and "queue" in full.json()["error"], full.text
        full = client.post("/api/batch", json={"repeats": 1})
        assert full.status_code == 429
        q = client.get("/api/queue").json()
        assert [j["id"] for j in q["running"]] == [big.json()["id"]]
        assert [j["id"] for j in q["queued"]] == [r.json()["id"] for r in waiting]
        assert q["max_queued"] == 3
        state_jobs = {j["id"] for j in client.get("/api/state").json()["worker"]["jobs"]}
        assert state_jobs >= {big.json()["id"], *(r.json()["id"] for r in waiting)}
        for job in [big.json(), *(r.json() for r in waiting)]:
            assert client.post(f"/api/jobs/{job['id']}/cancel").status_code == 200
        def empty():
            q = client.get("/api/queue").json()
            return not q["queued"] and not q["running"]

        wait_until(empty, what="the queue to empty")
        for job in [big.json(), *(r.json() for r in waiting)]:
            assert client.get(f"/api/jobs/{job['id']}").json()["status"] == "cancelled"
    finally:
        worker.max_queued = MAX_QUEUED_JOBS


def test_an_evolution_refused_by_a_full_queue_leaves_no_run_folder(tmp_path):
    from app.evolution_job import EvolutionManager
    from app.library import GenomeLibrary
    from engine.evolution import RunConfig

    w = table_only_worker()
    for k in range(MAX_QUEUED_JOBS):
        w.submit(a_map(seed=k), {})
    evo = EvolutionManager(w, tmp_path / "runs", GenomeLibrary(tmp_path / "shipped"))
    with pytest.raises(QueueFull):
        evo.start(RunConfig("bottleneck", 2, 1))
    assert list((tmp_path / "runs").iterdir()) == []
    assert evo.status()["status"] == "none"
