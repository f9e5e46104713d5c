"""Versioned genome files: every malformed file is a clear error; round trips; the CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest

from engine.conditions import Conditions
from engine.constants import MODEL_VERSION
from engine.genome import bits_to_string, decode, n_bits, random_population
from engine.genome_file import (
    Genome,
    GenomeFileError,
    genome_from_dict,
    genome_from_text,
    load_genome,
    save_genome,
)


def make_genome(kind="bottleneck", seed=1, cond=None):
    bits = random_population(kind, 1, np.random.default_rng(seed))[0]
    return Genome(kind, bits, cond or Conditions(), {"source": "test", "seed": seed},
                  {"goals": 3})


def good_dict(kind="bottleneck"):
    return make_genome(kind).to_dict()


def test_save_load_round_trip(tmp_path):
    cond = Conditions().with_overrides({"slip": 0.1, "depth": 4})
    g = make_genome("full", seed=4, cond=cond)
    path = save_genome(g, tmp_path / "g.json")
    back = load_genome(path)
    assert back.network == "full"
    assert np.array_equal(back.bits, g.bits)
    assert back.conditions == cond
    assert back.origin == g.origin and back.result == g.result
    assert back.name == "g"
    p, q = back.params, g.params
    for name in ("tau", "theta", "w", "ws", "tn0"):
        assert np.array_equal(getattr(p, name), getattr(q, name))
    d = json.loads(path.read_text())
    assert d["model_version"] == MODEL_VERSION and d["n_bits"] == 815
    # no temporary files left behind by the atomic write
    assert [f.name for f in tmp_path.iterdir()] == ["g.json"]


def test_expect_network(tmp_path):
    path = save_genome(make_genome("full"), tmp_path / "g.json")
    assert load_genome(path, expect_network="full").network == "full"
    with pytest.raises(GenomeFileError, match="holds a full network, expected bottleneck"):
        load_genome(path, expect_network="bottleneck")


def _broken(**changes):
    d = good_dict()
    for k, v in changes.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return d


@pytest.mark.parametrize("change,message", [
    (dict(model_version="paine-tani-2005/spec-0"), "model version .* differs"),
    (dict(format="something-else"), "not a ctrnn-lab genome file"),
    (dict(format_version=2), "format version 2 is not supported"),
    (dict(network="recurrent"), "unknown network kind 'recurrent'"),
    (dict(n_bits=815), "n_bits is 815 but a bottleneck genome has 835 bits"),
    (dict(bits="01" * 400), "a bottleneck genome has 835 bits, got 800"),
    (dict(bits="2" * 835), "only 0 and 1"),
    (dict(bits=[0, 1] * 10), "'bits' must be a string"),
    (dict(conditions={"gravity": 9.8}), "unknown condition 'gravity'"),
    (dict(conditions={"slip": 5.0}), "bad conditions: slip = 5 is out of range"),
    (dict(conditions="slow"), "bad conditions"),
    # numbers as numbers: a string is a hand edit, not converted behind the reader's back
    (dict(conditions={"dt_ms": "64"}), "dt_ms must be a number in a saved file, got str '64'"),
    (dict(conditions={"depth": True}), "depth must be a number in a saved file, got bool"),
    (dict(conditions={"segment_lengths_mm": "450,600,400,250"}),
     "segment_lengths_mm must be a list of numbers"),
    (dict(conditions={"f_oa_norm": 1}), "f_oa_norm must be a string in a saved file"),
    (dict(origin=[1, 2]), "'origin' must be a JSON object"),
])
def test_bad_fields_name_the_problem(change, message):
    with pytest.raises(GenomeFileError, match=message):
        genome_from_dict(_broken(**change))


def test_parameters_disagreeing_with_the_bits():
    d = good_dict()
    d["parameters"]["tau"][3] += 0.5
    with pytest.raises(GenomeFileError, match="parameters.tau disagrees with the bits"):
        genome_from_dict(d)
    d = good_dict()
    d["parameters"]["w"] = d["parameters"]["w"][:-1]  # wrong shape
    with pytest.raises(GenomeFileError, match="parameters.w disagrees"):
        genome_from_dict(d)
    d = good_dict()
    d["parameters"]["ws"] = "abc"
    with pytest.raises(GenomeFileError, match="parameters.ws is not an array of numbers"):
        genome_from_dict(d)
    # parameters are optional: the bits are what a replay uses
    d = good_dict()
    del d["parameters"]
    assert genome_from_dict(d).network == "bottleneck"


def test_malformed_files(tmp_path):
    with pytest.raises(GenomeFileError, match="not valid JSON"):
        genome_from_text("{not json")
    with pytest.raises(GenomeFileError, match="a genome file is a JSON object"):
        genome_from_text("[1, 2, 3]")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "ctrnn-lab-genome", ')
    with pytest.raises(GenomeFileError, match=r"bad\.json: not valid JSON"):
        load_genome(bad)
    with pytest.raises(GenomeFileError, match="cannot read"):
        load_genome(tmp_path / "missing.json")
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(GenomeFileError, match="cannot read"):
        load_genome(binary)


def test_wrong_model_version_file_is_refused(tmp_path):
    path = save_genome(make_genome(), tmp_path / "old.json")
    d = json.loads(path.read_text())
    d["model_version"] = "paine-tani-2005/spec-0"
    path.write_text(json.dumps(d))
    with pytest.raises(GenomeFileError, match="replaying it would use other physics"):
        load_genome(path)


# --- the command line --------------------------------------------------------------------

def cli(root, *args):
    return subprocess.run([sys.executable, "-m", "app.cli", *args], cwd=root,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_cli_import_and_show_json(root, tmp_path):
    bits = random_population("bottleneck", 1, np.random.default_rng(9))[0]
    text = bits_to_string(bits)
    src = tmp_path / "bits.txt"
    src.write_text(text[:400] + "\n" + text[400:] + "\n")  # whitespace is allowed
    out = tmp_path / "imported.json"
    res = cli(root, "genome", "import", "--net", "bottleneck", "--bits", f"@{src}",
              "--out", str(out), "--set", "slip=0.1")
    assert res.returncode == 0, res.stderr
    g = load_genome(out)
    assert np.array_equal(g.bits, bits) and g.conditions.slip == 0.1
    assert g.origin == {"source": "import"}

    # refuses to overwrite, and names bad input
    again = cli(root, "genome", "import", "--net", "bottleneck", "--bits", text, "--out",
                str(out))
    assert again.returncode == 2 and "exists" in again.stderr
    folder = cli(root, "genome", "import", "--net", "bottleneck", "--bits", text, "--out",
                 str(tmp_path), "--force")  # a folder is never a file to overwrite
    assert folder.returncode == 2 and "is a folder" in folder.stderr, folder.stderr
    short = cli(root, "genome", "import", "--net", "full", "--bits", text, "--out",
                str(tmp_path / "x.json"))
    assert short.returncode == 2 and "815 bits, got 835" in short.stderr

    show = cli(root, "genome", "show", str(out), "--json")
    assert show.returncode == 0, show.stderr
    s = json.loads(show.stdout)
    assert s["network"] == "bottleneck"
    assert s["conditions"] == g.conditions.to_dict()
    assert len(s["sessions"]) == 12
    tn0 = decode("bottleneck", bits).tn0
    for k, row in enumerate(s["sessions"]):
        assert set(row) >= {"session", "tn0", "goal", "sequence", "steps"}
        assert row["session"] == k + 1
        assert row["tn0"] == pytest.approx(tn0[k].tolist())
        assert 1 <= row["steps"] <= 2000 and -1 <= row["goal"] <= 8

    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    res = cli(root, "genome", "show", str(bad))
    assert res.returncode == 2 and "not a ctrnn-lab genome file" in res.stderr
    assert n_bits("bottleneck") == len(text)
