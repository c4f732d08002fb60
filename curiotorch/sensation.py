"""Sensations, events and action sets as the paper's strings (paper §2.1, docs/equations.md#sensations).

A sensation is a set of ``(label:value)`` pairs, written ``S((degs:178)(speed4:180)(mov4:0))``; an event
is written the same way with ``E`` (paper §2.2 "Perception"); an action set is a list of unique
identifiers separated by blanks, ``A1 A2 A3``. Inside Python they are plain ``dict[str, float]`` (insertion
ordered) and ``list[str]``.

The grammar is ASCII (paper §2.1): labels and identifiers are ASCII letters, digits and ``_ . -``; numbers
use the ASCII digits 0-9 only; blanks are the ASCII space, tab, CR, LF, FF and VT. Other Unicode digits
(``١٢٣``, full-width ``１２３``) and blanks (NBSP, U+3000) are rejected with :class:`ParseError`. Every parser
runs in time linear in its input.

Canonical strings print a value as an integer when it is integral (``178``) and otherwise with Python's
shortest round-trip ``repr`` (``0.25``, ``1e-05``), with no blanks;
``format_sensation(parse_sensation(s)) == s`` holds for every canonical ``s``. Malformed input raises
:class:`ParseError`, which names the position and what was expected there.

Labels get indices in a :class:`LabelVocabulary` when first seen; :class:`Normaliser` (defined in
:mod:`curiotorch.normaliser`) maps raw device values to [0, 1] per label from declared ranges, or from a
running min–max for labels that declare none.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence

from curiotorch.normaliser import Normaliser  # re-exported: one normaliser for every env

__all__ = [
    "LabelVocabulary",
    "Normaliser",
    "ParseError",
    "compute_event",
    "format_actions",
    "format_event",
    "format_sensation",
    "format_value",
    "parse_actions",
    "parse_event",
    "parse_sensation",
]

_LABEL = re.compile(r"[A-Za-z0-9_.\-]+", re.ASCII)
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*", re.ASCII)
BLANKS = " \t\n\r\f\v"  # the ASCII blanks allowed between tokens
_BLANK_RUN = re.compile(r"[ \t\n\r\f\v]*", re.ASCII)
_WORD = re.compile(r"[^ \t\n\r\f\v()]*")
_CONTEXT = 40  # characters of input shown either side of the error position


class ParseError(ValueError):
    """A malformed sensation, event or action string.

    ``position`` is the 0-based character offset where parsing failed and ``expected`` says what the
    grammar wanted there.
    """

    def __init__(self, text: str, position: int, expected: str, found: str | None = None) -> None:
        self.text = text
        self.position = position
        self.expected = expected
        if found is None:
            found = repr(text[position]) if position < len(text) else "end of input"
        self.found = found
        start = max(0, position - _CONTEXT)  # a window, so a 1 MB input gives a short message
        window = text[start : position + _CONTEXT]
        prefix = "..." if start else ""
        suffix = "..." if position + _CONTEXT < len(text) else ""
        pointer = prefix + window + suffix + "\n" + " " * (len(prefix) + position - start) + "^"
        super().__init__(f"at position {position}: expected {expected}, found {found}\n{pointer}")


def format_value(value: float) -> str:
    """The canonical text of a value: an integer when integral, else the shortest round-trip repr."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot format non-finite value {value!r}")
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def _parse_pairs(text: str, head: str) -> dict[str, float]:
    """Parse ``<head>(<pair>*)`` where ``<pair> = (<label>:<value>)``; blanks between tokens are allowed."""
    pos = 0
    n = len(text)

    def skip(p: int) -> int:
        return _BLANK_RUN.match(text, p).end()  # type: ignore[union-attr]

    pos = skip(pos)
    if not text.startswith(head, pos):
        raise ParseError(text, pos, f"'{head}(' to open the {'sensation' if head == 'S' else 'event'}")
    pos = skip(pos + len(head))
    if pos >= n or text[pos] != "(":
        raise ParseError(text, pos, f"'(' after '{head}'")
    pos += 1
    out: dict[str, float] = {}
    while True:
        pos = skip(pos)
        if pos >= n:
            raise ParseError(text, pos, "'(' to open a pair or ')' to close (unbalanced parentheses)")
        ch = text[pos]
        if ch == ")":
            pos += 1
            break
        if ch != "(":
            raise ParseError(text, pos, "'(' to open a (label:value) pair or ')' to close")
        pos = skip(pos + 1)
        m = _LABEL.match(text, pos)
        if m is None:
            if pos < n and text[pos] == ":":
                raise ParseError(text, pos, "a label (letters, digits, '_', '.', '-')", "empty label")
            raise ParseError(text, pos, "a label (letters, digits, '_', '.', '-')")
        label = m.group()
        if label in out:
            raise ParseError(
                text, pos, "a label not seen before in this string", f"duplicate label {label!r}"
            )
        pos = skip(m.end())
        if pos >= n or text[pos] != ":":
            raise ParseError(text, pos, f"':' after label {label!r}")
        pos = skip(pos + 1)
        m = _NUMBER.match(text, pos)
        if m is None:
            word = _WORD.match(text, pos, min(n, pos + _CONTEXT)).group()  # type: ignore[union-attr]
            found = f"non-numeric value {word!r}" if word else None
            if word.lower().lstrip("+-") in ("nan", "inf", "infinity"):
                found = f"non-finite value {word!r}"
            raise ParseError(text, pos, f"a finite real number as the value of {label!r}", found)
        value = float(m.group())
        if not math.isfinite(value):
            raise ParseError(
                text,
                pos,
                f"a finite real number as the value of {label!r}",
                f"non-finite value {m.group()!r}",
            )
        pos = skip(m.end())
        if pos >= n or text[pos] != ")":
            raise ParseError(text, pos, f"')' to close the pair of {label!r}")
        pos += 1
        out[label] = value
    pos = skip(pos)
    if pos != n:
        raise ParseError(text, pos, "end of input after the closing ')'")
    return out


def _format_pairs(pairs: Mapping[str, float], head: str) -> str:
    parts = []
    for label, value in pairs.items():
        if not isinstance(label, str) or _LABEL.fullmatch(label) is None:
            raise ValueError(f"invalid label {label!r}: use letters, digits, '_', '.', '-'")
        parts.append(f"({label}:{format_value(value)})")
    return f"{head}({''.join(parts)})"


def parse_sensation(text: str) -> dict[str, float]:
    """Parse ``S((label:value)...)`` (paper §2.1 "Device Manager") into an ordered dict."""
    return _parse_pairs(text, "S")


def format_sensation(sensation: Mapping[str, float]) -> str:
    """Print a sensation as the paper's canonical string, pairs in the mapping's order."""
    return _format_pairs(sensation, "S")


def parse_event(text: str) -> dict[str, float]:
    """Parse ``E((label:value)...)`` (paper §2.2 "Perception")."""
    return _parse_pairs(text, "E")


def format_event(event: Mapping[str, float]) -> str:
    """Print an event as ``E((label:value)...)``."""
    return _format_pairs(event, "E")


def parse_actions(text: str) -> list[str]:
    """Parse an action set ``A1 A2 A3`` (paper §2.1): unique identifiers separated by ASCII blanks."""
    out: list[str] = []
    seen: set[str] = set()
    pos, n = 0, len(text)
    while True:
        pos = _BLANK_RUN.match(text, pos).end()  # type: ignore[union-attr]
        if pos >= n:
            return out
        m = _IDENT.match(text, pos)
        if m is None:
            raise ParseError(text, pos, "an action identifier (a letter or '_' then letters, digits, '_.-')")
        end = m.end()
        if end < n and text[end] not in BLANKS:
            raise ParseError(text, end, "an ASCII blank between action identifiers")
        ident = m.group()
        if ident in seen:
            raise ParseError(text, pos, "a unique action identifier", f"duplicate action {ident!r}")
        seen.add(ident)
        out.append(ident)
        pos = end


def format_actions(actions: Sequence[str]) -> str:
    """Print an action set as identifiers separated by single blanks."""
    for a in actions:
        if _IDENT.fullmatch(a) is None:
            raise ValueError(f"invalid action identifier {a!r}")
    if len(set(actions)) != len(actions):
        raise ValueError(f"duplicate action in {list(actions)!r}")
    return " ".join(actions)


def compute_event(previous: Mapping[str, float], current: Mapping[str, float]) -> dict[str, float]:
    """Event E(t) = S(t) − S(t−1) over the labels present in both (paper §2.2 "Perception").

    Labels that appeared or vanished this step contribute nothing; pairs keep the order of ``current``.
    """
    return {k: v - previous[k] for k, v in current.items() if k in previous}


class LabelVocabulary:
    """A growing map from names (labels or actions) to indices: a name gets the next index when first seen."""

    def __init__(self, names: Iterable[str] = ()) -> None:
        self._index: dict[str, int] = {}
        self._names: list[str] = []
        for name in names:
            self.add(name)

    def add(self, name: str) -> int:
        """Index of ``name``, appending it if new."""
        idx = self._index.get(name)
        if idx is None:
            idx = len(self._names)
            self._index[name] = idx
            self._names.append(name)
        return idx

    def index(self, name: str) -> int:
        """Index of a known name (KeyError naming it otherwise)."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"unknown name {name!r}; known: {self._names}") from None

    def get(self, name: str, default: int = -1) -> int:
        return self._index.get(name, default)

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self):
        return iter(self._names)

    def state_dict(self) -> dict:
        return {"names": list(self._names)}

    def load_state_dict(self, state: Mapping) -> None:
        self._index.clear()
        self._names.clear()
        for name in state["names"]:
            self.add(name)
