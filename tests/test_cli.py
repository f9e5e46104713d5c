"""Usage errors of the ``ctrnn-lab`` command line name the command they belong to."""

import pytest

from app.cli import main


@pytest.mark.parametrize("argv, prog", [
    (["--bogus"], "ctrnn-lab"),
    (["tn-map", "genomes/bottleneck-best.json", "--bogus"], "ctrnn-lab tn-map"),
    (["bench", "--quick", "--bogus", "x"], "ctrnn-lab bench"),
    (["genome", "show", "genomes/bottleneck-best.json", "--bogus"], "ctrnn-lab genome show"),
])
def test_an_unknown_option_is_reported_by_its_own_command(argv, prog, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    extra = " ".join(argv[argv.index("--bogus"):])
    assert err == f"{prog}: error: unrecognized arguments: {extra} (see {prog} --help)"


def test_a_missing_argument_points_at_the_commands_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["tn-dimension"])
    assert exit_.value.code == 2
    assert "(see ctrnn-lab tn-dimension --help)" in capsys.readouterr().err


@pytest.mark.parametrize("steps", [1, 5, 20, 21, 606, 982, 2000])
def test_trace_prints_about_20_evenly_spaced_rows_and_the_last_step(steps):
    from app.commands.analysis import trace_rows

    rows = trace_rows(steps)
    assert rows[0] == 0 and rows[-1] == steps - 1 and rows == sorted(set(rows))
    assert len(rows) == min(steps, 21) or (steps <= 20 and len(rows) == steps)
    gaps = {b - a for a, b in zip(rows[:-2], rows[1:-1])}
    assert len(gaps) <= 1  # evenly spaced but for the last


def test_serve_on_a_folder_of_studies_points_at_one(tmp_path):
    """``serve --genome-dir`` of a folder without genome files but with sub-folders that hold
    some (the studies' parent folder) says which to give instead."""
    import shutil
    from pathlib import Path

    from app.commands.serve import _subfolder_hint

    root = Path(__file__).resolve().parents[1]
    for name in ("a-study", "default"):
        (tmp_path / name).mkdir()
        shutil.copy(root / "genomes" / "bottleneck-best.json", tmp_path / name / "g.json")
    (tmp_path / "empty").mkdir()
    hint = _subfolder_hint(tmp_path)
    assert hint == (f"; its sub-folders hold some: try --genome-dir {tmp_path / 'default'} "
                    "(or one of its 1 other sub-folders)")
    assert _subfolder_hint(tmp_path / "empty") == ""


def _options(parser, name="ctrnn-lab"):
    """(command, option) for every option of every sub-command."""
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for k, sp in a.choices.items():
                yield from _options(sp, f"{name} {k}")
        elif a.option_strings:
            yield name, a


def test_every_option_with_a_default_says_it_in_its_help():
    """README: every command's --help lists its options with their defaults. An option whose
    default is a value (not None, an empty list or a switch's False) says it."""
    import argparse

    from app.cli import build_parser

    silent = []
    for command, a in _options(build_parser()):
        if isinstance(a, (argparse._HelpAction, argparse._VersionAction,
                          argparse._StoreTrueAction)) or a.required:
            continue
        if a.default in (None, [], False):
            continue
        if "default" not in (a.help or ""):
            silent.append(f"{command} {a.option_strings[0]} (default {a.default!r})")
    assert not silent, silent


@pytest.mark.parametrize("argv, prog, usage", [
    (["tn-map", "genomes/bottleneck-best.json", "--grid", "3", "--seed", "3"],
     "ctrnn-lab tn-map", True),
    (["genome", "import", "--net", "bottleneck", "--bits", "0101", "--out", "x.json"],
     "ctrnn-lab genome import", False),
])
def test_a_commands_own_error_names_it_and_a_usage_error_points_at_its_help(
        argv, prog, usage, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if argv[0] == "tn-map":
        from pathlib import Path
        argv[1] = str(Path(__file__).resolve().parent.parent / argv[1])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{prog}: error: ")
    assert err.endswith(f"(see {prog} --help)") == usage, err
