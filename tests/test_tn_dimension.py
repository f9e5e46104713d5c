"""The uncertainty exponent (MODEL.md section 11) on maps whose boundary dimension is known, and
on the shipped champion's TN map."""

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from engine.tn_dimension import DimensionError, TnOutcome, tn_dimension, uncertainty_exponent

# --- maps with known boundaries --------------------------------------------------------------


def straight(points):
    """Above / below the line y = 0.3 x + 0.1: a smooth boundary, dimension 1."""
    return (points[:, 1] > 0.3 * points[:, 0] + 0.1).astype(np.int64)


def disc(points):
    """Inside / outside a circle: smooth but curved."""
    return (np.hypot(points[:, 0] - 0.1, points[:, 1] + 0.2) < 0.6).astype(np.int64)


WEIERSTRASS_WINDOW = (0.0, 2.0, -2.2, 2.2)  # one period in x; |W| <= 1 / (1 - a) = 2 for a 0.5


def weierstrass_terms(b: float, eps_min: float) -> int:
    """Highest n kept: b^N eps_min >= 1e3, so the dropped terms vary on scales 1000 times finer
    than the smallest eps and their sum, a^(N+1) / (1 - a), is about 1 % of the band
    eps_min^(2 - D) around the graph whose points are uncertain at eps_min."""
    return math.ceil(math.log(1e3 / eps_min) / math.log(b))


def weierstrass(a: float, b: int, n_terms: int):
    """F = 1 above the graph of W(x) = sum_{n=0..N} a^n cos(b^n pi x), 0 below.

    For odd integer b, cos(b theta) is the Chebyshev polynomial T_b of cos(theta); for b = 3,
    c_{n+1} = 4 c_n^3 - 3 c_n. A phase error grows 3x per step, as the rounding of b^n pi x does
    in the direct form, and the polynomial is 10x faster than cos of arguments up to 1e9
    (test_weierstrass_chebyshev_equals_direct_sum)."""
    assert b == 3

    def w(x):
        c = np.cos(np.pi * x)
        total, amp = c.copy(), 1.0
        for _ in range(n_terms):
            c = c * (4.0 * c * c - 3.0)
            amp *= a
            total += amp * c
        return total

    def outcome(points):
        return (points[:, 1] > w(points[:, 0])).astype(np.int64)

    outcome.w = w
    return outcome


def box_dimension(a: float, b: float) -> float:
    return 2.0 + math.log(a) / math.log(b)


EPS_MIN = 1e-6 * (WEIERSTRASS_WINDOW[1] - WEIERSTRASS_WINDOW[0])
N_TERMS = weierstrass_terms(3, EPS_MIN)  # 19: terms n = 0..19


def test_weierstrass_chebyshev_equals_direct_sum():
    x = np.random.default_rng(5).random(2000) * 2.0
    direct = sum(0.5 ** n * np.cos(3.0 ** n * np.pi * x) for n in range(N_TERMS + 1))
    assert np.max(np.abs(weierstrass(0.5, 3, N_TERMS).w(x) - direct)) < 1e-7


def test_straight_boundary_gives_alpha_one():
    r = uncertainty_exponent(straight, (-1, 1, -1, 1), max_points=1_000_000, seed=0)
    assert r.n_fitted >= 4
    assert abs(r.alpha - 1.0) < 0.05
    assert abs(r.boundary_dimension - 1.0) < 0.05
    assert r.alpha_se < 0.05


def test_curved_smooth_boundary_gives_alpha_one():
    r = uncertainty_exponent(disc, (-1, 1, -1, 1), max_points=1_000_000, seed=3)
    assert r.n_fitted >= 4
    assert abs(r.alpha - 1.0) < 0.05


@pytest.mark.parametrize("a", [0.5, 0.7])
def test_weierstrass_boundary_gives_its_box_dimension(a):
    d = box_dimension(a, 3)  # 1.369 for a = 0.5, 1.675 for a = 0.7
    r = uncertainty_exponent(weierstrass(a, 3, N_TERMS), WEIERSTRASS_WINDOW,
                             max_points=3_000_000, seed=1)
    assert r.n_fitted == 6  # every level reaches 100 uncertain points under the cap
    assert abs(r.alpha - (2.0 - d)) < 0.1
    assert abs(r.boundary_dimension - d) < 0.1
    # self-similar: the fine scales give the same answer, and so does every local slope
    assert r.n_fitted_fine == 3
    assert abs(r.alpha_fine - (2.0 - d)) < 0.1 and abs(r.boundary_dimension_fine - d) < 0.1
    assert all(abs(v - (2.0 - d)) < 0.15 for v in r.local_slopes)


def test_weierstrass_boundary_is_not_reported_smooth():
    # the case that must fail: a fractal boundary must not come out as alpha ~ 1
    r = uncertainty_exponent(weierstrass(0.5, 3, N_TERMS), WEIERSTRASS_WINDOW,
                             max_points=3_000_000, seed=2)
    assert r.alpha < 0.8 and r.boundary_dimension > 1.2


def stripes(points, width=1e-3):
    """Stripes of TN space 1e-3 of the window wide: every boundary is a straight line
    (dimension 1), but at the large eps nearly every point is within eps of one."""
    return (np.floor(points[:, 0] / width) % 2).astype(np.int64)


def test_dense_smooth_stripes_are_smooth_at_the_fine_scales():
    r = uncertainty_exponent(stripes, (0.0, 1.0, 0.0, 1.0), max_points=1_000_000, seed=3)
    assert r.n_fitted == 6 and r.fraction_uncertain[0] > 0.6  # saturated at eps = 0.1
    # the fit over the whole range reads the bend as roughness: a dimension near 1.4 ...
    assert r.boundary_dimension > 1.3
    # ... while the fine scales, and the local slopes below the stripes' width, read 1
    assert r.n_fitted_fine == 3 and abs(r.alpha_fine - 1.0) < 0.05
    assert abs(r.boundary_dimension_fine - 1.0) < 0.05
    assert r.local_slopes[0] < 0.2 and all(abs(v - 1.0) < 0.1 for v in r.local_slopes[3:])
    d = r.to_dict()
    assert {"alpha_fine", "alpha_fine_se", "boundary_dimension_fine", "n_fitted_fine",
            "local_slopes", "local_slopes_se"} <= set(d)


@pytest.mark.slow
def test_smooth_maps_matched_to_the_champions_read_smooth_at_the_studies_settings():
    """At the studies' settings (200,000 points per level, seed 0), smooth stripes as dense
    as each champion's map at eps = 1e-4 (the same fraction of uncertain points there) give a
    fine-scale dimension near 1 and no excess the studies' one-sided test detects: the
    champions' 1.04 is theirs, not a saturation of the estimator's finest levels. Quoted in
    the README."""
    from pathlib import Path

    from engine.rank_tests import signed_rank_p
    from engine.tn_dimension import DEFAULT_MAX_POINTS, DEFAULT_SEED

    root = Path(__file__).resolve().parents[1]
    assert (DEFAULT_MAX_POINTS, DEFAULT_SEED) == (200_000, 0)
    medians, ps = [], []
    for study in ("default", "depth=4"):
        cache = json.loads((root / "genomes" / "replication" / study / "tn_dimension.json")
                           .read_text())
        assert cache["settings"]["max_points"] == DEFAULT_MAX_POINTS
        for kind in ("bottleneck", "full"):
            dims = []
            for v in cache["per_genome"][kind].values():
                f4 = v["fraction_uncertain"][3] if len(v["fraction_uncertain"]) > 3 else 0.0
                if f4 <= 0:
                    continue
                # vertical stripes of width w: f(eps) = 4 eps / (pi w) for eps << w
                w = 4 * 1e-4 / (math.pi * f4)
                r = uncertainty_exponent(lambda p, w=w: (np.floor(p[:, 0] / w) % 2)
                                         .astype(np.int64), (0.0, 1.0, 0.0, 1.0),
                                         max_points=DEFAULT_MAX_POINTS, seed=DEFAULT_SEED)
                if np.isfinite(r.boundary_dimension_fine):
                    dims.append(r.boundary_dimension_fine)
            assert len(dims) >= 15
            medians.append(float(np.median(dims)))
            ps.append(signed_rank_p(np.array(dims) - 1.0, alternative="greater"))
    assert all(abs(m - 1.0) < 0.02 for m in medians) and min(ps) > 0.05
    readme = " ".join((root / "README.md").read_text().split())
    assert (f"give a median fine-scale dimension of {min(medians):.3f} to {max(medians):.3f} "
            f"for the bottleneck and full champions of either maze (one-sided p "
            f"{min(ps):.2f} to {max(ps):.2f};") in readme


def test_scale_fits_need_two_fine_levels_and_read_cached_levels():
    from engine.tn_dimension import scale_fits

    r = uncertainty_exponent(straight, (-1, 1, -1, 1), max_points=20_000, seed=3)
    assert r.n_fitted_fine < 2 and math.isnan(r.alpha_fine)  # a smooth boundary, a small cap
    # the same numbers from the levels alone (what a cache keeps)
    again = scale_fits(r.eps_relative, r.n_points, r.n_uncertain, r.fitted)
    assert again["n_fitted_fine"] == r.n_fitted_fine
    assert np.allclose(again["local_slopes"], r.local_slopes, equal_nan=True)


def test_no_boundary_no_fit():
    r = uncertainty_exponent(lambda p: np.zeros(p.shape[0], np.int64), (0, 1, 0, 1),
                             max_points=500)
    assert not r.has_fit and math.isnan(r.alpha) and r.n_fitted == 0
    assert r.n_points == [500] * 6 and r.n_uncertain == [0] * 6
    d = r.to_dict()
    assert d["alpha"] is None and d["boundary_dimension"] is None
    json.dumps(d)  # nan never reaches the JSON


def test_levels_eps_and_error_bars():
    r = uncertainty_exponent(straight, (-2, 2, -1, 1), max_points=20_000, seed=4)
    assert len(r.eps) == 6
    assert np.allclose(r.eps_relative, np.geomspace(1e-1, 1e-6, 6))
    assert np.allclose(r.eps, 4.0 * np.array(r.eps_relative))  # relative to the width x1 - x0
    for n, u, f, se, lse, fit in zip(r.n_points, r.n_uncertain, r.fraction_uncertain,
                                     r.fraction_se, r.log10_fraction_se, r.fitted):
        assert n <= 20_000 and (u >= 100 or n == 20_000)  # target reached or the cap
        assert f == u / n
        assert se == pytest.approx(math.sqrt(f * (1 - f) / n))
        if u:
            assert lse == pytest.approx(se / (f * math.log(10)))
        assert fit == (u >= 30)
    fitted = np.array(r.fitted)
    x = np.log10(np.array(r.eps)[fitted])
    y = np.log10(np.array(r.fraction_uncertain)[fitted])
    slope, intercept = np.polyfit(x, y, 1)
    assert r.alpha == pytest.approx(slope) and r.intercept == pytest.approx(intercept)
    resid = y - (intercept + slope * x)
    se = math.sqrt(np.sum(resid ** 2) / (len(x) - 2) / np.sum((x - x.mean()) ** 2))
    assert r.alpha_se == pytest.approx(se)


def test_base_outcomes_are_reused_and_levels_batched():
    calls = []

    def counted(points):
        calls.append(points.shape[0])
        return straight(points)

    steps = []
    r = uncertainty_exponent(counted, (-1, 1, -1, 1), max_points=50_000, seed=0,
                             progress=lambda *a: steps.append(a))
    n, u = np.array(r.n_points), np.array(r.n_uncertain)
    # F(x) once per point shared by all levels (max n), F(x + eps e) for every point of a level,
    # F(x - eps e) only where F(x + eps e) = F(x): at most n - u, at least n - u_plus >= n - u
    assert sum(calls) == r.evaluations
    assert n.max() + 2 * n.sum() - u.sum() <= r.evaluations <= n.max() + 2 * n.sum()
    # one call for F(x) and F(x + eps e) together, one for F(x - eps e), per growth step
    assert len(calls) == r.calls <= 2 * len(steps)
    assert [s[0] for s in steps] == sorted(s[0] for s in steps)  # levels in order


def test_same_seed_same_result_other_seed_other_points():
    w = weierstrass(0.5, 3, N_TERMS)
    a = uncertainty_exponent(w, WEIERSTRASS_WINDOW, max_points=20_000, seed=7)
    b = uncertainty_exponent(w, WEIERSTRASS_WINDOW, max_points=20_000, seed=7)
    c = uncertainty_exponent(w, WEIERSTRASS_WINDOW, max_points=20_000, seed=8)
    assert a.to_dict() == b.to_dict()
    assert a.n_uncertain != c.n_uncertain or a.n_points != c.n_points


def test_the_points_do_not_depend_on_numpys_vector_functions(monkeypatch):
    """Numpy picks its float64 sin, cos, log10 and power by the CPU (its own AVX-512 code
    differs from libm in the last bit of some values): the points an estimate asks for are
    computed without them, so a seed gives the same trials on any machine. Nudging numpy's
    versions by one ulp here must not move a single point."""
    def asked(**kw):
        seen = []

        def f(p):
            seen.append(np.array(p, copy=True))
            return straight(p)
        uncertainty_exponent(f, (-2, 2, -1, 1), max_points=5_000, seed=4, **kw)
        return np.concatenate(seen)

    plain = asked()
    for name in ("sin", "cos", "log10", "power", "geomspace", "logspace"):
        real = getattr(np, name)
        monkeypatch.setattr(np, name, lambda *a, _r=real, **k: np.nextafter(_r(*a, **k), np.inf))
    nudged = asked()
    assert plain.shape == nudged.shape and np.array_equal(plain, nudged)
    monkeypatch.undo()
    assert np.array_equal(asked(), plain)


def test_cap_keeps_the_same_points():
    # a level uses a prefix of one stream of points: a smaller cap sees the same first points
    seen = {}

    def record(key):
        def f(points):
            seen.setdefault(key, []).append(points.copy())
            return straight(points)
        return f

    uncertainty_exponent(record("big"), (-1, 1, -1, 1), max_points=5000, seed=2, n_levels=2)
    uncertainty_exponent(record("small"), (-1, 1, -1, 1), max_points=700, seed=2, n_levels=2)
    first_big, first_small = seen["big"][0], seen["small"][0]
    # each first call holds the points themselves, then x + eps e, as many of each
    k = first_small.shape[0] // 2
    assert np.array_equal(first_big[:k], first_small[:k])


@pytest.mark.parametrize("kwargs, match", [
    (dict(window=(1, 0, 0, 1)), "empty window"),
    (dict(max_points=0), "max_points"),
    (dict(seed=-1), "seed"),
    (dict(n_levels=1), "n_levels"),
    (dict(eps_range=(1e-6, 1e-1)), "eps_range"),
])
def test_bad_arguments_are_named(kwargs, match):
    kwargs = {"window": (0, 1, 0, 1), **kwargs}
    with pytest.raises(ValueError, match=match):
        uncertainty_exponent(straight, **kwargs)


def test_outcome_function_of_wrong_shape_is_refused():
    with pytest.raises(DimensionError, match="must return"):
        uncertainty_exponent(lambda p: np.zeros(3, np.int64), (0, 1, 0, 1), max_points=10)


# --- the TN map -----------------------------------------------------------------------------


def test_tn_outcome_agrees_with_the_engines_tn_map(champion):
    from engine.analysis import tn_map

    m = tn_map(champion.params, 7, conditions=champion.conditions)
    xx, yy = np.meshgrid(m.x, m.y)
    f = TnOutcome(champion.params, champion.conditions)
    out = f(np.column_stack([xx.ravel(), yy.ravel()])).reshape(7, 7)
    assert np.array_equal(out, m.outcome)
    assert len(np.unique(out)) >= 3  # several goals: the comparison covers boundaries
    assert f.trials == 49 and f.steps == int(m.steps.sum())


def test_tn_outcome_same_on_one_and_two_threads(champion):
    pts = np.random.default_rng(11).uniform(-10, 10, (64, 2))
    one = TnOutcome(champion.params, champion.conditions, threads=1)(pts)
    two = TnOutcome(champion.params, champion.conditions, threads=2)(pts)
    assert np.array_equal(one, two)


def test_tn_dimension_of_the_champion_small_cap(champion):
    d = tn_dimension(champion.params, champion.conditions, max_points=60, seed=3)
    ex = d.exponent
    assert ex.n_points == [60] * 6  # 100 uncertain points are out of reach at this cap
    assert ex.n_uncertain[0] > ex.n_uncertain[-1]  # fewer uncertain points at smaller eps
    assert d.trials == ex.evaluations and d.steps > d.trials
    again = tn_dimension(champion.params, champion.conditions, max_points=60, seed=3, threads=1)
    assert again.exponent.to_dict() == ex.to_dict()  # same points, 1 thread or all


# --- a stopped estimate resumes from its journal ----------------------------------------------


class _Stop(Exception):
    pass


def _stopped_after(levels_done: int):
    """A level progress that stops the estimate once ``levels_done`` levels have grown."""
    def progress(level, n_levels, n, u):
        if level >= levels_done:
            raise _Stop
    return progress


def _counting_trials(monkeypatch):
    import engine.tn_dimension as tnd

    ran = []
    real = tnd.run_trials

    def counted(*a, **kw):
        ran.append(a[4].shape[0])  # the chunk's initial states: its trials
        return real(*a, **kw)

    monkeypatch.setattr(tnd, "run_trials", counted)
    monkeypatch.setattr(tnd, "TN_CHUNK_TRIALS", 64)  # several chunks per call
    return ran


def test_a_stopped_estimate_resumes_from_its_journal_with_the_same_result(
        champion, tmp_path, monkeypatch):
    from engine.tn_dimension import OutcomeJournal

    ran = _counting_trials(monkeypatch)
    kw = dict(max_points=60, seed=3, threads=1)
    whole = tn_dimension(champion.params, champion.conditions, **kw)
    ran.clear()
    path = tmp_path / "partial" / "b.json"
    with pytest.raises(_Stop):  # stopped in its fourth level: the journal keeps what ran
        tn_dimension(champion.params, champion.conditions, progress=_stopped_after(3),
                     journal=OutcomeJournal(path, "k", save_every_s=1e9), **kw)
    before = sum(ran)
    assert path.exists() and 0 < before < whole.trials
    ran.clear()
    j = OutcomeJournal(path, "k")
    assert j.note is None and j.trials == before
    again = tn_dimension(champion.params, champion.conditions, journal=j, **kw)
    assert again.exponent.to_dict() == whole.exponent.to_dict()
    assert (again.trials, again.steps) == (whole.trials, whole.steps)  # as if in one session
    assert sum(ran) == whole.trials - before and j.replayed > 0  # only what had not run
    # CPU time counts every session's trials too: the journal's chunks and this session's
    kept_cpu = sum(c["cpu"] for c in j.chunks[:j.replayed])
    assert whole.cpu_seconds > 0 and kept_cpu > 0
    assert again.cpu_seconds == pytest.approx(sum(c["cpu"] for c in j.chunks))
    j.discard()
    assert not path.exists() and not path.parent.exists()


def test_a_journal_kept_before_cpu_time_was_kept_resumes_without_a_cpu_figure(
        champion, tmp_path):
    """A journal written by an earlier version has no CPU seconds per chunk: it still resumes
    to the same result, and the estimate says its CPU time is unknown (None), not a part."""
    import json

    from engine.tn_dimension import OutcomeJournal

    kw = dict(max_points=60, seed=3, threads=1)
    path = tmp_path / "b.json"
    with pytest.raises(_Stop):
        tn_dimension(champion.params, champion.conditions, progress=_stopped_after(3),
                     journal=OutcomeJournal(path, "k", save_every_s=1e9), **kw)
    d = json.loads(path.read_text())
    for c in d["chunks"]:
        del c["cpu"]
    path.write_text(json.dumps(d))
    j = OutcomeJournal(path, "k")
    assert j.note is None and j.trials > 0
    again = tn_dimension(champion.params, champion.conditions, journal=j, **kw)
    whole = tn_dimension(champion.params, champion.conditions, **kw)
    assert again.exponent.to_dict() == whole.exponent.to_dict()
    assert again.cpu_seconds is None and again.to_dict()["cpu_seconds"] is None


def test_a_journal_of_other_points_or_another_key_or_torn_is_not_trusted(
        champion, tmp_path, monkeypatch):
    from engine.tn_dimension import OutcomeJournal

    ran = _counting_trials(monkeypatch)
    kw = dict(max_points=60, threads=1)
    whole = tn_dimension(champion.params, champion.conditions, seed=3, **kw)
    path = tmp_path / "j.json"
    # a journal of another seed under the same key: its chunks' points do not match
    tn_dimension(champion.params, champion.conditions, seed=4,
                 journal=OutcomeJournal(path, "k"), **kw)
    ran.clear()
    j = OutcomeJournal(path, "k")
    got = tn_dimension(champion.params, champion.conditions, seed=3, journal=j, **kw)
    assert got.exponent.to_dict() == whole.exponent.to_dict()
    assert sum(ran) == whole.trials and j.replayed == 0  # every trial run again
    # another key, or a torn or tampered file: discarded with a note, the estimate starts over
    assert OutcomeJournal(path, "other").trials == 0
    assert "another genome" in OutcomeJournal(path, "other").note
    text = path.read_text()
    d = json.loads(text)
    d["chunks"][0]["n"] += 1
    path.write_text(json.dumps(d))
    tampered = OutcomeJournal(path, "k")
    assert tampered.trials == 0 and "do not add up" in tampered.note
    path.write_text(text[: len(text) // 2])
    torn = OutcomeJournal(path, "k")
    assert torn.trials == 0 and "discarded" in torn.note
    ran.clear()
    got = tn_dimension(champion.params, champion.conditions, seed=3, journal=torn, **kw)
    assert got.exponent.to_dict() == whole.exponent.to_dict() and sum(ran) == whole.trials


def test_engine_module_loads_no_web_stack(root):
    code = ("import sys, json, engine.tn_dimension;"
            "print(json.dumps([m for m in ('fastapi', 'viser', 'plotly', 'tqdm', 'uvicorn') "
            "if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


# --- the command ----------------------------------------------------------------------------


def test_cli_json(root, capsys, monkeypatch):
    from app.cli import main

    monkeypatch.chdir(root)
    code = main(["tn-dimension", "genomes/bottleneck-best.json", "--json", "--quiet",
                 "--max-points", "40", "--window", "-10", "0", "-10", "0", "--seed", "2"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("alpha", "boundary_dimension", "eps", "fraction_uncertain", "n_points",
                "n_uncertain", "fraction_se", "log10_fraction_se", "intercept", "alpha_se",
                "trials", "seconds", "alpha_fine", "boundary_dimension_fine", "local_slopes"):
        assert key in d
    assert d["window"] == [-10, 0, -10, 0] and d["seed"] == 2 and d["n_points"] == [40] * 6
    assert d["eps"][0] == pytest.approx(1.0) and len(d["eps"]) == 6
    assert d["fraction_uncertain"][0] == d["n_uncertain"][0] / 40


def test_cli_text_and_errors(root, capsys, monkeypatch):
    from app.cli import main

    monkeypatch.chdir(root)
    assert main(["tn-dimension", "genomes/full-best.json", "--quiet", "--max-points", "20",
                 "--window", "0", "1", "0", "1"]) == 0
    out = capsys.readouterr().out
    assert "full network" in out and "eps/width" in out and "points per level" in out
    assert len([ln for ln in out.splitlines() if re.match(r"\s+\d\.\d+e[-+]\d+\s", ln)]) == 6
    assert "fine scales (eps <= 0.0001 of the width)" in out
    for argv, msg in ((["--window", "1", "0", "0", "1"], "empty window"),
                      (["--levels", "5"], "--levels must be at least 6"),
                      (["--max-points", "0"], "--max-points"),
                      (["--threads", "99"], "threads")):
        assert main(["tn-dimension", "genomes/full-best.json", "--quiet", *argv]) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1
    assert main(["tn-dimension", "no-such-genome.json"]) == 2
    assert "no-such-genome.json" in capsys.readouterr().err


def test_bench_reports_where_the_time_goes(champion):
    from app.bench.bench_tn import bench_tn_dimension

    r = bench_tn_dimension(champion, max_points=20, map_grid=5, threads=1)
    dim, m = r["tn_dimension"], r["tn_map"]
    assert dim["trials"] >= 20 and dim["steps"] > dim["trials"] and dim["levels"] == 6
    assert dim["met"] is None  # the 5-minute target is for the default cap only
    assert m["trials"] == 25 and m["mean_steps"] == m["steps"] / 25 and m["met"] is None
    assert m["kernel_sample_cells"] == 25 and m["kernel_steps_per_s"] > 0
    assert len(r["machine"]["load_avg_start"]) == 3
    json.dumps(r)
