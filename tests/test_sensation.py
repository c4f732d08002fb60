"""Sensation/event/action strings (paper §2.1), vocabulary, normalisation, events."""

import math

import pytest

from curiotorch.sensation import (
    LabelVocabulary,
    Normaliser,
    ParseError,
    compute_event,
    format_actions,
    format_event,
    format_sensation,
    parse_actions,
    parse_event,
    parse_sensation,
)

CANONICAL = [
    "S((degs:178)(speed4:180)(mov4:0))",
    "S((xa:90)(degs:178)(speed4:180)(xt:22)(za:16)(mov4:0)(zt:4)(ya:0)(yt:0))",
    "S((xa:92)(speed5:180)(degs:178)(speed4:180)(ad1:18)(xt:23)(za:17)(mov5:0)(mov4:0)(zt:4)(ya:102)(yt:0))",
    "S()",
    "S((x:-2.5)(y:0.25)(z:1e-05)(w:-7))",
]


@pytest.mark.parametrize("text", CANONICAL)
def test_sensation_round_trip(text):
    assert format_sensation(parse_sensation(text)) == text


def test_sensation_values_and_order():
    s = parse_sensation("S((xa:90)(degs:178)(speed4:180))")
    assert list(s) == ["xa", "degs", "speed4"]
    assert s == {"xa": 90.0, "degs": 178.0, "speed4": 180.0}


def test_paper_string_with_line_breaks_parses():
    # The paper's PDF breaks lines inside values' neighbourhood; blanks between tokens are allowed.
    s = parse_sensation("S((xa:90)(degs:178)\n(speed4:180) (xt:22))")
    assert format_sensation(s) == "S((xa:90)(degs:178)(speed4:180)(xt:22))"


def test_event_round_trip_and_compute():
    prev = parse_sensation("S((degs:178)(speed4:180)(mov4:0))")
    cur = parse_sensation("S((xa:3)(degs:181)(mov4:1))")
    e = compute_event(prev, cur)
    assert e == {"degs": 3.0, "mov4": 1.0}  # xa appeared, speed4 vanished: nothing
    text = format_event(e)
    assert text == "E((degs:3)(mov4:1))"
    assert parse_event(text) == e


def test_actions_round_trip():
    assert parse_actions("A1 A2 A3") == ["A1", "A2", "A3"]
    assert format_actions(parse_actions("A1 A2 A3")) == "A1 A2 A3"
    assert parse_actions("") == []
    assert parse_actions("  A1\tA4  ") == ["A1", "A4"]


@pytest.mark.parametrize(
    ("text", "position", "fragment"),
    [
        ("S((degs:178)(speed4:180)", 24, "unbalanced"),  # missing closing ')'
        ("S((degs:178", 11, "')' to close the pair"),
        ("S((degs:178)))", 13, "end of input"),
        ("S((:178))", 3, "label"),
        ("S((degs:178)(degs:2))", 13, "duplicate label"),
        ("S((degs:abc))", 8, "non-numeric"),
        ("S((degs:nan))", 8, "non-finite"),
        ("S((degs:inf))", 8, "non-finite"),
        ("S((degs:1e999))", 8, "non-finite"),
        ("S((degs:178)xx(speed4:1))", 12, "'(' to open"),
        ("X((degs:178))", 0, "'S('"),
        ("S((degs 178))", 8, "':' after label"),
        ("S((degs:1 2))", 10, "')' to close"),
    ],
)
def test_malformed_sensations(text, position, fragment):
    with pytest.raises(ParseError) as info:
        parse_sensation(text)
    err = info.value
    assert err.position == position
    assert fragment in str(err)
    assert f"at position {position}" in str(err)


@pytest.mark.parametrize(
    ("text", "fragment"), [("A1 A1", "duplicate"), ("A1 1B", "identifier"), ("A1(A2", "blank")]
)
def test_malformed_actions(text, fragment):
    with pytest.raises(ParseError, match=fragment):
        parse_actions(text)


def test_format_rejects_bad_values_and_labels():
    with pytest.raises(ValueError):
        format_sensation({"degs": math.nan})
    with pytest.raises(ValueError):
        format_sensation({"a b": 1.0})


def test_vocabulary_grows_in_order_of_appearance():
    v = LabelVocabulary()
    assert v.add("degs") == 0 and v.add("speed4") == 1 and v.add("degs") == 0
    assert v.names == ["degs", "speed4"] and len(v) == 2 and "degs" in v
    with pytest.raises(KeyError, match="xa"):
        v.index("xa")
    w = LabelVocabulary()
    w.load_state_dict(v.state_dict())
    assert w.names == v.names


def test_normaliser_declared_and_running(caplog):
    n = Normaliser({"degs": (0, 359), "ad1": (0, 1023)})
    assert n.normalise("degs", 0) == 0.0
    assert n.normalise("degs", 359) == 1.0
    assert n.normalise("ad1", 1023 / 2) == pytest.approx(0.5)
    assert n.normalise("degs", 400) == 1.0  # clipped
    with caplog.at_level("WARNING"):
        assert n.normalise("mystery", 5.0) == 0.5  # min == max so far
    assert "mystery" in caplog.text and "running min-max" in caplog.text
    assert n.normalise("mystery", 15.0) == 1.0
    assert n.normalise("mystery", 10.0) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="degs"):
        n.normalise("degs", math.nan)
    with pytest.raises(ValueError, match="range"):
        n.declare("bad", 3, 3)
    m = Normaliser()
    m.load_state_dict(n.state_dict())
    assert m.normalise("mystery", 10.0) == pytest.approx(0.5)
