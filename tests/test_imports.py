"""The imports of curiotorch point one way: down the floors of docs/architecture.md, and never in a circle.

Every module under curiotorch/ is parsed (``ast``), its imports at module level and inside functions alike.
The floors table of docs/architecture.md places every module in one row; an import may go to a row of a
lower floor or to its own row, never up nor sideways to another row of its floor (the agent's side and the
device side of the same floor do not import each other), and the graph holds no cycle.
"""

from __future__ import annotations

import ast
import fnmatch
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "curiotorch"
DOC = ROOT / "docs" / "architecture.md"


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under curiotorch/ (a package is its ``__init__``)."""
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def imports(name: str, path: Path, known: set[str]) -> list[tuple[str, int]]:
    """``(module imported, line)`` for every import of curiotorch in ``path``, resolved to a known module
    (``from curiotorch.x import y`` is ``curiotorch.x.y`` where that is a module, else ``curiotorch.x``)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*up, base] if base else up)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name and (t, node.lineno) not in found:
                found.append((t, node.lineno))
    return found


def floors() -> list[tuple[int, str, list[str]]]:
    """``(floor, row name, module patterns)`` from the table after ``<a id="floors">`` in the doc."""
    text = DOC.read_text(encoding="utf-8")
    rows, seen = [], False
    for line in text[text.index('<a id="floors"></a>') :].splitlines()[1:]:
        if line.startswith("|"):
            seen = True
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif seen:
            break
    return [(int(r[0]), r[1], re.findall(r"`([^`]+)`", r[2])) for r in rows[2:]]


MODULES = modules()
GRAPH = {m: imports(m, p, set(MODULES)) for m, p in MODULES.items()}
ROWS = floors()


def row_of(module: str) -> tuple[int, str]:
    hits = [(f, name) for f, name, pats in ROWS if any(fnmatch.fnmatchcase(module, p) for p in pats)]
    assert len(hits) == 1, f"{module} matches {len(hits)} rows of docs/architecture.md's floors: {hits}"
    return hits[0]


def test_the_table_places_every_module_once():
    assert len(ROWS) >= 6 and len(MODULES) > 50
    for m in MODULES:
        row_of(m)


def test_no_import_goes_up_or_sideways():
    bad = []
    for m, targets in GRAPH.items():
        floor, row = row_of(m)
        for t, line in targets:
            tf, trow = row_of(t)
            if tf > floor or (tf == floor and trow != row):
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {m} ({row}, floor {floor}) imports {t} "
                           f"({trow}, floor {tf})")
    assert not bad, "imports against the floors of docs/architecture.md:\n" + "\n".join(bad)


def cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = len(index)
                stack.append(w)
                on.add(w)
                work.append((w, iter(graph[w])))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


def test_no_import_cycle():
    graph = {m: sorted({t for t, _ in ts}) for m, ts in GRAPH.items()}
    found = cycles(graph)
    lines = []
    for comp in found:
        for m in comp:
            lines += [f"{MODULES[m].relative_to(ROOT)}:{line}: {m} imports {t}"
                      for t, line in GRAPH[m] if t in comp]
    assert not found, f"import cycles {found}:\n" + "\n".join(lines)


def test_the_checks_can_fail(tmp_path):
    """The parser and the checks see what they must: a function-level import, an upward one, a cycle."""
    known = {"curiotorch.a", "curiotorch.b", "curiotorch.b.c"}
    src = tmp_path / "probe.py"
    src.write_text("def f():\n    from curiotorch.b import c\n    from . import a\n", encoding="utf-8")
    got = imports("curiotorch.probe", src, known)
    assert got == [("curiotorch.b.c", 2), ("curiotorch.a", 3)]
    assert cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert row_of("curiotorch.train")[0] > row_of("curiotorch.agent")[0]  # train would import the agent


@pytest.mark.parametrize("side,other", [("curiotorch.native", "curiotorch.envs"),
                                        ("curiotorch.envs.arm.native_readout", "curiotorch.native")])
def test_each_native_kernel_is_imported_by_its_own_side_only(side, other):
    users = sorted(m for m, ts in GRAPH.items() if any(t == side for t, _ in ts))
    assert users and not [u for u in users if u == other or u.startswith(other + ".")], users
