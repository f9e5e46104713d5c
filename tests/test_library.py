"""The genome library through the HTTP API: list, upload, download, delete; refusals change
nothing; saved genomes survive a restart; an interrupted write leaves the library readable.

The app runs without its worker (the library does not need it) on a genome folder of its own
(the "shipped" genomes: two random ones and a malformed file) and a data folder per module.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.library import MAX_UPLOAD_BYTES, GenomeLibrary
from app.server import LabConfig, create_app
from engine.genome import random_population
from engine.genome_file import Genome, load_genome
from lab_server import ROOT, make_genomes


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    return make_genomes(tmp_path_factory.mktemp("shipped"))


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


def make_app(genome_dir, data_dir):
    return create_app(LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0,
                                worker=False, data_dir=data_dir))


@pytest.fixture(scope="module")
def client(genome_dir, data_dir):
    with TestClient(make_app(genome_dir, data_dir), base_url="http://127.0.0.1") as c:
        yield c


@pytest.fixture
def lib(client, data_dir):
    """An empty saved folder per test."""
    for p in (data_dir / "genomes").iterdir():
        p.unlink()
    return client


def genome_bytes(rng_seed=0, network="bottleneck", **origin) -> bytes:
    g = Genome(network, random_population(network, 1, np.random.default_rng(rng_seed))[0],
               origin={"source": "test", **origin})
    return (json.dumps(g.to_dict(), indent=1) + "\n").encode()


def upload(client, filename, data, **kw):
    kw.setdefault("headers", {"content-type": "application/json"})  # what the page sends
    return client.post("/api/library", params={"filename": filename}, content=data, **kw)


def library_state(client, data_dir):
    """What a refusal must not change: the listing and every file of the saved folder."""
    listing = client.get("/api/library").json()["genomes"]
    files = {p.name: p.read_bytes() for p in sorted((data_dir / "genomes").iterdir())}
    return listing, files


def test_listing_shows_shipped_genomes_read_only_with_metadata(lib):
    d = lib.get("/api/library").json()
    by_name = {g["name"]: g for g in d["genomes"]}
    assert set(by_name) == {"rand-b", "rand-f", "broken"}
    assert all(g["source"] == "shipped" and g["read_only"] for g in by_name.values())
    b = by_name["rand-b"]
    assert b["usable"] and b["network"] == "bottleneck" and b["model_version"]
    assert set(b) >= {"goals", "seed", "generation", "model_version", "network"}
    assert not by_name["broken"]["usable"] and "not valid JSON" in by_name["broken"]["error"]
    assert d["max_upload_bytes"] == MAX_UPLOAD_BYTES
    assert b["n_goals"] == 8  # the maze's: what the goals column counts out of


def test_a_16_goal_genome_is_listed_with_its_16_goals(lib, data_dir):
    from engine.conditions import Conditions

    g = Genome("three-level", random_population("three-level", 1,
                                                np.random.default_rng(3))[0],
               Conditions(depth=4), origin={"source": "test", "goals": 5})
    r = upload(lib, "deep.json", (json.dumps(g.to_dict()) + "\n").encode())
    assert r.status_code == 201, r.text
    e = {x["name"]: x for x in lib.get("/api/library").json()["genomes"]}["deep"]
    assert e["n_goals"] == 16 and e["goals"] == 5 and e["conditions"] == "depth=4"


def test_a_valid_upload_is_listed_loadable_downloadable_and_deletable(lib, data_dir):
    data = genome_bytes(1, seed=11, generation=42, goals=3)
    r = upload(lib, "mine.json", data)
    assert r.status_code == 201, r.text
    e = r.json()
    assert (e["name"], e["source"], e["read_only"], e["usable"]) == ("mine", "saved", False, True)
    assert (e["network"], e["seed"], e["generation"], e["goals"]) == ("bottleneck", 11, 42, 3)
    assert (data_dir / "genomes" / "mine.json").read_bytes() == data
    names = {g["name"]: g for g in lib.get("/api/library").json()["genomes"]}
    assert names["mine"]["source"] == "saved"
    assert "mine" in {g["name"] for g in lib.get("/api/genomes").json()["genomes"]}
    # the lab loads it, and its session 1 is the file's
    s = lib.post("/api/genome", json={"name": "mine"}).json()
    g = load_genome(data_dir / "genomes" / "mine.json")
    assert s["genome"]["name"] == "mine"
    assert s["genome"]["sessions"][0]["tn0"] == pytest.approx(g.params.tn0[0].tolist())
    # download: the file as uploaded, as an attachment
    r = lib.get("/api/library/mine/file")
    assert r.status_code == 200 and r.content == data
    assert "attachment" in r.headers["content-disposition"]
    assert lib.get("/api/library/rand-b/file").content == (
        lib.app.state.library.folder / "rand-b.json").read_bytes()
    # delete: gone from the listing and the folder
    assert lib.delete("/api/library/mine").status_code == 200
    assert "mine" not in {g["name"] for g in lib.get("/api/library").json()["genomes"]}
    assert not (data_dir / "genomes" / "mine.json").exists()
    lib.post("/api/genome", json={"name": "rand-b"})


def _wrong_model_version():
    d = json.loads(genome_bytes(2))
    d["model_version"] = "paine-tani-2005/spec-0"
    return json.dumps(d).encode()


def _wrong_bit_count():
    d = json.loads(genome_bytes(3))
    d["bits"] = d["bits"][:-5]
    del d["n_bits"]
    return json.dumps(d).encode()


def _wrong_n_bits():
    d = json.loads(genome_bytes(3))
    d["n_bits"] = 830
    return json.dumps(d).encode()


REFUSED = [
    ("malformed-json", "bad.json", b'{"format": "ctrnn-lab-genome", "bits": ', 422,
     ["refused", "bad.json", "not valid JSON"]),
    ("not-utf8", "bin.json", b"\xff\xfe\x00\x01", 422, ["not UTF-8"]),
    ("wrong-model-version", "old.json", _wrong_model_version(), 422,
     ["model version", "spec-0", "other physics"]),
    ("wrong-bit-count", "short.json", _wrong_bit_count(), 422, ["835 bits, got 830"]),
    ("wrong-n-bits", "short2.json", _wrong_n_bits(), 422, ["n_bits is 830", "835 bits"]),
    ("parameters-disagree", "p.json",
     json.dumps({**json.loads(genome_bytes(4)),
                 "parameters": {"tau": [1.0] * 11}}).encode(), 422, ["disagrees with the bits"]),
    ("path-separator", "../evil.json", genome_bytes(5), 400, ["path separators"]),
    ("path-separator-dir", "sub/evil.json", genome_bytes(5), 400, ["path separators"]),
    ("backslash", "..\\evil.json", genome_bytes(5), 400, ["path separators"]),
    ("not-json-name", "genome.txt", genome_bytes(5), 400, ["must end in .json"]),
    ("hidden-name", ".hidden.json", genome_bytes(5), 400, ["letters, digits"]),
    ("empty-name", ".json", genome_bytes(5), 400, ["letters, digits"]),
    ("shipped-name", "rand-b.json", genome_bytes(5), 409, ["rand-b", "read-only"]),
    ("run-name", "run:x:3.json", genome_bytes(5), 400, ["letters, digits"]),
    ("newline-name", "evil\n.json", genome_bytes(5), 400, ["letters, digits"]),
    ("float-format-version", "v.json",
     json.dumps({**json.loads(genome_bytes(4)), "format_version": 1.0}).encode(), 422,
     ["format version 1.0"]),
    ("bool-format-version", "v.json",
     json.dumps({**json.loads(genome_bytes(4)), "format_version": True}).encode(), 422,
     ["format version True"]),
    ("unicode-digit-name", "g\u0663.json", genome_bytes(5), 400, ["letters, digits"]),
    # conditions valid one by one whose maze folds onto itself (long segments make distant
    # branches' corridors touch): refused here, not first when the lab loads it
    ("maze-not-buildable", "maze.json",
     json.dumps({**json.loads(genome_bytes(4)), "conditions": {
         "segment_lengths_mm": [10000, 10000, 10000, 10000]}}).encode(), 422,
     ["bad conditions", "maze corridors", "apart"]),
    # a JSON escape of half a surrogate pair: no character, and no answer could show it
    ("lone-surrogate", "half.json",
     genome_bytes(6).replace(b'"source": "test"', b'"source": "\\udfff"', 1), 422,
     ["\\udfff", "surrogate"]),
    ("lone-surrogate-key", "half2.json",
     genome_bytes(6).replace(b'"source": "test"', b'"\\ud800": 1, "source": "test"', 1), 422,
     ["\\ud800", "surrogate"]),
]


@pytest.mark.parametrize("filename,data,status,words", [r[1:] for r in REFUSED],
                         ids=[r[0] for r in REFUSED])
def test_a_refused_upload_says_why_and_changes_nothing(lib, data_dir, filename, data, status,
                                                       words):
    assert upload(lib, "keep.json", genome_bytes(9)).status_code == 201
    before = library_state(lib, data_dir)
    r = upload(lib, filename, data)
    assert r.status_code == status, r.text
    msg = r.json()["error"]
    for w in words:
        assert w in msg, (w, msg)
    assert library_state(lib, data_dir) == before


def test_a_second_upload_of_a_saved_name_is_refused(lib, data_dir):
    assert upload(lib, "twice.json", genome_bytes(1)).status_code == 201
    before = library_state(lib, data_dir)
    r = upload(lib, "twice.json", genome_bytes(2))
    assert r.status_code == 409 and "already in the library" in r.json()["error"]
    assert library_state(lib, data_dir) == before


def test_two_uploads_of_one_name_at_once_keep_exactly_one(tmp_path, genome_dir, monkeypatch):
    """Both uploads pass the name check and validation before either writes (held there
    together): one is stored and answered with its own genome, the other is refused with 409,
    and the file is the stored one's, whole."""
    import threading

    import app.library as library

    lib = GenomeLibrary(genome_dir, saved=tmp_path / "saved")
    both_checked = threading.Barrier(2, timeout=30)
    check = library.genome_from_bytes

    def held(*a, **kw):
        g = check(*a, **kw)
        both_checked.wait()
        return g

    monkeypatch.setattr(library, "genome_from_bytes", held)
    data = {"bottleneck": genome_bytes(1, "bottleneck"), "full": genome_bytes(2, "full")}
    answers = {}

    def add(network):
        try:
            answers[network] = lib.add("same.json", data[network])
        except Exception as e:  # noqa: BLE001 - the test reports what each got
            answers[network] = e

    threads = [threading.Thread(target=add, args=(n,)) for n in data]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    stored = [n for n, a in answers.items() if isinstance(a, dict)]
    refused = [a for a in answers.values() if not isinstance(a, dict)]
    assert len(stored) == 1 and len(refused) == 1, answers
    assert isinstance(refused[0], library.Conflict) and "already in the library" in str(
        refused[0])
    assert answers[stored[0]]["network"] == stored[0]
    assert (tmp_path / "saved" / "same.json").read_bytes() == data[stored[0]]
    assert sorted(p.name for p in (tmp_path / "saved").iterdir()) == ["same.json"]


def test_an_upload_deleted_as_it_is_stored_is_still_answered_with_its_entry(
        tmp_path, genome_dir, monkeypatch):
    """A delete of the name lands between the upload's write and its answer: the upload is
    answered 201 with the entry of what it stored (as a lone upload is), not 404."""
    import app.library as library

    lib = GenomeLibrary(genome_dir, saved=tmp_path / "saved")
    write = library.GenomeLibrary._write

    def write_then_deleted(self, path, text, exclusive=False):
        write(self, path, text, exclusive)
        path.unlink()  # the other request's delete

    monkeypatch.setattr(library.GenomeLibrary, "_write", write_then_deleted)
    entry = lib.add("gone.json", genome_bytes(1, seed=11, generation=42, goals=3))
    monkeypatch.undo()
    assert (entry["name"], entry["source"], entry["usable"], entry["seed"]) == (
        "gone", "saved", True, 11)
    lib.add("kept.json", genome_bytes(1, seed=11, generation=42, goals=3))
    assert {k: v for k, v in lib.entry("kept").items() if k != "name"} == \
        {k: v for k, v in entry.items() if k != "name"}  # the same entry as one read back


def test_deleting_the_loaded_genome_moves_the_lab_to_the_default_one(lib):
    """A DELETE of the loaded genome (a script's, a second tab's) moves the lab to the
    default genome in the same step: the name never stands for a genome that is gone, and a
    genome uploaded under it later is not shown as the one loaded (it was: the lab stayed on
    the deleted genome, and the listing named the new file the current one)."""
    assert upload(lib, "gone.json", genome_bytes(1, "bottleneck")).status_code == 201
    assert lib.post("/api/genome", json={"name": "gone"}).status_code == 200
    before = lib.get("/api/state").json()
    r = lib.delete("/api/library/gone")
    assert r.status_code == 200, r.text
    assert r.json() == {"deleted": "gone", "loaded": "rand-b"}
    s = lib.get("/api/state").json()
    assert s["genome"]["name"] == "rand-b" and s["default_genome"] == "rand-b"
    assert s["trial"]["id"] > before["trial"]["id"]  # a fresh trial of the default genome
    assert upload(lib, "gone.json", genome_bytes(2, "full")).status_code == 201
    listing = {g["name"]: g for g in lib.get("/api/library").json()["genomes"]}
    assert listing["gone"]["network"] == "full"
    assert lib.get("/api/state").json()["genome"]["name"] == "rand-b"
    # a genome not loaded is deleted without moving the lab
    r = lib.delete("/api/library/gone")
    assert r.json() == {"deleted": "gone", "loaded": None}
    assert lib.get("/api/state").json()["trial"]["id"] == s["trial"]["id"]


def test_a_refused_delete_of_the_loaded_genome_moves_nothing(lib):
    """Deleting the loaded shipped genome is refused (read-only) and the lab stays on it."""
    lib.post("/api/genome", json={"name": "rand-f"})
    before = lib.get("/api/state").json()
    r = lib.delete("/api/library/rand-f")
    assert r.status_code == 403 and "read-only" in r.json()["error"]
    after = lib.get("/api/state").json()
    assert after["genome"] == before["genome"] and after["trial"]["id"] == before["trial"]["id"]
    lib.post("/api/genome", json={"name": "rand-b"})


def test_the_last_genome_loaded_is_kept_rather_than_deleted(tmp_path):
    """With no other usable genome to move to, deleting the loaded one is refused (409) and
    the file stays."""
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "broken.json").write_text("{")
    data = tmp_path / "data"
    app = create_app(LabConfig(genome_dir=shipped, genome=None, viser_port=0, worker=False,
                               data_dir=data))
    with TestClient(app, base_url="http://127.0.0.1") as c:
        assert upload(c, "only.json", genome_bytes(3)).status_code == 201
        assert c.post("/api/genome", json={"name": "only"}).status_code == 200
        r = c.delete("/api/library/only")
        assert r.status_code == 409 and "no other usable genome" in r.json()["error"]
        assert (data / "genomes" / "only.json").exists()
        assert c.get("/api/state").json()["genome"]["name"] == "only"


def test_a_genome_replaced_under_its_name_is_loaded_again_for_a_trial(lib):
    """A saved genome deleted and uploaded again under the same name, as another network: a
    trial started by that name (the library's load, a shared URL) runs the file now there,
    never the one loaded before."""
    assert upload(lib, "swap.json", genome_bytes(1, "bottleneck")).status_code == 201
    assert lib.post("/api/genome", json={"name": "swap"}).status_code == 200
    assert lib.get("/api/state").json()["genome"]["network"] == "bottleneck"
    assert lib.delete("/api/library/swap").status_code in (200, 204)
    assert upload(lib, "swap.json", genome_bytes(2, "full")).status_code == 201
    r = lib.post("/api/trial", json={"genome": "swap", "session": 1})
    assert r.status_code == 200, r.text
    shown = lib.get("/api/state").json()["genome"]
    assert shown["name"] == "swap" and shown["network"] == "full"
    # the same file again: nothing reloads, the trial is simply restarted
    load = lib.get("/api/state").json()["genome"]["load"]
    assert lib.post("/api/trial", json={"genome": "swap", "session": 1}).status_code == 200
    assert lib.get("/api/state").json()["genome"]["load"] == load


def test_a_100_mb_upload_is_refused_with_413(lib, data_dir):
    before = library_state(lib, data_dir)
    big = b" " * (100 * 1024 * 1024)
    r = upload(lib, "huge.json", big)  # with its Content-Length: refused before reading
    assert r.status_code == 413, r.text
    assert "more than" in r.json()["error"] and str(MAX_UPLOAD_BYTES) in r.json()["error"]
    sent = [0]

    def chunks():  # no Content-Length: read up to the limit, then refused
        for _ in range(100):
            sent[0] += 1
            yield b" " * (1024 * 1024)

    r = upload(lib, "huge2.json", chunks())
    assert r.status_code == 413, r.text
    assert library_state(lib, data_dir) == before
    del big


def test_shipped_genomes_are_read_only_and_unknown_ones_404(lib):
    r = lib.delete("/api/library/rand-b")
    assert r.status_code == 403 and "read-only" in r.json()["error"]
    assert (lib.app.state.library.folder / "rand-b.json").exists()
    r = lib.delete("/api/library/nothing")
    assert r.status_code == 404 and "no genome named 'nothing'" in r.json()["error"]
    assert lib.get("/api/library/nothing/file").status_code == 404
    assert lib.get("/api/library/..%2Frand-b/file").status_code == 404


def test_saved_genomes_survive_a_server_restart(genome_dir, tmp_path):
    data = genome_bytes(7, seed=3)
    with TestClient(make_app(genome_dir, tmp_path), base_url="http://127.0.0.1") as c:
        assert upload(c, "kept.json", data).status_code == 201
    with TestClient(make_app(genome_dir, tmp_path), base_url="http://127.0.0.1") as c:
        e = c.get("/api/library/kept").json()
        assert e["source"] == "saved" and e["usable"] and e["seed"] == 3
        assert c.get("/api/library/kept/file").content == data
        assert c.post("/api/genome", json={"name": "kept"}).status_code == 200


def test_a_failed_write_leaves_no_file_behind(lib, data_dir, monkeypatch):
    import engine.genome_file as gf

    before = library_state(lib, data_dir)

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    # an upload is linked into place (it never replaces a file); a save elsewhere renames
    monkeypatch.setattr(gf.os, "replace", broken_replace)
    monkeypatch.setattr(gf.os, "link", broken_replace)
    r = upload(lib, "nospace.json", genome_bytes(1))
    assert r.status_code == 507 and "No space left" in r.json()["error"]
    monkeypatch.undo()
    assert library_state(lib, data_dir) == before


WRITER = """
import sys, json
sys.path.insert(0, {root!r})
import numpy as np
from app.library import GenomeLibrary
from engine.genome import random_population
from engine.genome_file import Genome
lib = GenomeLibrary({shipped!r}, saved={saved!r})
# big files (a padded origin, in strings as long as metadata may hold), so that a kill often
# lands inside a write
data = [json.dumps(Genome("bottleneck", random_population("bottleneck", 1,
        np.random.default_rng(k))[0], origin={{"pad": ["x" * 1000] * 3900}}).to_dict()).encode()
        for k in range(2)]
print("ready", flush=True)
k = 0
while True:
    name = f"g{{k % 7}}"
    try:
        lib.delete(name)
    except Exception:
        pass
    lib.add(name + ".json", data[k % 2])
    if k == 0:
        print("saved", flush=True)
    k += 1
"""


@pytest.mark.slow
def test_a_writer_killed_at_any_moment_leaves_the_library_readable(tmp_path, genome_dir):
    """SIGKILL a process that saves and deletes genomes in a loop, at several moments: every
    file listed afterwards is complete and loads; the killed writer's temporary files are
    never listed, and a later start clears them once stale."""
    saved = tmp_path / "saved"
    script = WRITER.format(root=str(ROOT), shipped=str(genome_dir), saved=str(saved))
    rng = np.random.default_rng(0)
    for attempt in range(8):
        p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().strip() == "ready"
        assert p.stdout.readline().strip() == "saved"  # a first file is written: then kill
        time.sleep(float(rng.uniform(0.05, 0.4)))  # at a moment of the writes that follow
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
        p.stdout.close()
        lib = GenomeLibrary(genome_dir, saved=saved)
        listing = [e for e in lib.listing() if e["source"] == "saved"]
        assert listing, "the writer saved nothing before it was killed"
        for e in listing:
            assert e["usable"], e
            assert load_genome(saved / f"{e['name']}.json").network == "bottleneck"
        assert all(not e["name"].startswith(".") for e in lib.listing())
    # a stale temporary (a write killed long ago) is removed at the next start
    stale = saved / ".g1.json.abcd.tmp"
    stale.write_text('{"half": ')
    old = time.time() - 3600
    os.utime(stale, (old, old))
    GenomeLibrary(genome_dir, saved=saved)
    assert not stale.exists()


def test_a_study_folder_offers_its_runs_champions_each_under_its_own_conditions(tmp_path):
    """``serve --genome-dir genomes/replication/STUDY``: every finished run's champion, named
    by its run folder, read-only; the study's own JSON files and unfinished runs are not
    genomes and are not listed; each champion loads under the conditions it evolved in."""
    from app.library import is_study_folder
    from engine.conditions import Conditions
    from engine.genome_file import save_genome

    study = tmp_path / "dt_ms=64"
    rng = np.random.default_rng(5)
    cond = Conditions(dt_ms=64)
    for name, kind in (("bottleneck-01", "bottleneck"), ("full-01", "full")):
        (study / name).mkdir(parents=True)
        save_genome(Genome(kind, random_population(kind, 1, rng)[0], cond,
                           origin={"seed": 1}), study / name / "champion.json")
        (study / name / "config.json").write_text("{}")
    (study / "bottleneck-02").mkdir()
    (study / "bottleneck-02" / "checkpoint.json").write_text("{}")  # still running
    for f in ("experiment.json", "summary.json", "runs.json"):
        (study / f).write_text("{}")
    assert is_study_folder(study) and not is_study_folder(tmp_path)
    app = create_app(LabConfig(genome_dir=study, genome=None, viser_port=0, worker=False,
                               data_dir=tmp_path / "data"))
    with TestClient(app, base_url="http://127.0.0.1") as c:
        d = c.get("/api/library").json()
        assert d["shipped_is_study"] is True
        by_name = {g["name"]: g for g in d["genomes"]}
        assert set(by_name) == {"bottleneck-01", "full-01"}
        assert all(g["source"] == "study" and g["read_only"] and g["usable"]
                   for g in by_name.values())
        assert by_name["full-01"]["network"] == "full"
        assert by_name["bottleneck-01"]["conditions"] == cond.label()
        assert c.post("/api/genome", json={"name": "full-01"}).status_code == 200
        state = c.get("/api/state").json()
        assert state["genome"]["name"] == "full-01"
        assert c.delete("/api/library/full-01").status_code == 403
        assert (study / "full-01" / "champion.json").exists()
        assert c.get("/api/library/full-01/file").content == (
            study / "full-01" / "champion.json").read_bytes()
    # the project's genomes/ folder is not a study's: its files are the genomes
    assert not is_study_folder(ROOT / "genomes")


def test_a_run_genome_name_is_ascii_digits_with_nothing_after():
    from app.library import parse_run_genome_name

    assert parse_run_genome_name("run:bottleneck-s1-x:3") == ("bottleneck-s1-x", "3")
    assert parse_run_genome_name("run:bottleneck-s1-x:champion") == ("bottleneck-s1-x",
                                                                      "champion")
    for name in ("run:bottleneck-s1-x:\u0663", "run:bottleneck-s1-x:3\n",
                 "run:bottleneck-s1-x\n:3", "run:bottleneck-s1-x:champion\n"):
        assert parse_run_genome_name(name) is None, name
