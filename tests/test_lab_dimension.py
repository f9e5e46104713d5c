"""The lab's TN-map boundary dimension (MODEL.md section 11) and its 16-goal TN maps.

- ``POST /api/maps/tn/dimension``: a worker job of ``engine.tn_dimension.tn_dimension`` for the
  genome shown over a window, with explicit, bounded settings; its result is the engine's,
  key for key; the same request while it is queued or running is that job, a finished one is
  answered from the lab's memory; it can be cancelled; a refused request is a 4xx with the
  reason, and a job whose worker dies fails with the reason.
- The TN map of a 16-goal genome (depth=4): 16 distinct goal colours, the 4-turn sequence of
  each goal named in the legend and the hover, and a click on a cell replays that cell.

The genomes: the shipped bottleneck champion, and the same bits on the 16-goal maze (its
conditions with depth=4), which reaches 11 of the 16 goals from its TN plane. Settings are
small (100-200 points per level) so that each estimate takes seconds.
"""

import os
import shutil
import signal

import numpy as np
import pytest
from fastapi.testclient import TestClient
from plotly.colors import convert_colors_to_same_type, qualitative

from app.figures import (
    COLLISION_COLOUR,
    GOAL_COLOURS,
    TIMEOUT_COLOUR,
    goal_legend,
    tn_map_figure,
)
from app.limits import DIMENSION_LEVELS_RANGE, DIMENSION_POINTS, DIMENSION_POINTS_RANGE
from app.server import LabConfig, create_app
from engine.analysis import TnMap
from engine.conditions import Conditions
from engine.genome_file import Genome, save_genome
from engine.maze import build_maze
from engine.tn_dimension import DEFAULT_MAX_POINTS, tn_dimension
from lab_server import ROOT, make_genomes
from lab_wait import wait_until

LAB = "http://127.0.0.1"
SMALL = {"window": [0, 5, 0, 5], "max_points": 100, "levels": 6, "seed": 3}
BIG = {"max_points": DIMENSION_POINTS_RANGE[1], "levels": 6}  # minutes: cancelled or killed
ENGINE_KEYS = ("alpha", "alpha_se", "boundary_dimension", "intercept", "n_fitted", "eps",
               "eps_relative", "fraction_uncertain", "fraction_se", "n_points", "n_uncertain",
               "fitted", "window", "seed", "max_points", "evaluations", "trials", "steps",
               "alpha_fine", "boundary_dimension_fine", "n_fitted_fine", "local_slopes")


def depth4(g: Genome) -> Genome:
    """The same bits on the 16-goal maze (depth=4, its default segment lengths)."""
    return Genome(g.network, g.bits, g.conditions.with_overrides({"depth": 4}))


@pytest.fixture(scope="module")
def client(tmp_path_factory, champion):
    folder = make_genomes(tmp_path_factory.mktemp("genomes"))
    shutil.copy(ROOT / "genomes" / "bottleneck-best.json", folder / "bottleneck-best.json")
    save_genome(depth4(champion), folder / "champion-depth4.json")
    app = create_app(LabConfig(genome_dir=folder, genome="bottleneck-best", viser_port=0,
                               worker_threads=1, data_dir=tmp_path_factory.mktemp("data")))
    with TestClient(app, base_url=LAB) as c:
        assert c.app.state.worker.ready.wait(60), "the worker process did not start"
        yield c


def finished(client, job_id: int) -> dict:
    return wait_until(lambda: (j := client.get(f"/api/jobs/{job_id}").json())["status"]
                      in ("done", "failed", "cancelled") and j, what=f"job {job_id} to end")


def status_is(client, job_id: int, status: str) -> dict:
    return wait_until(lambda: (j := client.get(f"/api/jobs/{job_id}").json())["status"]
                      == status and j, what=f"job {job_id} {status}")


def queue_empty(client) -> None:
    wait_until(lambda: not (q := client.get("/api/queue").json())["queued"]
               and not q["running"], what="the queue to empty")


def job_count(client) -> int:
    return len(client.get("/api/jobs").json()["jobs"])


# --- the job -------------------------------------------------------------------------------------

def test_the_job_gives_what_the_engine_gives_and_is_kept(client, champion):
    client.post("/api/genome", json={"name": "bottleneck-best"})
    r = client.post("/api/maps/tn/dimension", json=SMALL)
    assert r.status_code == 202, r.text
    entry = r.json()
    assert entry["kind"] == "tn_dimension" and entry["genome"] == "bottleneck-best"
    assert entry["window"] == SMALL["window"] and entry["max_points"] == 100
    j = finished(client, entry["id"])
    assert j["status"] == "done", j
    assert j["done"] == j["total"] == 6 * 100  # progress counts points, max_points per level
    res = j["result"]
    d = tn_dimension(champion.params, champion.conditions, (0, 5, 0, 5), max_points=100,
                     seed=3, n_levels=6, threads=1).to_dict()
    for key in ENGINE_KEYS:
        assert res[key] == d[key], key
    assert res["n_levels"] == 6 and res["cli_max_points"] == DEFAULT_MAX_POINTS
    names = [t["name"] for t in res["figure"]["data"]]
    assert "fitted level" in names
    # asked for again once done: the kept result at once, no new job
    n = job_count(client)
    again = client.post("/api/maps/tn/dimension", json=SMALL)
    assert again.status_code == 200 and again.json()["cached"] is True
    assert again.json()["id"] == entry["id"] and again.json()["result"] == res
    assert job_count(client) == n


def test_a_fit_over_the_whole_window_and_the_defaults(client, champion):
    from app.schemas import TnDimensionRequest

    body = TnDimensionRequest()  # the page's defaults, stated in the schema
    assert body.max_points == DIMENSION_POINTS < DEFAULT_MAX_POINTS
    assert body.levels == DIMENSION_LEVELS_RANGE[0] == 6 and body.window is None
    j = finished(client, client.post("/api/maps/tn/dimension",
                                     json={"max_points": 200}).json()["id"])
    res = j["result"]
    assert res["window"] == [-10, 10, -10, 10] and res["seed"] == 0
    d = tn_dimension(champion.params, champion.conditions, max_points=200, threads=1)
    assert res["alpha"] == d.exponent.alpha and d.exponent.has_fit
    assert res["boundary_dimension"] == pytest.approx(2 - res["alpha"])
    assert any(t["name"].startswith("slope alpha") for t in res["figure"]["data"])


BAD = [
    ({"window": [0, 11, 0, 1]}, ["window", "TN range"]),
    ({"window": [-10.5, 0, 0, 1]}, ["window", "TN range"]),
    ({"window": [1, 0, 0, 1]}, ["window", "empty window"]),
    ({"window": [0, 0.00001, 0, 1]}, ["window", "at least 0.0001 wide"]),
    ({"window": [0, 1, 0]}, ["window"]),
    ({"window": [0, 1, 0, "1"]}, ["window"]),
    ({"window": "0,1,0,1"}, ["window"]),
    ({"max_points": DIMENSION_POINTS_RANGE[0] - 1}, ["max_points", "100-20000"]),
    ({"max_points": DIMENSION_POINTS_RANGE[1] + 1}, ["max_points", "100-20000"]),
    ({"max_points": "500"}, ["max_points"]),
    ({"max_points": True}, ["max_points"]),
    ({"max_points": 500.0}, ["max_points"]),
    ({"levels": 5}, ["levels", "6-12"]),
    ({"levels": DIMENSION_LEVELS_RANGE[1] + 1}, ["levels", "6-12"]),
    ({"seed": -1}, ["seed"]),
    ({"seed": 2 ** 63}, ["seed"]),
    ({"grid": 21}, ["grid"]),
]


@pytest.mark.parametrize("body, words", BAD, ids=[str(b)[:50] for b, _ in BAD])
def test_a_bad_window_or_setting_is_refused_with_the_reason(client, body, words):
    n = job_count(client)
    r = client.post("/api/maps/tn/dimension", json=body)
    assert r.status_code == 422, r.text
    for w in words:
        assert w in r.json()["error"], (w, r.json())
    assert job_count(client) == n


def test_the_schema_documents_the_bounds(client):
    props = client.get("/openapi.json").json()["components"]["schemas"][
        "TnDimensionRequest"]["properties"]
    assert (props["max_points"]["minimum"], props["max_points"]["maximum"]) == \
        DIMENSION_POINTS_RANGE
    assert (props["levels"]["minimum"], props["levels"]["maximum"]) == DIMENSION_LEVELS_RANGE
    assert props["max_points"]["default"] == DIMENSION_POINTS
    limits = client.get("/api/state").json()["limits"]
    assert limits["dimension_points"] == list(DIMENSION_POINTS_RANGE)
    assert limits["dimension_points_default"] == DIMENSION_POINTS


def test_no_genome_and_no_worker_are_refused_with_the_reason(tmp_path):
    app = create_app(LabConfig(genome_dir=tmp_path, viser_port=0, worker=False,
                               data_dir=tmp_path / "data"))
    with TestClient(app, base_url=LAB) as c:
        r = c.post("/api/maps/tn/dimension", json=SMALL)
        assert r.status_code == 409 and "no genome is loaded" in r.json()["error"], r.text
    (tmp_path / "g").mkdir()
    folder = make_genomes(tmp_path / "g")
    app = create_app(LabConfig(genome_dir=folder, genome="rand-b", viser_port=0,
                               worker=False, data_dir=tmp_path / "data2"))
    with TestClient(app, base_url=LAB) as c:
        r = c.post("/api/maps/tn/dimension", json=SMALL)
        assert r.status_code == 422 and "worker is not running" in r.json()["error"], r.text


def test_the_same_request_while_it_runs_is_that_job_and_a_cancel_stops_it(client):
    client.post("/api/genome", json={"name": "bottleneck-best"})
    first = client.post("/api/maps/tn/dimension", json={**BIG, "seed": 11}).json()
    status_is(client, first["id"], "running")
    again = client.post("/api/maps/tn/dimension", json={**BIG, "seed": 11})
    assert again.status_code == 202 and again.json()["id"] == first["id"]
    assert again.json()["existing"] is True
    other = client.post("/api/maps/tn/dimension", json={**BIG, "seed": 12}).json()
    assert other["id"] != first["id"]  # other settings: another job, queued behind
    q = client.get("/api/queue").json()
    assert [j["id"] for j in q["running"]] == [first["id"]]
    assert [j["id"] for j in q["queued"]] == [other["id"]]
    for job in (first, other):
        assert client.post(f"/api/jobs/{job['id']}/cancel").status_code == 200
    assert finished(client, first["id"])["status"] == "cancelled"
    assert finished(client, other["id"])["status"] == "cancelled"
    queue_empty(client)
    # cancelled is not kept: the same request later is a new job
    fresh = client.post("/api/maps/tn/dimension", json={**BIG, "seed": 11}).json()
    assert fresh["id"] not in (first["id"], other["id"]) and "existing" not in fresh
    client.post(f"/api/jobs/{fresh['id']}/cancel")
    assert finished(client, fresh["id"])["status"] == "cancelled"


# --- the 16-goal TN map --------------------------------------------------------------------------

def _rgb(colour: str) -> tuple[int, int, int]:
    (rgb,), _ = convert_colors_to_same_type(colour, colortype="tuple")
    return tuple(int(round(255 * v)) for v in rgb)


def test_the_palette_has_16_distinct_goal_colours_and_the_8_goal_ones_are_unchanged():
    goals = [_rgb(c) for c in GOAL_COLOURS[:16]]
    assert len(set(goals)) == 16
    assert not {_rgb(COLLISION_COLOUR), _rgb(TIMEOUT_COLOUR)} & set(goals)
    assert GOAL_COLOURS[:12] == list(qualitative.Set3)  # the 8-goal maze's colours as before


def _colours(fig) -> list[str]:
    """The heatmap's colours, one per code (collision, timeout, goal 1, goal 2, ...)."""
    scale = fig["data"][0]["colorscale"] if isinstance(fig, dict) else \
        fig.data[0].colorscale
    return [c for _, c in scale][::2]


def test_a_16_goal_map_colours_every_goal_and_names_its_4_turn_sequence():
    maze = build_maze(Conditions(depth=4))
    seq = {g.number: g.sequence for g in maze.goals}
    assert seq[1] == "LLLL" and seq[7] == "LRRL" and seq[16] == "RRRR" and len(seq) == 16
    outcome = np.arange(1, 17).reshape(4, 4)
    tm = TnMap(np.linspace(-10, 10, 4), np.linspace(-10, 10, 4), (-10, 10, -10, 10), outcome,
               np.full((4, 4), 500), [[seq[int(o)] for o in row] for row in outcome])
    fig = tn_map_figure(tm)  # 4-turn sequences: 16 colours without being told
    colours = _colours(fig)
    assert len(colours) == 18 and len({_rgb(c) for c in colours[2:]}) == 16
    legend = {t.name: t.marker.color for t in fig.data[1:] if t.name and t.name[0].isdigit()}
    assert sorted(legend) == sorted(goal_legend(g, s) for g, s in seq.items())
    assert len(set(legend.values())) == 16
    cell = fig.data[0].customdata[1][2]  # row 1, column 2: goal 7
    assert list(cell) == ["goal 7", "LRRL"]
    assert any(t.name == "third or fourth turn differs" for t in fig.data)
    # an 8-goal map keeps its 8 colours and its legend of the goals found
    tm8 = TnMap(tm.x, tm.y, tm.window, np.where(outcome <= 8, outcome, -1), tm.steps,
                [[seq[int(o)][:3] if o <= 8 else "" for o in row] for row in outcome])
    assert len(_colours(tn_map_figure(tm8))) == 10


def test_the_lab_maps_a_16_goal_genome_and_a_click_replays_the_cell(client):
    client.post("/api/genome", json={"name": "champion-depth4"})
    queue_empty(client)
    r = client.post("/api/maps/tn", json={"grid": 11})
    assert r.status_code == 202, r.text
    assert finished(client, r.json()["id"])["status"] == "done"
    m = client.get("/api/maps/tn").json()["map"]
    fig = client.get("/api/maps/tn/figure").json()["figure"]
    maze = build_maze(Conditions(depth=4))
    canonical = {g.number: g.sequence for g in maze.goals}
    found = m["goals_found"]
    assert len(found) >= 8 and max(found) > 8, found  # the champion on 16 goals: 11 of them
    for g in found:  # each goal's 4-turn sequence, by the maze's numbering
        s = m["goal_sequences"][str(g)]
        assert s == canonical[g] and len(s) == 4
        assert g == 1 + sum(1 << (3 - k) for k, t in enumerate(s) if t == "R")
    colours = _colours(fig)
    assert len(colours) == 18 and len({_rgb(c) for c in colours[2:]}) == 16
    names = {t["name"] for t in fig["data"][1:]}
    assert {goal_legend(g, canonical[g]) for g in found} <= names
    # the cell clicked: the trial the page starts (maps.js CLICKS.tn), run to its end
    r_, c_ = next((r_, c_) for r_ in range(11) for c_ in range(11)
                  if m["outcome"][r_][c_] > 8)
    x, y = m["x"][c_], m["y"][r_]
    assert fig["data"][0]["customdata"][r_][c_] == [f"goal {m['outcome'][r_][c_]}",
                                                    m["sequence"][r_][c_]]
    t = client.post("/api/trial", json={
        "tn0": [x, y], "bn_clamp": None, "cut_upper": False, "cut_lower": False,
        "sensor_noise": False, "motor_noise": False, "origin": "tn-map", "play": False})
    assert t.status_code == 200, t.text
    assert client.post("/api/trial/finish").status_code == 200
    res = client.get("/api/trial").json()["result"]
    assert res["goal"] == m["outcome"][r_][c_] and res["sequence"] == m["sequence"][r_][c_]
    assert res["steps"] == m["steps"][r_][c_]
    client.post("/api/genome", json={"name": "bottleneck-best"})


# --- the worker dies -----------------------------------------------------------------------------

def test_a_dimension_job_whose_worker_dies_fails_with_the_reason(client):
    """Last in this module: the worker is replaced."""
    queue_empty(client)
    job = client.post("/api/maps/tn/dimension", json={**BIG, "seed": 21}).json()
    status_is(client, job["id"], "running")
    w = client.get("/api/state").json()["worker"]
    os.kill(w["pid"], signal.SIGKILL)
    j = finished(client, job["id"])
    assert j["status"] == "failed" and "died while it ran this job" in j["error"], j
    assert "SIGKILL" in j["error"]
    wait_until(lambda: (s := client.get("/api/state").json()["worker"])["alive"]
               and s["pid"] != w["pid"], what="a new worker")
    again = client.post("/api/maps/tn/dimension", json={**SMALL, "seed": 4})
    assert again.status_code == 202 and finished(client, again.json()["id"])["status"] == "done"
