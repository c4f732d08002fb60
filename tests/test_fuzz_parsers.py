"""Property tests of every parser: sensation/event/action strings (paper §2.1) and the LCP codec.

Bounded for CI (200 examples per property); ``pytest --fuzz tests/test_fuzz_parsers.py`` runs
10^5 examples per property with no deadline (see tests/conftest.py). Parsers must return a value or raise
their documented error (``ParseError``; ``lcp.LCPError``), never anything else, in time linear in the
input; the emulated brick must answer every telegram without raising.
"""

import contextlib
import string
import time
from datetime import timedelta

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.devices import DECODERS, implausible_input_values, implausible_output_state
from curiotorch.envs.nxt.emulator import EmulatedBrick
from curiotorch.sensation import (
    ParseError,
    format_actions,
    format_event,
    format_sensation,
    parse_actions,
    parse_event,
    parse_sensation,
)

_fuzzing = settings.default.max_examples >= 100_000  # the --fuzz profile is loaded
PROPS = settings(
    max_examples=settings.default.max_examples if _fuzzing else 200,
    deadline=None if _fuzzing else timedelta(seconds=2),
    database=None,  # no .hypothesis/ folder in the checkout
    suppress_health_check=[HealthCheck.too_slow],
)

LABEL_CHARS = string.ascii_letters + string.digits + "_.-"
labels = st.text(LABEL_CHARS, min_size=1, max_size=12)
idents = st.builds(lambda a, b: a + b, st.sampled_from(string.ascii_letters + "_"),
                   st.text(LABEL_CHARS, max_size=10))
values = st.one_of(st.integers(-10**15, 10**15).map(float),
                   st.floats(allow_nan=False, allow_infinity=False, width=64))
pair_maps = st.dictionaries(labels, values, max_size=12)
BLANKS = " \t\n\r\f\v"
NON_ASCII = ["١٢٣", "１２３", "\u00a0", "\u3000", "\u2009", "\u0660", "\u200b", "\u00b2"]
#: characters that mean something to the grammar, plus the non-ASCII look-alikes
GRAMMAR_CHARS = "SE():+-.eE0123456789 \tA_x" + "".join(NON_ASCII)
grammar_text = st.text(st.sampled_from(GRAMMAR_CHARS), max_size=80)


def only_parse_errors(parse, text):
    try:
        return parse(text)
    except ParseError as e:
        assert 0 <= e.position <= len(text) and e.expected
        assert len(str(e)) < 400  # a short message, whatever the input's size
        return None


# ------------------------------------------------------------------------------ sensations and events


@PROPS
@given(pair_maps)
def test_sensation_and_event_round_trip(pairs):
    s = format_sensation(pairs)
    assert parse_sensation(s) == pairs and format_sensation(parse_sensation(s)) == s
    e = format_event(pairs)
    assert parse_event(e) == pairs


@PROPS
@given(st.one_of(st.text(max_size=200), grammar_text))
def test_sensation_parsers_raise_only_parse_error(text):
    for parse in (parse_sensation, parse_event):
        got = only_parse_errors(parse, text)
        if got is not None:  # what parses is canonical again
            fmt = format_sensation if parse is parse_sensation else format_event
            assert parse(fmt(got)) == got


@PROPS
@given(pair_maps, st.integers(0, 10**6), st.sampled_from(list(GRAMMAR_CHARS) + NON_ASCII + ["", "()"]))
def test_mutated_sensations_raise_only_parse_error(pairs, where, insert):
    s = format_sensation(pairs)
    i = where % (len(s) + 1)
    for text in (s[:i] + insert + s[i:], s[:i] + s[i + 1:], s[:i] + insert + s[i + 1:]):
        only_parse_errors(parse_sensation, text)


@PROPS
@given(st.lists(labels, min_size=1, max_size=5, unique=True), st.sampled_from(NON_ASCII))
def test_non_ascii_digits_and_blanks_are_rejected(names, bad):
    with pytest.raises(ParseError):
        parse_sensation("S(" + "".join(f"({n}:{bad})" for n in names) + ")")
    with pytest.raises(ParseError):
        parse_sensation(f"S(({names[0]}:1){bad}({names[0]}x:2))" if bad.isspace() else f"S(({bad}:1))")


# ----------------------------------------------------------------------------------------- actions


@PROPS
@given(st.lists(idents, max_size=20, unique=True), st.lists(st.text(BLANKS, min_size=1, max_size=3),
                                                          min_size=21, max_size=21))
def test_actions_round_trip_with_any_ascii_blanks(actions, seps):
    assert parse_actions(format_actions(actions)) == actions
    text = seps[0] + "".join(a + sep for a, sep in zip(actions, seps[1:], strict=False))
    assert parse_actions(text) == actions


@PROPS
@given(st.one_of(st.text(max_size=200), grammar_text))
def test_action_parser_raises_only_parse_error(text):
    got = only_parse_errors(parse_actions, text)
    if got is not None:
        assert len(set(got)) == len(got) and parse_actions(format_actions(got)) == got


@PROPS
@given(st.lists(idents, min_size=2, max_size=6, unique=True), st.sampled_from(["\u00a0", "\u3000", "\u2009"]))
def test_non_ascii_blank_between_actions_is_rejected(actions, blank):
    with pytest.raises(ParseError, match="ASCII blank"):
        parse_actions(blank.join(actions))


# ------------------------------------------------------------------------------------------ linear time


def test_parsers_are_linear_on_1_mb_inputs():
    """1 MB inputs parse (or fail) well within a generous bound; a quadratic parser took minutes."""
    n = 1 << 20
    actions = " ".join(f"A{i}" for i in range(150_000))[:n].rsplit(" ", 1)[0]
    pairs = "S(" + "".join(f"(l{i}:{i})" for i in range(80_000)) + ")"
    cases = [
        (parse_actions, actions, None),
        (parse_actions, actions + " A1", "duplicate"),  # the duplicate is found at the very end
        (parse_actions, " " * n + "\u00a0", "identifier"),
        (parse_actions, "A" * n + "\u3000B", "ASCII blank"),
        (parse_sensation, pairs, None),
        (parse_sensation, pairs[:-1] + "(l0:1))", "duplicate"),
        (parse_sensation, "S(" + " " * n + ")", None),
        (parse_sensation, "S((a:" + "1" * n + "x))", None),
        (parse_event, "E(" + "(" * n, None),
    ]
    for parse, text, fragment in cases:
        t0 = time.perf_counter()
        try:
            parse(text)
        except ParseError as e:
            if fragment:
                assert fragment in str(e)
        else:
            assert fragment is None
        assert time.perf_counter() - t0 < 10.0, (parse.__name__, text[:20])


# ------------------------------------------------------------------------------------------ LCP codec

REPLY_OPCODES = sorted(lcp.REPLY_FIELDS)


@PROPS
@given(st.binary(max_size=70), st.sampled_from(REPLY_OPCODES))
def test_decode_reply_raises_only_lcp_errors(data, opcode):
    try:
        r = lcp.decode_reply(data, opcode)
    except lcp.LCPError:
        return
    assert r.status == 0 and len(data) == lcp.REPLY_LENGTH[opcode]
    if opcode == lcp.GETOUTPUTSTATE:
        implausible_output_state(r)
    elif opcode == lcp.GETINPUTVALUES:
        implausible_input_values(r)


@PROPS
@given(st.sampled_from(REPLY_OPCODES), st.integers(0, 60), st.integers(1, 255), st.data())
def test_a_flipped_reply_byte_is_an_error_or_another_valid_reply(opcode, pos, flip, data):
    """A corrupted byte is caught by the codec (type/opcode/status/length) or decodes to values."""
    good = lcp.encode_reply(opcode, **_reply_fields(opcode, data))
    bad = bytearray(good)
    bad[pos % len(bad)] ^= flip
    with contextlib.suppress(lcp.LCPError):
        lcp.decode_reply(bytes(bad), opcode)


def _reply_fields(opcode, data):
    fmt, names = lcp.REPLY_FIELDS[opcode]
    if opcode == lcp.LSREAD:
        payload = data.draw(st.binary(max_size=16))
        return {"bytes_read": len(payload), "data": payload}
    raw = data.draw(st.binary(min_size=lcp.REPLY_LENGTH[opcode] - 3, max_size=lcp.REPLY_LENGTH[opcode] - 3))
    return dict(zip(names, lcp.struct.unpack(fmt, raw), strict=True))


@PROPS
@given(st.binary(max_size=70))
def test_decode_request_raises_only_lcp_errors(data):
    try:
        req = lcp.decode_request(data)
    except lcp.LCPError:
        return
    assert req.opcode in lcp.REQUEST_FIELDS


@PROPS
@given(st.binary(max_size=300), st.lists(st.integers(1, 40), max_size=20))
def test_deframer_raises_only_protocol_errors_and_never_misframes(stream, cuts):
    d = lcp.Deframer()
    pos = 0
    out = []
    try:
        for c in [*cuts, len(stream)]:
            out += d.feed(stream[pos : pos + c])
            pos += c
    except lcp.ProtocolError:
        return
    assert all(1 <= len(t) <= lcp.MAX_TELEGRAM for t in out)


@PROPS
@given(st.lists(st.binary(min_size=1, max_size=64), max_size=8), st.lists(st.integers(1, 30), max_size=30))
def test_framed_telegrams_reassemble_from_any_split(telegrams, cuts):
    stream = b"".join(lcp.frame(t) for t in telegrams)
    d, out, pos = lcp.Deframer(), [], 0
    for c in [*cuts, len(stream)]:
        out += d.feed(stream[pos : pos + c])
        pos += c
    assert out == telegrams and d.needed() == 2


@PROPS
@given(st.sampled_from(sorted(DECODERS)), st.binary(min_size=6, max_size=16))
def test_device_decoders_take_any_bytes(name, data):
    assert all(isinstance(v, int) for v in DECODERS[name](data))


# --------------------------------------------------------------------------------- the emulated brick

requests = st.one_of(
    st.binary(min_size=1, max_size=64),
    st.builds(lambda head, op, rest: bytes([head, op]) + rest,
              st.sampled_from([0x00, 0x80, 0x01, 0x81, 0x02]),
              st.sampled_from([*sorted(lcp.REQUEST_FIELDS), 0x99, 0x55]),
              st.binary(max_size=20)),
)


@PROPS
@given(st.lists(requests, min_size=1, max_size=12))
def test_the_emulated_brick_answers_every_telegram(telegrams):
    now = [0.0]
    brick = EmulatedBrick(clock=lambda: now[0])
    for t in [lcp.set_input_mode(1, lcp.TYPE_LOWSPEED_9V, 0), *telegrams, lcp.ls_read(1), lcp.ls_read(2)]:
        now[0] += 0.01
        reply = brick.handle(t)
        if reply is not None:
            assert reply[0] == lcp.REPLY and 3 <= len(reply) <= lcp.MAX_TELEGRAM
            lcp.frame(reply)
    assert brick.internal_errors == 0
    assert lcp.decode_reply(brick.handle(lcp.keep_alive()), lcp.KEEPALIVE).sleep_limit_ms > 0
