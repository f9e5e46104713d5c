"""Study statistics beyond the paper (MODEL.md section 10): a masked study's graphs against
random graphs of the same size, adaptation speed under modularly varying goals, and a cost
study that borrows the paper's kinds from the study without the cost."""

import itertools
import json

import numpy as np
import pytest

from engine.conditions import Conditions
from engine.experiment import run_experiment
from engine.graph import (
    Separators,
    _apart,
    adjacency_measures,
    network_separators,
    random_graph_null,
    separator_candidates,
)
from engine.network import topology
from engine.study_measures import (
    adaptation_study,
    beyond_markdown,
    graph_study,
    pair_adaptation,
    run_adaptation,
)
from engine.study_stats import summarise

MASKED = topology("masked")


def _exhaustive(adj, directed=False):
    """The separator search without its shortcut: every subset, smallest first."""
    cands = separator_candidates(MASKED)
    for size in range(len(cands) + 1):
        found = tuple(c for c in itertools.combinations(cands, size)
                      if _apart(adj, MASKED.task, MASKED.motor, set(c), directed))
        if found:
            return Separators(cands, size, found)
    return Separators(cands, None, ())


def test_the_separator_shortcut_finds_what_the_whole_search_finds():
    rng = np.random.default_rng(5)
    sizes = set()
    for density in (0.08, 0.15, 0.3, 0.6):
        for _ in range(40):
            adj = rng.random((11, 11)) < density
            for directed in (False, True):
                got = network_separators(MASKED, adj, directed=directed)
                assert got == _exhaustive(adj, directed)
                sizes.add(got.size)
    assert None in sizes and 2 in sizes and 0 in sizes  # the cases were all met


def test_random_graph_null_is_seeded_and_has_the_champions_size():
    a = random_graph_null("masked", 30, seed=7, samples=20)
    assert a == random_graph_null("masked", 30, seed=7, samples=20)
    assert a != random_graph_null("masked", 30, seed=8, samples=20)
    assert len(a["modularity"]) == 20 and all(q >= 0.0 for q in a["modularity"])
    full = random_graph_null("masked", 121, seed=1, samples=3)
    assert full["modularity"] == [0.0] * 3 and full["two_neuron"] == [False] * 3
    with pytest.raises(ValueError, match="cannot enable 122"):
        random_graph_null("masked", 122, seed=1)


def _run(kind, seed, adj=None, goals=3.0, adaptation=None):
    result = {"goals_reevaluated_mean": goals, "goals_last_generation": int(goals),
              "goals_last10_mean": goals, "seconds": 1.0}
    if adj is not None:
        result["graph"] = adjacency_measures(MASKED, adj)
    if adaptation is not None:
        result["adaptation"] = adaptation
    return {"kind": kind, "seed": seed, "tau": [10.0] * topology(kind).n_neurons,
            "result": result, "best_goals": [1, 2, 3]}


def test_champions_with_the_bottleneck_networks_graph_are_modular_beyond_chance():
    """Must hold: the designed two-level graph is far more modular than random graphs of its
    size, and its separator is two neurons, which random graphs of 81 connections never
    have."""
    adj = topology("bottleneck").weight_mask
    g = graph_study("masked", [_run("masked", s, adj) for s in range(1, 9)])
    assert g["connections"]["mean"] == 81.0
    assert g["modularity_above_null"] == 8 and g["modularity_above_null_p"] < 1e-6
    assert g["emerged_bottlenecks"] == 8 and g["separator_sizes"]["2"] == 8
    assert g["emerged_null_rate"] < 0.05 and g["emerged_p"] < 1e-6


def test_champions_drawn_like_the_null_are_not_modular_beyond_chance():
    """Must fail: champions that are random graphs themselves (drawn from another stream)."""
    rng = np.random.default_rng(3)
    pairs = np.array(MASKED.allowed)
    runs = []
    for s in range(1, 21):
        adj = np.zeros((11, 11), dtype=bool)
        on = pairs[rng.choice(len(pairs), 25, replace=False)]
        adj[on[:, 0], on[:, 1]] = True
        runs.append(_run("masked", s, adj))
    g = graph_study("masked", runs)
    assert g["modularity_above_null_p"] > 0.05
    assert g["emerged_p"] > 0.05
    assert sum(g["separator_sizes"].values()) == 20


def test_a_kind_without_graphs_has_no_graph_statistics():
    assert graph_study("bottleneck", [_run("bottleneck", 1)]) is None
    assert adaptation_study([_run("bottleneck", 1)]) is None


def _adaptation(speeds_or_none, watched=20):
    sw = [{"generation": 20 * (i + 1), "before": "L", "after": "R", "target": 3,
           "generations": d, "censored_after": watched} for i, d in enumerate(speeds_or_none)]
    return {"switches": sw, "speeds": [d for d in speeds_or_none if d is not None],
            "censored": sum(d is None for d in speeds_or_none)}


def test_adaptation_counts_a_censored_switch_as_the_generations_watched():
    assert run_adaptation({"adaptation": _adaptation([0, 4, None])}) == pytest.approx(8.0)
    assert run_adaptation({"adaptation": _adaptation([])}) is None
    a = adaptation_study([_run("full", 1, adaptation=_adaptation([0, 4, None])),
                          _run("full", 2, adaptation=_adaptation([2, 2]))])
    assert a["switches"] == 5 and a["censored"] == 1 and a["speeds"] == [0, 4, 2, 2]
    assert a["median_speed"] == 2.0 and a["per_run_mean"]["values"] == [8.0, 2.0]


def test_a_switch_from_no_goals_says_nothing_and_is_left_out():
    trivial = _adaptation([0, 4])
    trivial["switches"][0]["target"] = 0  # regained at once by definition
    assert run_adaptation({"adaptation": trivial}) == pytest.approx(4.0)
    a = adaptation_study([_run("full", 1, adaptation=trivial)])
    assert a["switches"] == 1 and a["trivial"] == 1 and a["speeds"] == [4]


def test_the_median_speed_is_kaplan_meier_not_the_uncensored_median():
    from engine.study_measures import km_median

    # two quick switches and three never regained in 20 generations: the uncensored median
    # says 1 generation, but most switches take longer than 20
    a = adaptation_study([_run("full", 1, adaptation=_adaptation([1, 1, None, None, None]))])
    assert a["median_uncensored"] == 1.0 and a["median_speed"] is None
    assert km_median([1, 3, 20, 5], [True, True, False, True]) == 3.0
    assert km_median([2, 2, 2], [True, True, True]) == 2.0
    assert km_median([], []) is None


def test_an_emerged_bottleneck_against_a_null_that_never_has_one_is_not_p_zero():
    adj = topology("bottleneck").weight_mask
    g = graph_study("masked", [_run("masked", 1, adj)])
    assert g["emerged_null_rate_raw"] == 0.0
    assert 0.0 < g["emerged_null_rate"] and 0.0 < g["emerged_p"] < 0.01


def test_adaptation_is_paired_by_seed_and_reported():
    runs = []
    for s, (fast, slow) in enumerate([([0, 1], [5, 6]), ([1, 1], [4, None]), ([0, 2], [7, 3]),
                                      ([1, 0], [6, 6])], start=1):
        runs += [_run("bottleneck", s, goals=4.0, adaptation=_adaptation(fast)),
                 _run("full", s, goals=4.0, adaptation=_adaptation(slow))]
    s = summarise(runs, Conditions(goal_schedule="mvg:20"), 100)
    pair = s["pairs"]["bottleneck-full"]["adaptation"]
    assert pair["n"] == 4 and pair["mean"] < 0 and pair["ci95"][1] < 0
    ra = {r["seed"]: r for r in runs if r["kind"] == "bottleneck"}
    rb = {r["seed"]: r for r in runs if r["kind"] == "full"}
    assert pair == pair_adaptation(ra, rb, [1, 2, 3, 4])
    table = beyond_markdown([s])
    assert "| goal_schedule=mvg:20 | bottleneck | adaptation |" in table
    assert "| goal_schedule=mvg:20 | bottleneck-full | 4 | " in table
    # the paper's studies carry none of it: their summaries keep their keys
    plain = summarise([_run("bottleneck", 1), _run("full", 1)], Conditions(), 100)
    assert "graph" not in plain["kinds"]["bottleneck"]
    assert "adaptation" not in plain["pairs"]["bottleneck-full"]
    assert beyond_markdown([plain]) == ""


@pytest.mark.slow
def test_a_cost_study_borrows_the_paper_kinds_from_the_study_without_the_cost(tmp_path):
    ref = run_experiment(tmp_path / "default", runs=1, generations=1)
    cost = Conditions(connection_cost=0.1)
    s = run_experiment(tmp_path / cost.label(), runs=1, generations=1, conditions=cost,
                       kinds=["masked"])
    assert s["borrowed"]["from"] == "default"
    for kind in ("bottleneck", "full"):
        assert s["kinds"][kind]["goals_reevaluated"] == ref["kinds"][kind]["goals_reevaluated"]
    assert {"bottleneck-full", "bottleneck-masked", "full-masked"} <= set(s["pairs"])
    assert "graph" in s["kinds"]["masked"]
    runs = json.loads((tmp_path / cost.label() / "runs.json").read_text())
    assert {r["kind"]: r.get("borrowed_from") for r in runs} == {
        "bottleneck": "default", "full": "default", "masked": None}
    md = (tmp_path / cost.label() / "summary.md").read_text()
    assert "The bottleneck and full runs are the default study's" in md
    assert "| connection_cost=0.1 | masked | graph |" in md
    # a reference of other generations is not the same evolution: nothing is borrowed
    (tmp_path / "g2" / "default").mkdir(parents=True)
    config = json.loads((tmp_path / "default" / "experiment.json").read_text())
    (tmp_path / "g2" / "default" / "experiment.json").write_text(
        json.dumps(dict(config, generations=2)))
    other = run_experiment(tmp_path / "g2" / cost.label(), runs=1, generations=1,
                           conditions=cost, kinds=["masked"])
    assert "borrowed" not in other and other["runs"] == 0
    assert "No bottleneck or fully connected runs" in (
        tmp_path / "g2" / cost.label() / "summary.md").read_text()


@pytest.mark.slow
def test_under_a_cost_a_fixed_kind_evolves_exactly_as_without_it(tmp_path):
    """Why a cost study may borrow the bottleneck and full runs: every generation's best and
    the champion's goals are the same bits and numbers, the fitness lower by cost x 81."""
    from engine.evolution import EvolutionRun, RunConfig
    from engine.genome_file import load_genome

    runs = {}
    for cost in (0.0, 0.1):
        cfg = RunConfig("bottleneck", 4, 2, Conditions(connection_cost=cost), population=16)
        run = EvolutionRun(cfg, tmp_path / f"c{cost}", threads=1)
        runs[cost] = (run, run.run())
    (a, ra), (b, rb) = runs[0.0], runs[0.1]
    for ha, hb in zip(a.history, b.history):
        ga = load_genome(tmp_path / "c0.0" / "best" / f"gen-{ha['generation']:04d}.json")
        gb = load_genome(tmp_path / "c0.1" / "best" / f"gen-{hb['generation']:04d}.json")
        assert np.array_equal(ga.bits, gb.bits)
        assert ha["best_goals"] == hb["best_goals"] and ha["max_goals"] == hb["max_goals"]
        assert hb["best_fitness"] == pytest.approx(ha["best_fitness"] - 0.1 * 81, abs=1e-9)
    assert ra["goals_reevaluated"] == rb["goals_reevaluated"]


def test_the_paired_t_test_pairs_runs_by_seed():
    """A study cut short can hold a run whose partner has not finished: the paper's measures
    are paired by seed, never by position."""
    from scipy import stats

    b = {1: 2.0, 2: 5.0, 3: 4.0, 4: 6.0}
    f = {2: 3.0, 3: 3.5, 4: 4.0, 5: 1.0}
    runs = ([_run("bottleneck", s, goals=v) for s, v in b.items()]
            + [_run("full", s, goals=v) for s, v in f.items()])
    s = summarise(runs, Conditions(), 100)
    common = [2, 3, 4]
    t = stats.ttest_rel([b[x] for x in common], [f[x] for x in common])
    assert s["paired_t_test"]["goals_reevaluated"]["p"] == pytest.approx(float(t.pvalue))
    assert s["bottleneck_minus_full"] == pytest.approx(np.mean([b[x] - f[x] for x in common]))
    assert s["pairs"]["bottleneck-full"]["goals_reevaluated"]["p"] == pytest.approx(
        float(t.pvalue))
