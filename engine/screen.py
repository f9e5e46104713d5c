"""The screen of readings (MODEL.md section 9): where might hierarchy pay?

Each reading is a set of conditions. The list is fixed in advance (pre-registered): no reading
is dropped or added for its outcome. Every reading, and the defaults, is run as a small paired
study (8 seeds x 100 generations by default); the paired t-test p values of the primary
measure (bottleneck minus fully connected goals, champion re-evaluated 10 times) are
Holm-corrected over the whole list. A screen's hit is only a candidate: the two readings with
the largest bottleneck-minus-full difference (the defaults and ``depth=4`` aside) and the
16-goal maze go on to full 20 x 200 studies, whatever the screen shows, and only a full study
confirms.
"""

from __future__ import annotations

import math

from .conditions import Conditions

#: The pre-registered readings, in the order the screen runs them (cheap first).
READINGS: tuple[tuple[str, ...], ...] = (
    (),  # the defaults: today's reading
    ("f_oa_norm=steps_run",),
    ("motor_noise_schedule=always",),
    ("weight_grid=zero",),
    ("sensor_noise=0.2",),
    ("sensor_noise=0.3",),
    ("slip=0.1", "dt_ms=64"),
    ("corridor_width_mm=120",),
    ("net_substeps=3",),
    ("segment_lengths_mm=675,900,600,375",),
    ("depth=4",),
    ("net_substeps=10",),
)
SCREEN_RUNS = 8
SCREEN_GENERATIONS = 100
#: Confirmed regardless of the screen's outcome.
ALWAYS_CONFIRMED = ("depth=4",)
N_CONFIRM_BY_DIFFERENCE = 2


def reading_conditions(reading: tuple[str, ...]) -> Conditions:
    """The conditions of one reading."""
    return Conditions().with_overrides(list(reading))


def reading_label(reading: tuple[str, ...]) -> str:
    """The folder name and table label of a reading (``Conditions.label``)."""
    return reading_conditions(reading).label()


def holm(pvalues: list[float | None]) -> list[float | None]:
    """Holm-Bonferroni adjusted p values (None stays None and does not count as a test)."""
    idx = [i for i, p in enumerate(pvalues) if p is not None and not math.isnan(p)]
    order = sorted(idx, key=lambda i: pvalues[i])
    m = len(order)
    out: list[float | None] = [None] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(pvalues[i])))
        out[i] = running
    return out


def screen_table(summaries: dict[str, dict | None]) -> dict:
    """The screen's rows (label -> summary or None if not finished), Holm-corrected, and
    which readings go on to a full study."""
    labels = [reading_label(r) for r in READINGS]
    rows = []
    for label in labels:
        s = summaries.get(label)
        if s is None:
            rows.append({"label": label, "finished": False})
            continue
        pair = s["pairs"]["bottleneck-full"]["goals_reevaluated"]
        done = s.get("pairs_finished", s["runs"])
        rows.append({
            "label": label, "finished": done >= s.get("pairs_planned", s["runs"]),
            "pairs": done, "generations": s["generations"],
            "bottleneck": s["kinds"]["bottleneck"]["goals_reevaluated"]["mean"],
            "full": s["kinds"]["full"]["goals_reevaluated"]["mean"],
            "difference": pair["mean"], "ci95": pair["ci95"], "p": pair["p"]})
    complete = all(r["finished"] for r in rows)
    adjusted = holm([r.get("p") if r["finished"] else None for r in rows])
    for r, q in zip(rows, adjusted):
        r["p_holm"] = q
    candidates = [r for r in rows if r["finished"] and r["label"] != "default"
                  and r["label"] not in ALWAYS_CONFIRMED]
    candidates.sort(key=lambda r: -r["difference"])
    confirm = ([r["label"] for r in candidates[:N_CONFIRM_BY_DIFFERENCE]] if complete else [])
    return {"rows": rows, "complete": complete,
            "holm_over": sum(1 for q in adjusted if q is not None),
            "confirm": confirm + list(ALWAYS_CONFIRMED) if complete else list(ALWAYS_CONFIRMED),
            "runs": SCREEN_RUNS, "generations": SCREEN_GENERATIONS}


def screen_findings(table: dict) -> str:
    """What the finished readings show, in words: how many favour each network, whether any
    interval excludes 0, and the smallest Holm p ("" before any reading has finished). A
    screen reports; only a reading's full study confirms."""
    done = [r for r in table["rows"] if r.get("finished") and "difference" in r]
    if not done:
        return ""

    def one(r):
        return f"{r['label']} {r['difference']:+.2f}, p {r['p']:.3g}" if r["p"] is not None \
            else f"{r['label']} {r['difference']:+.2f}"

    ahead = [r for r in done if r["difference"] > 0]
    behind = [r for r in done if r["difference"] < 0]
    parts = [f"{len(done)} of {len(table['rows'])} readings finished."]
    parts.append(f"The bottleneck network is ahead in {len(ahead)}"
                 + (" (" + "; ".join(one(r) for r in ahead) + ")" if ahead else "")
                 + f" and behind in {len(behind)}"
                 + (f" ({min(r['difference'] for r in behind):+.2f} to "
                    f"{max(r['difference'] for r in behind):+.2f})" if behind else "")
                 + (f", level in {len(done) - len(ahead) - len(behind)}"
                    if len(done) > len(ahead) + len(behind) else "") + ".")
    excl = [r for r in done if r["ci95"][0] > 0 or r["ci95"][1] < 0]
    parts.append("No 95 % interval excludes 0" if not excl else
                 "95 % intervals that exclude 0: " + "; ".join(one(r) for r in excl))
    holm_done = [r for r in done if r.get("p_holm") is not None]
    if holm_done:
        best = min(holm_done, key=lambda r: r["p_holm"])
        parts[-1] += (f"; the smallest Holm p is {best['p_holm']:.3g} ({best['label']})."
                      if best["p_holm"] < 1 else "; every Holm p is 1.")
    else:
        parts[-1] += "."
    return " ".join(parts)


def screen_markdown(table: dict) -> str:
    """The screen as one markdown table, with the readings chosen for full studies."""
    lines = ["| reading | pairs x gens | bottleneck goals | full goals | B - F [95 % CI] | "
             "paired p | Holm p |", "|---|---|---|---|---|---|---|"]
    for r in table["rows"]:
        if "difference" not in r:
            lines.append(f"| {r['label']} | not run yet | | | | | |")
            continue
        ci = r["ci95"]
        p = "n/a" if r["p"] is None else f"{r['p']:.3g}"
        q = "n/a" if r["p_holm"] is None else f"{r['p_holm']:.3g}"
        part = "" if r["finished"] else " (partial)"
        interval = ("(one pair: no interval)" if any(math.isnan(v) for v in ci)
                    else f"[{ci[0]:+.2f}, {ci[1]:+.2f}]")
        lines.append(f"| {r['label']} | {r['pairs']} x {r['generations']}{part} | "
                     f"{r['bottleneck']:.2f} | {r['full']:.2f} | {r['difference']:+.2f} "
                     f"{interval} | {p} | {q} |")
    lines.append("")
    findings = screen_findings(table)
    if findings:
        lines += [findings, ""]
    if table["complete"]:
        lines.append("Full 20 x 200 studies (chosen by the pre-registered rule): "
                     + ", ".join(table["confirm"]) + ".")
    else:
        lines.append("The screen is not complete: the two readings with the largest "
                     "difference are chosen once every reading has finished (depth=4 is "
                     "studied in full whatever the screen shows). Until then the Holm p is "
                     f"over the {table.get('holm_over', 0)} readings finished so far, not yet "
                     f"over all {len(table['rows'])}.")
    return "\n".join(lines) + "\n"
