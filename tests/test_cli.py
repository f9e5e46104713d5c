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
