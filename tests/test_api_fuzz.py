"""Validated at the door (issue 13 item 3): strict types, bounds, and no 5xx for any input.

- strict types: a field takes its own JSON type only ("5" is not 5, true is not 1), seeds are
  in [0, 2^63), names and lists are bounded, grids within the documented limit; each refusal
  is a 4xx with the reason and changes nothing;
- a property-based test over the lab's own OpenAPI schema (schemathesis, offline, against the
  app in-process: every operation, valid and invalid cases, bounded in examples) finds no 5xx
  and every refusal carries its reason.

The app runs without its worker (maps, batches and evolution are refused with 422 after their
body was checked) on a genome folder and a data folder of its own.
"""

import json

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.config import SchemathesisConfig
from schemathesis.core import NotSet

from app.limits import (
    MAX_GENERATIONS,
    MAX_NAME,
    MAX_REPEATS,
    MAX_SCHEDULE_EVENTS,
    MAX_STEP_REQUEST,
)
from app.server import LabConfig, create_app
from engine.analysis import MAX_GRID
from lab_server import make_genomes

LAB = "http://127.0.0.1"
FUZZ_EXAMPLES = 12  # per operation and generation mode: the suite's budget


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    genome_dir = make_genomes(tmp_path_factory.mktemp("shipped"))
    app = create_app(LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0,
                               worker=False, data_dir=tmp_path_factory.mktemp("data")))
    with TestClient(app, base_url=LAB) as c:
        yield c


def state(client) -> dict:
    s = client.get("/api/state").json()
    return {"trial": s["trial"]["id"], "controls": s["controls"], "genome": s["genome"]["name"]}


# --- strict types and bounds -------------------------------------------------------------------

STRICT = [
    ("/api/controls", {"seed": "5"}), ("/api/controls", {"seed": True}),
    ("/api/controls", {"seed": 5.0}), ("/api/controls", {"seed": 2 ** 63}),
    ("/api/controls", {"seed": 2 ** 64}), ("/api/controls", {"seed": -1}),
    ("/api/controls", {"sensor_noise": 1}), ("/api/controls", {"sensor_noise": "true"}),
    ("/api/controls", {"speed": "2"}), ("/api/controls", {"speed": True}),
    ("/api/controls", {"tn0": ["1", 2]}), ("/api/controls", {"tn0": [True, 2]}),
    ("/api/controls", {"tn0": "1,2"}), ("/api/controls", {"tn0": {"0": 1, "1": 2}}),
    ("/api/trial", {"session": "3"}), ("/api/trial", {"session": True}),
    ("/api/trial", {"session": 3.0}), ("/api/trial", {"play": 1}),
    ("/api/trial", {"genome": "x" * 1000}), ("/api/trial", {"genome": 5}),
    ("/api/trial", {"seed": 2 ** 64}),
    ("/api/trial", {"schedule": [{"step": "3", "kind": "lesion"}]}),
    ("/api/trial", {"schedule": [{"step": 3, "kind": "lesion", "cut_upper": 1}]}),
    ("/api/trial", {"schedule": [{"step": 3, "kind": "clamp", "bn": ["1", "2"]}]}),
    ("/api/trial", {"schedule": [{"step": 3, "kind": "clamp", "x": 1}]}),
    ("/api/trial", {"schedule": [{"step": 1, "kind": "lesion"}] * (MAX_SCHEDULE_EVENTS + 1)}),
    ("/api/step", {"steps": "10"}), ("/api/step", {"steps": True}),
    ("/api/lesion", {"cut_upper": 1}), ("/api/clamp", {"bn": [1, "2"]}),
    ("/api/genome", {"name": 5}), ("/api/genome", {"name": "x" * (MAX_NAME * 2)}),
    ("/api/maps/tn", {"grid": "21"}), ("/api/maps/tn", {"grid": True}),
    ("/api/maps/tn", {"grid": MAX_GRID + 1}), ("/api/maps/tn", {"grid": 21.0}),
    ("/api/maps/tn", {"window": [0, 1, 0, "1"]}), ("/api/maps/bn", {"seed": 2 ** 63}),
    ("/api/batch", {"repeats": "10"}),
    ("/api/evolution", {"seed": 2 ** 64}), ("/api/evolution", {"seed": 2 ** 63}),
    ("/api/evolution", {"seed": "3"}), ("/api/evolution", {"generations": True}),
    ("/api/evolution", {"generations": MAX_GENERATIONS + 1}),
    ("/api/evolution", {"set": ["slip=0.1"] * 100}), ("/api/evolution", {"set": "slip=0.1"}),
    ("/api/evolution", {"set": ["x" * 1000]}), ("/api/evolution", {"network": 1}),
    ("/api/evolution/save", {"name": "x" * (MAX_NAME + 1)}),
    ("/api/evolution/save", {"name": "../up"}), ("/api/evolution/save", {"generation": "1"}),
    ("/api/evolution/save", {"generation": -1}), ("/api/evolution/resume", {"run": 5}),
    ("/api/evolution/resume", {"run": "r" * (MAX_NAME + 1)}),
    ("/api/evolution/replay", {"run": "r" * (MAX_NAME + 1)}),
]


@pytest.mark.parametrize("path, body", STRICT, ids=[f"{p} {json.dumps(b)[:60]}" for p, b in STRICT])
def test_a_field_of_another_type_or_out_of_range_is_refused_at_the_door(client, path, body):
    before = state(client)
    r = client.post(path, json=body)
    assert r.status_code == 422, (r.status_code, r.text)
    assert r.json()["error"]
    assert state(client) == before


def test_the_right_types_pass(client):
    assert client.post("/api/controls", json={"seed": 2 ** 63 - 1, "speed": 2,
                                              "tn0": [1, -2.5]}).status_code == 200
    assert client.post("/api/controls", json={"speed": "max"}).status_code == 200
    r = client.post("/api/trial", json={"session": 2, "play": False, "schedule": [
        {"step": 3, "kind": "clamp", "bn": [1, 2.5]}, {"step": 5, "kind": "lesion",
                                                      "cut_upper": True}]})
    assert r.status_code == 200, r.text
    assert client.post("/api/step", json={"steps": 4}).json()["step"] == 4
    client.post("/api/controls", json={"speed": 1, "seed": 0})


def test_the_schema_documents_the_bounds(client):
    schemas = client.app.openapi()["components"]["schemas"]
    seed = schemas["ControlsPatch"]["properties"]["seed"]["anyOf"][0]
    assert seed["minimum"] == 0 and seed["exclusiveMaximum"] == 2 ** 63
    assert schemas["EvolutionStart"]["properties"]["seed"]["exclusiveMaximum"] == 2 ** 63
    assert schemas["EvolutionStart"]["properties"]["generations"]["maximum"] == MAX_GENERATIONS
    sched = schemas["TrialStart"]["properties"]["schedule"]["anyOf"][0]
    assert sched["maxItems"] == MAX_SCHEDULE_EVENTS
    steps = schemas["StepRequest"]["properties"]["steps"]
    assert (steps["minimum"], steps["maximum"]) == (1, MAX_STEP_REQUEST)
    for body in ("BatchRequest", "RepeatRequest"):
        repeats = schemas[body]["properties"]["repeats"]
        assert (repeats["minimum"], repeats["maximum"]) == (1, MAX_REPEATS)


# --- property-based: no 5xx for anything the schema allows, or does not ---------------------------
#
# The cases come from schemathesis' hypothesis strategies (its public API), drawn in a plain
# test: its pytest plugin reaches into pytest internals that pytest 9.2 renamed, and a fresh
# machine gets the newest pytest.

def _operations(client):
    config = SchemathesisConfig.from_dict({"generation": {"max-examples": FUZZ_EXAMPLES}})
    schema = schemathesis.openapi.from_dict(client.app.openapi(), config=config)
    return [result.ok() for result in schema.get_all_operations()]


def _request(client, case):
    query = dict(case.query or {})
    if case.path == "/api/evolution/events":
        query["follow"] = False  # the stream would never end
    kwargs = {"params": query, "headers": {k: v for k, v in (case.headers or {}).items()
                                           if k.lower() not in ("host", "origin")}}
    body = case.body
    if not isinstance(body, NotSet):
        kwargs["content"] = body if isinstance(body, bytes) else json.dumps(body).encode()
        kwargs["headers"]["content-type"] = case.media_type or "application/json"
    return client.request(case.method, case.formatted_path, **kwargs), body


@pytest.mark.slow  # about 30 s: every operation, valid and invalid cases
def test_no_input_answers_5xx(client):
    """Every operation of the API, with cases inside and outside its schema: a 2xx, or a 4xx
    whose ``error`` says why; never a 5xx."""
    operations = _operations(client)
    assert len(operations) >= 20  # the whole API, not a part of it
    tried = {GenerationMode.POSITIVE: 0, GenerationMode.NEGATIVE: 0}
    for op in operations:
        for mode in tried:
            seen = []

            @given(case=op.as_strategy(generation_mode=mode))
            @settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True,
                      database=None, suppress_health_check=list(HealthCheck))
            def check(case):
                r, body = _request(client, case)
                seen.append(r.status_code)
                where = (mode.value, case.method, case.formatted_path, body, r.text[:500])
                assert r.status_code < 500, where
                if r.status_code >= 400:
                    assert r.json().get("error"), where

            try:
                check()
            except Unsatisfiable:
                continue  # nothing outside the schema to send (an operation without inputs)
            tried[mode] += len(seen)
    # both kinds of case were sent, across the API
    assert tried[GenerationMode.POSITIVE] >= len(operations)
    assert tried[GenerationMode.NEGATIVE] >= FUZZ_EXAMPLES
