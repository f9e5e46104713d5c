"""How common is each finding: the claims of MODEL.md section 9 over a study's champions.

``study_claims(folder)`` analyses every champion of a finished (or partial) study with noise
off, judges the per-genome claims on each, and gives per network kind the fraction of
champions for which each claim holds (with counts: held / testable). It adds the study-level
claims: time constants against the unselected gene, TN slower than motor, TN largest, the
bottleneck beating the full network (3.1), learning speed (4.6) and interference (3.2.4).

The result is cached in ``claims.json`` beside the study's summary, keyed by the champions'
bit strings and the model version, so a re-run only recomputes what changed.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Callable

import numpy as np

from . import claim_checks as C
from .claims import analyse_genome, genome_claims, population_claims
from .conditions import Conditions
from .constants import MODEL_VERSION
from .genome import bits_to_string
from .genome_file import atomic_write_text, load_genome
from .network import NETWORK_KINDS
from .study_stats import LEARNING_K, generations_to_reach, summarise

CLAIMS_FILE = "claims.json"
#: 2: lower_level_alone over whole clamped trials and noisy free sessions; bn_avoid_collision
#: over the steps inside the clamp map's window; the TN-map permutation p counts the real map.
#: 3: bn_turns over the sessions with distinct turn sequences, Bonferroni over the BNs.
CLAIMS_VERSION = 3
#: The version of the study-level claims: a change to them is recomputed from the cached
#: per-champion results (seconds), without analysing a champion again (CLAIMS_VERSION would).
#: 3: time constants judged one value per genome.
#: 4: a signed-rank test's side is its larger rank sum (``engine.rank_tests``), not the
#: median difference.
STUDY_CLAIMS_VERSION = 4

#: The paper's figure beside each claim, where it gives one.
PAPER_FIGURES = {
    "motor_fast": "Fig. 3 (one genome)", "bn_turns": "Fig. 3 (one genome)",
    "tn_slower_than_motor": "Fig. 7 (20 runs)", "bn_avoid_collision_region": "3.2.1",
    "tn_second_turn_order": "Fig. 6 (one genome)", "tn_independence": "measure",
    "bn_regions": "Fig. 4 (one genome)", "lower_level_alone": "3.2.1 (one genome)",
    "cut_lower_similar": "Fig. 5 (one genome)", "tn_map_goals": "Fig. 6 (one genome)",
    "tn_first_turn_order": "Fig. 6 (one genome)", "tn_hierarchy": "Fig. 6 (one genome)",
    "tau_motor_selected_fast": "median 1 (20 runs)", "tau_bn_selected_slow": "median 41",
    "tau_tn_selected_slow": "median 52", "motor_memoryless": "median 1",
    "bottleneck_beats_full": "5.1 vs 2.3, p = 0.015", "learning_faster": "4.6 (stated)",
    "interference": "3.2.4 (predicted)", "interference_full11": "3.2.4 (predicted)",
    "tau_order": "median 1 / 41 / 52 (20 runs)", "tn_slower_than_motor_": "p << 0.02 (20 runs)",
    "tn_largest_": "stated (20 runs)",
}


def paper_figure(key: str) -> str:
    """The paper's figure for a claim (a per-kind study claim, ``tn_largest_full``, by its
    prefix); "" where the paper gives none."""
    if key in PAPER_FIGURES:
        return PAPER_FIGURES[key]
    return next((v for k, v in PAPER_FIGURES.items() if k.endswith("_") and key.startswith(k)),
                "")


def _summarised_runs(folder: Path) -> set[str] | None:
    """The run folders the study's last summary covers (``runs.json``), or None without one."""
    from .experiment import run_name

    try:
        runs = json.loads((folder / "runs.json").read_text())
        return {run_name(r["kind"], int(r["seed"])) for r in runs}
    except (OSError, ValueError, TypeError, KeyError):
        return None


def _champions(folder: Path) -> dict[str, list]:
    """The champions of the study's summarised runs, per kind: a run that finished after the
    last summary (a kind being added to the study, run by run) is judged once the study is
    summarised again, so that its claims are never reported apart from its goals."""
    covered = _summarised_runs(folder)
    out: dict[str, list] = {}
    for kind in NETWORK_KINDS:
        runs = [f for f in sorted(folder.glob(f"{kind}-[0-9]*/champion.json"))
                if covered is None or f.parent.name in covered]
        if runs:
            out[kind] = [(f.parent.name, load_genome(f, kind)) for f in runs]
    return out


def _genome_key(kind: str, name: str, g) -> str:
    """What a champion's cached claims depend on: the model, the checks' version, its bits and
    the conditions off their defaults (a condition added later with a neutral default does not
    make the cache stale)."""
    return hashlib.sha256(f"{MODEL_VERSION}/{CLAIMS_VERSION}/{kind}/{name}/"
                          f"{bits_to_string(g.bits)}/{g.conditions.label()}".encode()).hexdigest()


def _key(champions: dict[str, list]) -> str:
    h = hashlib.sha256(f"{MODEL_VERSION}/{CLAIMS_VERSION}".encode())
    for kind in sorted(champions):
        for name, g in champions[kind]:
            h.update(_genome_key(kind, name, g).encode())
    return h.hexdigest()


def cached_claims(folder: str | Path) -> dict | None:
    """The study's claims from its cache, if the cache is of its current champions and of
    this version of the checks; else None (nothing is analysed)."""
    folder = Path(folder)
    try:
        saved = json.loads((folder / CLAIMS_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(saved, dict) or saved.get("study_claims_version") != STUDY_CLAIMS_VERSION:
        return None
    try:
        return saved if saved.get("key") == _key(_champions(folder)) else None
    except Exception:  # an unreadable champion: the cache cannot be vouched for
        return None


def summary_claims(claims: dict) -> dict:
    """What a study's summary carries of its claims: the fractions per kind and each
    study-level claim's verdict and figure."""
    return {"fractions": claims["fractions"],
            "study_claims": [{k: x[k] for k in ("key", "holds", "measured")}
                             for x in claims["study_claims"]]}


def _refresh_summary(folder: Path, claims: dict) -> None:
    """Put the claims into the study's summary.json and summary.md (where it has them)."""
    from .study_stats import write_summary_files

    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        return
    summary["claims"] = summary_claims(claims)
    write_summary_files(folder, summary)


def study_claims(folder: str | Path, *, threads: int | None = None, recompute: bool = False,
                 progress: Callable[[str], None] | None = None) -> dict:
    """Claim fractions per kind and the study-level claims of one study folder (cached).

    The cache is per champion: a study that gains runs or a kind analyses only the new
    champions; the fractions and study-level claims are recomputed from the per-champion
    results (cheap)."""
    folder = Path(folder)
    champions = _champions(folder)
    key = _key(champions)
    cache = folder / CLAIMS_FILE
    saved: dict = {}
    if cache.exists() and not recompute:
        try:
            saved = json.loads(cache.read_text())
        except (OSError, json.JSONDecodeError):
            saved = {}
        if saved.get("key") == key:
            if saved.get("study_claims_version") == STUDY_CLAIMS_VERSION:
                return saved
            independence = {k: {int(x): float(v) for x, v in d.items()}
                            for k, d in saved.get("independence", {}).items()}
            out = dict(saved, study_claims=_study_level(folder, champions, independence),
                       study_claims_version=STUDY_CLAIMS_VERSION)
            atomic_write_text(cache, json.dumps(out, indent=1) + "\n")
            _refresh_summary(folder, out)
            return out
    old_rows = saved.get("per_genome", {})
    old_keys = saved.get("genome_keys", {})
    old_ind = saved.get("independence", {})
    per_genome: dict[str, dict[str, dict]] = {}
    independence: dict[str, dict[int, float]] = {}
    genome_keys: dict[str, dict[str, str]] = {}
    for kind, items in champions.items():
        per_genome[kind], independence[kind], genome_keys[kind] = {}, {}, {}
        for name, g in items:
            gk = _genome_key(kind, name, g)
            seed = int(name.rsplit("-", 1)[1])
            genome_keys[kind][name] = gk
            if old_keys.get(kind, {}).get(name) == gk and name in old_rows.get(kind, {}):
                per_genome[kind][name] = old_rows[kind][name]
                independence[kind][seed] = float(old_ind[kind][str(seed)])
                continue
            if progress:
                progress(f"{folder.name}/{name}")
            an = analyse_genome(g.params, g.conditions, name=name, threads=threads)
            per_genome[kind][name] = {c.key: {"holds": c.holds, "measured": c.measured}
                                      for c in genome_claims(an)}
            independence[kind][seed] = float(np.nanmean(an.tn_independence))
    fractions = {kind: _fractions(rows) for kind, rows in per_genome.items()}
    study = _study_level(folder, champions, independence)
    out = {"key": key, "model_version": MODEL_VERSION, "study": folder.name,
           "fractions": fractions, "per_genome": per_genome, "genome_keys": genome_keys,
           "study_claims": study, "study_claims_version": STUDY_CLAIMS_VERSION,
           "independence": {k: {str(s): v for s, v in d.items()}
                            for k, d in independence.items()}}
    atomic_write_text(cache, json.dumps(out, indent=1) + "\n")
    _refresh_summary(folder, out)
    return out


def _fractions(rows: dict[str, dict]) -> dict:
    keys = list(next(iter(rows.values())).keys()) if rows else []
    out = {}
    for k in keys:
        vals = [r[k]["holds"] for r in rows.values() if k in r]
        testable = [v for v in vals if v is not None]
        held = sum(1 for v in testable if v)
        out[k] = {"held": held, "testable": len(testable), "genomes": len(vals),
                  "fraction": held / len(testable) if testable else None}
    return out


def _study_level(folder: Path, champions: dict[str, list],
                 independence: dict[str, dict[int, float]]) -> list[dict]:
    genomes = [g.params for items in champions.values() for _, g in items]
    claims = []
    if genomes:
        common = sorted(set(independence.get("bottleneck", {})) & set(
            independence.get("full", {})))
        ind = None
        if common:
            ind = {k: [independence[k][s] for s in common] for k in ("bottleneck", "full")}
        _, pop = population_claims(genomes, ind)
        claims += [c.to_dict() for c in pop]
        # 3.2.4 against the fully connected network of the bottleneck network's size too, so
        # that the comparison does not confound levels with neuron count (MODEL.md section 9)
        same_size = sorted(set(independence.get("bottleneck", {})) & set(
            independence.get("full11", {})))
        if same_size:
            r = C.interference([independence["bottleneck"][s] for s in same_size],
                               [independence["full11"][s] for s in same_size])
            claims.append({
                "key": "interference_full11", "section": "3.2.4",
                "text": "The bottleneck network's TNs are more independent of sensor noise than "
                        "those of the 11-neuron fully connected network.",
                "criterion": "per run the mean TN independence over sessions; bottleneck > "
                             "full11, paired Wilcoxon over runs, p < 0.05",
                "holds": r["holds"],
                "measured": f"{r['n']} pairs: bottleneck {r['mean_a']:.3f}, full11 "
                            f"{r['mean_b']:.3f}, p = "
                            f"{'n/a' if r['p'] is None else format(r['p'], '.3g')}",
                "values": r})
    if (folder / "runs.json").exists() and {"bottleneck", "full"} <= set(champions):
        config = json.loads((folder / "experiment.json").read_text())
        all_runs = json.loads((folder / "runs.json").read_text())
        summary = summarise(all_runs, Conditions.from_dict(config["conditions"]),
                            config["generations"])
        pair = summary.get("pairs", {}).get("bottleneck-full")
        if pair:
            r = C.bottleneck_beats_full(pair["goals_reevaluated"])
            d = pair["goals_reevaluated"]
            claims.append({
                "key": "bottleneck_beats_full", "section": "3.1",
                "text": "The bottleneck network reaches more goals than the fully connected one.",
                "criterion": "paired difference of the primary measure > 0 with paired t-test "
                             "p < 0.05", "holds": r["holds"],
                "measured": f"{d['n']} pairs: {d['mean']:+.2f} goals [95 % CI "
                            f"{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}], p = "
                            f"{'n/a' if d['p'] is None else format(d['p'], '.3g')}",
                "values": r})
            kb = summary["kinds"]["bottleneck"]
            kf = summary["kinds"]["full"]
            if kb.get("generations_to_reach") and kf.get("generations_to_reach"):
                seeds = pair["seeds"]
                runs = {(r["kind"], r["seed"]): r for r in all_runs}
                ga = {str(k): [generations_to_reach(runs[("bottleneck", s)]["best_goals"], k)
                               for s in seeds] for k in LEARNING_K}
                gb = {str(k): [generations_to_reach(runs[("full", s)]["best_goals"], k)
                               for s in seeds] for k in LEARNING_K}
                lr = C.learning_faster(ga, gb)
                claims.append({
                    "key": "learning_faster", "section": "4.6",
                    "text": "The bottleneck network learns faster than the fully connected one.",
                    "criterion": "generations until the best first reaches k goals (k = 3-6; "
                                 f"{config['generations'] + 1} if never), paired Wilcoxon per "
                                 "k, Holm over k: faster for some k and slower for none (the "
                                 "side: the median of the paired differences)",
                    "holds": lr["holds"],
                    "measured": "; ".join(
                        f"{k} goals: {v['median_a']:.0f} vs {v['median_b']:.0f} gens (Holm p "
                        f"{'n/a' if v.get('p_holm') is None else format(v['p_holm'], '.2g')})"
                        for k, v in lr["per_k"].items()), "values": lr})
    return claims


def fractions_markdown(claims_by_study: dict[str, dict]) -> str:
    """Per study and kind, held / testable champions for each per-genome claim."""
    keys: list[str] = []
    for c in claims_by_study.values():
        for rows in c["fractions"].values():
            keys += [k for k in rows if k not in keys]
    cols = [(study, kind) for study, c in claims_by_study.items() for kind in c["fractions"]]
    head = "| claim | paper | " + " | ".join(f"{s} {k}" for s, k in cols) + " |"
    lines = [head, "|---|---|" + "---|" * len(cols)]
    for key in keys:
        cells = []
        for study, kind in cols:
            f = claims_by_study[study]["fractions"][kind].get(key)
            cells.append("-" if not f or not f["testable"] else f"{f['held']}/{f['testable']}")
        lines.append(f"| {key} | {paper_figure(key)} | " + " | ".join(cells) + " |")
    lines += ["", "| study claim | paper | " + " | ".join(claims_by_study) + " |",
              "|---|---|" + "---|" * len(claims_by_study)]
    skeys: list[str] = []
    for c in claims_by_study.values():
        skeys += [x["key"] for x in c["study_claims"] if x["key"] not in skeys]
    for key in skeys:
        cells = []
        for c in claims_by_study.values():
            x = next((x for x in c["study_claims"] if x["key"] == key), None)
            cells.append("-" if x is None else
                         f"{'holds' if x['holds'] else 'n/a' if x['holds'] is None else 'no'}: "
                         f"{x['measured']}")
        lines.append(f"| {key} | {paper_figure(key)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def holders_markdown(claims_by_study: dict[str, dict]) -> str:
    """Per study, kind and per-genome claim, the champions it holds for, by run name (the
    names ``serve --genome-dir STUDY`` lists them by), and how many were testable."""
    lines = ["| study | network | claim | holds for | held / testable |",
             "|---|---|---|---|---|"]
    for study, c in claims_by_study.items():
        for kind, rows in c["per_genome"].items():
            keys: list[str] = []
            for r in rows.values():
                keys += [k for k in r if k not in keys]
            for key in keys:
                held = [n for n, r in sorted(rows.items()) if (r.get(key) or {}).get("holds")]
                testable = sum((r.get(key) or {}).get("holds") is not None
                               for r in rows.values())
                if not testable:
                    continue
                lines.append(f"| {study} | {kind} | {key} | {', '.join(held) or 'none'} | "
                             f"{len(held)}/{testable} |")
    return "\n".join(lines) + "\n"

