"""The lab on the networks of MODEL.md section 10, through its HTTP API (FastAPI's TestClient):
a three-level genome's cuts of either bottleneck and clamps of either BN pair, live and as
schedule events; a masked genome's emerged bottleneck cut like the bottleneck network's; the
graph of the loaded genome; every bad cut or clamp a clear 4xx that changes nothing.

Genomes are random (there are no shipped ones of these kinds): ``lab_server.make_genomes`` and
``make_level_genomes``. Trials are checked against the engine run directly.
"""

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.server import LabConfig, create_app
from engine.genome_file import load_genome
from engine.graph import graph_measures
from engine.trial import Lesion, LiveTrial
from lab_client import assert_error
from lab_server import LADDER, make_genomes, make_level_genomes
from lab_wait import wait_until

CUT2 = [[1, "below"]]  # the second bottleneck (BN3-BN4) from the middle level


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    return make_level_genomes(make_genomes(tmp_path_factory.mktemp("genomes")))


@pytest.fixture(scope="module")
def client(genome_dir, tmp_path_factory):
    app = create_app(LabConfig(genome_dir=genome_dir, genome="three-a", viser_port=0,
                               worker_threads=1, data_dir=tmp_path_factory.mktemp("data")))
    with TestClient(app, base_url="http://127.0.0.1") as c:
        assert c.app.state.worker.ready.wait(60), "the worker process did not start"
        yield c


def load(client, name):
    """A clean slate on genome ``name``: 1x, noise off, nothing cut or clamped."""
    assert client.post("/api/genome", json={"name": name}).status_code == 200
    assert client.post("/api/controls", json={"speed": 1, "sensor_noise": False,
                                              "motor_noise": False, "seed": 0}).status_code \
        == 200
    assert client.post("/api/clamp", json={"bn": None}).status_code == 200
    assert client.post("/api/lesion", json={"cut_upper": False, "cut_lower": False,
                                            "cut_bottlenecks": []}).status_code == 200
    assert client.post("/api/genome", json={"name": name}).status_code == 200
    return client


def genome_of(genome_dir, name):
    g = load_genome(genome_dir / f"{name}.json")
    return g.params, g.conditions


def gamma(client):
    return np.array(client.get("/api/trace").json()["gamma"])


# --- what the lab says about a genome -------------------------------------------------------

def test_a_three_level_genome_lists_its_two_bottlenecks_and_its_graph(client, genome_dir):
    s = load(client, "three-a").get("/api/state").json()
    g = s["genome"]
    assert g["network"] == "three-level" and g["has_levels"] and not g["masked"]
    assert [(b["index"], b["label"], b["neurons"]) for b in g["bottlenecks"]] == [
        (0, "BN1-BN2", [5, 6]), (1, "BN3-BN4", [9, 10])]
    assert g["bottlenecks"][1]["below"] == [5, 6, 7, 8]
    assert [n["role"] for n in g["neurons"]][7:11] == ["middle", "middle", "bottleneck2",
                                                       "bottleneck2"]
    assert s["controls"]["cut_bottlenecks"] == [] and s["controls"]["clamp_bottleneck"] == 0
    graph = client.get("/api/genome/graph").json()
    params, _ = genome_of(genome_dir, "three-a")
    assert graph["name"] == "three-a" and graph["load"] == g["load"]
    assert graph["measures"] == graph_measures(params)
    assert graph["measures"]["connections"] == 113 == len(graph["connections"])
    assert graph["measures"]["separator"]["sets"] == [[5, 6], [9, 10]]
    assert all(params.w[i, j] == w for i, j, w in graph["connections"])
    assert graph["levels_unavailable"] is None


def test_the_graph_is_of_the_current_load_when_a_genome_is_loaded_again(client):
    """Loading the genome already loaded is a new load: its graph says so (the page draws a
    graph only of the state's load, and asked again and again for one of the last load)."""
    first = load(client, "three-a").get("/api/state").json()["genome"]["load"]
    assert client.get("/api/genome/graph").json()["load"] == first
    again = load(client, "three-a").get("/api/state").json()["genome"]["load"]
    assert again != first
    assert client.get("/api/genome/graph").json()["load"] == again


def test_a_masked_genome_is_drawn_from_its_enabled_connections(client, genome_dir):
    load(client, "masked-bn")
    graph = client.get("/api/genome/graph").json()
    params, _ = genome_of(genome_dir, "masked-bn")
    assert graph["masked"] and graph["network"] == "masked"
    assert sorted((i, j) for i, j, _ in graph["connections"]) == sorted(set(LADDER))
    m = graph["measures"]
    assert m == graph_measures(params) and m["connections"] == len(set(LADDER))
    assert m["two_neuron_separator"] and m["separator"]["first"] == [2, 4]
    roles = {n["index"]: (n["role"], n["label"]) for n in graph["neurons"]}
    assert roles[2] == ("bottleneck", "BN1") and roles[4] == ("bottleneck", "BN2")
    assert [roles[i][0] for i in (3, 8)] == ["upper", "upper"]
    assert [roles[i][0] for i in (5, 6, 7)] == ["hidden"] * 3
    assert graph["bottlenecks"] == [{"index": 0, "label": "BN1-BN2", "neurons": [2, 4],
                                     "below": [0, 1], "above": [3, 8, 9, 10]}]
    assert graph["levels_unavailable"] is None
    # Q and the separator against random graphs of its size (engine.study_measures' null)
    from engine.graph import against_null

    assert graph["null"] == against_null("masked", m, 0)  # the file's origin names no seed
    assert graph["null"]["samples"] == 200 and 0 < graph["null"]["modularity_p"] <= 1
    assert client.get("/api/state").json()["lesion_unavailable"] is None
    load(client, "masked-all")
    graph = client.get("/api/genome/graph").json()
    assert len(graph["connections"]) == 121 and graph["measures"]["separator"]["size"] is None
    assert not graph["measures"]["two_neuron_separator"] and graph["bottlenecks"] == []
    assert "no two-neuron separator" in graph["levels_unavailable"]
    assert [n["role"] for n in graph["neurons"]][5:7] == ["bottleneck", "bottleneck"]  # nominal
    s = client.get("/api/state").json()
    assert s["lesion_unavailable"] == graph["levels_unavailable"]
    assert s["genome"]["bottlenecks"] == [] and not s["genome"]["has_levels"]


def test_a_fixed_kinds_graph_is_its_topology(client):
    load(client, "rand-b")
    graph = client.get("/api/genome/graph").json()
    assert not graph["masked"] and graph["measures"]["connections"] == 81
    assert graph["null"] is None  # a fixed graph is no draw: no null
    assert graph["measures"]["separator"]["sets"] == [[5, 6]]
    load(client, "rand-f")
    graph = client.get("/api/genome/graph").json()
    assert graph["measures"]["connections"] == 81 and graph["measures"]["separator"]["size"] \
        is None
    assert "no levels" in graph["levels_unavailable"]


# --- three-level: the second bottleneck cut, live and scheduled --------------------------------

def test_a_cut_of_the_second_bottleneck_made_live_equals_it_scheduled(client, genome_dir):
    lab = load(client, "three-a")
    params, cond = genome_of(genome_dir, "three-a")
    lab.post("/api/controls", json={"sensor_noise": True, "motor_noise": True, "seed": 7})
    lab.post("/api/trial", json={"session": 2, "play": False})
    lab.post("/api/step", json={"steps": 40})
    t = lab.post("/api/lesion", json={"cut_bottlenecks": CUT2}).json()
    assert t["lesion"] == {"cut_upper": False, "cut_lower": False, "cut_bottlenecks": CUT2}
    assert t["live_events"] == [{"step": 40, "kind": "lesion", "cut_upper": False,
                                 "cut_lower": False, "cut_bottlenecks": CUT2}]
    t = lab.post("/api/step", json={"steps": 160}).json()
    assert t["step"] == 200, "the trial is long enough to show the cut"
    live = gamma(lab)
    schedule = t["replay_schedule"]
    # the engine, by hand
    ref = LiveTrial(params, cond, session=2, sensor_noise=True, motor_noise=True, seed=7)
    ref.advance(40)
    ref.set_lesion(Lesion(cut_bottlenecks=((1, "below"),)))
    ref.advance(160)
    np.testing.assert_array_equal(live, ref.record().gamma)
    intact = LiveTrial(params, cond, session=2, sensor_noise=True, motor_noise=True, seed=7)
    intact.advance(200)
    g0 = intact.record().gamma
    np.testing.assert_array_equal(live[:40], g0[:40])
    assert not np.array_equal(live[40:], g0[40:])  # the cut changed the trial
    assert not np.array_equal(live[41:, 5:9], g0[41:, 5:9])  # the middle level first of all
    # the same cut as a schedule event, and the replay schedule as a new trial: step for step
    for body in ({"session": 2, "seed": 7, "sensor_noise": True, "motor_noise": True,
                  "schedule": [{"step": 40, "kind": "lesion", "cut_bottlenecks": CUT2}]},
                 {"session": 2, "seed": 7, "sensor_noise": True, "motor_noise": True,
                  "schedule": schedule}):
        t2 = lab.post("/api/trial", json={**body, "play": False, "origin": "url",
                                          "cut_upper": False, "cut_lower": False,
                                          "cut_bottlenecks": []}).json()  # as a shared URL
        assert t2["lesion"] == {"cut_upper": False, "cut_lower": False}  # not cut yet
        t2 = lab.post("/api/step", json={"steps": 200}).json()
        np.testing.assert_array_equal(gamma(lab), live)
        assert t2["lesion"]["cut_bottlenecks"] == CUT2
        marks = [e for e in lab.get("/api/trace").json()["events"] if e["kind"] == "lesion"]
        assert [(m["step"], m["action"]) for m in marks] == [(40, "cut BN3-BN4 from below")]
    # new noise with the same seed: the setup with the cut at its step
    lab.post("/api/trial/again", json={"seed": 7, "play": False})
    lab.post("/api/step", json={"steps": 200})
    np.testing.assert_array_equal(gamma(lab), live)


def test_every_cut_of_three_level_through_the_api_is_the_engines(client, genome_dir):
    lab = load(client, "three-a")
    params, cond = genome_of(genome_dir, "three-a")
    for body, lesion in (({"cut_lower": True}, Lesion(cut_lower=True)),
                         ({"cut_bottlenecks": [[0, "above"]]},
                          Lesion(cut_bottlenecks=((0, "above"),))),
                         ({"cut_upper": True}, Lesion(cut_upper=True)),
                         ({"cut_bottlenecks": [[1, "above"]]}, Lesion(cut_upper=True))):
        load(lab, "three-a")
        assert lab.post("/api/lesion", json=body).status_code == 200  # standing, then a trial
        t = lab.post("/api/trial", json={"session": 1, "play": False}).json()
        assert t["setup"]["cut_upper"] == lesion.cut_upper  # the standing cut, in one form
        lab.post("/api/step", json={"steps": 60})
        ref = LiveTrial(params, cond, session=1, lesion=lesion)
        ref.advance(60)
        np.testing.assert_array_equal(gamma(lab), ref.record().gamma)
        # the lab's cut state in the network's one form: BN3-BN4 from above is cut upper
        assert lab.get("/api/trial").json()["lesion"]["cut_upper"] == lesion.cut_upper


def test_the_clamp_holds_either_bn_pair_of_three_level(client, genome_dir):
    lab = load(client, "three-a")
    params, cond = genome_of(genome_dir, "three-a")
    lab.post("/api/trial", json={"session": 1, "play": False})
    lab.post("/api/step", json={"steps": 5})
    t = lab.post("/api/clamp", json={"bn": [2.0, -3.0], "bottleneck": 1}).json()
    assert t["bn_clamp"] == [2.0, -3.0] and t["clamp_bottleneck"] == 1
    assert t["live_events"] == [{"step": 5, "kind": "clamp", "bn": [2.0, -3.0],
                                 "bottleneck": 1}]
    lab.post("/api/step", json={"steps": 10})
    g = gamma(lab)
    np.testing.assert_array_equal(g[5:, [9, 10]], np.tile([2.0, -3.0], (10, 1)))
    assert not np.allclose(g[5:, [5, 6]], [2.0, -3.0])
    s = lab.get("/api/state").json()["controls"]
    assert s["bn_clamp"] == [2.0, -3.0] and s["clamp_bottleneck"] == 1
    # the next trial starts with the standing clamp of BN3-BN4
    t = lab.post("/api/trial", json={"session": 1, "play": False}).json()
    assert t["setup"]["clamp_bottleneck"] == 1 and t["clamp_bottleneck"] == 1
    lab.post("/api/step", json={"steps": 3})
    ref = LiveTrial(params, cond, session=1, bn_clamp=(2.0, -3.0), clamp_bottleneck=1)
    ref.advance(3)
    np.testing.assert_array_equal(gamma(lab), ref.record().gamma)
    # a BN-map cell's clamp (bn_clamp given, no pair) holds BN1, BN2 for its trial only
    t = lab.post("/api/trial", json={"session": 1, "bn_clamp": [1.0, 1.0], "cut_upper": True,
                                     "stop_at_checkpoint": True, "origin": "bn-map",
                                     "play": False}).json()
    assert t["clamp_bottleneck"] == 0 and t["setup"]["cut_bottlenecks"] == []
    assert lab.post("/api/clamp", json={"bn": None}).json()["clamp_bottleneck"] == 0


def test_levels_given_to_a_trial_are_its_whole_levels(client):
    lab = load(client, "three-a")
    lab.post("/api/lesion", json={"cut_bottlenecks": CUT2})
    t = lab.post("/api/trial", json={"session": 1, "play": False}).json()
    assert t["setup"]["cut_bottlenecks"] == CUT2  # the standing cuts
    # a TN-map cell's trial (cuts given: none) is intact
    t = lab.post("/api/trial", json={"tn0": [1.0, 2.0], "bn_clamp": None, "cut_upper": False,
                                     "cut_lower": False, "origin": "tn-map",
                                     "play": False}).json()
    assert t["setup"]["cut_bottlenecks"] == [] and t["lesion"] == {"cut_upper": False,
                                                                   "cut_lower": False}
    assert lab.get("/api/state").json()["controls"]["cut_bottlenecks"] == CUT2
    # a genome of another network starts intact (three-level BN1-BN2 from above would be the
    # bottleneck network's upper level: a lesion must not follow unseen and change meaning)
    lab.post("/api/lesion", json={"cut_bottlenecks": [[0, "above"], [1, "below"]]})
    s = lab.post("/api/genome", json={"name": "rand-b"}).json()
    c = s["controls"]
    assert not c["cut_upper"] and not c["cut_lower"] and c["cut_bottlenecks"] == []
    assert not s["trial"]["setup"]["cut_upper"] and c["bn_clamp"] is None
    # ... and one of the same network keeps the standing levels (one lesion across champions)
    lab.post("/api/lesion", json={"cut_upper": True})
    lab.post("/api/clamp", json={"bn": [1.0, -2.0]})
    s = lab.post("/api/genome", json={"name": "rand-b"}).json()
    assert s["controls"]["cut_upper"] and s["controls"]["bn_clamp"] == [1.0, -2.0]
    lab.post("/api/lesion", json={"cut_upper": False})
    lab.post("/api/clamp", json={"bn": None})
    load(client, "rand-b")


def test_a_repeat_runs_the_cut_setup_in_the_worker(client):
    lab = load(client, "three-a")
    lab.post("/api/trial", json={"session": 1, "play": False, "cut_bottlenecks": CUT2,
                                 "bn_clamp": [0.5, 0.5], "clamp_bottleneck": 1})
    job = lab.post("/api/repeat", json={"repeats": 2}).json()
    job = wait_until(lambda: (j := lab.get(f"/api/jobs/{job['id']}").json())["status"]
                     in ("done", "failed") and j, what="the repeat job", every=0.05)
    assert job["status"] == "done", job
    su = job["result"]["setup"]
    assert su["cut_bottlenecks"] == CUT2 and su["clamp_bottleneck"] == 1
    assert len(job["result"]["repeats"]) == 2


# --- masked: the emerged bottleneck is cut like the bottleneck network's ----------------------

def test_a_masked_genome_with_an_emerged_bottleneck_is_cut_and_clamped(client, genome_dir):
    lab = load(client, "masked-bn")
    params, cond = genome_of(genome_dir, "masked-bn")
    lab.post("/api/trial", json={"session": 1, "play": False})
    lab.post("/api/step", json={"steps": 30})
    t = lab.post("/api/lesion", json={"cut_lower": True}).json()
    assert t["lesion"] == {"cut_upper": False, "cut_lower": True}
    lab.post("/api/step", json={"steps": 40})
    ref = LiveTrial(params, cond, session=1)
    ref.advance(30)
    ref.set_lesion(Lesion(cut_lower=True))
    ref.advance(40)
    got = gamma(lab)
    np.testing.assert_array_equal(got, ref.record().gamma)
    intact = LiveTrial(params, cond, session=1)
    intact.advance(70)
    assert not np.array_equal(got, intact.record().gamma)
    # the pair (2, 4) and the motors are joined: the cut had weights to cut
    w = params.w * ref.params.connections
    assert np.any(w[np.ix_([0, 1], [2, 4])] != 0)
    t = lab.post("/api/clamp", json={"bn": [4.0, -4.0]}).json()
    lab.post("/api/step", json={"steps": 5})
    g = gamma(lab)
    np.testing.assert_array_equal(g[70:, [2, 4]], np.tile([4.0, -4.0], (5, 1)))
    t = lab.post("/api/lesion", json={"cut_upper": True}).json()
    assert t["lesion"] == {"cut_upper": True, "cut_lower": True}
    # the BN map is defined for it (the pair clamped, the upper level cut)
    r = lab.post("/api/maps/bn", json={"grid": 3})
    assert r.status_code == 202, r.text


# --- bad cuts and clamps: a clear 4xx, nothing changed -----------------------------------------

BAD = [
    ("three-a", "/api/lesion", {"cut_bottlenecks": [[2, "below"]]}, 422, ["0-1"]),
    ("three-a", "/api/lesion", {"cut_bottlenecks": [[0, "sideways"]]}, 422,
     ["below", "above"]),
    ("three-a", "/api/lesion", {"cut_bottlenecks": [[True, "below"]]}, 422, ["cut_bottlenecks"]),
    ("three-a", "/api/lesion", {"cut_bottlenecks": [[0]]}, 422, ["cut_bottlenecks"]),
    ("three-a", "/api/lesion", {"cut_bottlenecks": "below"}, 422, ["cut_bottlenecks"]),
    ("three-a", "/api/lesion", {"cut_bottlenecks": [[0, "below"]] * 9}, 422,
     ["cut_bottlenecks"]),
    ("three-a", "/api/clamp", {"bn": [1, 1], "bottleneck": 2}, 422, ["bottleneck", "0-1"]),
    ("three-a", "/api/clamp", {"bn": [1, 1], "bottleneck": "1"}, 422, ["bottleneck"]),
    ("three-a", "/api/trial", {"schedule": [{"step": 3, "kind": "lesion",
                                             "cut_bottlenecks": [[5, "above"]]}]}, 422,
     ["0-1"]),
    ("three-a", "/api/trial", {"schedule": [{"step": 3, "kind": "clamp", "bn": [0, 0],
                                             "bottleneck": -1}]}, 422, ["bottleneck"]),
    ("three-a", "/api/trial", {"clamp_bottleneck": 7, "bn_clamp": [0, 0]}, 422,
     ["clamp_bottleneck"]),
    ("rand-b", "/api/lesion", {"cut_bottlenecks": [[1, "below"]]}, 409,
     ["one bottleneck", "(1, 'below')"]),
    ("rand-b", "/api/clamp", {"bn": [1, 1], "bottleneck": 1}, 409, ["one bottleneck"]),
    ("rand-b", "/api/trial", {"session": 1, "cut_bottlenecks": [[1, "above"]]}, 409,
     ["one bottleneck"]),
    ("rand-b", "/api/trial", {"session": 1, "schedule": [
        {"step": 900, "kind": "lesion", "cut_bottlenecks": [[1, "above"]]}]}, 409,
     ["one bottleneck"]),
    ("rand-b", "/api/trial", {"session": 1, "bn_clamp": [0, 0], "clamp_bottleneck": 1}, 409,
     ["one bottleneck"]),
    ("rand-f", "/api/lesion", {"cut_bottlenecks": [[0, "below"]]}, 409, ["rand-f", "no levels"]),
    ("rand-f", "/api/trial", {"session": 1, "cut_bottlenecks": [[0, "above"]]}, 409,
     ["no levels"]),
    ("rand-f", "/api/clamp", {"bn": [1, 1], "bottleneck": 1}, 409, ["clamping the BNs"]),
    ("rand-f", "/api/trial", {"schedule": [{"step": 9, "kind": "clamp", "bn": [1, 1]}]}, 409,
     ["clamping"]),
    ("masked-all", "/api/lesion", {"cut_lower": True}, 409,
     ["masked-all", "no two-neuron separator"]),
    ("masked-all", "/api/lesion", {"cut_bottlenecks": [[0, "above"]]}, 409, ["no levels"]),
    ("masked-all", "/api/clamp", {"bn": [1, 1]}, 409, ["clamping the BNs"]),
    ("masked-all", "/api/trial", {"session": 2, "cut_upper": True}, 409,
     ["no two-neuron separator"]),
    ("masked-all", "/api/maps/bn", {"grid": 5}, 409, ["no two-neuron separator"]),
]


@pytest.mark.parametrize("genome,path,body,status,words", BAD,
                         ids=[f"{g} {p} {b}"[:90] for g, p, b, _, _ in BAD])
def test_a_bad_cut_or_clamp_is_a_clear_4xx_and_changes_nothing(client, genome, path, body,
                                                               status, words):
    lab = load(client, genome)
    lab.post("/api/trial", json={"session": 1, "play": False})
    lab.post("/api/step", json={"steps": 3})
    before = lab.get("/api/state").json()
    assert_error(lab.post(path, json=body), status, *words)
    after = lab.get("/api/state").json()
    assert after["genome"]["name"] == genome and after["trial"]["id"] == before["trial"]["id"]
    assert after["controls"] == before["controls"]
    assert after["trial"]["lesion"] == before["trial"]["lesion"]
    assert after["trial"]["live_events"] == before["trial"]["live_events"] == []
    assert lab.post("/api/step", json={"steps": 2}).status_code in (200, 409)
