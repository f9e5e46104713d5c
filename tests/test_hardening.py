"""Genome files that cannot break what reads them (issue 13 items 2, 7, 8 and 9).

- every metadata field (``origin``, ``result``) is checked: finite numbers, bounded strings,
  bounded nesting and size, the known keys' types; a file that is not is refused with the
  reason, and one that is accepted serialises as strict JSON (what the lab's answers need);
- a file without its ``conditions`` is refused (no replay under the wrong model), and every
  genome file the project ships has them;
- only regular files are read: a FIFO, a device or a folder is refused at once;
- what is written follows the umask, atomic writes included.
"""

import json
import os
import stat
import subprocess
import sys
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.conditions import Conditions
from engine.genome import random_population
from engine.genome_file import (
    KNOWN_METADATA,
    MAX_FILE_BYTES,
    MAX_FILE_DEPTH,
    MAX_META_DEPTH,
    MAX_META_ITEMS,
    MAX_META_STRING,
    Genome,
    GenomeFileError,
    atomic_write_text,
    check_metadata,
    genome_from_bytes,
    genome_from_dict,
    genome_from_text,
    json_depth,
    load_genome,
    new_file_mode,
    read_regular_file,
)
from lab_server import ROOT


def good_dict(seed=1, **origin):
    bits = random_population("bottleneck", 1, np.random.default_rng(seed))[0]
    return Genome("bottleneck", bits, Conditions(), {"source": "test", **origin}).to_dict()


def text_with(key, value) -> str:
    d = good_dict()
    d[key] = value
    return json.dumps(d)


# --- metadata ----------------------------------------------------------------------------------

@pytest.mark.parametrize("raw, where", [
    ('{"fitness": NaN}', "NaN"), ('{"fitness": Infinity}', "Infinity"),
    ('{"fitness": -Infinity}', "Infinity"), ('{"x": [1, NaN]}', "NaN"),
])
def test_non_finite_numbers_in_the_text_are_refused(raw, where):
    d = good_dict()
    text = json.dumps(d).replace('"origin": {', f'"origin": {{"nested": {raw}, ', 1)
    with pytest.raises(GenomeFileError, match=where):
        genome_from_text(text)


@pytest.mark.parametrize("key, value, message", [
    ("origin", {"fitness": 1e400}, "origin.fitness must be a finite number"),
    ("origin", {"extra": 2 ** 63}, "origin.extra must be a finite number"),
    ("origin", {"extra": -(2 ** 70)}, "origin.extra must be a finite number"),
    ("origin", {"seed": "5"}, "origin.seed must be a whole number >= 0"),
    ("origin", {"seed": -1}, "origin.seed must be a whole number >= 0"),
    ("origin", {"seed": True}, "origin.seed must be a whole number >= 0"),
    ("origin", {"generation": 1.5}, "origin.generation must be a whole number"),
    ("origin", {"goals": None}, "origin.goals must be a whole number"),
    ("origin", {"fitness": "high"}, "origin.fitness must be a finite number"),
    ("origin", {"fitness": False}, "origin.fitness must be a finite number"),
    ("origin", {"motor_noise": 1}, "origin.motor_noise must be true or false"),
    ("origin", {"source": ["evolve"]}, "origin.source must be a string"),
    ("origin", {"note": "x" * (MAX_META_STRING + 1)}, "origin.note is a string of"),
    ("origin", {"k" * 101: 1}, "has a key of 101 characters"),
    ("origin", [1, 2], "'origin' must be a JSON object"),
    ("origin", "evolve", "'origin' must be a JSON object"),
    ("result", {"goals_reevaluated_mean": 1e999}, "result.goals_reevaluated_mean"),
    ("result", {"goals_reevaluated": [1, "2"]}, "result.goals_reevaluated must be a list"),
    ("result", {"goals_reevaluated": 3}, "result.goals_reevaluated must be a list"),
    ("result", {"motor_noise_off_from": "12"}, "result.motor_noise_off_from"),
    ("result", {"seconds": [1]}, "result.seconds must be a finite number"),
    ("result", 7, "'result' must be a JSON object"),
])
def test_every_metadata_field_is_checked_with_the_reason(key, value, message):
    d = good_dict()
    d[key] = value
    with pytest.raises(GenomeFileError, match=message.replace("(", r"\(").replace(".", r"\.")):
        genome_from_dict(d)


def test_a_number_too_large_for_a_float_is_refused():
    text = text_with("origin", {}).replace('"origin": {}', '"origin": {"fitness": 1e400}')
    with pytest.raises(GenomeFileError, match="origin.fitness must be a finite number"):
        genome_from_text(text)


def test_metadata_nesting_and_size_are_bounded():
    deep = 1
    for _ in range(MAX_META_DEPTH):
        deep = [deep]
    assert genome_from_text(text_with("origin", {"d": deep})).origin["d"] == deep
    with pytest.raises(GenomeFileError, match="nests deeper"):
        genome_from_text(text_with("origin", {"d": [deep]}))
    with pytest.raises(GenomeFileError, match=f"more than {MAX_META_ITEMS} values"):
        genome_from_text(text_with("result", {"many": list(range(MAX_META_ITEMS + 1))}))


def test_a_file_nesting_too_deep_is_refused_before_it_is_parsed():
    for depth in (MAX_FILE_DEPTH + 1, 10_000, 1_000_000):
        text = text_with("origin", {}).replace('"origin": {}', '"origin": ' + "[" * depth
                                                + "]" * depth)
        with pytest.raises(GenomeFileError, match="nests"):
            genome_from_text(text)
    with pytest.raises(GenomeFileError):  # truncated: the parser's own reason, no crash
        genome_from_text('{"origin": ' + "[" * 5)


def test_an_integer_too_long_to_convert_is_a_reason_not_a_crash():
    with pytest.raises(GenomeFileError, match="not valid JSON"):
        genome_from_text(text_with("origin", {}).replace('"origin": {}', '"origin": {"x": '
                                                         + "9" * 5000 + "}"))


def test_the_shipped_metadata_passes_and_known_keys_cover_what_the_project_writes(champion):
    assert set(champion.origin) <= set(KNOWN_METADATA["origin"])
    assert set(champion.result) <= set(KNOWN_METADATA["result"])
    assert check_metadata("origin", champion.origin) == champion.origin


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2 ** 80), max_value=2 ** 80)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=1200),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=120), inner,
                                                                max_size=5),
    max_leaves=30)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(origin=json_values, result=json_values)
def test_any_metadata_is_accepted_as_strict_json_or_refused_with_a_reason(origin, result):
    """Whatever a file holds in origin / result: a GenomeFileError, or metadata the lab can
    answer with (strict JSON: no NaN, no infinity) that survives a round trip."""
    d = good_dict()
    d["origin"], d["result"] = origin, result
    try:
        text = json.dumps(d)
    except ValueError:
        return
    try:
        g = genome_from_text(text)
    except GenomeFileError:
        return
    json.dumps({"origin": g.origin, "result": g.result}, allow_nan=False)
    assert genome_from_dict(g.to_dict()).origin == g.origin


# --- conditions --------------------------------------------------------------------------------

def test_a_file_without_conditions_is_refused_with_the_reason(tmp_path):
    d = good_dict()
    del d["conditions"]
    with pytest.raises(GenomeFileError, match="no 'conditions'.*wrong model|no 'conditions'"):
        genome_from_dict(d)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(d))
    with pytest.raises(GenomeFileError, match="under the defaults"):
        load_genome(path)
    for bad in (None, [], "dt_ms=64", {"dt_ms": float("nan")}, {"no_such": 1}):
        d["conditions"] = bad
        with pytest.raises(GenomeFileError, match="conditions"):
            genome_from_dict(d)


def test_every_genome_file_the_project_ships_holds_its_conditions():
    files = sorted((ROOT / "genomes").rglob("*.json"))
    genomes = []
    for p in files:
        d = json.loads(p.read_text())
        if isinstance(d, dict) and d.get("format") == "ctrnn-lab-genome":
            genomes.append(p)
            assert isinstance(d.get("conditions"), dict), p
    assert len(genomes) >= 2
    for p in sorted((ROOT / "genomes").glob("*.json")):
        load_genome(p)  # the top-level champions load, every field checked


# --- regular files only ------------------------------------------------------------------------

def _in_thread(fn, timeout=60.0):
    """fn() in a thread; its exception or result, or a failure if it blocks (never returns)."""
    out = {}

    def run():
        try:
            out["value"] = fn()
        except BaseException as e:  # noqa: BLE001 - handed to the test
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout)
    assert not t.is_alive(), f"{fn} blocked"
    return out


def test_a_fifo_a_device_and_a_folder_are_refused_at_once(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "FIFO"), (tmp_path, "folder"), ("/dev/null", "device"),
                       ("/dev/zero", "device")):
        out = _in_thread(lambda p=path: load_genome(p))
        assert isinstance(out.get("error"), GenomeFileError), out
        assert kind in str(out["error"]) and "not a regular" in str(out["error"])


def test_a_file_over_the_limit_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(GenomeFileError, match="too large"):
        load_genome(big)
    with pytest.raises(GenomeFileError, match="too large"):
        genome_from_bytes(b" " * (MAX_FILE_BYTES + 1))
    with pytest.raises(OSError, match="too large"):
        read_regular_file(big, 10)


@pytest.mark.slow
def test_the_cli_refuses_a_fifo_at_once_for_every_genome_path(tmp_path):
    fifo = tmp_path / "g.json"
    os.mkfifo(fifo)
    bits_fifo = tmp_path / "bits.txt"
    os.mkfifo(bits_fifo)
    commands = [["genome", "show", str(fifo)], ["tn-map", str(fifo), "--grid", "2"],
                ["bn-map", str(fifo), "--grid", "2"], ["trace", str(fifo)],
                ["report", str(fifo), "--out", str(tmp_path / "r.html")],
                ["genome", "import", "--net", "bottleneck", "--bits", f"@{bits_fifo}",
                 "--out", str(tmp_path / "x.json")]]
    for args in commands:
        r = subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True,
                           text=True, timeout=120, cwd=ROOT)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "FIFO" in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)


# --- the umask ---------------------------------------------------------------------------------

def test_atomic_writes_get_the_mode_the_umask_gives_a_new_file(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "x")
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == new_file_mode() == \
        stat.S_IMODE(plain.stat().st_mode)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002, 0o027])
def test_every_write_path_follows_the_umask(tmp_path, umask):
    """In a process with that umask: a genome file, an atomic text file, and a library save
    get 0o666 & ~umask (mkstemp's temporary files are owner-only)."""
    script = f"""
import os, sys
os.umask({umask:#o})
from pathlib import Path
import numpy as np
from app.library import GenomeLibrary
from engine.genome import random_population
from engine.genome_file import Genome, atomic_write_text, save_genome
out = Path(sys.argv[1])
g = Genome("bottleneck", random_population("bottleneck", 1, np.random.default_rng(1))[0])
save_genome(g, out / "g.json")
atomic_write_text(out / "t.txt", "x")
lib = GenomeLibrary(out / "shipped", saved=out / "saved")
lib.add("kept.json", (out / "g.json").read_bytes())
"""
    (tmp_path / "shipped").mkdir()
    subprocess.run([sys.executable, "-c", script, str(tmp_path)], check=True, cwd=ROOT,
                   timeout=120)
    want = 0o666 & ~umask
    for p in (tmp_path / "g.json", tmp_path / "t.txt", tmp_path / "saved" / "kept.json"):
        assert stat.S_IMODE(p.stat().st_mode) == want, (p, oct(p.stat().st_mode), oct(want))


def test_json_depth_counts_brackets_outside_strings_only():
    assert json_depth(b"1") == 0 and json_depth(b"") == 0 and json_depth("[]") == 1
    assert json_depth(b'{"a": [1, {"b": []}]}') == 4
    assert json_depth(b'{"a": "[[[[{{{{"}') == 1
    assert json_depth(rb'{"a": "\" [[[["}') == 1
    assert json_depth(b"[" * 100) == 100


def test_the_scheduler_help_and_the_readme_say_a_dask_scheduler_must_be_trusted():
    from app.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    help_text = " ".join(sub.choices["experiment"].format_help().split())  # unwrapped
    assert "pickled code" in help_text and "trust" in help_text
    row = next(line for line in (ROOT / "README.md").read_text().splitlines()
               if line.startswith("| `ctrnn-lab experiment"))
    assert "--scheduler" in row and "pickled code" in row and "trust" in row
