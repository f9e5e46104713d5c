"""The README's study tables are the shipped studies' own output, not copies that can drift,
and the figures its prose quotes from them (differences in goals, their intervals and p, the
TN dimensions) are theirs at the precision quoted.

Run as a script (``python tests/test_readme_tables.py --write``) it rewrites those tables in
the README from the shipped studies, after a study has finished: the tests below then hold.
"""

import json
import re
import sys
from pathlib import Path

from engine.plan import PLAN
from engine.study_claims import fractions_markdown, study_claims
from engine.study_stats import comparison_markdown, with_pairs

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ["default", "dt_ms=64", "slip=0.1", "sensor_noise=0.1", "dt_ms=64,slip=0.1",
           "sensor_noise=0.3", "depth=4", "connection_cost=0.1", "goal_schedule=mvg:20"]


def _block(name: str) -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(rf"<!-- {name} -->\n(.*?)<!-- /{name} -->", text, flags=re.S)
    assert m, f"README has no {name} block"
    return m.group(1)


def _study(name: str) -> dict:
    """A shipped study's summary with its pairs, as ``ctrnn-lab studies`` reads it."""
    folder = ROOT / "genomes" / "replication" / name
    return with_pairs(json.loads((folder / "summary.json").read_text()),
                      json.loads((folder / "runs.json").read_text()))


def _summaries() -> list[dict]:
    """The shipped studies' summaries, as ``ctrnn-lab studies`` reads them."""
    return [_study(s) for s in STUDIES]


def studies_table() -> str:
    """What ``ctrnn-lab studies`` prints for the shipped studies."""
    return comparison_markdown(_summaries())


def beyond_table() -> str:
    """What ``ctrnn-lab studies`` prints after that table for them: the evolved graphs of
    masked networks and the adaptation speed under varying goals (MODEL.md section 10)."""
    from engine.study_measures import beyond_markdown

    return beyond_markdown(_summaries())


def test_beyond_table_is_the_studies_output():
    assert _block("beyond-table") == beyond_table()


def claims_table() -> str:
    """What ``ctrnn-lab studies --claims`` prints for them (from each study's cache)."""
    return fractions_markdown({s: study_claims(ROOT / "genomes" / "replication" / s)
                               for s in STUDIES})


def screen_table() -> str:
    """The screen's table as it stands (``genomes/screen/screen.json``), as ``screen.md``."""
    from engine.screen import screen_markdown

    return screen_markdown(json.loads((ROOT / "genomes" / "screen" / "screen.json").read_text()))


def test_screen_table_is_the_screens_own():
    assert _block("screen-table") == screen_table()
    assert screen_table() == (ROOT / "genomes" / "screen" / "screen.md").read_text()


#: The studies whose champions' TN-map boundary dimension the README reports, and the kinds:
#: the plan's pre-registered TN-dimension analyses (one list, ``engine.plan.PLAN``).
TN_STUDIES = {s.conditions().label(): list(s.kinds) for s in PLAN if s.analysis == "tn-dimension"}


def _cached_dimensions(study: str, kinds=None) -> dict:
    """A shipped study's TN dimensions as its cache holds them (nothing estimated)."""
    from engine.study_dimension import study_tn_dimension

    return study_tn_dimension(ROOT / "genomes" / "replication" / study, kinds=kinds,
                              estimate=False)


def tn_dimension_table() -> str:
    """What ``ctrnn-lab studies --tn-dimension`` reports of the estimates cached so far."""
    from engine.study_dimension import dimension_markdown

    return dimension_markdown({s: _cached_dimensions(s, kinds)
                               for s, kinds in TN_STUDIES.items()})


def test_tn_dimension_table_is_the_cached_estimates():
    assert _block("tn-dimension-table") == tn_dimension_table()


def _flat(text: str) -> str:
    return " ".join(text.split())


def _and(items: list[str], last: str = " and ") -> str:
    """A list as the prose writes it: "a, b and c"."""
    return ", ".join(items[:-1]) + last + items[-1]


def _sci(p: float) -> str:
    """A p value to one figure in the prose's scientific form: 5e-5."""
    return f"{p:.0e}".replace("e-0", "e-")


def _between(first: str, until: str) -> str:
    """The README from ``first`` up to ``until`` after it, its whitespace made single spaces
    (the prose wraps anywhere)."""
    text = (ROOT / "README.md").read_text()
    start = text.index(first)
    return _flat(text[start:text.index(until, start)])


def _top() -> str:
    """The README's summary: everything before its first section."""
    text = (ROOT / "README.md").read_text()
    return _flat(text[:text.index("## Set up and run")])


def _study_claims_by_key(name: str) -> dict:
    """A shipped study's study claims (from its cache), by key."""
    found = study_claims(ROOT / "genomes" / "replication" / name)["study_claims"]
    return {c["key"]: c for c in found}


def test_tn_dimension_prose_quotes_the_finished_study():
    """The figures the README's prose quotes for the default study's TN dimensions (the
    Beyond-the-paper bullet and the summary at the top) are its cache's, at the precision
    quoted: a re-estimate or an edit that changes one fails here, as the table does above."""
    d = _cached_dimensions("default")
    b, f = d["kinds"]["bottleneck"], d["kinds"]["full"]
    n = b["champions"]
    assert b["estimated"] == f["estimated"] == n == f["champions"]  # the prose says "all"
    bullet = _between("- **Is the TN map fractal?**",
                       "<!-- tn-dimension-table -->")

    def med(k, key):
        return k[key]["median"]

    def diff(x):
        return (f"{x['mean']:+.3f} [{x['ci95'][0]:+.3f}, {x['ci95'][1]:+.3f}], "
                f"p {x['p']:.2g}")

    pair = d["pairs"]["bottleneck-full"]
    for phrase in (
            f"**The default study's {2 * n} champions are all estimated.**",
            f"median dimension {med(b, 'boundary_dimension_fine'):.3f} (bottleneck) and "
            f"{med(f, 'boundary_dimension_fine'):.3f} (full)",
            f"(one-sided Wilcoxon p {b['fine_above_one_wilcoxon_p']:.2g} and "
            f"{f['fine_above_one_wilcoxon_p']:.2g})",
            f"rough beyond twice its own error in only {b['rough_at_fine_scales']} and "
            f"{f['rough_at_fine_scales']} of {n}",
            f"the fits say {med(b, 'boundary_dimension'):.3f} and "
            f"{med(f, 'boundary_dimension'):.3f}, but {b['bends']} and {f['bends']} of {n} bend",
            f"Bottleneck - full, paired by seed: {diff(pair)}, over the whole range; "
            f"{diff(pair['fine'])}, at fine scales"):
        assert phrase in bullet, phrase
    fine = {f"{med(k, 'boundary_dimension_fine'):.2f}" for k in (b, f)}
    assert len(fine) == 1  # the summary's "for both networks"
    n_fine = sum(k["boundary_dimension_fine"]["n"] for k in (b, f))
    assert (f"median dimension {fine.pop()} for both networks on each maze, over the champions "
            f"whose fine scales could be fitted: {n_fine} of {2 * n} on the paper's maze"
            in _top())



def _depth4_dimensions() -> tuple[dict, list[str]]:
    """The 16-goal study's cached TN dimensions, and its pre-registered kinds (the plan's)."""
    item = next(p for p in PLAN if p.key == "TN dimension, 16 goals")
    return _cached_dimensions("depth=4"), list(item.kinds)


def _dimension_figures(kind: dict) -> set[str]:
    """A network's TN-dimension figures as the README quotes them (3 decimals): the median,
    quartiles and extremes of both dimensions."""
    out = set()
    for key in ("boundary_dimension", "boundary_dimension_fine"):
        x = kind[key]
        if x.get("n"):
            out |= {f"{v:.3f}" for v in (x["median"], x["min"], x["max"], *x["iqr"])}
    return out


def _all_estimated(kind: dict) -> bool:
    return kind["estimated"] == kind["champions"]


def test_the_16_goal_tn_dimensions_are_reported_per_network_once_it_is_all_estimated():
    """The 16-goal study's TN dimensions are pre-registered: a network's are read (its test,
    its pairs, the prose) only once all its champions are estimated. While any planned network
    is unfinished, the bullet and the section's opening name it as under way and the summary
    names it only so; once all are in, "under way" must go, so that the finished study gets
    its prose (and a check like the ones here)."""
    d, kinds = _depth4_dimensions()
    waiting = [k for k in kinds if not _all_estimated(d["kinds"][k])]
    bullet = _between("- **Is the TN map fractal?**", "<!-- tn-dimension-table -->")
    opening = _between("## Beyond the paper", "<!-- beyond-table -->")
    if waiting:
        names = " and ".join(waiting)
        assert f"The 16-goal study's {names} champions are under way" in bullet
        assert f"the 16-goal study's {names} champions' estimates are under way" in opening
        tail = _top().split("task-neuron map")[1]
        assert f"the {names} champions' estimates are under way" in tail
        default = _cached_dimensions("default")
        # figures the bullet may quote for a finished network (an interim one equal to one of
        # them by chance is no leak)
        finished = {v for k, x in d["kinds"].items() if k not in waiting
                    for v in _dimension_figures(x)}
        finished |= {v for x in default["kinds"].values() for v in _dimension_figures(x)}
        for k in waiting:  # named only as under way, none of its figures so far quoted
            assert tail.count(k) == 1, k
            for figure in _dimension_figures(d["kinds"][k]) - finished:
                assert figure not in bullet, (k, figure)
    else:
        assert "under way" not in bullet and "under way" not in opening
        assert "under way" not in _top().split("task-neuron map")[1]


def test_the_16_goal_tn_dimension_prose_quotes_the_finished_networks():
    """Once the 16-goal study's bottleneck and full champions are all estimated, the bullet
    quotes their cache at the precision quoted, as the default study's prose does above."""
    d, _ = _depth4_dimensions()
    b, f = d["kinds"]["bottleneck"], d["kinds"]["full"]
    assert _all_estimated(b) and _all_estimated(f)  # the prose says "all"
    bullet = _between("- **Is the TN map fractal?**", "<!-- tn-dimension-table -->")
    nf = {k: x["boundary_dimension_fine"]["n"] for k, x in (("b", b), ("f", f))}

    def diff(x):
        return (f"{x['mean']:+.3f} [{x['ci95'][0]:+.3f}, {x['ci95'][1]:+.3f}], "
                f"p {x['p']:.2g}")

    pair = d["pairs"]["bottleneck-full"]
    assert f["no_fit"] == 1 and b["no_fit"] == 0  # "one full champion gives no fit at all"
    assert b["no_fine_fit"] == 3 and f["no_fine_fit"] == f["no_fit"]
    for phrase in (
            "**On the 16-goal maze the bottleneck and full champions are all estimated too",
            f"median dimension at fine scales {b['boundary_dimension_fine']['median']:.3f} "
            f"(bottleneck) and {f['boundary_dimension_fine']['median']:.3f} (full)",
            f"(one-sided Wilcoxon p {b['fine_above_one_wilcoxon_p']:.2g} and "
            f"{f['fine_above_one_wilcoxon_p']:.2g})",
            f"rough beyond twice its own error in {b['rough_at_fine_scales']} of {nf['b']} and "
            f"{f['rough_at_fine_scales']} of {nf['f']}",
            f"over the whole range {b['boundary_dimension']['median']:.3f} and "
            f"{f['boundary_dimension']['median']:.3f}, with {b['bends']} of {nf['b']} and "
            f"{f['bends']} of {nf['f']} bending",
            f"Bottleneck - full, paired by seed: {diff(pair)}, over the whole range "
            f"({pair['n']} seeds); {diff(pair['fine'])}, at fine scales "
            f"({pair['fine']['n']} seeds)"):
        assert phrase in bullet, phrase
    assert pair["ci95"][0] < 0 < pair["ci95"][1]  # "its interval holds 0"
    default = bullet.split("**On the 16-goal maze")[0]  # the paper's maze's pair
    assert "Bottleneck - full, paired by seed: -0.071 [" in default
    assert f"({pair['mean']:.3f} against -0.071)" in bullet
    fine = {f"{x['boundary_dimension_fine']['median']:.2f}" for x in (b, f)}
    assert fine == {"1.04"}  # the summary's "1.04 for both networks ... on each maze"
    dflt = _cached_dimensions("default")
    n_def = sum(dflt["kinds"][k]["boundary_dimension_fine"]["n"] for k in ("bottleneck", "full"))
    n_d4 = b["boundary_dimension_fine"]["n"] + f["boundary_dimension_fine"]["n"]
    assert ("(median dimension 1.04 for both networks on each maze, over the champions whose "
            f"fine scales could be fitted: {n_def} of 40 on the paper's maze, {n_d4} of 40 on "
            "the 16-goal one;") in _top()



def test_the_16_goal_three_level_tn_dimension_prose_quotes_its_cache():
    """Once the 16-goal study's three-level champions are all estimated too, the bullet quotes
    their figures and both of their pairs at the precision quoted, the multiple-comparison
    sentence its p values, and the summary their median."""
    d, kinds = _depth4_dimensions()
    assert "three-level" in kinds
    assert all(_all_estimated(d["kinds"][k]) for k in kinds)  # the prose says "estimated last"
    t = d["kinds"]["three-level"]
    bullet = _between("- **Is the TN map fractal?**", "<!-- tn-dimension-table -->")
    fine = t["boundary_dimension_fine"]
    n_fine = fine["n"]
    assert t["no_fit"] == 0 and t["no_fine_fit"] == 2  # "every one gives a fit, 2 too few"

    def diff(x):
        return (f"{x['mean']:+.3f} [{x['ci95'][0]:+.3f}, {x['ci95'][1]:+.3f}], "
                f"p {x['p']:.2g}")

    bt, ft = d["pairs"]["bottleneck-three-level"], d["pairs"]["full-three-level"]
    for phrase in (
            f"median dimension at fine scales {fine['median']:.3f}, above 1 (one-sided "
            f"Wilcoxon p {t['fine_above_one_wilcoxon_p']:.2g}), rough beyond twice its own "
            f"error in {t['rough_at_fine_scales']} of {n_fine}",
            f"over the whole range {t['boundary_dimension']['median']:.3f}, with "
            f"{t['bends']} of {n_fine} bending",
            f"bottleneck - three-level {diff(bt)}, over the whole range ({bt['n']} seeds), "
            f"and {diff(bt['fine'])}, at fine scales ({bt['fine']['n']} seeds)",
            f"full - three-level {diff(ft)} ({ft['n']} seeds), and {diff(ft['fine'])} "
            f"({ft['fine']['n']} seeds)"):
        assert phrase in bullet, phrase
    pairs = [bt, ft, bt["fine"], ft["fine"]]
    assert all(x["ci95"][0] < 0 < x["ci95"][1] for x in pairs)  # "differs from neither"
    assert min(x["p"] for x in (*pairs, d["pairs"]["bottleneck-full"],
                                d["pairs"]["bottleneck-full"]["fine"])) > 0.05  # "none"
    # "room for differences of up to 0.17 over the whole range and 0.06 at fine scales"
    reach = [max(abs(c) for x in xs for c in x["ci95"]) for xs in (pairs[:2], pairs[2:])]
    assert (f"differences of up to {reach[0]:.2f} over the whole range and {reach[1]:.2f} "
            f"at fine scales" in bullet)
    above = [d["kinds"][k]["fine_above_one_wilcoxon_p"] for k in kinds]
    assert len(above) == 3 and 3 * max(above) < 0.05  # Bonferroni for the three
    assert (f"(the largest, {max(above):.2g}, times 3 is {3 * max(above):.2g})" in bullet)
    assert f"{fine['median']:.2f}" == "1.04"
    assert (f"1.04 too for {n_fine} of the {t['champions']} three-level champions, with no "
            f"difference detected paired by seed)" in _top())
    # the bullet's answer: "median dimension 1.04 for every network on both mazes ... at fine
    # scales no network's is rougher than another's"
    default = _cached_dimensions("default")
    medians = {f"{x['boundary_dimension_fine']['median']:.2f}"
               for s, ks in ((default, ("bottleneck", "full")), (d, kinds)) for x in
               (s["kinds"][k] for k in ks)}
    assert medians == {"1.04"}
    assert all(x["fine"]["p"] > 0.05 for s in (default, d) for x in s["pairs"].values())
    assert "(median dimension 1.04 for every network on both mazes)" in bullet
    every = [s["kinds"][k] for s, ks in ((default, ("bottleneck", "full")), (d, kinds))
             for k in ks]
    rough = sum(x["rough_at_fine_scales"] for x in every)
    fitted = sum(x["boundary_dimension_fine"]["n"] for x in every)
    assert (f"both mazes), {rough} of the {fitted} with a fine-scale fit are rough beyond twice "
            f"their error" in bullet)


def _pair(study: dict, a: str, b: str) -> tuple[dict, int]:
    """The study's paired difference in goals of ``a`` and ``b`` and the sign that makes it
    ``a - b`` (the study keeps either order)."""
    pairs = study["pairs"]
    if f"{a}-{b}" in pairs:
        return pairs[f"{a}-{b}"]["goals_reevaluated"], 1
    return pairs[f"{b}-{a}"]["goals_reevaluated"], -1


def _interval(study: dict, a: str, b: str, ci: str = "") -> str:
    """``a - b`` in goals as the prose quotes it: "mean [CI lo, hi]"."""
    g, sign = _pair(study, a, b)
    lo, hi = sorted(sign * c for c in g["ci95"])
    return f"{sign * g['mean']:+.2f} [{ci}{lo:+.2f}, {hi:+.2f}]"


def _diff(study: dict, a: str, b: str, ci: str = "", p: str = ".2g", paired: str = "",
          then: str = ", ") -> str:
    """``a - b`` with its p: "mean [CI], p = ..." (``then`` between the interval and p)."""
    return f"{_interval(study, a, b, ci)}{then}{paired}p = {_pair(study, a, b)[0]['p']:{p}}"


def _goals(study: dict, kind: str) -> str:
    g = study["kinds"][kind]["goals_reevaluated"]
    return f"{g['mean']:.2f} +- {g['sd']:.2f}"


def _at_most(p: float) -> str:
    """An upper bound on ``p`` to two figures, as "p <= ..." quotes it (rounded up)."""
    import math

    scale = 10.0 ** (1 - math.floor(math.log10(p)))
    return f"{math.ceil(p * scale - 1e-9) / scale:.2g}"


def _claims_cells() -> dict[tuple[str, str], str]:
    """The README's per-champion claims table (the studies' cache: the test below) as
    {(claim, "study kind"): "holds/testable"}."""
    rows = []
    for line in _block("claims-table").splitlines():
        if not line.startswith("|"):
            break  # the study claims' table follows a blank line
        rows.append([c.strip() for c in line.strip("|").split("|")])
    head = rows[0]
    return {(r[0], col): c for r in rows[2:] for col, c in zip(head[2:], r[2:])}


def test_claims_prose_quotes_the_claims_table():
    """The per-champion counts the README's prose quotes (BNs track the turns, the lower level
    alone, Figs. 4-6, the TN map checks) are the claims table's, which is the studies' own."""
    cell = _claims_cells()
    eight = ["default", "dt_ms=64", "slip=0.1", "sensor_noise=0.1", "dt_ms=64,slip=0.1",
             "sensor_noise=0.3"]
    seven = eight + ["depth=4"]

    def held(claim, kind, studies):
        return [cell[(claim, f"{s} {kind}")] for s in studies]

    def number(c):
        return int(c.split("/")[0])

    def counts(cells, of=20):  # "12, 7 and 9" where each is of 20
        assert all(c.endswith(f"/{of}") for c in cells), cells
        return _and([str(number(c)) for c in cells])

    def span(cells):
        nums = [number(c) for c in cells]
        return f"{min(nums)}-{max(nums)}"

    def fraction(c):
        return number(c) / int(c.split("/")[1])

    mvg = "goal_schedule=mvg:20"
    prose = _between("### What the studies show, as measured",
                      "### Where might hierarchy pay")
    regions = held("bn_regions", "bottleneck", seven)
    avoid = held("bn_avoid_collision_region", "bottleneck", seven)
    goals_map = {c: cell[("tn_map_goals", c)] for c in
                 [f"{s} {k}" for s in eight for k in ("bottleneck", "full")]}
    not_all = [c for c, v in goals_map.items() if v != "20/20"]
    assert not_all == ["sensor_noise=0.3 full"] and goals_map[not_all[0]] == "19/20"
    d4_full = cell[("tn_map_goals", "depth=4 full")]
    fails = int(d4_full.split("/")[1]) - number(d4_full)
    phrases = [
        f"for {counts(held('bn_turns', 'bottleneck', eight))} of 20 bottleneck champions "
        f"(default, dt_ms=64, slip, sensor_noise=0.1, dt_ms=64 with slip, sensor_noise=0.3) and "
        f"for {cell[('bn_turns', 'depth=4 bottleneck')].replace('/', ' of ')} testable ones "
        f"on the 16-goal maze",
        f"for {counts(held('lower_level_alone', 'bottleneck', seven))} of 20 bottleneck "
        f"champions (default, dt_ms=64, slip, sensor_noise=0.1, dt_ms=64 with slip, "
        f"sensor_noise=0.3, depth=4)",
        f"half or more of the champions on the 8-goal maze ({_and(avoid[:-1])}), for fewer "
        f"than half on the 16-goal one ({avoid[-1]})",
        f"for {span(regions[:-1])} of 20 bottleneck champions on the 8-goal maze and "
        f"{number(regions[-1])} of 20 on the 16-goal one",
        f"for {span(held('cut_lower_similar', 'bottleneck', seven + [mvg]))} of 20 champions in "
        f"every study",
        f"(bottleneck {_and(held('tn_first_turn_order', 'bottleneck', seven))} on the 16-goal "
        f"maze; full {_and(held('tn_first_turn_order', 'full', seven))}; full11 "
        f"only half, {cell[('tn_first_turn_order', 'default full11')]})",
        f"(bottleneck {_and(held('tn_hierarchy', 'bottleneck', seven), ', ')}; full "
        f"{_and(held('tn_hierarchy', 'full', seven), ', ')}; full11 "
        f"{cell[('tn_hierarchy', 'default full11')]})",
        f"(bottleneck {cell[('tn_second_turn_order', 'depth=4 bottleneck')]}, full "
        f"{cell[('tn_second_turn_order', 'depth=4 full')]})",
        f"fails for {fails} of {d4_full.split('/')[1]} full champions on the 16-goal maze "
        f"(bottleneck {cell[('tn_map_goals', 'depth=4 bottleneck')]}, full11 "
        f"{cell[('tn_map_goals', 'depth=4 full11')]}, three-level "
        f"{cell[('tn_map_goals', 'depth=4 three-level')]}, bottleneck15 "
        f"{cell[('tn_map_goals', 'depth=4 bottleneck15')]})",
        f"fails for one masked champion in each of the default and connection-cost studies "
        f"({cell[('tn_map_goals', 'default masked')]} each)",
        f"the BNs track the turns for {number(cell[('bn_turns', f'{mvg} bottleneck')])} of 20, "
        f"Fig. 4's three regions hold for {number(cell[('bn_regions', f'{mvg} bottleneck')])}, "
        f"the lower level alone avoids walls for "
        f"{number(cell[('lower_level_alone', f'{mvg} bottleneck')])}, Fig. 5 for "
        f"{number(cell[('cut_lower_similar', f'{mvg} bottleneck')])}; the TN maps are ordered "
        f"by the first turn for "
        f"{cell[('tn_first_turn_order', f'{mvg} bottleneck')].replace('/', ' of ')} testable "
        f"(full {cell[('tn_first_turn_order', f'{mvg} full')]})",
        f"Its TN map is ordered by the first turn for "
        f"{cell[('tn_first_turn_order', 'default full11')].replace('/', ' of ')} testable "
        f"champions (bottleneck {cell[('tn_first_turn_order', 'default bottleneck')]}, full "
        f"{cell[('tn_first_turn_order', 'default full')]}), by first and second turn together "
        f"for {cell[('tn_hierarchy', 'default full11')].replace('/', ' of ')}"]
    assert min(map(fraction, avoid[:-1])) >= 0.5 > fraction(avoid[-1])  # the words' reading
    assert fraction(cell[("tn_first_turn_order", "default full11")]) == 0.5  # "only half"
    assert cell[("tn_map_goals", "connection_cost=0.1 masked")] == \
        cell[("tn_map_goals", "default masked")] == "19/20"
    for phrase in phrases:
        assert phrase in prose, phrase


def test_time_scales_prose_quotes_the_study_claims():
    """The time constants the README's prose quotes (Fig. 7: motor neurons selected fast but
    not memoryless, BN and TN time constants against unselected genes, the order of the
    medians) are the study claims' values, at the precision quoted."""
    from engine.screen import holm

    seven = STUDIES[:7]
    assert seven[-1] == "depth=4"
    claims = {s: _study_claims_by_key(s) for s in STUDIES}

    def values(key, studies):
        return [claims[s][key]["values"] for s in studies]

    def span(vs, f=".0f"):
        return f"{min(vs):{f}}-{max(vs):{f}}"

    fast = values("tau_motor_selected_fast", seven)
    memory = values("motor_memoryless", seven)
    bn = values("tau_bn_selected_slow", seven)
    tn = {s: claims[s]["tau_tn_selected_slow"]["values"] for s in seven}
    assert all(v["holds"] for v in fast) and not any(v["holds"] for v in memory + bn)
    assert all(v["median"] > v["threshold"] for v in memory)  # "never <= 3.2"

    def tn_text(s, first=""):  # p to two places from 0.1, two figures below
        p = tn[s]["p"]
        return f"({first}{tn[s]['median']:.0f}, p = {p:.2f})" if p >= 0.1 else \
            f"({first}{tn[s]['median']:.0f}, p = {p:.2g})"

    slow = [s for s in seven if tn[s]["holds"]]
    assert slow == ["dt_ms=64", "sensor_noise=0.1", "depth=4"]
    order = {s: c["tau_order"] for s, c in claims.items() if "tau_order" in c}  # bottlenecks
    assert [s for s in order if not order[s]["holds"]] == ["sensor_noise=0.3",
                                                           "goal_schedule=mvg:20"]
    mvg = claims["goal_schedule=mvg:20"]
    m_fast = mvg["tau_motor_selected_fast"]["values"]
    both = [(st, k) for st in seven for k in ("bottleneck", "full")]
    slower = [claims[st][f"tn_slower_than_motor_{k}"]["values"] for st, k in both]
    assert all(v["holds"] for v in slower)
    cell = _claims_cells()
    per_champion = [int(cell[("tn_slower_than_motor", f"{st} {k}")].split("/")[0])
                    for st, k in both]
    largest = [claims[st][f"tn_largest_{k}"]["values"] for st, k in both
               if claims[st][f"tn_largest_{k}"]["values"]["holds"]]
    assert [(st, k) for st, k in both if claims[st][f"tn_largest_{k}"]["values"]["holds"]] \
        == [("dt_ms=64", "bottleneck")] and len(both) == 14  # "one of fourteen"
    mvg_slower = [mvg[f"tn_slower_than_motor_{k}"]["values"]["p"]
                  for k in ("bottleneck", "full", "masked")]
    assert all(mvg[f"tn_slower_than_motor_{k}"]["values"]["holds"]
               for k in ("bottleneck", "full", "masked"))
    largest_p = [claims[st][f"tn_largest_{k}"]["values"]["p"] for st, k in both]
    tn_all = {s: claims[s]["tau_tn_selected_slow"]["values"]["p"] for s in STUDIES
              if s != "connection_cost=0.1"}  # its bottleneck runs are the default study's
    assert len(tn_all) == 8
    tn_holm = dict(zip(tn_all, holm(list(tn_all.values()))))
    assert f"{tn_holm['dt_ms=64']:.2g}" == f"{tn_holm['depth=4']:.2g}"  # "0.012 each"
    assert [s for s, q in tn_holm.items() if q < 0.05] == ["dt_ms=64", "depth=4"]
    prose = _between("### What the studies show, as measured",
                      "### Where might hierarchy pay")
    for phrase in (
            f"(median of the champions' means {span([v['median'] for v in fast[:6]])} on the "
            f"8-goal maze, {fast[6]['median']:.0f} on the 16-goal one; p <= "
            f"{_at_most(max(v['p'] for v in fast))})",
            f"here the median motor tau is {span([v['median'] for v in memory[:6]])} on the "
            f"8-goal maze, {memory[6]['median']:.1f} on the 16-goal one, and never <= "
            f"{memory[0]['threshold']:.1f})",
            f"BN time constants are indistinguishable from unselected ones in every study "
            f"(median {span([v['median'] for v in bn])}, p {span([v['p'] for v in bn], '.2f')})",
            f"TN time constants are selected slow only with dt_ms=64 "
            f"{tn_text('dt_ms=64', 'median ')}, sensor_noise=0.1 {tn_text('sensor_noise=0.1')} "
            f"and on the 16-goal maze {tn_text('depth=4')}, not under the defaults "
            f"{tn_text('default')}, slip {tn_text('slip=0.1')}, slip with the larger step "
            f"{tn_text('dt_ms=64,slip=0.1')} or sensor_noise=0.3 {tn_text('sensor_noise=0.3')}",
            f"the bottleneck network's median BN tau "
            f"({order['sensor_noise=0.3']['values']['BN']:.1f}) is above its median TN tau "
            f"({order['sensor_noise=0.3']['values']['TN']:.1f})",
            f"Motor neurons are selected fast (median of the champions' means "
            f"{m_fast['median']:.1f}, p = {_sci(m_fast['p'])}) and are not memoryless (median "
            f"{mvg['motor_memoryless']['values']['median']:.1f}); BN and TN time constants are "
            f"not selected slow "
            f"({mvg['tau_bn_selected_slow']['values']['median']:.1f}, p = "
            f"{mvg['tau_bn_selected_slow']['values']['p']:.2f}; "
            f"{mvg['tau_tn_selected_slow']['values']['median']:.1f}, p = "
            f"{mvg['tau_tn_selected_slow']['values']['p']:.2f})",
            f"(BN {order['goal_schedule=mvg:20']['values']['BN']:.1f} above TN "
            f"{order['goal_schedule=mvg:20']['values']['TN']:.1f})",
            f"than motor neurons in every study for both networks (paired t-test p <= "
            f"{_at_most(max(v['p'] for v in slower))}; per champion in {span(per_champion)} of "
            f"20)",
            f"more often than chance only in one of fourteen cases (dt_ms=64, "
            f"bottleneck: {largest[0]['count']} of 20, p = {largest[0]['p']:.1g}), about what "
            f"chance gives in fourteen tests (Holm's correction over them: "
            f"{min(holm(largest_p)):.2f})",
            f"over the eight 20-run studies (modularly varying goals: p = "
            f"{tn_all['goal_schedule=mvg:20']:.2f}), Holm's correction keeps dt_ms=64 and the "
            f"16-goal maze ({tn_holm['dt_ms=64']:.2g} each), not sensor_noise=0.1 "
            f"({tn_holm['sensor_noise=0.1']:.2g})",
            f"(paired p <= {_at_most(max(mvg_slower))} for bottleneck, full and masked)"):
        assert phrase in prose, phrase


def test_interference_and_learning_prose_quotes_the_study_claims():
    """The README's prose on interference (3.2.4) and on learning speed (4.6) quotes the study
    claims' values: the correlations and their p, the medians of the generations to 3-6 goals
    and their Wilcoxon p before and after Holm's correction."""
    claims = {s: _study_claims_by_key(s) for s in STUDIES}
    seven, mvg = STUDIES[:7], "goal_schedule=mvg:20"
    inter = [claims[s]["interference"]["values"] for s in seven]
    assert all(v["holds"] for v in inter) and claims[mvg]["interference"]["values"]["holds"]
    full11 = claims["default"]["interference_full11"]["values"]
    m = claims[mvg]["interference"]["values"]
    learn = {s: claims[s]["learning_faster"]["values"]["per_k"] for s in seven + [mvg]}
    assert not any(claims[s]["learning_faster"]["values"]["holds"] for s in seven + [mvg])

    def smallest_holm(studies):
        return min(k["p_holm"] for s in studies for k in learn[s].values())

    d5, n6 = learn["depth=4"]["5"], learn["sensor_noise=0.3"]["6"]
    prose = _between("### What the studies show, as measured",
                      "### Where might hierarchy pay")
    for phrase in (
            f"(mean correlation {min(v['mean_a'] for v in inter):.3f}-"
            f"{max(v['mean_a'] for v in inter):.3f} against {min(v['mean_b'] for v in inter):.3f}"
            f"-{max(v['mean_b'] for v in inter):.3f}, paired Wilcoxon p <= "
            f"{_at_most(max(v['p'] for v in inter))})",
            f"(default study: {full11['mean_a']:.3f} against {full11['mean_b']:.3f}, p = "
            f"{full11['p']:.2g})",
            f"Interference is lower in the bottleneck network ({m['mean_a']:.3f} against "
            f"{m['mean_b']:.3f}, p = {_sci(m['p'])})",
            f"(the smallest Holm-corrected Wilcoxon p is {smallest_holm(STUDIES[:6]):.2f} in the "
            f"six 8-goal studies of fixed goals, "
            f"{smallest_holm(['goal_schedule=mvg:20']):.2g} under modularly varying goals, "
            f"{smallest_holm(['depth=4']):.2f} on the 16-goal maze)",
            f"(5 goals after a median of {d5['median_b']:g} generations against "
            f"{d5['median_a']:g}; Wilcoxon p = {d5['p']:.1g} before the correction for four "
            f"thresholds, {d5['p_holm']:.2f} after)",
            f"(6 goals after {n6['median_b']:g} against {n6['median_a']:g}, a run that never "
            f"reaches them counted as 201; p = {n6['p']:.2g} before the correction, "
            f"{n6['p_holm']:.2f} after)",
            "(medians " + _and([f"{learn[mvg][k]['median_b']:g}" for k in "3456"])
            + " generations against "
            + _and([f"{learn[mvg][k]['median_a']:g}" for k in "3456"])
            + f"; the smallest Holm p {smallest_holm([mvg]):.2g})"):
        assert phrase in prose, phrase


def test_screen_prose_quotes_the_screen():
    """The README's bullet on the screen quotes the screen's own differences, intervals and
    Holm p, at the precision quoted."""
    screen = json.loads((ROOT / "genomes" / "screen" / "screen.json").read_text())
    row = {r["label"]: r for r in screen["rows"]}
    assert screen["complete"] and screen["holm_over"] == len(row) == 12

    def d(label):
        return f"{row[label]['difference']:+.2f}"

    def ci(label):
        lo, hi = row[label]["ci95"]
        return f"[{lo:+.2f}, {hi:+.2f}]"

    prose = _between("- **Where hierarchy pays, the screen", "The shipped champions are chosen")
    n10 = row["net_substeps=10"]
    margin = row["sensor_noise=0.3"]["difference"] - row["corridor_width_mm=120"]["difference"]
    assert all(r["p_holm"] == 1.0 for r in row.values())  # "every Holm p (over all 12) is 1"
    for phrase in (
            f"At {screen['runs']} pairs x {screen['generations']} generations the bottleneck "
            f"network is ahead under the defaults ({d('default')} goals [95 % CI "
            f"{ci('default')[1:]}), with slip and the larger step together "
            f"({d('dt_ms=64,slip=0.1')} {ci('dt_ms=64,slip=0.1')}) and on the 16-goal maze "
            f"({d('depth=4')} of 16 {ci('depth=4')})",
            f"the fully connected network is ahead with F_OA over the steps run "
            f"({d('f_oa_norm=steps_run')}), motor noise kept on "
            f"({d('motor_noise_schedule=always')}), a weight grid that holds 0 "
            f"({d('weight_grid=zero')}), sensor noise 0.2 ({d('sensor_noise=0.2')}) and 0.3 "
            f"({d('sensor_noise=0.3')}), 120 mm corridors ({d('corridor_width_mm=120')}), 3 "
            f"network sub-steps ({d('net_substeps=3')}), 10 sub-steps ({d('net_substeps=10')} "
            f"{ci('net_substeps=10')}, p = {n10['p']:.2g}) and the longer segments "
            f"({d('segment_lengths_mm=675:900:600:375')})",
            "every Holm p (over all 12) is 1",
            f"`dt_ms=64,slip=0.1` ({d('dt_ms=64,slip=0.1')}) and `sensor_noise=0.3` "
            f"({d('sensor_noise=0.3')}, ahead of 120 mm corridors, {d('corridor_width_mm=120')}, "
            f"by {margin:g} goals"):
        assert phrase in prose, phrase
    assert screen["confirm"] == ["dt_ms=64,slip=0.1", "sensor_noise=0.3", "depth=4"]


def test_the_confirmations_overlap_with_the_screen_and_are_also_given_on_fresh_seeds():
    """A full study's seeds 1-8 are its screen reading's runs carried on (the README says so):
    every screen run's best goals per generation are the first of the full run's; and the
    differences on the seeds the screen never saw are the runs' own."""
    from engine.study_stats import paired_difference

    prose = _between("- **Where hierarchy pays, the screen", "The shipped champions are chosen")
    quoted = []
    for label in ("dt_ms=64,slip=0.1", "sensor_noise=0.3", "depth=4"):
        full = json.loads((ROOT / "genomes" / "replication" / label / "runs.json").read_text())
        screen = json.loads((ROOT / "genomes" / "screen" / label / "runs.json").read_text())
        by = {(r["kind"], r["seed"]): r for r in full}
        assert len(screen) == 16 and {r["seed"] for r in screen} == set(range(1, 9))
        for r in screen:
            assert by[r["kind"], r["seed"]]["best_goals"][:100] == r["best_goals"]
        fresh = [s for s in range(9, 21)]
        d = paired_difference(
            [by["bottleneck", s]["result"]["goals_reevaluated_mean"] for s in fresh],
            [by["full", s]["result"]["goals_reevaluated_mean"] for s in fresh])
        quoted.append(f"{d['mean']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}] "
                      f"(p = {d['p']:.2g})")
    assert (f"the differences are {quoted[0]} for `dt_ms=64,slip=0.1`, {quoted[1]} for "
            f"`sensor_noise=0.3` and {quoted[2]} on the 16-goal maze") in prose
    assert "for all 16 runs of each of the three" in prose


def test_model_md_quotes_how_little_pairing_by_seed_correlates():
    import numpy as np

    rs = []
    for name in STUDIES:
        if name == "connection_cost=0.1":  # its bottleneck and full runs are the default's
            continue
        runs = json.loads((ROOT / "genomes" / "replication" / name / "runs.json").read_text())
        by = {(r["kind"], r["seed"]): r["result"]["goals_reevaluated_mean"] for r in runs}
        rs.append(np.corrcoef([by["bottleneck", s] for s in range(1, 21)],
                              [by["full", s] for s in range(1, 21)])[0, 1])
    assert len(rs) == 8
    model = _flat((ROOT / "docs" / "MODEL.md").read_text())
    assert (f"(r from {min(rs):+.2f} to {max(rs):+.2f} over the eight 20-run studies of the "
            f"README, {np.mean(rs):.2f} on average)") in model


def test_shipped_champions_prose_names_the_shipped_files():
    """The README's paragraph on the shipped champions names, for every genomes/*-best.json,
    the study and seed it was shipped from and its goals on re-evaluation."""
    import re

    from engine.genome_file import load_genome

    prose = _between("The shipped champions are chosen by one rule", "### Where might hierarchy")
    named = {m[1]: (m[2], int(m[3]), m[4]) for m in re.finditer(
        r"`genomes/([\w-]+)-best\.json` \(([^ ]+) seed (\d+), ([\d.]+)", prose)}
    shipped = sorted(f.name[:-len("-best.json")] for f in (ROOT / "genomes").glob("*-best.json"))
    assert sorted(named) == shipped
    for kind, (study, seed, goals) in named.items():
        g = load_genome(ROOT / "genomes" / f"{kind}-best.json")
        assert g.origin["shipped_from"] == f"replication/{study}/{kind}-{seed:02d}", kind
        assert f"{g.result['goals_reevaluated_mean']:.1f}" == goals, kind


def test_goal_differences_prose_quotes_the_studies():
    """The paired differences in goals that the README's prose quotes for claim 3.1 (the
    bottleneck network reaches more goals), for the varying-goals study and for Fig. 7's
    third network are the studies' own, at the precision quoted."""
    prose = _between("### What the studies show, as measured",
                      "### Where might hierarchy pay")
    st = {name: _study(name) for name in STUDIES}

    def bf(name, ci=""):
        return _interval(st[name], "bottleneck", "full", ci)

    phrases = [f"are {bf('default', '95 % CI ')} (default), {bf('dt_ms=64')} (dt_ms=64), "
               f"{bf('slip=0.1')} (slip=0.1), {bf('sensor_noise=0.1')} (sensor_noise=0.1), "
               f"{bf('dt_ms=64,slip=0.1')} (dt_ms=64 with slip=0.1,",
               f"and {bf('sensor_noise=0.3')} (sensor_noise=0.3, the second pick, p = "
               f"{_pair(st['sensor_noise=0.3'], 'bottleneck', 'full')[0]['p']:.2g}:"]
    for name, tail in (("depth=4", " of 16 (p = "), ("goal_schedule=mvg:20", " (p = ")):
        p = _pair(st[name], "bottleneck", "full")[0]["p"]
        mb, mf = (st[name]["kinds"][k]["goals_reevaluated"]["mean"] for k in ("bottleneck", "full"))
        ci = "95 % CI " if name != "depth=4" else ""
        phrases.append(f"{bf(name, ci)}{tail}{p:.2g}; {mb:.2f} against {mf:.2f} goals")
    d = st["default"]
    phrases.append(f"it reaches {_goals(d, 'full11')} goals")
    phrases.append(f"bottleneck - full11 "
                   f"{_diff(d, 'bottleneck', 'full11', '95 % CI ', then=' (')}), "
                   f"full - full11 {_diff(d, 'full', 'full11', then=' (')})")
    for phrase in phrases:
        assert phrase in prose, phrase
    # the summary at the top: every interval holds 0 and excludes +2.8; the largest upper
    # bounds on the 8-goal maze and on the 16-goal one
    eight = [n for n in STUDIES if n != "connection_cost=0.1"]  # its B and F: the default's
    ci = {n: _pair(st[n], "bottleneck", "full")[0]["ci95"] for n in eight}
    assert len(ci) == 8 and all(lo < 0 < hi < 2.8 for lo, hi in ci.values())
    top8 = max(hi for n, (lo, hi) in ci.items() if n != "depth=4")
    assert (f"every 95 % interval of the difference holds 0 and excludes the paper's +2.8 "
            f"goals, though an advantage of up to {top8:.2f} goals ({ci['depth=4'][1]:.2f} of "
            f"16 on the 16-goal maze) is not excluded") in _top()


def test_evolvable_connections_prose_quotes_its_three_studies():
    """The figures the README's prose quotes for the masked network (its bullet in Beyond the
    paper) are those of the default, connection-cost and varying-goals studies."""
    from engine.screen import holm

    default, cost = _study("default"), _study("connection_cost=0.1")
    mvg = _study("goal_schedule=mvg:20")
    bullet = _between("- **Does a bottleneck emerge by itself?",
                       "- **Do three levels carry longer sequences?**")

    def graph(study, key):
        g = study["kinds"]["masked"]["graph"][key]
        return f"{g['mean']:.2f} +- {g['sd']:.2f}"

    def speed(kind):
        g = mvg["kinds"][kind]["adaptation"]["per_run_mean"]
        return f"{g['mean']:.2f} +- {g['sd']:.2f}"

    p_mvg = holm([mvg["pairs"][k]["goals_reevaluated"]["p"]
                  for k in ("bottleneck-full", "bottleneck-masked", "full-masked")])
    adapt = {k: mvg["kinds"][k]["adaptation"] for k in ("bottleneck", "full", "masked")}

    zero = [sum(1 for v in a["speeds"] if v == 0) / a["switches"] for a in adapt.values()]
    assert all(0.3 <= f <= 0.37 for f in zero), zero  # "about a third"

    for phrase in (
            f"in a Kaplan-Meier median of {adapt['bottleneck']['median_speed']:g} generations "
            f"(bottleneck), {adapt['full']['median_speed']:g} (full) and "
            f"{adapt['masked']['median_speed']:g} (masked), at once in about a third of the "
            f"switches (" + _and([f"{sum(1 for v in a['speeds'] if v == 0)} of {a['switches']}"
                                  for a in adapt.values()])
            + " informative switches; " + _and([str(a["censored"]) for a in adapt.values()])
            + " never within their period)",
            f"The masked network reaches {_goals(default, 'masked')} goals, with no "
            f"difference detected from the bottleneck network (bottleneck - masked "
            f"{_diff(default, 'bottleneck', 'masked', '95 % CI ')}) or the fully connected "
            f"one (full - masked {_diff(default, 'full', 'masked')};",
            f"the champions keep fewer connections, {graph(cost, 'connections')},",
            f"It reaches {_goals(cost, 'masked')} goals (bottleneck - masked "
            f"{_diff(cost, 'bottleneck', 'masked')}; full - masked "
            f"{_diff(cost, 'full', 'masked')})",
            f"the masked champions keep {graph(mvg, 'connections')} connections",
            f"the runs' mean speeds ({speed('bottleneck')}, {speed('full')} and "
            f"{speed('masked')} generations)",
            f"The masked network has the highest mean under this schedule, "
            f"{_goals(mvg, 'masked')}: ahead of the bottleneck network by "
            f"{_diff(mvg, 'masked', 'bottleneck', p='.1g', paired='paired ', then=' (')} "
            f"before any correction for the three pairs, {p_mvg[1]:.1g} after Holm's, so not "
            f"a finding) and of the full one by {_diff(mvg, 'masked', 'full', then=' (')})"):
        assert phrase in bullet, phrase


def test_three_level_prose_quotes_the_16_goal_study():
    """The figures the README's prose quotes for the three-level study (its bullet in Beyond
    the paper and the summary at the top) are the depth=4 study's, at the precision quoted."""
    from engine.screen import holm

    s = _study("depth=4")
    goals = {k: v["goals_reevaluated"] for k, v in s["kinds"].items()}
    pairs = s["pairs"]

    tl, b15, f11 = "three-level", "bottleneck15", "full11"
    learn_b15 = pairs[f"{tl}-{b15}"]["learning"]
    learn_f11 = pairs[f"{f11}-{tl}"]["learning"]
    adjusted = holm([pairs[f"{tl}-{b15}"]["goals_reevaluated"]["p"],
                     pairs[f"{f11}-{tl}"]["goals_reevaluated"]["p"],
                     pairs[f"bottleneck-{tl}"]["goals_reevaluated"]["p"]])
    holm_b15 = holm([learn_b15[k]["wilcoxon_p"] for k in ("3", "4", "5", "6")])
    holm_f11 = holm([learn_f11[k]["wilcoxon_p"] for k in ("3", "4", "5", "6")])
    bullet = _between("- **Do three levels carry longer sequences?**",
                       "- **Is the TN map fractal?**")
    for phrase in (
            f"three-level reaches {_goals(s, tl)} goals, against {_goals(s, b15)} for "
            f"bottleneck15 (three-level - bottleneck15 "
            f"{_diff(s, tl, b15, '95 % CI ', '.1g', 'paired ')}), {_goals(s, f11)} for full11 "
            f"({_diff(s, tl, f11)}) and {_goals(s, 'bottleneck')} for the 11-neuron "
            f"bottleneck network ({_diff(s, tl, 'bottleneck')})",
            "Holm's correction gives " + _and([f"{q:.2g}" for q in adjusted]),
            f"median generations to first reach 5 and 6 goals {learn_b15['5']['median_a']:g} "
            f"and {learn_b15['6']['median_a']:g} (never, within 200) against "
            f"{learn_b15['5']['median_b']:g} and {learn_b15['6']['median_b']:g} for bottleneck15 "
            f"(Wilcoxon p = {learn_b15['5']['wilcoxon_p']:.2g} and "
            f"{learn_b15['6']['wilcoxon_p']:.2g}) and {learn_f11['5']['median_a']:g} and "
            f"{learn_f11['6']['median_a']:g} for full11 (p = {learn_f11['5']['wilcoxon_p']:.3f} "
            f"and {learn_f11['6']['wilcoxon_p']:.2g})",
            "Holm's correction over the four thresholds (3-6 goals) gives "
            f"{holm_b15[2]:.1g} and {holm_b15[3]:.1g} against bottleneck15, "
            f"{holm_f11[2]:.2g} and {holm_f11[3]:.2g} against full11",
            f"bottleneck15 - bottleneck {_diff(s, b15, 'bottleneck')}",
            f"full11 - bottleneck15 {_diff(s, f11, b15)}"):
        assert phrase in bullet, phrase
    assert learn_b15["6"]["median_a"] > s["generations"]  # "never, within 200"
    summary = _top()
    assert (f"({goals[tl]['mean']:.2f} against {goals[b15]['mean']:.2f} of 16 for a two-level "
            f"network of the same 15 neurons, paired p = "
            f"{pairs[f'{tl}-{b15}']['goals_reevaluated']['p']:.1g})") in summary


def test_studies_table_is_the_studies_output():
    assert _block("studies-table") == studies_table()


def test_claims_table_is_the_cached_study_claims():
    claims = {}
    for s in STUDIES:
        folder = ROOT / "genomes" / "replication" / s
        before = (folder / "claims.json").stat().st_mtime_ns
        claims[s] = study_claims(folder)
        # the cache is valid for the shipped champions: nothing was recomputed
        assert (folder / "claims.json").stat().st_mtime_ns == before
    assert _block("claims-table") == fractions_markdown(claims)


def write() -> None:
    """Rewrite the README's tables from the shipped studies."""
    path = ROOT / "README.md"
    text = path.read_text()
    for name, table in (("studies-table", studies_table()), ("beyond-table", beyond_table()),
                        ("claims-table", claims_table()),
                        ("tn-dimension-table", tn_dimension_table()),
                        ("screen-table", screen_table())):
        text, n = re.subn(rf"<!-- {name} -->\n.*?<!-- /{name} -->",
                          lambda m, t=table, b=name: f"<!-- {b} -->\n{t}<!-- /{b} -->", text,
                          flags=re.S)
        if n != 1:
            raise SystemExit(f"README has {n} {name} blocks, not 1")
    path.write_text(text)


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/test_readme_tables.py --write")
    write()


def test_the_shipped_champions_tn_dimensions_are_their_kept_estimates():
    """The README's figures for the shipped bottleneck and full champions' TN-map dimension are
    the kept estimates in docs/tn-dimension/, each of the genome file shipped today (its
    SHA-256): a champion shipped anew must be estimated anew."""
    import hashlib

    prose = _flat((ROOT / "README.md").read_text())
    for kind in ("bottleneck", "full"):
        rec = json.loads((ROOT / "docs" / "tn-dimension" / f"{kind}-best.json").read_text())
        genome = ROOT / "genomes" / f"{kind}-best.json"
        assert rec["genome_sha256"] == hashlib.sha256(genome.read_bytes()).hexdigest(), kind
        r = rec["result"]
        assert (r["max_points"], r["seed"], len(r["eps"]), r["window"]) == (
            200_000, 0, 6, [-10.0, 10.0, -10.0, 10.0])
        slopes = ", ".join(f"{v:.2f}" for v in r["local_slopes"])
        phrase = (f"{r['alpha']:.3f} +- {r['alpha_se']:.3f} over the whole range (dimension "
                  f"{r['boundary_dimension']:.2f}), {r['alpha_fine']:.3f} +- "
                  f"{r['alpha_fine_se']:.3f} at fine scales (dimension "
                  f"{r['boundary_dimension_fine']:.2f}), local slopes {slopes}")
        assert phrase in prose, (kind, phrase)
