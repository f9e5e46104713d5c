"""Disks fail cleanly (issue 13 item 4): a full or read-only data folder gets 507 with the reason
on every write path, leaves no half-made run folder, and a run that could not checkpoint says
so and resumes from its last good checkpoint, bit-identical to a run never stopped.

The tests run as root, where a chmod'ed folder stays writable, and mounting a read-only folder
needs privileges the tests do not have: a full disk and a read-only one are simulated by
making the write functions raise OSError(ENOSPC) / OSError(EROFS), in-process (the worker's
side runs its loop in a thread of the test, with in-process queues).
"""

import errno
import json
import queue
import threading

import numpy as np
import pytest

import app.evolution_job as evolution_job
import engine.evolution as evolution
import engine.genome_file as genome_file
from app.errors import LabError
from app.library import GenomeLibrary
from app.worker.child import WorkerLoop
from app.worker.kinds import EvolveJob
from app.worker.protocol import Failed, Ready, Stop, Submit
from engine.evolution import EvolutionRun, RunConfig, read_history
from engine.genome_file import load_genome
from lab_client import lab_client
from lab_server import make_genomes
from lab_wait import wait_until

FULL = OSError(errno.ENOSPC, "No space left on device")
READ_ONLY = OSError(errno.EROFS, "Read-only file system")


def raising(error):
    def write(*args, **kwargs):
        raise error
    return write


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    genome_dir = make_genomes(tmp_path_factory.mktemp("shipped"))
    with lab_client(genome_dir, "rand-b", tmp_path_factory.mktemp("data")) as c:
        yield c


def runs_folder(client):
    return sorted(p.name for p in (client.app.state.data_dir / "runs").iterdir())


@pytest.mark.parametrize("error, words", [(FULL, "disk is full"), (READ_ONLY, "read-only")])
def test_an_evolution_start_on_a_full_or_read_only_folder_is_507_and_leaves_nothing(
        client, monkeypatch, error, words):
    before_runs, before = runs_folder(client), client.get("/api/evolution").json()
    body = {"network": "bottleneck", "seed": 4, "generations": 2}
    monkeypatch.setattr(evolution_job, "atomic_write_text", raising(error))
    r = client.post("/api/evolution", json=body)
    assert r.status_code == 507, r.text
    assert error.strerror in r.json()["error"] and words in r.json()["error"]
    assert runs_folder(client) == before_runs  # no half-made run folder
    monkeypatch.undo()
    monkeypatch.setattr(evolution_job, "create_run_folder", raising(error))
    r = client.post("/api/evolution", json=body)
    assert r.status_code == 507 and error.strerror in r.json()["error"], r.text
    assert runs_folder(client) == before_runs
    assert client.get("/api/evolution").json() == before
    assert all(j["kind"] != "evolve" for j in client.get("/api/jobs").json()["jobs"])


@pytest.mark.parametrize("error", [FULL, READ_ONLY])
def test_library_uploads_and_saves_on_a_full_or_read_only_folder_are_507(
        client, monkeypatch, error, tmp_path):
    saved = client.app.state.data_dir / "genomes"
    before = sorted(saved.iterdir())
    data = (client.app.state.library.folder / "rand-b.json").read_bytes()
    # the last step of a write: a rename, or for an upload (which never replaces a file) a link
    monkeypatch.setattr(genome_file.os, "replace", raising(error))
    monkeypatch.setattr(genome_file.os, "link", raising(error))
    r = client.post("/api/library", params={"filename": "kept.json"}, content=data,
                    headers={"content-type": "application/json"})
    assert r.status_code == 507 and error.strerror in r.json()["error"], r.text
    lib = client.app.state.library
    source = tmp_path / "champion.json"
    source.write_bytes(data)
    with pytest.raises(LabError) as e:  # what /api/evolution/save does with a run's file
        lib.save("saved-champion", source)
    assert e.value.status == 507 and error.strerror in e.value.message
    monkeypatch.undo()
    assert sorted(saved.iterdir()) == before  # no temporary file left either


def test_a_library_folder_that_cannot_be_made_says_why(tmp_path, monkeypatch):
    monkeypatch.setattr(type(tmp_path), "mkdir", raising(READ_ONLY))
    with pytest.raises(LabError, match="Read-only file system"):
        GenomeLibrary(tmp_path, saved=tmp_path / "saved")


# --- a run that cannot checkpoint ----------------------------------------------------------------

CONFIG = RunConfig("bottleneck", 3, 7, population=8)


def strip_seconds(history):
    return [{k: v for k, v in h.items() if k != "seconds"} for h in history]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    er = EvolutionRun(CONFIG, tmp_path_factory.mktemp("ref"), threads=1)
    er.run()
    return er


def run_in_worker_loop(job: EvolveJob) -> list:
    """The worker's own loop, in a thread of this process: submit ``job``, wait for its end,
    stop; every reply."""
    requests, replies = queue.Queue(), queue.Queue()
    loop = WorkerLoop(requests, replies, 1)
    t = threading.Thread(target=loop.run, daemon=True)
    t.start()
    seen = []

    def ended():
        while True:
            try:
                seen.append(replies.get_nowait())
            except queue.Empty:
                break
        return any(type(m).__name__ in ("Result", "Failed", "Cancelled") for m in seen)

    requests.put(Submit(1, job))
    wait_until(ended, what="the evolution job to end", every=0.05)
    requests.put(Stop())
    t.join(60)
    assert not t.is_alive()
    assert isinstance(seen[0], Ready)
    return seen


@pytest.mark.slow
@pytest.mark.parametrize("error", [FULL, READ_ONLY])
def test_a_run_that_cannot_checkpoint_says_so_and_resumes_from_its_last_good_one(
        tmp_path, monkeypatch, uninterrupted, error):
    run_dir = tmp_path / "run"
    real = evolution.atomic_write_text
    writes = {"checkpoints": 0}

    def write(path, text):
        if path.name == "checkpoint.json":
            writes["checkpoints"] += 1
            if writes["checkpoints"] == 2:  # the second generation's checkpoint
                raise error
        return real(path, text)

    monkeypatch.setattr(evolution, "atomic_write_text", write)
    replies = run_in_worker_loop(EvolveJob(str(run_dir), CONFIG.to_dict()))
    monkeypatch.undo()
    failed = [m for m in replies if isinstance(m, Failed)]
    assert len(failed) == 1, replies
    message = failed[0].message
    assert "could not write the run's files" in message and error.strerror in message
    assert "1 of 3 generations" in message and "resume" in message
    assert len(read_history(run_dir)) == 1  # the last good checkpoint, kept
    # resumed (as the lab's resume does), it ends as the run never stopped
    replies = run_in_worker_loop(EvolveJob(str(run_dir), CONFIG.to_dict(), resume=True))
    assert any(type(m).__name__ == "Result" for m in replies), replies
    assert strip_seconds(read_history(run_dir)) == strip_seconds(uninterrupted.history)
    mine, ref = load_genome(run_dir / "champion.json"), load_genome(
        uninterrupted.dir / "champion.json")
    assert np.array_equal(mine.bits, ref.bits)
    assert {k: v for k, v in mine.result.items() if k != "seconds"} == {
        k: v for k, v in ref.result.items() if k != "seconds"}
    assert json.loads((run_dir / "config.json").read_text()) == CONFIG.to_dict()


@pytest.mark.slow
def test_a_full_disk_while_a_best_genome_is_written_stops_the_run_resumably(
        tmp_path, monkeypatch, uninterrupted):
    run_dir = tmp_path / "run"
    monkeypatch.setattr(evolution, "save_genome", raising(FULL))
    replies = run_in_worker_loop(EvolveJob(str(run_dir), CONFIG.to_dict()))
    monkeypatch.undo()
    failed = [m for m in replies if isinstance(m, Failed)]
    assert failed and "0 of 3 generations" in failed[0].message, replies
    replies = run_in_worker_loop(EvolveJob(str(run_dir), CONFIG.to_dict(), resume=True))
    assert strip_seconds(read_history(run_dir)) == strip_seconds(uninterrupted.history)


@pytest.mark.slow  # the report computes every analysis of the champion first (about 30 s)
def test_a_report_on_a_full_disk_says_why_and_leaves_no_file(tmp_path, monkeypatch, capsys):
    from app.cli import main
    from lab_server import ROOT

    monkeypatch.setattr(genome_file.os, "replace", raising(FULL))
    out = tmp_path / "report.html"
    rc = main(["report", str(ROOT / "genomes" / "bottleneck-best.json"), "--out", str(out),
               "--grid", "2", "--bn-grid", "2", "--threads", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write" in err and "No space left" in err, err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no report, no temporary file
