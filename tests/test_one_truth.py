"""One source of truth for the conditions: the table gives the defaults, the docs, the CLI
help, the API's limits and the request checks, and they agree."""

import math
import re

import pytest

from app.cli import build_parser
from app.limits import page_limits
from engine.conditions import CONDITION_TABLE, ConditionError, Conditions, api_limits, help_text


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text)


def test_defaults_cli_help_and_api_limits_come_from_the_table():
    c = Conditions()
    for f in CONDITION_TABLE:
        if f.default is not None:
            assert getattr(c, f.name) == f.default, f.name
    help_ = _norm(build_parser()._subparsers._group_actions[0].choices["evolve"].format_help())
    assert _norm(help_text()) in help_
    limits = page_limits()["conditions"]
    assert limits == api_limits()
    for f in CONDITION_TABLE:
        d = limits[f.name]
        assert d["default"] == f.default
        if f.kind is str:
            assert d["choices"] == list(f.choices)
        else:
            assert (d["lo"], d["hi"]) == (f.lo, f.hi)


@pytest.mark.parametrize("f", CONDITION_TABLE, ids=lambda f: f.name)
def test_every_bound_of_the_table_is_the_one_enforced(f):
    if f.kind is str:
        for choice in f.choices:
            Conditions().with_overrides({f.name: choice})
        with pytest.raises(ConditionError, match=f.name):
            Conditions().with_overrides({f.name: "no-such-choice"})
        return
    if f.name == "segment_lengths_mm":
        return  # lengths are checked against each other too (tests/test_geometry.py)
    extra = {"depth": 4} if f.name == "corridor_width_mm" else {}
    for ok in (f.lo, f.hi):
        if f.name == "corridor_width_mm" and ok == f.hi:
            continue  # a 1 m corridor needs longer segments than the default maze has
        Conditions().with_overrides({f.name: ok, **extra})
    step = 1 if f.kind is int else max(abs(f.hi), 1.0) * 1e-6
    for bad in (f.lo - step, f.hi + step):
        with pytest.raises(ConditionError, match=f.name):
            Conditions().with_overrides({f.name: bad})
    assert not math.isnan(f.lo)


@pytest.mark.parametrize("text", ["1_0", "\uff11\uff10", "\u0661\u0660", "0x10", "1e", "--5",
                                  "inf", "nan", "10ms", ""])
def test_a_condition_value_is_a_plain_decimal_number(text):
    """Python's float() reads "1_0" as 10 and other scripts' digits as digits; a value on
    the command line or in the API is a decimal number as a person writes it, or refused."""
    with pytest.raises(ConditionError, match="dt_ms must be a number"):
        Conditions().with_overrides([f"dt_ms={text}"])
    for ok, want in (("10", 10.0), (" 32 ", 32.0), ("1e1", 10.0), ("5.", 5.0), ("+64", 64.0),
                     ("62.5", 62.5)):
        assert Conditions().with_overrides([f"dt_ms={ok}"]).dt_ms == want
