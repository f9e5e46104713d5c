"""The analyses of paper section 3.2 (engine.analysis, engine.claims) and their CLI commands."""

import json
import math
import subprocess
import sys
from dataclasses import replace

import numba
import numpy as np
import pytest

from engine import analysis as A
from engine.claims import analyse_genome, genome_claims, population_claims
from engine.conditions import Conditions
from engine.evaluate import session_outcomes
from engine.genome import decode, random_population
from engine.genome_file import Genome, save_genome
from engine.trial import Lesion, LesionError, run_trial

CHAMPION = "genomes/bottleneck-best.json"
TWO_THREADS = numba.config.NUMBA_NUM_THREADS >= 2


def random_params(kind="bottleneck", seed=5):
    bits = random_population(kind, 1, np.random.default_rng(seed))[0]
    return decode(kind, bits)


# --- grids and validation ----------------------------------------------------------------------

def test_grid_axes_follow_the_documented_convention():
    x, y = A.grid_axes(21)
    assert x.tolist() == list(range(-10, 11)) and y.tolist() == list(range(-10, 11))
    x, y = A.grid_axes(3, (0, 1, -4, 4))
    assert x.tolist() == [0, 0.5, 1] and y.tolist() == [-4, 0, 4]
    x, y = A.grid_axes(1, (0, 2, 4, 8))
    assert x.tolist() == [1] and y.tolist() == [6]


@pytest.mark.parametrize("grid", [0, -3, A.MAX_GRID + 1, 2.5, "x", None])
def test_bad_grids_are_clear_errors(grid):
    p = random_params()
    with pytest.raises(A.GridError, match="grid must be"):
        A.tn_map(p, grid)
    with pytest.raises(ValueError, match="grid must be"):
        A.bn_clamp_map(p, grid)


@pytest.mark.parametrize("window", [(1, 1, 0, 2), (0, 2, 3, -3), (0, math.inf, 0, 1),
                                    (0, math.nan, 0, 1), (0, 1, 2), "abcd",
                                    (-1e308, 1e308, 0, 1), (0, 1, -1.5e308, 1e308)])
def test_bad_windows_are_clear_errors(window):
    with pytest.raises(A.WindowError, match="window"):
        A.tn_map(random_params(), 3, window)


def test_level_analyses_on_a_fully_connected_network_are_clear_errors():
    p = random_params("full")
    for call in (lambda: A.bn_clamp_map(p, 3), lambda: A.cut_lower_comparison(p),
                 lambda: A.lesion_outcomes(p, Lesion(cut_upper=True)),
                 lambda: A.trace_trial(p, lesion=Lesion(cut_lower=True))):
        with pytest.raises(LesionError, match="fully connected|no levels|full network"):
            call()
    assert issubclass(LesionError, ValueError)


# --- TN map ----------------------------------------------------------------------------------

def test_tn_map_at_the_evolved_pairs_gives_the_genomes_own_goals(champion):
    p, cond = champion.params, champion.conditions
    own = session_outcomes(p, cond)
    res = A.tn_points(p, p.tn0, cond)
    assert res.outcome.tolist() == [s["goal"] for s in own]
    assert res.sequence == [s["sequence"] for s in own]
    assert res.steps.tolist() == [s["steps"] for s in own]
    assert any(o > 0 for o in res.outcome), "a champion reaches goals"


def test_map_cells_are_the_trials_at_their_coordinates(champion):
    p, cond = champion.params, champion.conditions
    m = A.tn_map(p, 4, (-6, 3, -2, 7), cond)
    assert m.outcome.shape == (4, 4) and len(m.sequence) == 4
    for r, c in [(0, 0), (1, 3), (3, 2), (2, 1)]:
        one = run_trial(p, cond, tn0=(m.x[c], m.y[r]))
        assert m.outcome[r, c] == one.outcome and m.steps[r, c] == one.steps
        assert m.sequence[r][c] == one.sequence


@pytest.mark.skipif(not TWO_THREADS, reason="needs 2 numba threads")
def test_tn_map_is_identical_on_1_and_2_threads(champion):
    p, cond = champion.params, champion.conditions
    a = A.tn_map(p, 9, conditions=cond, threads=1)
    b = A.tn_map(p, 9, conditions=cond, threads=2)
    assert np.array_equal(a.outcome, b.outcome) and np.array_equal(a.steps, b.steps)
    assert a.sequence == b.sequence
    kw = dict(conditions=cond, sensor_noise=True, motor_noise=True, seed=7)
    a = A.tn_map(p, 6, threads=1, **kw)
    b = A.tn_map(p, 6, threads=2, **kw)
    assert np.array_equal(a.steps, b.steps) and a.sequence == b.sequence


def test_noise_is_off_by_default_and_seeded_when_on(champion):
    p, cond = champion.params, champion.conditions
    quiet = A.tn_map(p, 5, conditions=cond)
    assert quiet.noise == {"sensor": False, "motor": False, "seed": None}
    n1 = A.tn_map(p, 5, conditions=cond, sensor_noise=True, motor_noise=True, seed=1)
    n1b = A.tn_map(p, 5, conditions=cond, sensor_noise=True, motor_noise=True, seed=1)
    n2 = A.tn_map(p, 5, conditions=cond, sensor_noise=True, motor_noise=True, seed=2)
    assert np.array_equal(n1.steps, n1b.steps)
    assert not np.array_equal(n1.steps, n2.steps)
    assert not np.array_equal(n1.steps, quiet.steps)


def test_progress_is_reported_in_chunks(champion, monkeypatch):
    monkeypatch.setattr(A, "CHUNK_TRIALS", 10)
    calls = []
    m = A.tn_map(champion.params, 5, conditions=champion.conditions,
                 progress=lambda done, total: calls.append((done, total)))
    assert calls == [(0, 25), (10, 25), (20, 25), (25, 25)]
    monkeypatch.setattr(A, "CHUNK_TRIALS", 2048)
    assert np.array_equal(m.outcome, A.tn_map(champion.params, 5,
                                              conditions=champion.conditions).outcome)


def test_bench_tn_map_returns_seconds(champion):
    from app.bench.bench import bench_tn_map

    s = bench_tn_map(champion.params, 3, champion.conditions)
    assert 0 < s < 60


# --- BN clamp map ------------------------------------------------------------------------------

def test_bn_clamp_map_of_a_champion_has_left_right_and_collision_cells(champion):
    m = A.bn_clamp_map(champion.params, 21, conditions=champion.conditions)
    c = m.counts()
    assert c["L"] > 0 and c["R"] > 0 and c["C"] > 0, c
    assert sum(c.values()) == 441
    labels = m.labels()
    assert len(labels) == 21 and {v for row in labels for v in row} <= {"L", "R", "C", "-"}


def test_bn_clamp_cells_match_a_clamped_trial_with_the_upper_level_cut(champion):
    p, cond = champion.params, champion.conditions
    m = A.bn_clamp_map(p, 5, (-8, 8, -8, 8), cond)
    for r, c in [(0, 0), (2, 3), (4, 1), (3, 4)]:
        one = run_trial(p, cond, bn_clamp=(m.x[c], m.y[r]), lesion=Lesion(cut_upper=True),
                        stop_at_checkpoint=True)
        want = {"L": "L", "R": "R"}.get(one.p_first, "C" if one.outcome == -1 else "-")
        assert m.labels()[r][c] == want
        assert m.steps[r, c] == one.steps


# --- cut lower level ---------------------------------------------------------------------------

def test_cut_lower_comparison_of_a_champion(champion):
    p, cond = champion.params, champion.conditions
    s = A.pick_session(p, cond)
    c = A.cut_lower_comparison(p, cond, session=s)
    assert c.intact.outcome > 0
    assert c.labels == ("BN1", "BN2", "TN1", "TN2")
    t = c.intact.steps
    assert c.intact_gamma.shape == c.cut_gamma.shape == (t, 4)
    assert np.all(np.isfinite(c.corr_gamma)) and np.all(c.corr_gamma <= 1 + 1e-12)
    assert 0 <= c.rms_act_all <= 1 and np.isfinite(c.mean_corr_gamma)
    # the cut network's own trial agrees with the run-on upper level where both exist
    ov = min(c.cut.steps, t)
    kern = c.cut.trace.gamma[:ov][:, list(c.neurons)]
    assert np.allclose(c.cut_gamma[:ov], kern, rtol=0, atol=1e-12)
    d = c.to_dict()
    assert d["mean_corr_gamma"] == pytest.approx(np.mean(d["corr_gamma"]))


def test_upper_level_runs_on_past_an_early_collision():
    p = random_params(seed=3)
    c = A.cut_lower_comparison(p, session=1)
    assert c.cut.outcome == -1 and c.cut.steps < c.steps  # this genome's cut robot crashes
    assert c.cut_gamma.shape == (c.steps, 4)
    ov = c.cut.steps
    assert np.allclose(c.cut_gamma[:ov], c.cut.trace.gamma[:, list(c.neurons)], atol=1e-12)


def test_run_upper_level_refuses_a_network_fed_by_the_robot():
    p = random_params()
    with pytest.raises(LesionError, match="cut the lower level"):
        A.run_upper_level(p, p.w, np.zeros(11), 5)


def test_cut_lower_of_an_unchanged_upper_level_is_perfectly_similar():
    # A genome with no BN-lower weights is its own cut: similarity must be exact.
    p = random_params(seed=11)
    top = p.topology
    w = p.w.copy()
    bn, lower = list(top.bottleneck), list(top.lower)
    w[np.ix_(bn, lower)] = 0
    w[np.ix_(lower, bn)] = 0
    q = replace(p, w=w)
    c = A.cut_lower_comparison(q, session=2)
    assert np.allclose(c.corr_gamma, 1.0) and c.rms_act_all < 1e-9


def test_correlation_of_flat_series():
    assert A._correlation(np.ones(5), np.ones(5)) == 1.0
    assert A._correlation(np.ones(5), np.arange(5.0)) == 0.0
    assert A._correlation(np.arange(5.0), 2 * np.arange(5.0)) == pytest.approx(1.0)


# --- lesions -----------------------------------------------------------------------------------

def test_lesions_zero_the_chosen_weights():
    p = random_params()
    q = A.lesioned(p, Lesion(neurons=(3,), connections=((0, 1),)))
    assert np.all(q.w[3, :] == 0) and np.all(q.w[:, 3] == 0) and q.w[0, 1] == 0
    assert np.all(q.ws[3] == 0) and np.array_equal(q.ws[0], p.ws[0])
    up = A.lesioned(p, Lesion(cut_upper=True))
    assert np.all(up.w[np.ix_([5, 6], [7, 8, 9, 10])] == 0)
    assert np.array_equal(up.w[:7, :7], p.w[:7, :7])
    with pytest.raises(LesionError, match="does not exist"):
        A.lesioned(p, Lesion(neurons=(11,)))


def test_lesion_outcomes_equal_lesioned_single_trials(champion):
    p, cond = champion.params, champion.conditions
    for lesion in (Lesion(cut_upper=True), Lesion(neurons=(9,)), Lesion(connections=((5, 9),))):
        res = A.lesion_outcomes(p, lesion, cond)
        for s in (1, 5):
            one = run_trial(p, cond, session=s, lesion=lesion)
            assert res.outcome[s - 1] == one.outcome and res.steps[s - 1] == one.steps


# --- clusters, time constants, claims ------------------------------------------------------------

def test_map_clusters_by_hand():
    outcome = np.array([[1, 1, 8, 8], [1, 1, 8, 8]])
    rows = A.map_clusters(outcome, {1: "LLL", 8: "RRR"})
    assert [r["depth"] for r in rows] == [1, 2, 3]
    d1 = rows[0]
    assert d1["classes"] == 2 and d1["regions"] == 2 and d1["in_largest_region"] == 1.0
    assert d1["neighbour_pairs"] == 10 and d1["neighbour_agreement"] == pytest.approx(0.8)
    assert d1["chance_agreement"] == pytest.approx(24 / 56)
    split = A.map_clusters(np.array([[1, 8, 1, 8]]), {1: "LLL", 8: "RRR"})[0]
    assert split["regions"] == 4 and split["in_largest_region"] == 0.5
    assert split["neighbour_agreement"] == 0.0


def test_time_constants_by_role():
    a, b, c = random_params(seed=1), random_params(seed=2), random_params(seed=3)
    tc = A.time_constants([a, b, c, random_params("full", 4)])
    bt = tc["bottleneck"]
    assert bt["labels"][9] == "TN1" and len(bt["tau"]) == 3
    tn = np.concatenate([g.tau[[9, 10]] for g in (a, b, c)])
    assert bt["by_role"]["TN"]["median"] == pytest.approx(np.median(tn))
    assert bt["mean"] == pytest.approx(np.mean([a.tau, b.tau, c.tau], axis=0).tolist())
    assert bt["tn_vs_motor"]["p"] is not None and 0 <= bt["tn_vs_motor"]["p"] <= 1
    assert tc["full"]["tn_vs_motor"]["p"] is None  # one genome: no test
    assert set(tc["full"]["by_role"]) == {"motor", "hidden", "TN"}
    with pytest.raises(A.AnalysisError):
        A.time_constants([])


def test_claims_report_what_was_measured(champion):
    an = analyse_genome(champion.params, champion.conditions, name="champion")
    claims = {c.key: c for c in genome_claims(an)}
    assert set(claims) == {"motor_fast", "tn_slower_than_motor", "bn_turns", "bn_regions",
                           "lower_level_alone", "bn_avoid_collision_region",
                           "cut_lower_similar", "tn_map_goals", "tn_first_turn_order",
                           "tn_second_turn_order", "tn_hierarchy", "tn_independence"}
    from engine import claim_checks as C
    from engine.analysis import BN_COLLISION, BN_LEFT, BN_RIGHT
    reg = C.bn_map_regions(an.bn_map.outcome, BN_LEFT, BN_RIGHT, BN_COLLISION)
    assert claims["bn_regions"].holds == reg["holds"]
    goal_sessions = [row["session"] for row in an.sessions if row["intact"] > 0]
    assert [c.session for c in an.cut_lower_sessions] == goal_sessions
    similar = [c.mean_corr_gamma >= 0.9 and c.rms_act_all <= 0.1 for c in an.cut_lower_sessions]
    assert claims["cut_lower_similar"].holds == (2 * sum(similar) > len(similar))
    assert f"{sum(similar)} of {len(similar)}" in claims["cut_lower_similar"].measured
    assert len(an.tn_independence) == 12 and claims["tn_independence"].holds is None
    p = champion.params
    assert claims["motor_fast"].holds == bool(
        p.tau[[0, 1]].max() * 2 <= p.tau[[5, 6, 9, 10]].min())
    # the lower level alone: whole trials over the clamp map's cells; a trial that collided
    # before P1 / P2 runs the same steps to the same wall, so the map's collisions are a subset
    whole = an.clamp_whole.outcome == BN_COLLISION
    assert whole.shape == (21, 21) and np.all(whole[an.bn_map.outcome == BN_COLLISION])
    assert np.array_equal(an.clamp_whole.outcome[~whole] == BN_LEFT,
                          an.bn_map.outcome[~whole] == BN_LEFT)  # the same first turns
    alone = claims["lower_level_alone"].values
    assert alone["clamp_trials"] == 441 and alone["free_sessions"] == 12
    assert alone["clamp_collision_share"] == pytest.approx(whole.mean())
    assert alone["free_sessions_without_collision"] == sum(o != -1 for o in an.free_noisy)
    turns = {"".join(side for _j, side, _s in t.exits) for t in an.session_traces}
    assert claims["bn_turns"].values["sessions"] == len(turns)  # one session per sequence
    av = claims["bn_avoid_collision_region"].values
    assert av["steps"] == sum(t.steps for t in an.session_traces)
    assert 0 <= av["steps_inside"] <= av["steps"]


def test_a_claim_that_does_not_hold_is_reported_so(champion):
    p = champion.params
    tau = p.tau.copy()
    tau[[0, 1]] = 1.0
    tau[[5, 6, 9, 10]] = 60.0
    fast = {c.key: c for c in genome_claims(analyse_genome(replace(p, tau=tau), tn_grid=3,
                                                           bn_grid=3))}
    tau[[0, 1]] = 70.0
    slow = {c.key: c for c in genome_claims(analyse_genome(replace(p, tau=tau), tn_grid=3,
                                                           bn_grid=3))}
    assert fast["motor_fast"].holds is True and slow["motor_fast"].holds is False
    assert "70.0" in slow["motor_fast"].measured


def test_population_claims_need_enough_genomes():
    one = [random_params(seed=1)]
    _, claims = population_claims(one)
    k = {c.key: c for c in claims}
    assert k["tn_slower_than_motor_bottleneck"].holds is None
    def genomes(tn_tau):
        ps = []
        for s in range(4):
            q = random_params(seed=s)
            tau = np.full(11, 10.0)
            tau[[0, 1]] = 1.0 + s
            tau[[9, 10]] = tn_tau + s * 0.5
            ps.append(replace(q, tau=tau))
        return ps

    tc, claims = population_claims(genomes(60.0))
    k = {c.key: c for c in claims}
    assert k["tn_slower_than_motor_bottleneck"].holds is True
    assert k["tn_largest_bottleneck"].holds is True and k["tau_order"].holds is True
    _, claims = population_claims(genomes(5.0))
    k = {c.key: c for c in claims}
    assert k["tn_largest_bottleneck"].holds is False and k["tau_order"].holds is False
    assert "in 0 of 4 bottleneck genome(s)" in k["tn_largest_bottleneck"].measured


# --- layering and CLI ------------------------------------------------------------------------

def cli(root, *args):
    return subprocess.run([sys.executable, "-m", "app.cli", *args], cwd=root,
                          capture_output=True, text=True)


def test_cli_tn_map_json(root, champion):
    r = cli(root, "tn-map", CHAMPION, "--grid", "5", "--window", "-5", "5", "-4", "6", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["grid"] == 5 and d["x"] == [-5, -2.5, 0, 2.5, 5] and d["y"][0] == -4
    assert len(d["outcome"]) == 5 and all(len(row) == 5 for row in d["outcome"])
    assert {v for row in d["outcome"] for v in row} <= set(range(-1, 9))
    assert len(d["sequence"]) == 5 and all(isinstance(s, str) for s in d["sequence"][0])
    assert d["goals_found"] == sorted({v for row in d["outcome"] for v in row if v > 0})
    m = A.tn_map(champion.params, 5, (-5, 5, -4, 6), champion.conditions)
    assert d["outcome"] == m.outcome.tolist()


def test_cli_bn_map_json(root, champion):
    r = cli(root, "bn-map", CHAMPION, "--grid", "7", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert len(d["outcome"]) == 7 and {v for row in d["outcome"] for v in row} <= set("LRC-")


@pytest.mark.slow
def test_cli_trace(root, champion):
    r = cli(root, "trace", CHAMPION, "--session", "2", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    t = d["trace"]
    assert len(t["gamma"]) == d["steps"] and len(t["gamma"][0]) == 11
    assert {"act", "inputs", "commands", "pose", "events"} <= set(t)
    r = cli(root, "trace", CHAMPION, "--tn", "-3", "4", "--cut-lower", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["tn0"] == [-3, 4] and "mean_corr_gamma" in d["comparison"]
    r = cli(root, "trace", CHAMPION, "--session", "3", "--cut-lower")
    assert r.returncode == 0 and "mean correlation of gamma" in r.stdout
    r = cli(root, "trace", CHAMPION, "--session", "4", "--zero-neuron", "9", "--zero-weight",
            "0", "1", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    one = run_trial(champion.params, champion.conditions, session=4,
                    lesion=Lesion(neurons=(9,), connections=((0, 1),)))
    assert (d["outcome"], d["steps"]) == (one.outcome, one.steps)


def test_the_text_tn_map_gives_each_cell_one_character_on_the_16_goal_maze(root):
    """Goals past 9 are letters (a = 10 ... g = 16), so every row is the grid's width and each
    character is the cell's outcome in the JSON map; the legend says so."""
    three = "genomes/three-level-best.json"
    text = cli(root, "tn-map", three, "--grid", "15", "--quiet")
    d = json.loads(cli(root, "tn-map", three, "--grid", "15", "--json").stdout)
    assert text.returncode == 0, text.stderr
    lines = text.stdout.splitlines()
    assert "1-9 and a-g: goals 1-16, x collision, . timeout" in lines[1]
    rows = [line.strip() for line in lines[2:17]]
    chars = "123456789abcdefg"
    want = ["".join({-1: "x", 0: "."}.get(v) or chars[v - 1] for v in row)
            for row in d["outcome"][::-1]]
    assert rows == want and all(len(r) == 15 for r in rows)
    assert any(c in "abcdefg" for r in rows for c in r)  # goals past 9 are reached


@pytest.mark.parametrize("args, message", [
    (["tn-map", CHAMPION, "--grid", "0"], "grid must be"),
    (["tn-map", CHAMPION, "--grid", str(A.MAX_GRID + 1)], "grid must be"),
    (["tn-map", CHAMPION, "--window", "2", "1", "0", "1"], "empty window"),
    (["bn-map", CHAMPION, "--window", "0", "1", "3", "3"], "empty window"),
    (["trace", CHAMPION, "--session", "13"], "session must be 1-12"),
    (["trace", CHAMPION, "--session", "0"], "session must be 1-12"),
    (["tn-map", CHAMPION, "--grid", "3", "--seed", "3"], "--seed goes with --noise"),
    (["trace", CHAMPION, "--seed", "3"], "--seed goes with --noise"),
    (["report", CHAMPION, "--out", "docs"], "docs is a folder"),
    (["tn-map", "no-such-genome.json"], "cannot read"),
    (["trace", CHAMPION, "--zero-neuron", "11"], "does not exist"),
])
def test_cli_errors_are_one_line(root, champion, args, message):
    r = cli(root, *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr


def test_cli_level_commands_on_a_full_network_fail_cleanly(root, tmp_path):
    bits = random_population("full", 1, np.random.default_rng(0))[0]
    path = save_genome(Genome("full", bits, Conditions()), tmp_path / "full.json")
    for args in (["bn-map", str(path), "--grid", "3"], ["trace", str(path), "--cut-lower"],
                 ["trace", str(path), "--cut-upper"]):
        r = cli(root, *args)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "no levels" in lines[0], r.stderr
