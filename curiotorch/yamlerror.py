"""A YAML syntax error as one line naming the file, the line and the column (docs/train.md, "Errors").

PyYAML's message spreads over several lines (the context, the problem, each with an excerpt of the file);
the command-line tools print the first line of an error only, which said just "while parsing a flow
mapping". :func:`describe` puts the position first, then the problem, then its context.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["describe", "problem", "where"]

_STREAMS = ("<unicode string>", "<byte string>", "<file>", "<stdin>")  # PyYAML's names for unnamed input


def where(exc: BaseException) -> str | None:
    """Where a YAML error is: ``line L, column C`` (1-based), ``position P`` for bytes that are not text
    (a ``ReaderError``), or None."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}"
    pos = getattr(exc, "position", None)
    return None if pos is None else f"position {pos}"


def problem(exc: BaseException) -> str:
    """``invalid YAML: <problem> (<context> at line L, column C)``: what is wrong, on one line."""
    what, context = getattr(exc, "problem", None), getattr(exc, "context", None)
    if what is None and context is None:  # a ReaderError, or a YAMLError raised with a plain message
        return f"invalid YAML: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
    text = what or context
    if what and context:
        cm, pm = getattr(exc, "context_mark", None), getattr(exc, "problem_mark", None)
        if cm is not None and pm is not None and (cm.line, cm.column) != (pm.line, pm.column):
            text += f" ({context} at line {cm.line + 1}, column {cm.column + 1})"
        else:
            text += f" ({context})"
    if getattr(exc, "note", None):
        text += f"; {exc.note}"
    return f"invalid YAML: {text}"


def describe(exc: BaseException, path: str | Path | None = None) -> str:
    """``<file>: line L, column C: invalid YAML: <problem> (<context> at ...)`` for a YAML error.

    The file is the one the parser names (Hydra and ``yaml.safe_load`` of an open file name it), else
    ``path`` (a string or bytes read beforehand: PyYAML calls it "<unicode string>").
    """
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    name = getattr(mark, "name", None) or getattr(exc, "name", None)
    file = str(name) if name and name not in _STREAMS else None if path is None else str(path)
    at = where(exc)
    return ": ".join(part for part in (file, at, problem(exc)) if part)
