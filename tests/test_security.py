"""The lab's door (app.security), in-process: Host, origin, content type, size, nesting, token.

Issue 13 item 1. One app serves the module without its worker (the door does not need it); a
request is refused before any route runs, so a refused change leaves the lab as it was. The
browser's side (a real page of another origin in Chromium) is tests/test_security_browser.py.
"""

import json
import re

import pytest
from fastapi.testclient import TestClient

from app.security import (
    MAX_JSON_BYTES,
    MAX_JSON_DEPTH,
    STATE_CHANGING,
    DoorPolicy,
    Refusal,
    is_loopback,
    split_host,
)
from app.server import LabConfig, create_app
from lab_server import make_genomes

LAB = "http://127.0.0.1"  # the TestClient's server: 127.0.0.1, port 80
EVIL = "http://evil.example"
TOKEN = "a-token-of-the-tests-0123456789"


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    return make_genomes(tmp_path_factory.mktemp("shipped"))


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def client(genome_dir, data_dir):
    app = create_app(LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0,
                               worker=False, data_dir=data_dir))
    with TestClient(app, base_url=LAB) as c:
        yield c


def lab_state(client) -> dict:
    """What a refused change must leave as it was: the trial, controls, genome, library."""
    s = client.get("/api/state").json()
    return {"trial": {k: s["trial"][k] for k in ("id", "setup")},  # a playing trial steps on
            "controls": s["controls"], "genome": s["genome"]["name"],
            "saved": sorted(p.name for p in (client.app.state.data_dir / "genomes").iterdir()),
            "history": len(client.get("/api/history").json()["trials"])}


def concrete(path: str) -> str:
    """A route's path with its parameters filled in ({name} -> rand-b, {job_id} -> 1)."""
    return re.sub(r"\{[^}]+\}", lambda m: "1" if "id" in m.group(0) else "rand-b", path)


def state_changing_routes(app) -> list[tuple[str, str]]:
    """Every (method, path) of the API that may change state (from its OpenAPI schema)."""
    return [(m.upper(), concrete(path)) for path, ops in app.openapi()["paths"].items()
            for m in ops if m.upper() in STATE_CHANGING]


# --- Host ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "[::1]", "LOCALHOST", "127.0.0.1:80"])
def test_the_lab_answers_to_its_own_names(client, host):
    r = client.get("/api/trial", headers={"host": host})
    assert r.status_code == 200, r.text


@pytest.mark.parametrize("host", ["evil.example", "evil.example:80", "127.0.0.1.evil.example",
                                  "127.0.0.1:81", "localhost:8000", "[::1]:1", "10.0.0.1",
                                  "127.0.0.1:x", "[::1", "::1"])
def test_another_host_is_refused_with_400_dns_rebinding(client, host):
    before = lab_state(client)
    for method, path in [("GET", "/api/state"), ("POST", "/api/reset"), ("GET", "/")]:
        r = client.request(method, path, headers={"host": host})
        assert r.status_code == 400, (method, path, host, r.text)
        assert "Host" in r.json()["error"]
    assert lab_state(client) == before


def test_host_parsing():
    assert split_host("127.0.0.1:8000") == ("127.0.0.1", 8000)
    assert split_host("[::1]:8000") == ("::1", 8000)
    assert split_host("LocalHost") == ("localhost", None)
    for bad in ("[::1]x", "a:b:c", "h:0", "h:70000", "h:-1"):
        with pytest.raises(Refusal) as e:
            split_host(bad)
        assert e.value.status == 400
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert is_loopback("127.5.0.1") and not is_loopback("0.0.0.0")
    assert not is_loopback("192.168.1.5") and not is_loopback("example.org")


# --- origin ------------------------------------------------------------------------------------

def test_every_state_changing_request_from_another_origin_is_refused(client):
    routes = state_changing_routes(client.app)
    assert len(routes) >= 15  # the lab's POST and DELETE endpoints (a guard against a rename)
    before = lab_state(client)
    for headers in ({"origin": EVIL}, {"origin": "null"}, {"origin": "http://127.0.0.1:81"},
                    {"origin": "https://127.0.0.1"}, {"sec-fetch-site": "cross-site"},
                    {"sec-fetch-site": "same-site"},
                    {"origin": LAB, "sec-fetch-site": "cross-site"}):
        for method, path in routes:
            body = {"name": "x"} if method != "DELETE" else None
            r = client.request(method, path, json=body, headers=headers)
            assert r.status_code == 403, (method, path, headers, r.text)
            error = r.json()["error"]
            assert "refused" in error and ("origin" in error or "site" in error), error
    assert lab_state(client) == before


def test_a_change_from_the_labs_own_page_or_a_script_is_carried_out(client):
    for headers in ({"origin": LAB}, {"origin": "HTTP://127.0.0.1"},
                    {"sec-fetch-site": "same-origin"}, {"sec-fetch-site": "none"},
                    {"origin": LAB, "sec-fetch-site": "same-origin"}, {}):
        before = client.get("/api/trial").json()["id"]
        r = client.post("/api/reset", headers=headers)
        assert r.status_code == 200, (headers, r.text)
        assert r.json()["id"] == before + 1
    # the Origin must be the one the request was sent to
    r = client.post("/api/reset", headers={"host": "localhost", "origin": "http://localhost"})
    assert r.status_code == 200, r.text
    r = client.post("/api/reset", headers={"host": "localhost", "origin": LAB})
    assert r.status_code == 403


def test_reads_from_another_origin_are_answered_without_cors_headers(client):
    """A GET changes nothing; the browser keeps its answer from the other page (no CORS)."""
    r = client.get("/api/state", headers={"origin": EVIL})
    assert r.status_code == 200
    assert not any(k.lower().startswith("access-control-") for k in r.headers)
    r = client.options("/api/trial", headers={"origin": EVIL,
                                              "access-control-request-method": "POST"})
    assert r.status_code >= 400
    assert not any(k.lower().startswith("access-control-") for k in r.headers)


@pytest.mark.parametrize("method, path, headers, status", [
    ("get", "/", {}, 200), ("get", "/static/lab.js", {}, 200), ("get", "/api/state", {}, 200),
    ("get", "/vendor/plotly.min.js", {}, 200), ("get", "/docs", {}, 200),
    ("get", "/api/state", {"host": "evil.example"}, 400),  # a refusal says it too
    ("post", "/api/trial", {"origin": EVIL}, 403),
])
def test_no_other_page_may_frame_the_lab(client, method, path, headers, status):
    """Framed invisibly by another site, the page's own requests would carry the lab's Origin;
    so every answer forbids framing (both headers: old and new browsers)."""
    r = getattr(client, method)(path, headers=headers)
    assert r.status_code == status, (path, r.status_code)
    assert r.headers["x-frame-options"] == "DENY", (path, r.status_code)
    assert r.headers["content-security-policy"] == "frame-ancestors 'none'"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["referrer-policy"] == "no-referrer"


# --- content type, size, nesting ------------------------------------------------------------------

@pytest.mark.parametrize("ctype", ["text/plain", "application/x-www-form-urlencoded",
                                   "multipart/form-data; boundary=x", None, "application/jsonx"])
def test_json_endpoints_take_only_json(client, ctype):
    before = lab_state(client)
    headers = {"content-type": ctype} if ctype else {}
    r = client.post("/api/trial", content=json.dumps({"session": 3}).encode(), headers=headers)
    assert r.status_code == 415, r.text
    assert "application/json" in r.json()["error"]
    assert lab_state(client) == before
    r = client.post("/api/trial", content=b'{"session": 3}',
                    headers={"content-type": "application/json; charset=utf-8"})
    assert r.status_code == 200 and r.json()["setup"]["session"] == 3


def test_uploads_take_only_what_the_page_sends(client, genome_dir, data_dir):
    data = (genome_dir / "rand-f.json").read_bytes()
    before = lab_state(client)
    for ctype in ("text/plain", "application/octet-stream", "multipart/form-data; boundary=b",
                  None):
        headers = {"content-type": ctype} if ctype else {}
        r = client.post("/api/library", params={"filename": "sent.json"}, content=data,
                        headers=headers)
        assert r.status_code == 415, (ctype, r.text)
    r = client.post("/api/library", params={"filename": "sent.json"}, content=data,
                    headers={"content-type": "text/plain", "origin": EVIL})
    assert r.status_code == 403
    assert lab_state(client) == before
    r = client.post("/api/library", params={"filename": "sent.json"}, content=data,
                    headers={"content-type": "application/json", "origin": LAB})
    assert r.status_code == 201, r.text
    assert (data_dir / "genomes" / "sent.json").read_bytes() == data
    assert client.delete("/api/library/sent").status_code == 200


def test_a_body_too_large_is_refused_with_413(client):
    big = b'{"name": "' + b"x" * MAX_JSON_BYTES + b'"}'
    r = client.post("/api/genome", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text

    def chunks():  # no Content-Length: counted as it arrives
        yield b'{"name": "'
        for _ in range(MAX_JSON_BYTES // 65536 + 2):
            yield b"x" * 65536
        yield b'"}'

    r = client.post("/api/genome", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text


def test_a_body_with_two_framings_is_refused_before_it_is_read(client):
    """A chunked body beside "Content-Length: 0" was taken for no body by the door and read
    by the HTTP parser all the same: its size and nesting limits never saw it."""
    before = lab_state(client)

    def chunks():
        yield b'{"name": "'
        for _ in range(MAX_JSON_BYTES // 65536 + 2):
            yield b"x" * 65536
        yield b'"}'

    r = client.post("/api/step", content=chunks(),
                    headers={"content-type": "application/json", "content-length": "0",
                             "transfer-encoding": "chunked"})
    assert r.status_code == 400 and "not both" in r.json()["error"], r.text
    assert lab_state(client) == before


@pytest.mark.parametrize("depth", [MAX_JSON_DEPTH + 1, 100, 5000, 90_000])
def test_deeply_nested_json_is_refused_with_400(client, depth):
    for body in ("[" * depth + "]" * depth, '{"a":' * depth + "1" + "}" * depth,
                 '{"tn0": ' + "[" * depth):
        r = client.post("/api/trial", content=body.encode(),
                        headers={"content-type": "application/json"})
        assert r.status_code == 400, r.text[:300]
        assert "nests" in r.json()["error"]


def test_a_number_too_long_to_read_is_a_body_that_is_not_json(client):
    """Python refuses to read an integer of more than 4300 digits: the lab answers as for any
    body that is not JSON (422 and why), not with the framework's bare 400."""
    before = lab_state(client)
    r = client.post("/api/trial", content='{"seed": ' + "9" * 5000 + "}",
                    headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["error"] == ("body: the body is not valid JSON (it holds a number too "
                                 "long to read)")
    bad = client.post("/api/trial", content='{"seed": 9', headers={"content-type":
                                                                    "application/json"})
    assert bad.status_code == 422 and "not valid JSON" in bad.json()["error"]
    assert lab_state(client) == before


def test_nesting_within_the_bound_reaches_the_schema(client):
    body = '{"schedule": [{"step": 1, "kind": "clamp", "bn": [1, 2]}]}'
    r = client.post("/api/trial", content=body.encode(),
                    headers={"content-type": "application/json"})
    assert r.status_code == 200, r.text
    body = '{"tn0": ' + "[" * (MAX_JSON_DEPTH - 1) + "]" * (MAX_JSON_DEPTH - 1) + "}"
    r = client.post("/api/trial", content=body.encode(),
                    headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text  # the schema's answer: not a pair of numbers


def test_a_bodyless_post_needs_no_content_type(client):
    assert client.post("/api/pause").status_code == 200
    assert client.post("/api/pause", headers={"content-length": "0",
                                              "content-type": "text/plain"}).status_code == 200


# --- the token --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def token_client(genome_dir, tmp_path_factory):
    app = create_app(LabConfig(genome_dir=genome_dir, genome="rand-b", viser_port=0,
                               worker=False, data_dir=tmp_path_factory.mktemp("data-token"),
                               token=TOKEN))
    with TestClient(app, base_url=LAB) as c:
        yield c


def test_a_lab_with_a_token_requires_it_on_every_api_request(token_client):
    c = token_client
    for method, path in [("GET", "/api/state"), ("GET", "/api/library"), ("POST", "/api/reset"),
                         ("GET", "/api/evolution/events?follow=false"),
                         ("GET", "/api/library/rand-b/file")]:
        for headers in ({}, {"x-lab-token": "wrong-" + TOKEN}, {"authorization": "token x"},
                        {"x-lab-token": ""}):
            r = c.request(method, path, headers=headers)
            assert r.status_code == 403, (method, path, headers, r.text)
            assert "token" in r.json()["error"]
        for headers, query in (({"x-lab-token": TOKEN}, ""),
                               ({"authorization": f"token {TOKEN}"}, ""), ({}, f"token={TOKEN}")):
            sep = "&" if "?" in path else "?"
            r = c.request(method, path + (sep + query if query else ""), headers=headers)
            assert r.status_code == 200, (method, path, headers, r.text)


def test_the_page_and_the_api_description_are_served_without_the_token(token_client):
    c = token_client
    for path in ("/", "/static/api.js", "/openapi.json", "/docs"):
        assert c.get(path).status_code == 200, path
    schema = c.get("/openapi.json").json()
    assert schema["components"]["securitySchemes"]["labToken"] == {
        "type": "apiKey", "in": "header", "name": "X-Lab-Token"}
    # the token does not replace the origin check
    r = c.post("/api/reset", headers={"x-lab-token": TOKEN, "origin": EVIL})
    assert r.status_code == 403


def test_a_lab_not_on_loopback_gets_a_token_and_takes_any_host():
    config = LabConfig(host="0.0.0.0", worker=False)
    app = create_app(config)
    assert config.token and len(config.token) >= 32
    c = TestClient(app, base_url="http://lab.example:8000")  # no lifespan: the door only
    r = c.get("/api/state")
    assert r.status_code == 403 and "token" in r.json()["error"]
    assert c.get("/").status_code == 200
    assert c.get("/api/state", headers={"host": "other.example"}).status_code == 403
    other = create_app(LabConfig(host="0.0.0.0", worker=False))
    assert other.state.config.token != config.token


def test_a_lab_bound_to_one_address_answers_to_that_address_only():
    policy = DoorPolicy.for_host("192.168.7.9", token=TOKEN, allow_hosts=("lab.local",))
    assert policy.host_names >= {"192.168.7.9", "lab.local", "127.0.0.1", "localhost", "::1"}
    assert not policy.any_host
    with pytest.raises(ValueError, match="token"):
        DoorPolicy.for_host("192.168.7.9")
    app = create_app(LabConfig(host="192.168.7.9", worker=False, token=TOKEN))
    c = TestClient(app, base_url="http://192.168.7.9")
    h = {"x-lab-token": TOKEN}
    assert c.get("/api/state", headers={**h, "host": "evil.example"}).status_code == 400
    assert c.get("/", headers={"host": "192.168.7.9"}).status_code == 200
