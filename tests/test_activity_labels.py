"""The activity panel's labels (paper Fig. 3) in Debian's headless Chromium: a cut right after
a junction exit, and its undoing two steps later, near the goal, are each named over its own
step without any label lying over another, on the 8-goal and the 16-goal maze, and again once
the window is narrower.

``ctrnn-lab serve`` runs on the shipped genomes (its data folder the test's); the genome is
picked in the page's menu, the trials are started through the HTTP API, noise off, so the exit
the cut follows is the engine's own.
"""

from __future__ import annotations

import pytest

from lab_browser import WatchedPage
from lab_server import ROOT, serving
from lab_wait import wait_js

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with serving(ROOT / "genomes", tmp_path_factory,
                 data_dir=tmp_path_factory.mktemp("data")) as lab:
        yield lab


@pytest.fixture
def page(browser, server):
    p = WatchedPage(browser, server.url)
    p.goto()
    yield p
    p.close()


def post(p, path, body):
    r = p.api.post(path, json=body)
    assert r.is_success, (path, r.status_code, r.text)
    return r.json()


def run_to_the_end(p, body):
    """A trial of session 1, noise off, run to its end; its marks (the trace's events)."""
    t = post(p, "/api/trial", {"session": 1, "play": False, "sensor_noise": False,
                               "motor_noise": False, **body})
    post(p, "/api/trial/finish", {})
    p.wait(lambda: (s := p.api.get("/api/trial").json())["id"] == t["id"]
           and s["status"] == "done", what="the trial's end")
    trace = p.api.get("/api/trace").json()
    assert trace["trial_id"] == t["id"]
    return trace["events"]


# every label of the activity plot: its text, its step (x), its box on the page and the pixel
# of its step
_LABELS = """() => { const gd = document.getElementById('activity');
  const xa = gd._fullLayout.xaxis, box = gd.getBoundingClientRect();
  const drawn = [...gd.querySelectorAll('g.annotation')];
  return gd.layout.annotations.map((a, i) => {
    const r = drawn[i].querySelector('.annotation-text-g').getBoundingClientRect();
    return {text: a.text, x: a.x, step_px: box.left + xa._offset + xa.l2p(a.x),
            drawn: drawn[i].textContent, box: [r.left, r.top, r.right, r.bottom]}; }); }"""


def labels_drawn(p, texts):
    wait_js(p.page, "(() => { const gd = document.getElementById('activity');"
                    " const t = (gd.layout.annotations || []).map((a) => a.text);"
                    f" return {texts!r}.every((x) => t.includes(x))"
                    " && gd.querySelectorAll('g.annotation').length === t.length; })()",
            what=f"the labels {texts}")
    p.page.locator("#activity").scroll_into_view_if_needed()
    return p.page.evaluate(_LABELS)


def overlaps(labels):
    out = []
    for i, a in enumerate(labels):
        for b in labels[i + 1:]:
            (l1, t1, r1, b1), (l2, t2, r2, b2) = a["box"], b["box"]
            if l1 < r2 and l2 < r1 and t1 < b2 and t2 < b1:
                out.append((a["text"], b["text"]))
    return out


def check(labels, marks):
    # the texts and steps as the trace gives them (the row of step k is drawn at k + 1)...
    assert sorted((a["text"], a["x"]) for a in labels) == sorted(marks)
    assert all(a["drawn"] == a["text"] for a in labels)
    # ...no label over another...
    assert overlaps(labels) == [], labels
    # ...and each centred over its own step
    for a in labels:
        left, _, right, _ = a["box"]
        assert abs((left + right) / 2 - a["step_px"]) < 1.5, a


@pytest.mark.parametrize("genome, cut, undo", [
    ("bottleneck-best", "lower", True),    # 8 goals: cut lower, uncut lower, R and the goal
    ("three-level-best", "upper", False),  # 16 goals: cut upper, R and the goal
])
def test_a_cut_next_to_a_junction_exit_and_the_goal_keep_their_labels_apart(page, genome,
                                                                            cut, undo):
    p = page
    p.page.select_option("#genome", genome)  # the genome menu, as a user picks one
    p.wait(lambda: p.state()["genome"]["name"] == genome, what=f"genome {genome}")
    intact = run_to_the_end(p, {})
    exits = [e["step"] for e in intact if e["kind"] == "turn"]
    (goal,) = [e for e in intact if e["kind"] == "goal"]
    # the cut the step after the last exit (the route to it unchanged), undone two steps on
    schedule = [{"step": exits[-1] + 1, "kind": "lesion", f"cut_{cut}": True}]
    if undo:
        schedule.append({"step": exits[-1] + 3, "kind": "lesion", f"cut_{cut}": False})
    events = run_to_the_end(p, {"schedule": schedule})
    ends = [e for e in events if e["kind"] == "goal"]
    assert [e["step"] for e in events if e["kind"] == "turn"] == exits
    assert [e["action"] for e in events if e["kind"] == "lesion"] == (
        [f"cut {cut}", f"uncut {cut}"] if undo else [f"cut {cut}"])
    assert ends and ends[0]["goal"] == goal["goal"]
    texts = [f"cut {cut}", f"goal {goal['goal']}"] + ([f"uncut {cut}"] if undo else [])
    labels = labels_drawn(p, texts)
    # the labels the trace's events give, each at its step (re-exits named as such)
    seen, marks = set(), []
    for e in events:
        if e["kind"] == "turn":
            again = e["junction"] in seen
            seen.add(e["junction"])
            marks.append((f"{e['side']} (re-exit after U-turn)" if again else e["side"],
                          e["step"] + 1))
        elif e["kind"] == "lesion":
            marks.append((e["action"], e["step"] + 1))
        elif e["kind"] == "goal":
            marks.append((f"goal {e['goal']}", e["step"] + 1))
        else:
            marks.append((e["kind"], e["step"] + 1))
    check(labels, marks)
    if undo:  # a narrower window brings the steps closer: the labels are placed again
        width = p.page.evaluate("document.getElementById('activity')._fullLayout.width")
        p.page.set_viewport_size({"width": 1150, "height": 1100})
        wait_js(p.page, f"document.getElementById('activity')._fullLayout.width < {width} - 50",
                what="the plot drawn narrower")
        check(labels_drawn(p, texts), marks)
    p.assert_clean()
