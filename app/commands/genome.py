"""``ctrnn-lab genome import|show``: genome files from raw bit strings, and what they hold."""

from __future__ import annotations

import json
from pathlib import Path

from app.commands import CommandError

MAX_BITS_FILE_BYTES = 1_000_000  # a bit string of any network, with room for whitespace


def register(sub) -> None:
    """Add ``genome import`` and ``genome show`` to the command line's sub-parsers."""
    from engine.network import NETWORK_KINDS

    p = sub.add_parser("genome", help="import a raw bit string, or show a genome file")
    gsub = p.add_subparsers(dest="genome_command", metavar="ACTION")
    imp = gsub.add_parser("import",
                          help="a raw bit string (layout: MODEL.md section 4) -> genome file")
    imp.add_argument("--net", required=True, choices=list(NETWORK_KINDS))
    imp.add_argument("--bits", required=True,
                     help="the bit string, or @FILE to read it from a file")
    imp.add_argument("--out", required=True, help="genome file to write (JSON)")
    imp.add_argument("--set", dest="assignments", action="append", default=[],
                     metavar="NAME=VALUE", help="a condition the genome was evolved under")
    imp.add_argument("--force", action="store_true", help="overwrite an existing file")
    imp.set_defaults(func=run_import)
    show = gsub.add_parser("show", help="kind, conditions, parameters and the 12 sessions")
    show.add_argument("file")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.set_defaults(func=run_show)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_import(args) -> int:
    """``genome import``: write a genome file from a raw bit string; the exit status."""
    from engine.conditions import ConditionError, Conditions
    from engine.genome import bits_from_string
    from engine.genome_file import Genome, read_regular_file, save_genome

    text = args.bits
    if text.startswith("@"):
        try:  # a regular file only: a FIFO or a device is refused before a read could block
            data = read_regular_file(text[1:], MAX_BITS_FILE_BYTES, "bit-string file")
            text = data.decode("utf-8")
        except OSError as e:
            raise CommandError(f"cannot read {text[1:]}: {e.strerror or e}") from None
        except UnicodeDecodeError:
            raise CommandError(f"cannot read {text[1:]}: not UTF-8 text") from None
    try:
        bits = bits_from_string(text, args.net)
    except ValueError as e:
        raise CommandError(str(e)) from None
    try:
        cond = Conditions().with_overrides(args.assignments)
    except ConditionError as e:
        raise CommandError(str(e)) from None
    out = Path(args.out)
    if out.is_dir():
        raise CommandError(f"{out} is a folder: --out names the genome file to write")
    if out.exists() and not args.force:
        raise CommandError(f"{out} exists (use --force to overwrite)")
    try:
        save_genome(Genome(args.net, bits, cond, {"source": "import"}), out)
    except OSError as e:
        raise CommandError(f"cannot write {out}: {e}") from None
    print(f"wrote {out}: {args.net} genome, {bits.size} bits, conditions {cond.label()}")
    return 0


def genome_summary(path: str) -> dict:
    """What ``genome show`` prints: kind, conditions, origin, neurons, the 12 sessions."""
    from engine.evaluate import session_outcomes
    from engine.genome_file import GenomeFileError, load_genome

    try:
        g = load_genome(path)
    except GenomeFileError as e:
        raise CommandError(str(e)) from None
    p = g.params
    top = p.topology
    neurons = [{"index": i, "label": top.neuron_label(i), "role": top.roles[i],
                "tau": float(p.tau[i]), "theta": float(p.theta[i])}
               for i in range(top.n_neurons)]
    sessions = session_outcomes(p, g.conditions)
    return {"file": str(path), "network": g.network, "n_bits": int(g.bits.size),
            "conditions": g.conditions.to_dict(), "origin": g.origin, "result": g.result,
            "neurons": neurons, "w": p.w.tolist(), "ws": p.ws.tolist(), "tn0": p.tn0.tolist(),
            "sessions": sessions,
            "goals_found": sorted({s["goal"] for s in sessions if s["goal"] > 0})}


def run_show(args) -> int:
    """``genome show``: print a genome file's summary (``--json``: one JSON object)."""
    s = genome_summary(args.file)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['file']}: {s['network']} network, {s['n_bits']} bits")
    from engine.conditions import Conditions
    print(f"conditions: {Conditions.from_dict(s['conditions']).label()}")
    if s["origin"]:
        print("origin: " + ", ".join(f"{k}={v}" for k, v in s["origin"].items()))
    print("\nneuron          role        tau     theta")
    for n in s["neurons"]:
        print(f"  {n['index']:2d} {n['label']:<10} {n['role']:<10} {n['tau']:6.2f}  "
              f"{n['theta']:+.3f}")
    print("\nsession  TN1 gamma(0)  TN2 gamma(0)  outcome        steps")
    for r in s["sessions"]:
        o = r["goal"]
        name = f"goal {o} {r['sequence']}" if o > 0 else {0: "timeout", -1: "collision"}[o]
        print(f"  {r['session']:2d}     {r['tn0'][0]:+7.2f}       {r['tn0'][1]:+7.2f}      "
              f"{name:<14} {r['steps']}")
    print(f"\ngoals found (noise off): {len(s['goals_found'])} {s['goals_found']}")
    return 0
