"""The paired study: local pool and Dask cluster agree; statistics; resumability."""

import json

import numpy as np
import pytest

from app.executors import DaskRunExecutor, ProcessPoolRunExecutor
from engine.conditions import Conditions
from engine.evolution import RunError
from engine.experiment import run_experiment, summarise_finished
from engine.study_stats import summarise


def _pool(n):
    return ProcessPoolRunExecutor(n)


def _runs(path):
    runs = json.loads((path / "runs.json").read_text())
    for r in runs:
        r["result"] = {k: v for k, v in r["result"].items() if k != "seconds"}
    return runs


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_results_as_local(tmp_path):
    from dask.distributed import LocalCluster

    local = run_experiment(tmp_path / "local", runs=1, generations=2, executor=_pool(2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        dask = run_experiment(tmp_path / "dask", runs=1, generations=2,
                              executor=DaskRunExecutor(cluster.scheduler_address))
    assert _runs(tmp_path / "local") == _runs(tmp_path / "dask")
    def science(summary):
        return {kind: {k: v for k, v in d.items() if k != "run_seconds_mean"}
                for kind, d in summary["kinds"].items()}

    assert science(local) == science(dask)
    assert local["paired_t_test"] == dask["paired_t_test"]
    assert (tmp_path / "dask" / "summary.md").exists()


@pytest.mark.slow
def test_finished_runs_are_not_redone_and_settings_must_match(tmp_path):
    out = tmp_path / "s"
    run_experiment(out, runs=1, generations=1, executor=_pool(1))
    stamp = (out / "full-01" / "champion.json").stat().st_mtime_ns
    run_experiment(out, runs=1, generations=1, executor=_pool(1))
    assert (out / "full-01" / "champion.json").stat().st_mtime_ns == stamp
    with pytest.raises(RunError, match="other settings"):
        run_experiment(out, runs=1, generations=2, executor=_pool(1))


def test_a_study_of_the_bottleneck_network_alone_is_summarised_as_one(tmp_path):
    """No fully connected partner: no paper table of nan, no "0 of 1 pairs", no resumed-study
    wall time; the bottleneck's goals in the per-kind table."""
    out = tmp_path / "b"
    summary = run_experiment(out, runs=1, generations=1, kinds=["bottleneck"])
    assert summary["pairs_finished"] == summary["pairs_planned"] == 1
    md = (out / "summary.md").read_text()
    assert md.startswith("### Condition: default (1 runs x 1 generations)\n")
    assert "No fully connected runs" in md and "nan" not in md
    assert "| bottleneck | 1 |" in md and "| full |" not in md
    assert "Wall time of the study:" in md and "resumed" not in md


def test_summary_statistics():
    def run(kind, seed, goals, tau):
        return {"kind": kind, "seed": seed, "tau": tau,
                "result": {"goals_reevaluated_mean": goals, "goals_last_generation": int(goals),
                           "goals_last10_mean": goals, "seconds": 1.0}}

    tb = [1.0] * 2 + [10.0] * 3 + [41.0] * 2 + [30.0] * 2 + [52.0] * 2
    tf = [1.0] * 2 + [20.0] * 5 + [50.0] * 2
    runs = []
    for seed, (gb, gf) in enumerate([(5, 2), (6, 3), (4, 2), (7, 1)], start=1):
        runs += [run("bottleneck", seed, gb, tb), run("full", seed, gf, tf)]
    s = summarise(runs, Conditions(), 200)
    kb, kf = s["kinds"]["bottleneck"], s["kinds"]["full"]
    assert kb["goals_reevaluated"]["mean"] == pytest.approx(5.5)
    assert kf["goals_reevaluated"]["mean"] == pytest.approx(2.0)
    assert kb["runs_ge5"] == 3 and kf["runs_ge5"] == 0
    from scipy import stats
    assert s["paired_t_test"]["goals_reevaluated"]["p"] == pytest.approx(
        stats.ttest_rel([5, 6, 4, 7], [2, 3, 2, 1]).pvalue)
    assert kb["median_tau"] == {"motor": 1.0, "lower": 10.0, "bottleneck": 41.0, "upper": 30.0,
                                "task": 52.0}
    assert kf["median_tau"]["hidden"] == 20.0


@pytest.mark.slow
def test_shipped_study_is_complete_and_best_genomes_are_refreshed(tmp_path):
    from app.commands.experiment import ship
    from engine.genome_file import load_genome

    out = tmp_path / "work"
    run_experiment(out, runs=1, generations=1, executor=_pool(1))
    genomes = tmp_path / "genomes"
    dest = genomes / "replication" / "default"
    ship(out, dest)
    for kind in ("bottleneck", "full"):
        best = load_genome(genomes / f"{kind}-best.json", kind)
        champion = load_genome(dest / f"{kind}-01" / "champion.json", kind)
        assert (best.bits == champion.bits).all()
        assert best.origin["shipped_from"] == f"replication/default/{kind}-01"
    stamp = (dest / "full-01" / "champion.json").stat().st_mtime_ns
    # the shipped folder is itself a finished study: nothing is recomputed
    again = run_experiment(dest, runs=1, generations=1, executor=_pool(1))
    assert (dest / "full-01" / "champion.json").stat().st_mtime_ns == stamp
    assert not (dest / "full-01" / "best").exists()
    first = json.loads((out / "summary.json").read_text())
    full = first["kinds"]["full"]["goals_reevaluated"]
    assert again["kinds"]["full"]["goals_reevaluated"] == full
    assert again["wall_s"] == first["wall_s"]  # the study's own wall time, not the re-summary's
    # summarising again keeps the wall time of the invocation that evolved the runs
    summarise_finished(dest)
    assert json.loads((dest / "summary.json").read_text())["wall_s"] == first["wall_s"]
    # a study whose summary records no wall time: running it again with nothing to do
    # invents none (a "0.0 min" study)
    kept = json.loads((dest / "summary.json").read_text())
    for key in ("wall_s", "runs_run_now"):
        kept.pop(key)
    (dest / "summary.json").write_text(json.dumps(kept))
    summarise_finished(dest)
    assert "wall_s" not in json.loads((dest / "summary.json").read_text())
    third = run_experiment(dest, runs=1, generations=1, executor=_pool(1))
    assert "wall_s" not in third and "runs_run_now" not in third
    assert "Wall time" not in (dest / "summary.md").read_text()


@pytest.mark.slow
def test_experiment_command_writes_summary_figures_and_ships(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "study"
    dest = tmp_path / "genomes" / "replication" / "default"
    r = subprocess.run([sys.executable, "-m", "app.cli", "experiment", "--runs", "1",
                        "--generations", "1", "--out", str(out), "--workers", "2",
                        "--ship", str(dest)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "| goals, champion re-evaluated 10x (primary) |" in r.stdout
    html = (out / "figures.html").read_text()
    assert "Goals per run" in html
    assert 'src="http' not in html and len(html) > 1_000_000  # plotly.js inlined, no CDN
    # every figure without plotly.js 4's "Share chart" button (it uploads the data)
    n_figures = html.count("Plotly.newPlot(")
    assert n_figures >= 3 and html.count('"showSendToCloud": false') == n_figures
    for name in ("summary.json", "summary.md", "figures.html", "full-01/champion.json",
                 "bottleneck-01/history.jsonl"):
        assert (dest / name).exists(), name
    assert (tmp_path / "genomes" / "bottleneck-best.json").exists()
    table = subprocess.run([sys.executable, "-m", "app.cli", "studies", str(dest)],
                           capture_output=True, text=True, timeout=60)
    assert table.returncode == 0 and "| default | 1 x 1 |" in table.stdout


def test_a_ship_folder_outside_a_replication_folder_is_refused_before_any_run(tmp_path):
    """--ship writes the best champions two levels above its folder: anywhere but a study
    folder under GENOMES/replication/ is refused at once, with nothing run or written."""
    import subprocess
    import sys

    out = tmp_path / "study"
    r = subprocess.run([sys.executable, "-m", "app.cli", "experiment", "--runs", "1",
                        "--generations", "1", "--out", str(out), "--ship",
                        str(tmp_path / "a" / "b" / "mystudy")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "replication/" in r.stderr, r.stderr
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []


def test_studies_figures_are_made_on_demand_and_not_tracked(root, tmp_path):
    import shutil
    import subprocess
    import sys

    shipped = root / "genomes" / "replication" / "default"
    tracked = subprocess.run(["git", "ls-files", "genomes/replication"], cwd=root,
                             capture_output=True, text=True, check=True).stdout.split()
    assert "genomes/replication/default/summary.json" in tracked
    assert not [f for f in tracked if f.endswith("figures.html")]
    ignored = subprocess.run(["git", "check-ignore", "-q", str(shipped / "figures.html")],
                             cwd=root)
    assert ignored.returncode == 0
    study, bare = tmp_path / "default", tmp_path / "bare"
    study.mkdir()
    bare.mkdir()
    for name in ("summary.json", "runs.json"):
        shutil.copy(shipped / name, study / name)
    shutil.copy(shipped / "summary.json", bare / "summary.json")
    r = subprocess.run([sys.executable, "-m", "app.cli", "studies", "--figures", str(study),
                        str(bare)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "runs.json" in r.stderr  # checked before anything is written
    assert not (study / "figures.html").exists()
    r = subprocess.run([sys.executable, "-m", "app.cli", "studies", "--figures", str(study)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "| default | 20 x 200 |" in r.stdout and "figures.html" in r.stderr
    html = (study / "figures.html").read_text()
    assert "Goals per run" in html and "Evolved time constants per neuron" in html
    assert 'src="http' not in html and len(html) > 1_000_000  # plotly.js inlined, no CDN


@pytest.mark.slow
def test_a_study_can_grow_and_a_partial_study_is_summarised(tmp_path):
    from engine.experiment import summarise_finished

    out = tmp_path / "s"
    run_experiment(out, runs=1, generations=1, executor=_pool(2))
    stamp = (out / "bottleneck-01" / "champion.json").stat().st_mtime_ns
    grown = run_experiment(out, runs=2, generations=1, executor=_pool(2))
    assert (out / "bottleneck-01" / "champion.json").stat().st_mtime_ns == stamp
    assert grown["runs"] == 2 and (out / "full-02" / "champion.json").exists()
    # its wall time is that of the 2 runs evolved now, and the summary says so
    assert grown["runs_run_now"] == 2
    assert "Wall time of the last invocation" in (out / "summary.md").read_text()
    assert "for 2 of the 4 runs" in (out / "summary.md").read_text()
    # a study planned larger than what has finished: only finished pairs count, and say so
    config = json.loads((out / "experiment.json").read_text())
    config["runs"] = 5
    (out / "experiment.json").write_text(json.dumps(config))
    (out / "full-02" / "champion.json").unlink()  # seed 2 is no longer a finished pair
    partial = summarise_finished(out)
    assert partial["pairs_finished"] == 1 and partial["pairs_planned"] == 5
    assert partial["kinds"]["bottleneck"]["seeds"] == [1]
    assert "1 of 5 planned pairs finished" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_a_study_gains_a_kind_and_keeps_its_numbers(tmp_path):
    out = tmp_path / "s"
    first = run_experiment(out, runs=1, generations=1, executor=_pool(2))
    stamp = (out / "full-01" / "champion.json").stat().st_mtime_ns
    grown = run_experiment(out, runs=1, generations=1, kinds=["full11"], executor=_pool(1))
    assert (out / "full-01" / "champion.json").stat().st_mtime_ns == stamp
    assert (out / "full11-01" / "champion.json").exists()
    for kind in ("bottleneck", "full"):
        assert grown["kinds"][kind]["goals_reevaluated"] == first["kinds"][kind][
            "goals_reevaluated"]
    assert grown["paired_t_test"] == first["paired_t_test"]
    assert set(grown["pairs"]) == {"bottleneck-full", "bottleneck-full11", "full-full11"}
    assert json.loads((out / "experiment.json").read_text())["kinds"] == [
        "bottleneck", "full", "full11"]
    assert "| full11 | 1 |" in (out / "summary.md").read_text()
    # the studies table gives the third kind's paired differences with both others
    from engine.study_stats import comparison_markdown

    table = comparison_markdown([grown])
    b, f = (grown["pairs"][k]["goals_reevaluated"]["mean"] for k in ("bottleneck-full11",
                                                                     "full-full11"))
    assert f"B - full11 {b:+.2f} [" in table and f"F - full11 {f:+.2f} [" in table
    with pytest.raises(RunError, match="unknown network kind"):
        run_experiment(out, runs=1, generations=1, kinds=["fully"])


def test_paired_difference_interval():
    from scipy import stats

    from engine.study_stats import generations_to_reach, paired_difference

    a, b = [5.0, 6.0, 4.0, 7.0], [2.0, 3.0, 2.5, 1.0]
    d = paired_difference(a, b)
    diff = np.subtract(a, b)
    half = stats.t.ppf(0.975, 3) * diff.std(ddof=1) / 2.0
    assert d["mean"] == pytest.approx(diff.mean())
    assert d["ci95"] == pytest.approx([diff.mean() - half, diff.mean() + half])
    assert d["p"] == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert paired_difference([1.0, 2.0], [1.0, 2.0])["p"] is None  # no difference: no test
    assert generations_to_reach([0, 2, 3, 5], 3) == 3
    assert generations_to_reach([0, 2], 3) == 3  # never: len + 1


@pytest.mark.slow
def test_a_dask_study_writes_every_run_on_the_client(tmp_path, monkeypatch):
    """Workers started in another folder: every run still lands in the client's study."""
    from dask.distributed import LocalCluster

    elsewhere, home = tmp_path / "elsewhere", tmp_path / "home"
    elsewhere.mkdir()
    home.mkdir()
    monkeypatch.chdir(elsewhere)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        monkeypatch.chdir(home)
        run_experiment("study", runs=1, generations=2,
                       executor=DaskRunExecutor(cluster.scheduler_address))
    for kind in ("bottleneck", "full"):
        run = home / "study" / f"{kind}-01"
        for name in ("config.json", "history.jsonl", "champion.json", "best/gen-0001.json"):
            assert (run / name).exists(), name
    assert not list(elsewhere.rglob("champion.json"))


def test_scheduler_addresses_are_checked():
    import socket
    import threading

    from app.executors import ExecutorError, parse_scheduler, probe_scheduler

    assert parse_scheduler("tcp://10.0.0.5:8786") == ("10.0.0.5", 8786)
    for bad in ("10.0.0.5:8786", "tcp://host", "tcp://host:0", "http://h:1", "tcp://h:99999"):
        with pytest.raises(ExecutorError, match="tcp://HOST:PORT"):
            parse_scheduler(bad)
    # something that is not Dask: a server that greets with a banner, one that says nothing
    for greeting in (b"SSH-2.0-OpenSSH_9.2\r\n", None):
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        port = srv.getsockname()[1]

        def serve(srv=srv, greeting=greeting):
            conn, _ = srv.accept()
            if greeting:
                conn.sendall(greeting)
            try:
                conn.recv(1)  # hold the connection until the client gives up
            except OSError:
                pass
            conn.close()

        t = threading.Thread(target=serve, daemon=True)
        t.start()
        with pytest.raises(ExecutorError, match="Dask"):
            probe_scheduler(f"tcp://127.0.0.1:{port}", timeout_s=0.5)
        srv.close()
    free = socket.socket()
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()
    with pytest.raises(ExecutorError, match="cannot reach"):
        probe_scheduler(f"tcp://127.0.0.1:{port}", timeout_s=0.5)


def test_refresh_best_ships_a_kind_only_once_a_study_of_it_is_complete(tmp_path):
    from app.commands.experiment import refresh_best
    from engine.genome import random_population
    from engine.genome_file import Genome, load_genome, save_genome

    studies, shipped = tmp_path / "replication", tmp_path
    study = studies / "default"
    rng = np.random.default_rng(3)
    for kind, seeds in (("bottleneck", (1, 2)), ("full", (1, 2)), ("full11", (1,))):
        for s, bits in zip(seeds, random_population(kind, len(seeds), rng)):
            (study / f"{kind}-{s:02d}").mkdir(parents=True)
            save_genome(Genome(kind, bits, Conditions(), result={"goals_reevaluated_mean": s}),
                        study / f"{kind}-{s:02d}" / "champion.json")
    (study / "experiment.json").write_text(json.dumps({"runs": 2}))
    written = refresh_best(studies, shipped)
    assert sorted(p.name for p in written) == ["bottleneck-best.json", "full-best.json"]
    assert load_genome(shipped / "full-best.json").origin["shipped_from"] == \
        "replication/default/full-02"  # the most goals
    assert not (shipped / "full11-best.json").exists()  # 1 of 2 runs: not yet
    # a study on the 16-goal maze: its bottleneck champion reaches more goals (of 16), which
    # does not beat the 8-goal maze's; a kind studied only there ships from there
    deep = studies / "depth=4"
    deep_cond = Conditions(depth=4)
    for kind in ("bottleneck", "three-level"):
        (deep / f"{kind}-01").mkdir(parents=True)
        bits = random_population(kind, 1, rng)[0]
        save_genome(Genome(kind, bits, deep_cond, result={"goals_reevaluated_mean": 9.0}),
                    deep / f"{kind}-01" / "champion.json")
    (deep / "experiment.json").write_text(json.dumps({"runs": 1}))
    refresh_best(studies, shipped)
    assert load_genome(shipped / "bottleneck-best.json").origin["shipped_from"] == \
        "replication/default/bottleneck-02"
    three = load_genome(shipped / "three-level-best.json")
    assert three.origin["shipped_from"] == "replication/depth=4/three-level-01"
    assert three.conditions.depth == 4
    # a study half done on the paper's maze, whose first champion beats every finished one:
    # it does not ship until its study is complete
    half = studies / "slip=0.1"
    (half / "bottleneck-01").mkdir(parents=True)
    save_genome(Genome("bottleneck", random_population("bottleneck", 1, rng)[0],
                       Conditions(slip=0.1), result={"goals_reevaluated_mean": 8.0}),
                half / "bottleneck-01" / "champion.json")
    (half / "experiment.json").write_text(json.dumps({"runs": 2}))
    refresh_best(studies, shipped)
    assert load_genome(shipped / "bottleneck-best.json").origin["shipped_from"] == \
        "replication/default/bottleneck-02"
    (half / "bottleneck-02").mkdir()
    save_genome(Genome("bottleneck", random_population("bottleneck", 1, rng)[0],
                       Conditions(slip=0.1), result={"goals_reevaluated_mean": 1.0}),
                half / "bottleneck-02" / "champion.json")
    refresh_best(studies, shipped)  # now complete: its best is the best
    assert load_genome(shipped / "bottleneck-best.json").origin["shipped_from"] == \
        "replication/slip=0.1/bottleneck-01"


def test_refresh_best_leaves_a_shipped_file_alone_when_its_champion_is_the_same(tmp_path):
    """Shipping the same champion again does not rewrite its file (a file spelled by an older
    release stays byte for byte), and a new best replaces it."""
    from app.commands.experiment import refresh_best
    from engine.genome import random_population
    from engine.genome_file import Genome, load_genome, save_genome

    studies, shipped = tmp_path / "replication", tmp_path
    study = studies / "default"
    rng = np.random.default_rng(5)
    for kind in ("bottleneck", "full"):
        (study / f"{kind}-01").mkdir(parents=True)
        save_genome(Genome(kind, random_population(kind, 1, rng)[0], Conditions(),
                           result={"goals_reevaluated_mean": 4.0}),
                    study / f"{kind}-01" / "champion.json")
    (study / "experiment.json").write_text(json.dumps({"runs": 1}))
    assert len(refresh_best(studies, shipped)) == 2
    best = shipped / "bottleneck-best.json"
    respelled = json.dumps(json.loads(best.read_text()), indent=3) + "\n"
    best.write_text(respelled)
    assert refresh_best(studies, shipped) == []
    assert best.read_text() == respelled
    # a better champion in the same study replaces it
    save_genome(Genome("bottleneck", random_population("bottleneck", 1, rng)[0], Conditions(),
                       result={"goals_reevaluated_mean": 5.0}),
                study / "bottleneck-01" / "champion.json")
    assert refresh_best(studies, shipped) == [best]
    assert load_genome(best).result["goals_reevaluated_mean"] == 5.0
