"""The TN map's boundary dimension from its uncertainty exponent (MODEL.md section 11).

For an outcome function F over a window of the plane, a point x is *uncertain at eps* if
F(x) != F(x + eps e) or F(x) != F(x - eps e), e a random unit vector per point. Near a boundary
of box dimension D the uncertain fraction scales as f(eps) ~ eps^alpha with alpha = 2 - D
(McDonald, Grebogi, Ott & Yorke 1985, "Fractal basin boundaries"): alpha = 1 for a smooth
boundary, smaller for a fractal one.

``uncertainty_exponent`` estimates alpha for any vectorised ``outcome(points (K, 2)) -> (K,)``:

- eps runs over ``n_levels`` values (default 6) geometric from 1e-1 to 1e-6 of the window's
  width ``x1 - x0`` (a TN map's window is square; for another window the width sets the scale);
- the points are one stream, uniform in the window, each with its own direction e; block b of
  ``BLOCK_POINTS`` points is drawn by ``numpy.random.default_rng([seed, b])``, so every level
  uses a prefix of the same stream and the result depends on the seed alone;
- F(x) of a point is computed once and reused by every level; F(x - eps e) only where
  F(x + eps e) == F(x); each growth step of a level is one call of ``outcome`` for the new
  points' F(x) together with all their F(x + eps e), and one for the F(x - eps e) still needed;
- a level grows in batches until it holds ``target_uncertain`` (default 100) uncertain points
  or ``max_points`` points (the stated cap), whichever comes first (stopping at a count biases
  f by about 1 / target, 1 %, far below its standard error);
- alpha is the least-squares slope of log10 f against log10 eps over the levels with at least
  ``min_fit_uncertain`` (default 30) uncertain points, with the standard error of the slope from
  the fit's residuals (from the levels' counting errors where only two levels qualify); the
  boundary dimension is 2 - alpha. With fewer than two such levels there is no fit: alpha is
  nan (a window inside one region, or a cap too small for the boundary's length).

Beside the fit over the whole range (MODEL.md section 11's alpha), every estimate gives the
*fine-scale* alpha, the same least squares over the fitted levels with eps <= ``FINE_EPS`` of the
width (``alpha_fine``, ``boundary_dimension_fine``), and the *local slope* between each pair of
neighbouring levels with its counting error (``local_slopes``). The exponent is defined in the
limit eps -> 0: where the slope is the same at every scale the boundary is self-similar and the
two estimates agree; where the map has structure only down to some scale (stripes of TN space
narrower than the large eps, smooth below), f saturates near 1 at the large eps, the local slopes
climb towards 1 at the small ones, and only the fine-scale estimate reads the boundary's own
dimension. ``scale_fits`` computes both from the levels alone, so a cached estimate can be read
again without a trial.

``tn_dimension`` applies it to a genome: ``TnOutcome`` is F of MODEL.md section 11, the outcome of
a noise-free trial from home with the TN initial states set to the point (goal 1..G,
``TN_TIMEOUT`` 0, ``TN_COLLISION`` -1: the engine's codes), run in parallel by
``engine.trial.run_trials`` exactly as ``engine.analysis.tn_map`` runs its cells, so the two
agree cell for cell, and on any thread count.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import time
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .analysis import DEFAULT_WINDOW, AnalysisError, check_window
from .conditions import Conditions
from .constants import MAX_STEPS
from .kernels import OUT_COLLISION, OUT_TIMEOUT
from .network import NetworkParams
from .trial import run_trials

__all__ = [
    "DimensionError", "UncertaintyExponent", "uncertainty_exponent", "TnOutcome", "TnDimension",
    "tn_dimension", "TN_TIMEOUT", "TN_COLLISION", "DEFAULT_LEVELS", "EPS_RANGE",
    "DEFAULT_MAX_POINTS", "DEFAULT_SEED", "TARGET_UNCERTAIN", "MIN_FIT_UNCERTAIN", "FINE_EPS",
    "scale_fits", "OutcomeJournal",
]

TN_TIMEOUT = OUT_TIMEOUT  # 0: the step limit ran out
TN_COLLISION = OUT_COLLISION  # -1: the robot touched a wall

DEFAULT_LEVELS = 6  # MODEL.md section 11: at least 6 values of eps
EPS_RANGE = (1e-1, 1e-6)  # largest and smallest eps, as fractions of the window's width
TARGET_UNCERTAIN = 100  # a level stops growing at this many uncertain points ...
#: ... or at this many points. For a TN map a level costs up to 2 trials per point, so even
#: with every level at the cap an estimate runs 13 x 200,000 = 2.6 M trials, about 1.8 G steps
#: at the shipped champions' 570-780 steps per trial: under 5 minutes at the 6.5-7 M steps/s
#: that ``ctrnn-lab bench`` measured on 2 quiet cores (on a loaded day 2-2.4 M, and then up to
#: 15 minutes). The larger eps reach 100 uncertain points long before the cap, so a real
#: estimate runs far fewer (``app.bench.bench_tn`` times one).
DEFAULT_MAX_POINTS = 200_000
MIN_FIT_UNCERTAIN = 30  # levels with fewer uncertain points are left out of the fit
#: The fine scales: the fitted levels with eps at most this fraction of the window's width (the
#: smaller half of the default range, 1e-4 ... 1e-6). The exponent is a limit as eps -> 0, and
#: f(eps) <= 1 bends the line at the large eps, where most points are uncertain: a fit over the
#: whole range then reads a boundary that is smooth at fine scales as rough (module docstring).
FINE_EPS = 1e-4
DEFAULT_SEED = 0
BLOCK_POINTS = 4096  # points per random block (block b from default_rng([seed, b]))
FIRST_BATCH = 1000  # points of the first growth step of the first level
TN_CHUNK_TRIALS = 8192  # trials per run_trials call: bounds the exit records to ~13 MB

Outcome = Callable[[np.ndarray], np.ndarray]
#: ``progress(level, n_levels, n_points, n_uncertain)`` after every growth step of a level
LevelProgress = Callable[[int, int, int, int], None]


class DimensionError(AnalysisError):
    """An uncertainty-exponent estimate asked for with arguments it cannot use."""


@dataclass(frozen=True)
class UncertaintyExponent:
    """One estimate of the uncertainty exponent: the fitted line, its points and error bars.

    Per level (lists, largest eps first): ``eps`` (absolute), ``eps_relative`` (fraction of the
    window's width), ``n_points``, ``n_uncertain``, ``fraction_uncertain`` f, ``fraction_se``
    (binomial, sqrt(f (1 - f) / n)), ``log10_fraction_se`` (the same error on log10 f,
    se / (f ln 10); nan where f = 0) and ``fitted`` (the level has >= ``min_fit_uncertain``
    uncertain points and is in the fit). The line: log10 f = ``intercept`` + ``alpha`` log10 eps.
    ``alpha_se`` is the slope's standard error from the residuals (with 3+ fitted levels; with
    2, ``alpha_se_counting``); ``alpha_se_counting`` is the error the levels' binomial error
    bars alone would give the slope. ``evaluations`` counts the points passed to ``outcome``.
    """

    alpha: float
    alpha_se: float
    alpha_se_counting: float
    boundary_dimension: float
    intercept: float
    n_fitted: int
    eps: list[float]
    eps_relative: list[float]
    n_points: list[int]
    n_uncertain: list[int]
    fraction_uncertain: list[float]
    fraction_se: list[float]
    log10_fraction_se: list[float]
    fitted: list[bool]
    window: tuple[float, float, float, float]
    seed: int
    max_points: int
    target_uncertain: int
    min_fit_uncertain: int
    evaluations: int
    calls: int
    alpha_fine: float = float("nan")
    alpha_fine_se: float = float("nan")
    boundary_dimension_fine: float = float("nan")
    n_fitted_fine: int = 0
    local_slopes: list[float] | None = None
    local_slopes_se: list[float] | None = None

    @property
    def has_fit(self) -> bool:
        """At least two levels were fitted, so alpha is a number."""
        return self.n_fitted >= 2

    def to_dict(self) -> dict:
        """JSON-ready: nan becomes None, tuples become lists."""
        return _jsonable(asdict(self))


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# --- the estimator -----------------------------------------------------------------------------

def _libm(fn, values: np.ndarray) -> np.ndarray:
    """``fn`` (a function of ``math``) of every value, as a float64 array.

    What decides an estimate's trials is computed with the C library's functions one value at
    a time, never numpy's vector ones: numpy picks its float64 sin, cos, log10 and power at run
    time by the CPU (on AVX-512 machines its own vector code, which differs from libm in the
    last bit of some values), so the same seed gave other points, and a partial estimate's
    journal no longer matched, on another machine. With libm's, the points are the same
    wherever the C library is (and equal numpy's on machines without AVX-512).
    """
    return np.fromiter((fn(float(v)) for v in values), dtype=np.float64, count=len(values))


def geometric_levels(big: float, small: float, n: int) -> np.ndarray:
    """``n`` values from ``big`` down to ``small``, evenly spaced in log: ``np.geomspace``'s
    arithmetic (log10 of the ends, a linspace, 10 to those powers, the ends kept exact) with
    libm's log10 and pow (``_libm``)."""
    y = np.linspace(math.log10(big), math.log10(small), n)
    out = _libm(lambda v: 10.0 ** v, y)
    if n > 0:
        out[0] = big
        if n > 1:
            out[-1] = small
    return out


class _PointStream:
    """The points x and directions e of one estimate, drawn block by block, with F(x) cached."""

    def __init__(self, window, seed: int):
        self.x0, self.x1, self.y0, self.y1 = window
        self.seed = seed
        self.points = np.empty((0, 2))
        self.dirs = np.empty((0, 2))
        self.base = np.empty(0, dtype=np.int64)  # F(x) of the first ``n_known`` points
        self.n_known = 0

    def ensure(self, n: int) -> None:
        """Draw blocks until at least ``n`` points exist."""
        blocks_p, blocks_d = [self.points], [self.dirs]
        have = self.points.shape[0]
        while have < n:
            rng = np.random.default_rng([self.seed, have // BLOCK_POINTS])
            u = rng.random((BLOCK_POINTS, 3))
            blocks_p.append(np.column_stack([self.x0 + (self.x1 - self.x0) * u[:, 0],
                                             self.y0 + (self.y1 - self.y0) * u[:, 1]]))
            phi = 2.0 * math.pi * u[:, 2]
            blocks_d.append(np.column_stack([_libm(math.cos, phi), _libm(math.sin, phi)]))
            have += BLOCK_POINTS
        if len(blocks_p) > 1:
            self.points = np.concatenate(blocks_p)
            self.dirs = np.concatenate(blocks_d)
            self.base = np.concatenate([self.base, np.zeros(have - self.base.size, np.int64)])


class _Counter:
    """``outcome`` with its calls and evaluated points counted and its answers checked."""

    def __init__(self, outcome: Outcome):
        self.outcome = outcome
        self.calls = 0
        self.evaluations = 0

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        out = np.asarray(self.outcome(pts))
        if out.shape != (pts.shape[0],) or not np.issubdtype(out.dtype, np.integer):
            raise DimensionError(f"the outcome function must return ({pts.shape[0]},) integers "
                                 f"for {pts.shape[0]} points, got {out.dtype} {out.shape}")
        self.calls += 1
        self.evaluations += pts.shape[0]
        return out.astype(np.int64, copy=False)


def _uncertain(stream: _PointStream, f: _Counter, lo: int, hi: int, eps: float) -> int:
    """How many of points lo..hi are uncertain at ``eps`` (two calls of ``outcome`` at most)."""
    x, e = stream.points[lo:hi], stream.dirs[lo:hi]
    plus_pts = x + eps * e
    new = max(lo, stream.n_known)
    if new < hi:  # the points' own F(x), in the same call as their F(x + eps e)
        out = f(np.concatenate([stream.points[new:hi], plus_pts]))
        stream.base[new:hi] = out[:hi - new]
        stream.n_known = hi
        plus = out[hi - new:]
    else:
        plus = f(plus_pts)
    base = stream.base[lo:hi]
    same = plus == base
    n_unc = int(np.count_nonzero(~same))
    if same.any():
        minus = f((x - eps * e)[same])
        n_unc += int(np.count_nonzero(minus != base[same]))
    return n_unc


def level_done(n: int, n_unc: int, target: int = TARGET_UNCERTAIN,
               cap: int = DEFAULT_MAX_POINTS) -> bool:
    """A level stops growing: it holds ``target`` uncertain points, or ``cap`` points."""
    return n_unc >= target or n >= cap


def _next_size(n: int, n_unc: int, target: int, cap: int) -> int:
    """Points a level should hold after its next growth step: enough for ``target`` at the rate
    seen so far (10 % over), at least 1.25x and at most 10x the current count, at most ``cap``."""
    want = math.ceil(1.1 * target * n / n_unc) if n_unc else 10 * n
    return min(cap, max(math.ceil(1.25 * n), min(want, 10 * n)))


def _check_int(name: str, v, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise DimensionError(f"{name} must be a whole number >= {lo}, got {v!r}")
    return int(v)


def uncertainty_exponent(outcome: Outcome, window=DEFAULT_WINDOW, *,
                         n_levels: int = DEFAULT_LEVELS, eps_range=EPS_RANGE,
                         target_uncertain: int = TARGET_UNCERTAIN,
                         min_fit_uncertain: int = MIN_FIT_UNCERTAIN,
                         max_points: int = DEFAULT_MAX_POINTS, seed: int = DEFAULT_SEED,
                         progress: LevelProgress | None = None) -> UncertaintyExponent:
    """The uncertainty exponent of ``outcome``'s boundaries in ``window`` (module docstring).

    Args:
        outcome: F, vectorised: a (K, 2) float64 array of points in, (K,) integer outcomes out.
        window: (x0, x1, y0, y1) where the points are drawn; eps is relative to x1 - x0.
        n_levels: number of eps values, geometric over ``eps_range`` (at least 2; MODEL.md
            section 11 asks for 6 or more).
        eps_range: (largest, smallest) eps as fractions of the window's width.
        target_uncertain: a level stops growing once it holds this many uncertain points.
        min_fit_uncertain: levels with fewer uncertain points are left out of the fit.
        max_points: the cap on points per level (the points are shared by all levels).
        seed: the seed of the points and directions (a non-negative integer).
        progress: called as ``progress(level, n_levels, n_points, n_uncertain)`` after every
            growth step (``level`` counts from 0).
    """
    x0, x1, y0, y1 = window = check_window(window)
    n_levels = _check_int("n_levels", n_levels, 2)
    target = _check_int("target_uncertain", target_uncertain, 1)
    min_fit = _check_int("min_fit_uncertain", min_fit_uncertain, 1)
    cap = _check_int("max_points", max_points, 1)
    seed = _check_int("seed", seed, 0)
    try:
        big, small = (float(v) for v in eps_range)
    except (TypeError, ValueError):
        raise DimensionError("eps_range is two numbers: the largest and smallest eps") from None
    if not 0.0 < small < big <= 1.0:
        raise DimensionError(f"eps_range must satisfy 0 < smallest < largest <= 1 (fractions of "
                             f"the window's width), got {eps_range!r}")
    rel = geometric_levels(big, small, n_levels)
    eps = rel * (x1 - x0)
    stream = _PointStream(window, seed)
    f = _Counter(outcome)
    n_pts, n_unc = [], []
    for level, e in enumerate(eps):
        if level == 0:
            size = min(cap, FIRST_BATCH)
        else:  # guess from the level before, assuming alpha = 0.5: undershoots a smooth boundary
            fr = max(n_unc[-1], 1) / n_pts[-1]  # (one more step) rather than overshoot a rough
            size = min(cap, max(FIRST_BATCH, math.ceil(
                target / (fr * math.sqrt(rel[level] / rel[level - 1])))))
        n, u = 0, 0
        while True:
            stream.ensure(size)
            u += _uncertain(stream, f, n, size, float(e))
            n = size
            if progress:
                progress(level, n_levels, n, u)
            if level_done(n, u, target, cap):
                break
            size = _next_size(n, u, target, cap)
        n_pts.append(n)
        n_unc.append(u)
    return _fit(eps, rel, n_pts, n_unc, window, seed, cap, target, min_fit, f)


def _line(x: np.ndarray, y: np.ndarray, y_se: np.ndarray) -> tuple[float, float, float, float]:
    """(slope, its error, its counting error, intercept) of the least squares of y on x: the
    error from the residuals with 3 or more points, else from the points' errors ``y_se``."""
    m = x.size
    if m < 2:
        return (float("nan"),) * 4
    dx = x - x.mean()
    sxx = float(np.sum(dx * dx))
    slope = float(np.sum(dx * (y - y.mean())) / sxx)
    intercept = float(y.mean() - slope * x.mean())
    se_count = float(math.sqrt(np.sum(dx * dx * y_se * y_se)) / sxx)
    se = se_count
    if m >= 3:
        resid = y - (intercept + slope * x)
        se = float(math.sqrt(np.sum(resid * resid) / (m - 2) / sxx))
    return slope, se, se_count, intercept


def _levels(n_pts, n_unc) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = np.asarray(n_pts, dtype=np.float64)
    u = np.asarray(n_unc, dtype=np.float64)
    frac = u / n
    se = np.sqrt(frac * (1.0 - frac) / n)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_se = np.where(u > 0, se / (frac * math.log(10.0)), np.nan)
    return frac, se, log_se


def scale_fits(eps_relative, n_points, n_uncertain, fitted) -> dict:
    """The fine-scale alpha and the local slopes of one estimate's levels (module docstring):
    ``alpha_fine``, ``alpha_fine_se`` (the larger of the residuals' and the counting error),
    ``boundary_dimension_fine``, ``n_fitted_fine`` (nan / 0 with fewer than two fitted levels
    at eps <= ``FINE_EPS``), and ``local_slopes`` / ``local_slopes_se`` between levels k and
    k + 1 (nan where either is not fitted)."""
    rel = np.asarray(eps_relative, dtype=np.float64)
    use = np.asarray(fitted, dtype=bool)
    frac, _, log_se = _levels(n_points, n_uncertain)
    with np.errstate(divide="ignore", invalid="ignore"):
        lx, ly = np.log10(rel), np.log10(frac)
    fine = use & (rel <= FINE_EPS * (1.0 + 1e-9))
    a, a_se, a_se_count, _ = _line(lx[fine], ly[fine], log_se[fine])
    # three levels leave the residuals one degree of freedom: never quote less than counting
    a_se = max(a_se, a_se_count)
    slopes, slopes_se = [], []
    for k in range(rel.size - 1):
        if use[k] and use[k + 1]:
            d = lx[k] - lx[k + 1]
            slopes.append(float((ly[k] - ly[k + 1]) / d))
            slopes_se.append(float(math.hypot(log_se[k], log_se[k + 1]) / abs(d)))
        else:
            slopes.append(float("nan"))
            slopes_se.append(float("nan"))
    return {"alpha_fine": a, "alpha_fine_se": a_se, "boundary_dimension_fine": 2.0 - a,
            "n_fitted_fine": int(fine.sum()), "local_slopes": slopes,
            "local_slopes_se": slopes_se}


def _fit(eps, rel, n_pts, n_unc, window, seed, cap, target, min_fit, f) -> UncertaintyExponent:
    frac, se, log_se = _levels(n_pts, n_unc)
    use = np.asarray(n_unc, dtype=np.float64) >= min_fit
    m = int(use.sum())
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha, se_res, se_count, intercept = _line(np.log10(eps[use]), np.log10(frac[use]),
                                                   log_se[use])
    alpha_se = se_res if m >= 3 else se_count
    return UncertaintyExponent(
        alpha=alpha, alpha_se=alpha_se, alpha_se_counting=se_count,
        boundary_dimension=2.0 - alpha, intercept=intercept, n_fitted=m,
        eps=eps.tolist(), eps_relative=rel.tolist(), n_points=[int(v) for v in n_pts],
        n_uncertain=[int(v) for v in n_unc], fraction_uncertain=frac.tolist(),
        fraction_se=se.tolist(), log10_fraction_se=log_se.tolist(),
        fitted=[bool(v) for v in use], window=tuple(window), seed=int(seed), max_points=cap,
        target_uncertain=target, min_fit_uncertain=min_fit, evaluations=f.evaluations,
        calls=f.calls, **scale_fits(rel, n_pts, n_unc, use))


# --- resuming an estimate inside a genome -----------------------------------------------------

JOURNAL_VERSION = 1


class OutcomeJournal:
    """The chunks of trials an estimate has run, kept on disk so that a stopped estimate
    resumes where it stopped instead of from its first trial.

    The estimator is deterministic: the same genome, settings and seed ask for the same
    points in the same order. So the journal keeps, chunk by chunk in the order they were
    run, each chunk's outcomes, its steps, seconds and CPU seconds (the process's, all threads;
    absent in journals written before they were kept), and a digest of its points; a resumed
    estimate is answered from the journal while its chunks' points match, and runs trials
    from the first chunk that does not (or is not there). Its result is the uninterrupted
    estimate's, bit for bit (a trial's outcome does not depend on the chunk it runs in).

    ``key`` names what the journal is of (the caller's genome-and-settings key): a journal of
    another key, another version, or one that does not parse is discarded, never trusted, and
    ``note`` says why. It is written (atomically) at most every ``save_every_s`` seconds of
    trials and by ``flush``; ``discard`` removes it once the estimate is kept elsewhere.
    """

    def __init__(self, path: str | Path, key: str, *, save_every_s: float = 15.0):
        self.path = Path(path)
        self.key = str(key)
        self.save_every_s = float(save_every_s)
        self.chunks: list[dict] = []  # {"n", "digest", "steps", "seconds", "cpu"}, in run order
        self.outcomes: list[np.ndarray] = []
        self.note: str | None = None
        self.replayed = 0  # chunks answered from the journal in this session
        self._dirty = False
        self._last_save = time.monotonic()
        self._load()

    @staticmethod
    def digest(points: np.ndarray) -> str:
        """A digest of a chunk's points (their exact float64 bits)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        return hashlib.blake2b(pts.tobytes(), digest_size=16).hexdigest()

    def _load(self) -> None:
        if not self.path.exists():
            return
        try:
            d = json.loads(self.path.read_text())
            if not isinstance(d, dict) or d.get("version") != JOURNAL_VERSION:
                raise ValueError("another journal version")
            if d.get("key") != self.key:
                raise ValueError("it is of another genome or other settings")
            chunks = d["chunks"]
            raw = np.frombuffer(zlib.decompress(base64.b64decode(d["outcomes"])),
                                dtype=np.int16)
            sizes = [int(c["n"]) for c in chunks]
            if any(n <= 0 for n in sizes) or sum(sizes) != raw.size:
                raise ValueError("its chunks and outcomes do not add up")
            outs, lo = [], 0
            for c, n in zip(chunks, sizes):
                outs.append(raw[lo:lo + n].astype(np.int64))
                lo += n
                if not isinstance(c["digest"], str):
                    raise ValueError("a chunk has no digest")
                int(c["steps"]), float(c["seconds"])
                if c.get("cpu") is not None:
                    float(c["cpu"])
        except (OSError, ValueError, KeyError, TypeError, zlib.error) as e:
            self.note = f"the partial estimate {self.path} was discarded ({e}); starting over"
            return
        self.chunks = [{"n": int(c["n"]), "digest": c["digest"], "steps": int(c["steps"]),
                        "seconds": float(c["seconds"]),
                        "cpu": None if c.get("cpu") is None else float(c["cpu"])}
                       for c in chunks]
        self.outcomes = outs

    @property
    def trials(self) -> int:
        """Trials the journal holds."""
        return sum(c["n"] for c in self.chunks)

    def replay(self, index: int, points: np.ndarray):
        """(outcomes, steps, seconds, cpu seconds or None) of chunk ``index`` if the journal
        holds it for exactly these points, else None; a chunk that does not match drops it and
        all after it."""
        if index >= len(self.chunks):
            return None
        c = self.chunks[index]
        if c["n"] != points.shape[0] or c["digest"] != self.digest(points):
            del self.chunks[index:], self.outcomes[index:]
            self._dirty = True
            return None
        self.replayed += 1
        return self.outcomes[index], c["steps"], c["seconds"], c["cpu"]

    def record(self, index: int, points: np.ndarray, outcomes: np.ndarray, steps: int,
               seconds: float, cpu: float | None = None) -> None:
        """Keep chunk ``index``'s outcomes (the chunk after the last one kept)."""
        if index != len(self.chunks):
            raise ValueError(f"chunk {index} recorded after {len(self.chunks)} chunks")
        out = np.asarray(outcomes, dtype=np.int64)
        if out.size and (out.min() < np.iinfo(np.int16).min or out.max() > np.iinfo(np.int16).max):
            raise ValueError("outcome codes out of the journal's range")
        self.chunks.append({"n": int(points.shape[0]), "digest": self.digest(points),
                            "steps": int(steps), "seconds": float(seconds),
                            "cpu": None if cpu is None else float(cpu)})
        self.outcomes.append(out.copy())
        self._dirty = True
        if time.monotonic() - self._last_save >= self.save_every_s:
            self.flush()

    def flush(self) -> None:
        """Write the journal if anything changed since it was last written."""
        if not self._dirty:
            return
        from .genome_file import atomic_write_text

        raw = (np.concatenate(self.outcomes) if self.outcomes else np.zeros(0)).astype(np.int16)
        text = json.dumps({"version": JOURNAL_VERSION, "key": self.key, "chunks": self.chunks,
                           "outcomes": base64.b64encode(zlib.compress(raw.tobytes(), 6))
                           .decode("ascii")})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, text + "\n")
        self._dirty = False
        self._last_save = time.monotonic()

    def discard(self) -> None:
        """Remove the journal (and its folder, if that leaves it empty)."""
        self.path.unlink(missing_ok=True)
        try:
            self.path.parent.rmdir()
        except OSError:
            pass
        self.chunks, self.outcomes, self._dirty = [], [], False


# --- the TN map's outcome function ------------------------------------------------------------

class TnOutcome:
    """F of MODEL.md section 11 for one genome: points (K, 2) of (TN1, TN2) initial gamma in,
    the outcome of a noise-free trial from home from each out (goal 1..G, ``TN_TIMEOUT``,
    ``TN_COLLISION``), run in parallel in chunks of ``TN_CHUNK_TRIALS``.

    ``trials`` and ``steps`` count what it has run; ``progress(done, total)`` is called after
    every chunk with the trials done of the current call.
    """

    def __init__(self, params: NetworkParams, conditions: Conditions | None = None, *,
                 max_steps: int = MAX_STEPS, threads: int | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 journal: OutcomeJournal | None = None):
        self.params = params
        self.conditions = conditions or Conditions()
        self.max_steps = max_steps
        self.threads = threads
        self.progress = progress
        self.journal = journal
        self.trials = 0
        self.steps = 0
        self.replayed_seconds = 0.0  # the seconds of the chunks the journal answered
        # CPU seconds of every chunk (the process's, over all its threads); None once a chunk
        # the journal answered has none on record
        self.cpu_seconds: float | None = 0.0
        self._chunk = 0  # chunks asked for so far, over every call
        self._task = list(params.topology.task)

    def __call__(self, points) -> np.ndarray:
        """The outcome code of each point's trial, (K,) int64."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise DimensionError(f"TN points are a (K, 2) array, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise DimensionError("TN initial states must be finite")
        p = self.params
        k = pts.shape[0]
        out = np.empty(k, dtype=np.int64)
        for lo in range(0, k, TN_CHUNK_TRIALS):
            hi = min(lo + TN_CHUNK_TRIALS, k)
            chunk, index = pts[lo:hi], self._chunk
            self._chunk += 1
            kept = self.journal.replay(index, chunk) if self.journal is not None else None
            if kept is not None:
                out[lo:hi], steps, seconds, cpu = kept
                self.replayed_seconds += seconds
                self._add_cpu(cpu)
            else:
                t0 = time.perf_counter()
                c0 = time.process_time()
                g0 = np.zeros((hi - lo, p.topology.n_neurons))
                g0[:, self._task] = chunk
                res = run_trials(p.tau, p.theta, p.w, p.ws, np.zeros(hi - lo, np.int64), g0,
                                 np.zeros(hi - lo, np.uint64), self.conditions,
                                 sensor_noise=False, motor_noise=False,
                                 max_steps=self.max_steps, threads=self.threads)
                out[lo:hi] = res.outcome
                steps = int(res.steps.sum())
                cpu = time.process_time() - c0
                self._add_cpu(cpu)
                if self.journal is not None:
                    self.journal.record(index, chunk, res.outcome, steps,
                                        time.perf_counter() - t0, cpu)
            self.trials += hi - lo
            self.steps += steps
            if self.progress:
                self.progress(hi, k)
        return out

    def _add_cpu(self, cpu: float | None) -> None:
        self.cpu_seconds = None if cpu is None or self.cpu_seconds is None else \
            self.cpu_seconds + cpu


@dataclass(frozen=True)
class TnDimension:
    """A genome's TN-map uncertainty exponent with what it cost: trials, steps, seconds."""

    exponent: UncertaintyExponent
    trials: int
    steps: int
    seconds: float
    threads: int | None
    #: CPU seconds of the trials (the process's, over all threads), every session's counted;
    #: None when part of it came from a journal written before CPU time was kept. Unlike
    #: ``seconds`` it does not grow when other work shares the cores.
    cpu_seconds: float | None = None

    @property
    def mean_steps(self) -> float:
        """Steps per trial, over every trial the estimate ran."""
        return self.steps / self.trials if self.trials else float("nan")

    def to_dict(self) -> dict:
        """The exponent's keys (``alpha``, ``boundary_dimension``, ``eps``, ...) and the cost."""
        return {**self.exponent.to_dict(), "trials": self.trials, "steps": self.steps,
                "mean_steps": _jsonable(self.mean_steps), "seconds": self.seconds,
                "cpu_seconds": self.cpu_seconds, "threads": self.threads}


def tn_dimension(params: NetworkParams, conditions: Conditions | None = None,
                 window=DEFAULT_WINDOW, *, max_points: int = DEFAULT_MAX_POINTS,
                 seed: int = DEFAULT_SEED, n_levels: int = DEFAULT_LEVELS,
                 max_steps: int = MAX_STEPS, threads: int | None = None,
                 progress: LevelProgress | None = None,
                 trial_progress: Callable[[int, int], None] | None = None,
                 journal: OutcomeJournal | None = None) -> TnDimension:
    """The uncertainty exponent and boundary dimension of a genome's TN map (noise off) over
    ``window`` (default [-10, 10]^2); the arguments as for ``uncertainty_exponent``, and
    ``trial_progress`` as ``TnOutcome``'s ``progress``.

    With a ``journal`` (``OutcomeJournal``) the trials are kept as they run and a stopped
    estimate resumes from them: the result is the same, and its ``trials``, ``steps`` and
    ``seconds`` count every session's trials, as if it had run in one."""
    t0 = time.perf_counter()
    f = TnOutcome(params, conditions, max_steps=max_steps, threads=threads,
                  progress=trial_progress, journal=journal)
    try:
        ex = uncertainty_exponent(f, window, n_levels=n_levels, max_points=max_points,
                                  seed=seed, progress=progress)
    finally:
        if journal is not None:
            journal.flush()  # stopped or finished: what has run is kept
    return TnDimension(ex, f.trials, f.steps, time.perf_counter() - t0 + f.replayed_seconds,
                       threads, f.cpu_seconds)
