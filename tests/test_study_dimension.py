"""The TN-map boundary dimension across a study's champions: per champion, cached, resumable."""

import json
import subprocess
import sys

import numpy as np
import pytest

import engine.study_dimension as sd
from engine.conditions import Conditions
from engine.genome import random_population
from engine.genome_file import Genome, save_genome
from engine.tn_dimension import tn_dimension

POINTS = 400  # a small cap keeps each estimate to a second or two


def _study(folder, seeds=(1, 2, 3)):
    """A folder laid out like a study: <kind>-<seed>/champion.json for two kinds."""
    for k, kind in enumerate(("bottleneck", "full")):
        bits = random_population(kind, len(seeds), np.random.default_rng(10 + k))
        for s, b in zip(seeds, bits):
            (folder / f"{kind}-{s:02d}").mkdir(parents=True)
            save_genome(Genome(kind, b, Conditions()), folder / f"{kind}-{s:02d}" / "champion.json")
    return folder


@pytest.mark.slow
def test_every_champion_is_estimated_as_the_command_would(tmp_path):
    folder = _study(tmp_path / "s")
    r = sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
    from engine.genome_file import load_genome

    g = load_genome(folder / "full-02" / "champion.json")
    direct = tn_dimension(g.params, g.conditions, max_points=POINTS, threads=1).to_dict()
    row = r["per_genome"]["full"]["full-02"]
    for key in ("alpha", "boundary_dimension", "n_points", "fraction_uncertain"):
        assert row[key] == direct[key], key
    for kind in ("bottleneck", "full"):
        k = r["kinds"][kind]
        assert k["champions"] == k["estimated"] == 3
        dims = [x["boundary_dimension"] for x in r["per_genome"][kind].values()
                if x["boundary_dimension"] is not None]
        assert k["boundary_dimension"]["n"] == len(dims)
        if dims:
            assert k["boundary_dimension"]["median"] == pytest.approx(float(np.median(dims)))
    pair = r["pairs"].get("bottleneck-full")
    if pair is not None:  # paired by seed, bottleneck minus full
        both = [s for s in (1, 2, 3)
                if r["per_genome"]["bottleneck"][f"bottleneck-{s:02d}"]["boundary_dimension"]
                is not None and r["per_genome"]["full"][f"full-{s:02d}"]["boundary_dimension"]
                is not None]
        assert pair["seeds"] == both
    table = sd.dimension_markdown({"default": r})
    assert "| default | bottleneck | 3/3" in table and "| default | full | 3/3" in table


@pytest.mark.slow
def test_cache_resumes_and_recomputes_only_what_changed(tmp_path, monkeypatch):
    folder = _study(tmp_path / "s", seeds=(1, 2))
    calls = []
    real = sd.tn_dimension

    def counting(params, conditions, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt  # stopped during the third champion
        return real(params, conditions, **kw)

    monkeypatch.setattr(sd, "tn_dimension", counting)
    with pytest.raises(KeyboardInterrupt):
        sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
    saved = json.loads((folder / sd.DIMENSION_FILE).read_text())
    assert sum(len(v) for v in saved["per_genome"].values()) == 2  # both kept before the stop
    calls.clear()

    def counted(params, conditions, **kw):
        calls.append(1)
        return real(params, conditions, **kw)

    monkeypatch.setattr(sd, "tn_dimension", counted)
    r = sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
    assert len(calls) == 2  # the two not estimated yet, and no others
    # a changed champion is estimated again, alone
    g = random_population("full", 1, np.random.default_rng(99))[0]
    save_genome(Genome("full", g, Conditions()), folder / "full-01" / "champion.json")
    calls.clear()
    r2 = sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
    assert len(calls) == 1
    assert r2["per_genome"]["bottleneck"] == r["per_genome"]["bottleneck"]
    # what the cache holds, without an estimate and without writing it
    calls.clear()
    stamp = (folder / sd.DIMENSION_FILE).stat().st_mtime_ns
    cached = sd.study_tn_dimension(folder, max_points=POINTS, estimate=False)
    assert not calls and cached["kinds"] == r2["kinds"]
    assert (folder / sd.DIMENSION_FILE).stat().st_mtime_ns == stamp
    # other settings are another estimate: every champion again
    calls.clear()
    sd.study_tn_dimension(folder, max_points=POINTS + 1, threads=1)
    assert len(calls) == 4
    # a torn cache is not trusted: everything is estimated again
    (folder / sd.DIMENSION_FILE).write_text('{"per_genome": {"full": {"full-01"')
    calls.clear()
    sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
    assert len(calls) == 4


@pytest.mark.slow
def test_a_champion_stopped_part_way_resumes_from_its_journal(tmp_path, monkeypatch):
    import engine.tn_dimension as tnd

    folder = _study(tmp_path / "s", seeds=(1,))
    reference = sd.study_tn_dimension(_study(tmp_path / "r", seeds=(1,)),  # the same champions
                                      max_points=POINTS, threads=1)
    monkeypatch.setattr(tnd, "TN_CHUNK_TRIALS", 64)
    real, calls = tnd.run_trials, []

    def stopping(*a, **kw):
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt  # stopped inside the first champion
        return real(*a, **kw)

    monkeypatch.setattr(tnd, "run_trials", stopping)
    with pytest.raises(KeyboardInterrupt):
        sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
    partial = folder / sd.PARTIAL_DIR / "bottleneck-01.json"
    assert partial.exists() and not (folder / sd.DIMENSION_FILE).exists()
    monkeypatch.setattr(tnd, "run_trials", real)
    said = []
    r = sd.study_tn_dimension(folder, max_points=POINTS, threads=1, progress=said.append)
    assert said[0].startswith("s/bottleneck-01 (resumed: 256 trials kept)")
    # then its levels as each is done, and its result, before the next champion
    levels = [m for m in said[1:said.index(next(m for m in said if m.startswith("s/full-01")))]
              if m.startswith("s/bottleneck-01 level ")]
    n_points = reference["per_genome"]["bottleneck"]["bottleneck-01"]["n_points"]
    n_uncertain = reference["per_genome"]["bottleneck"]["bottleneck-01"]["n_uncertain"]
    assert levels == [f"s/bottleneck-01 level {i + 1}/{len(n_points)}: {u} uncertain of "
                      f"{n:,} points"
                      for i, (n, u) in enumerate(zip(n_points, n_uncertain))]
    result = next(m for m in said if m.startswith("s/bottleneck-01: "))
    assert f"({reference['per_genome']['bottleneck']['bottleneck-01']['trials']:,} trials" \
        in result
    assert not (folder / sd.PARTIAL_DIR).exists()  # removed once the estimates are cached
    for kind in ("bottleneck", "full"):
        for key in ("alpha", "n_points", "n_uncertain", "trials", "steps"):
            assert (r["per_genome"][kind][f"{kind}-01"][key]
                    == reference["per_genome"][kind][f"{kind}-01"][key]), (kind, key)


def test_a_second_process_is_refused_while_one_estimates(root, tmp_path):
    import shutil

    folder = _study(tmp_path / "s", seeds=(1,))
    # a real study's summary, for the table the command prints before it estimates
    shutil.copy(root / "genomes" / "replication" / "default" / "summary.json", folder)
    holder = sd._StudyLock(folder)  # as a process estimating the study holds it
    try:
        with pytest.raises(sd.DimensionBusyError, match="another process is estimating"):
            sd.study_tn_dimension(folder, max_points=POINTS, threads=1)
        assert not (folder / sd.DIMENSION_FILE).exists()  # nothing written, nothing lost
        r = subprocess.run([sys.executable, "-m", "app.cli", "studies", str(folder),
                            "--tn-dimension"], cwd=root, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 2 and "another process is estimating" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
        # reading the cache needs no lock
        kinds = sd.study_tn_dimension(folder, estimate=False)["kinds"]
        assert {k: (v["estimated"], v["champions"]) for k, v in kinds.items()} == {
            "bottleneck": (0, 1), "full": (0, 1)}  # none estimated, each kind listed
    finally:
        holder.release()
    sd._StudyLock(folder).release()  # free again once its holder lets go


def test_studies_command_refuses_an_unknown_kind(root, tmp_path):
    folder = _study(tmp_path / "s", seeds=(1,))
    (folder / "summary.json").write_text("{}")
    res = subprocess.run([sys.executable, "-m", "app.cli", "studies", str(folder)], cwd=root,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "is not a study summary" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr
    res = subprocess.run([sys.executable, "-m", "app.cli", "studies", str(folder),
                          "--tn-dimension", "--kinds", "bottleneck,recurrent"], cwd=root,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "unknown network kind 'recurrent'" in res.stderr
    res = subprocess.run([sys.executable, "-m", "app.cli", "studies", str(folder), "--cached"],
                         cwd=root, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "--cached goes with --tn-dimension" in res.stderr
    res = subprocess.run([sys.executable, "-m", "app.cli", "studies", str(folder), "--kinds",
                          "bottleneck"], cwd=root, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "--kinds goes with --tn-dimension" in res.stderr


def test_studies_that_share_a_condition_label_keep_a_column_each():
    """The default study and the screen's default reading are both "default": keyed by label
    alone, the second's claims and dimensions would replace the first's."""
    from pathlib import Path

    from app.commands.studies import _names

    studies = [(Path("genomes/replication/default"), {"condition_label": "default"}),
               (Path("genomes/screen/default"), {"condition_label": "default"}),
               (Path("genomes/replication/slip=0.1"), {"condition_label": "slip=0.1"})]
    names = _names(studies)
    assert len(set(names)) == 3 and names[2] == "slip=0.1"
    assert names[0] == "default (genomes/replication/default)"


def test_fine_scales_tell_dense_smooth_stripes_from_a_fractal_boundary():
    """Two champions' cached estimates made on maps of known boundary (the stripes and the
    Weierstrass boundary of test_tn_dimension): the stripes are counted as a bend and not as
    rough at fine scales, the fractal as rough and without a bend."""
    from engine.tn_dimension import uncertainty_exponent
    from test_tn_dimension import N_TERMS, WEIERSTRASS_WINDOW, stripes, weierstrass

    smooth = uncertainty_exponent(stripes, (0.0, 1.0, 0.0, 1.0), max_points=1_000_000, seed=3)
    rough = uncertainty_exponent(weierstrass(0.5, 3, N_TERMS), WEIERSTRASS_WINDOW,
                                 max_points=3_000_000, seed=1)
    rows = {"bottleneck": {"bottleneck-01": {k: smooth.to_dict()[k] for k in sd.KEPT
                                             if k in smooth.to_dict()}},
            "full": {"full-01": {k: rough.to_dict()[k] for k in sd.KEPT
                                 if k in rough.to_dict()}}}
    wanted = {k: dict.fromkeys(v, "key") for k, v in rows.items()}
    kinds = sd._distributions(rows, wanted)
    b, f = kinds["bottleneck"], kinds["full"]
    assert b["boundary_dimension"]["median"] > 1.3  # the whole range reads the stripes rough
    assert abs(b["boundary_dimension_fine"]["median"] - 1.0) < 0.05
    assert b["bends"] == 1 and b["rough_at_fine_scales"] == 0
    assert f["bends"] == 0 and f["rough_at_fine_scales"] == 1
    assert abs(f["boundary_dimension_fine"]["median"] - 1.369) < 0.1
    # the fine-scale numbers come from the cached levels: the same as the estimate's own
    assert sd.fine_scale(rows["full"]["full-01"])["alpha_fine"] == rough.alpha_fine
    table = sd.dimension_markdown({"default": {"kinds": kinds, "pairs": {}}})
    assert "| default | bottleneck | 1/1 | 1." in table and "| 0/1 | 1 |" in table
    assert "| 1/1 | 0 |" in table


def test_the_study_figure_draws_every_estimated_champion(root, tmp_path):
    """The shipped default study's cached estimates, read without running a trial: the figure
    draws each champion's dimension with twice its error, the median bar is the table's, and a
    champion whose bits changed since its estimate is left out."""
    import shutil

    from app.experiment_figures import study_html, tn_dimension_per_champion

    shipped = root / "genomes" / "replication" / "default"
    cache = json.loads((shipped / sd.DIMENSION_FILE).read_text())
    dims = sd.estimated_champions(shipped)
    assert {k: len(v["estimates"]) for k, v in dims.items() if v["estimates"]} == \
        {k: v["estimated"] for k, v in cache["kinds"].items()}
    fig = tn_dimension_per_champion(dims)
    for col, value, table in ((1, "boundary_dimension", "boundary_dimension"),
                              (2, "boundary_dimension_fine", "boundary_dimension_fine")):
        axis = "x" if col == 1 else "x2"
        for kind in ("bottleneck", "full"):
            est = dims[kind]["estimates"]
            points = next(t for t in fig.data if t.xaxis == axis and t.legendgroup == kind)
            want = [est[n][value] for n in sorted(est)]
            assert list(points.y) == want
            assert list(points.error_y.array) == [
                2 * est[n]["alpha_se" if col == 1 else "alpha_fine_se"] for n in sorted(est)]
            if col == 1:
                assert want == [cache["per_genome"][kind][n]["boundary_dimension"]
                                for n in sorted(est)]
            bar = [t for t in fig.data if t.xaxis == axis and t.legendgroup == "median"]
            med = bar[("bottleneck", "full").index(kind)].y
            assert med[0] == med[1] == pytest.approx(cache["kinds"][kind][table]["median"])
    # a study whose champion changed: that one is not drawn; a study without a cache: none
    study = tmp_path / "default"
    for d in ("bottleneck-01", "bottleneck-02", "full-01"):
        shutil.copytree(shipped / d, study / d)
    assert sd.estimated_champions(study)["bottleneck"] == {"champions": 2, "estimates": {}}
    shutil.copy(shipped / sd.DIMENSION_FILE, study / sd.DIMENSION_FILE)
    other = random_population("bottleneck", 1, np.random.default_rng(5))[0]
    save_genome(Genome("bottleneck", other, Conditions()),
                study / "bottleneck-02" / "champion.json")
    dims = sd.estimated_champions(study)
    assert sorted(dims["bottleneck"]["estimates"]) == ["bottleneck-01"]
    assert dims["bottleneck"]["champions"] == 2 and list(dims["full"]["estimates"]) == ["full-01"]
    summary = json.loads((shipped / "summary.json").read_text())
    runs = json.loads((shipped / "runs.json").read_text())
    assert "TN-map boundary dimension per champion" in study_html(summary, runs, dims)
    # each panel's labels count the champions it draws: on the 16-goal maze one full champion
    # has no fit and three bottleneck ones no fine-scale fit, all 20 of each estimated
    d4 = sd.estimated_champions(root / "genomes" / "replication" / "depth=4")
    cache = json.loads((root / "genomes" / "replication" / "depth=4" /
                        sd.DIMENSION_FILE).read_text())["kinds"]
    fig = tn_dimension_per_champion(d4)
    kinds = ["bottleneck", "full", "three-level"]
    for axis, key in ((fig.layout.xaxis, "boundary_dimension"),
                      (fig.layout.xaxis2, "boundary_dimension_fine")):
        want = [[f"{cache[k][key]['n']} fitted",
                 f"{cache[k]['estimated']} of {cache[k]['champions']} estimated"] for k in kinds]
        assert [tick.split("<br>")[1:] for tick in axis.ticktext] == want
    assert fig.layout.xaxis.ticktext[1].endswith("19 fitted<br>20 of 20 estimated")
    assert fig.layout.xaxis2.ticktext[0].endswith("17 fitted<br>20 of 20 estimated")
    assert "TN-map boundary dimension per champion" not in study_html(summary, runs)


def test_an_unfinished_kind_gets_its_counts_and_no_test(root):
    """Until every champion of a kind is estimated its row is interim: the counts and
    distributions so far, no Wilcoxon p, and its pairs no test at all (the studies are
    pre-registered). A kind none of whose champions is estimated keeps a row, so the table
    shows the whole study. Built from the shipped default study's cached estimates."""
    cache = json.loads((root / "genomes" / "replication" / "default" /
                        sd.DIMENSION_FILE).read_text())
    est = [r for k in ("bottleneck", "full") for _, r in sorted(cache["per_genome"][k].items())]
    names = {"bottleneck": 4, "full": 4, "three-level": 3, "bottleneck15": 3, "masked": 2}
    wanted = {k: dict.fromkeys((f"{k}-{s:02d}" for s in range(1, n + 1)), "key")
              for k, n in names.items()}
    cur = {k: {} for k in wanted}
    for k, n in (("bottleneck", 4), ("full", 3), ("three-level", 3), ("bottleneck15", 2)):
        cur[k] = {f"{k}-{s:02d}": est.pop() for s in range(1, n + 1)}

    def table():
        r = {"kinds": sd._distributions(cur, wanted), "pairs": sd._pairs(cur)}
        lines = sd.dimension_markdown({"default": r}).splitlines()
        return r, {ln.split(" | ")[1]: ln for ln in lines if ln.startswith("| default | ")}

    r, row = table()
    assert r["kinds"]["masked"]["estimated"] == 0 and r["kinds"]["masked"]["champions"] == 2
    assert r["kinds"]["full"]["fine_above_one_wilcoxon_p"] is not None  # the data keep it
    assert "(p " in row["bottleneck"] and "(interim)" not in row["bottleneck"]  # 4 of 4
    assert row["full"].startswith("| default | full | 3/4 |")
    assert "(interim)" in row["full"] and "(p " not in row["full"]
    assert row["masked"] == "| default | masked | 0/2 | - | - | - | - |"
    assert "interim (3 seeds): no test" in row["bottleneck-full"]
    assert "], p" not in row["bottleneck-full"]
    assert "interim (2 seeds)" in row["three-level-bottleneck15"]
    # the last champions in, the rows and their pairs are tested again; a pair whose name
    # has a hyphenated kind in it is matched by its kinds
    cur["full"]["full-04"] = est.pop()
    cur["bottleneck15"]["bottleneck15-03"] = est.pop()
    _, row = table()
    assert "(p " in row["full"] and "(interim)" not in row["full"]
    assert "interim" not in row["bottleneck-full"] and "(4 seeds)" in row["bottleneck-full"]
    assert "interim" not in row["three-level-bottleneck15"]
    assert "(3 seeds)" in row["three-level-bottleneck15"]
    assert "bottleneck-masked" not in row  # no pair without estimates
