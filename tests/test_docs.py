"""The README and docs/*.md stay true: their code runs and what they quote from files matches the files.

Conventions for the docs (README.md "Development" says the same for writers):

* a ```python block runs, the blocks of one file in order in one namespace, unless the line before it
  is ``<!-- not-run -->``; a line ``expr  # <literal>`` checks that ``expr`` evaluates to the literal;
* in a ```bash block, every ``python -m curiotorch.train ...`` command is parsed and composed as
  ``--cfg`` would (no run), every ``python -m <module>`` names an importable module and every
  ``python <file>.py`` an existing file;
* in the prose, every inline ``python -m curiotorch.train ...`` composes too (a value ``...`` stands for
  one left out), and every inline ``<group>.<key>=<value>`` names a key the part, env or group it belongs
  to takes (with the group choices and ``_target_`` of the same span; its value may be a placeholder or a
  bad value shown as an error);
* a ```yaml block after ``<!-- quote: <file> [<key.path>] -->`` is a quote of that file (of the mapping
  at ``key.path``): every key and value it shows must be in the file with the same value;
* the parameter tables of docs/equations.md name config keys; their values must be the configs' and the
  agent's defaults; the README's Python and torch ranges must be pyproject.toml's.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import io
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: pytest brings tomli, the same parser
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\s*$")
MARK = re.compile(r"^<!--\s*(.*?)\s*-->$")


@dataclass
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    mark: str  # the HTML comment just before the fence ('' if none)
    text: str

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    out: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = MARK.match(lines[k].strip()) if k >= 0 else None
        out.append(Block(path, i + 1, m.group(1), mark.group(1) if mark else "", "\n".join(lines[i + 1 : j])))
        i = j + 1
    return out


ALL = [b for p in DOCS for b in blocks(p)]


def _ids(items):
    return [str(p.relative_to(ROOT)) for p in items]


# ---------------------------------------------------------------------------------------------- python
PY_FILES = sorted({b.path for b in ALL if b.lang == "python" and b.mark != "not-run"})


def _run_block(block: Block, ns: dict) -> None:
    """Execute ``block``; a top-level expression line ending in ``# <literal>`` must evaluate to it."""
    src = block.text
    tree = ast.parse(src, filename=block.where())
    lines = src.splitlines()
    for node in tree.body:
        code_line = lines[node.lineno - 1]
        expect = None
        if isinstance(node, ast.Expr) and node.end_lineno == node.lineno and "#" in code_line:
            comment = code_line[node.end_col_offset :].strip()
            if comment.startswith("#"):
                with contextlib.suppress(ValueError, SyntaxError):
                    expect = ast.literal_eval(comment[1:].strip())
        where = f"{block.where()} + {node.lineno}: {code_line.strip()}"
        if expect is not None:
            got = eval(compile(ast.Expression(node.value), where, "eval"), ns)
            assert got == expect, f"{where}: the doc says {expect!r}, the code gives {got!r}"
        else:
            exec(compile(ast.Module([node], []), where, "exec"), ns)


@pytest.mark.parametrize("path", PY_FILES, ids=_ids(PY_FILES))
def test_python_blocks_run(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a block that writes files writes them here
    ns: dict = {"__name__": "__doc_block__"}
    for b in ALL:
        if b.path == path and b.lang == "python" and b.mark != "not-run":
            with contextlib.redirect_stdout(io.StringIO()):
                _run_block(b, ns)


# ---------------------------------------------------------------------------------------------- bash
def _commands(block: Block) -> list[list[str]]:
    """The shell commands of a block: one list of words per command (``&&``/``;`` split, comments cut)."""
    out = []
    for line in block.text.splitlines():
        words = shlex.split(line, comments=True)
        cmd: list[str] = []
        for w in [*words, "&&"]:
            if w in ("&&", ";", "||"):
                if cmd:
                    out.append(cmd)
                cmd = []
            else:
                cmd.append(w)
    return out


BASH = [(b, c) for b in ALL if b.lang == "bash" for c in _commands(b)]
PY_CMDS = [(b, c[c.index("python"):]) for b, c in BASH if "python" in c]


def _worked_example(words: list[str], tmp_path: Path, monkeypatch) -> None:
    """docs/agent.md's worked example where a command uses it: its module ``mynets`` importable, its
    ``configs/network/bandit.yaml`` in a copy of the configs (``$CURIOTORCH_CONFIGS``)."""
    text = (ROOT / "docs" / "agent.md").read_text()
    if any("mynets." in a or a == "network=bandit" for a in words):
        example = re.search(r"```python\n(# mynets\.py.*?)```", text, re.S)
        (tmp_path / "mynets.py").write_text(example.group(1))
        monkeypatch.syspath_prepend(str(tmp_path))
        sys.modules.pop("mynets", None)
    if "network=bandit" in words:
        import shutil

        shutil.copytree(ROOT / "configs", tmp_path / "configs")
        bandit = re.search(r"```yaml\n(# configs/network/bandit\.yaml.*?)```", text, re.S)
        (tmp_path / "configs" / "network" / "bandit.yaml").write_text(bandit.group(1))
        monkeypatch.setenv("CURIOTORCH_CONFIGS", str(tmp_path / "configs"))


def _own_robot(words: list[str], tmp_path: Path, monkeypatch) -> None:
    """docs/interfaces.md's robot of one's own where a command uses it: its module ``myrobots`` importable."""
    if any("myrobots." in a for a in words):
        text = (ROOT / "docs" / "interfaces.md").read_text()
        example = re.search(r"```python\n(# myrobots\.py.*?)```", text, re.S)
        (tmp_path / "myrobots.py").write_text(example.group(1))
        monkeypatch.syspath_prepend(str(tmp_path))
        sys.modules.pop("myrobots", None)


def _compose_train_command(args: list[str], where: str) -> None:
    """Compose the arguments of ``python -m curiotorch.train`` as ``--cfg`` would (no run)."""
    from curiotorch.config import compose, expand_sweeps

    if any(a in ("-h", "--help") for a in args):
        return
    flags = [a for a in args if a.startswith("-")]
    assert set(flags) <= {"-m", "--multirun", "--cfg"}, where
    # a placeholder such as runs/<name> stands for a value: compose with the bare word; key=... leaves it out
    given = [a for a in args if not a.startswith("-") and not a.endswith("=...")]
    overrides = [re.sub(r"<([\w-]+)>", r"\1", a) for a in given]
    for job in expand_sweeps(overrides, multirun=bool({"-m", "--multirun"} & set(flags))):
        compose(job)  # raises ConfigError naming the bad key


@pytest.mark.parametrize("block, cmd", PY_CMDS, ids=[f"{b.where()}:{' '.join(c)[:60]}" for b, c in PY_CMDS])
def test_bash_python_commands(block, cmd, tmp_path, monkeypatch):
    _worked_example(cmd, tmp_path, monkeypatch)
    _own_robot(cmd, tmp_path, monkeypatch)
    where = f"{block.where()}: {' '.join(cmd)}"
    args = cmd[1:]
    if args[:2] == ["-m", "curiotorch.train"]:
        _compose_train_command(args[2:], where)
    elif args[:1] == ["-m"]:
        if args[1] != "pytest":
            assert importlib.util.find_spec(args[1]) is not None, f"{where}: no module {args[1]}"
    elif args and args[0].endswith(".py"):
        assert (ROOT / args[0]).is_file(), f"{where}: no file {args[0]}"


def test_some_commands_are_checked():
    assert any(c[:3] == ["python", "-m", "curiotorch.train"] for _, c in PY_CMDS)


# ---------------------------------------------------------------------------------------------- inline
def inline_spans(path: Path) -> list[tuple[int, str]]:
    """The ``code`` spans of a file's prose (fenced blocks left out), with their 1-based line numbers."""
    out, fenced = [], False
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced:
            out += [(n, m.group(1)) for m in re.finditer(r"`([^`]+)`", line)]
    return out


SPANS = [(p, n, s) for p in DOCS for n, s in inline_spans(p)]
INLINE_TRAIN = [(p, n, s) for p, n, s in SPANS if s.startswith("python -m curiotorch.train")]
_GROUPS = "env|schedule|agent|network|novelty|motivation|policy|logging"
DOTTED = re.compile(rf"^\+?({_GROUPS})\.[A-Za-z_][\w.]*=")
INLINE_KEYS = [(p, n, s) for p, n, s in SPANS if any(DOTTED.match(w) for w in s.split())]


def _span_id(item) -> str:
    return f"{item[0].relative_to(ROOT)}:{item[1]}:{item[2][:50]}"


@pytest.mark.parametrize("item", INLINE_TRAIN, ids=[_span_id(i) for i in INLINE_TRAIN])
def test_inline_train_commands_compose(item, tmp_path, monkeypatch):
    path, line, span = item
    words = shlex.split(span)
    _worked_example(words, tmp_path, monkeypatch)
    _own_robot(words, tmp_path, monkeypatch)
    _compose_train_command(words[3:], f"{path.relative_to(ROOT)}:{line}: {span}")


@pytest.mark.parametrize("item", INLINE_KEYS, ids=[_span_id(i) for i in INLINE_KEYS])
def test_inline_keys_exist(item, tmp_path, monkeypatch):
    """``network.init_scale=0.5`` in prose about the default perceptron (which has no such key) fails."""
    from curiotorch.config import ConfigError, _check_key, _legacy, _parse, compose

    path, line, span = item
    words = span.split()
    _worked_example(words, tmp_path, monkeypatch)
    _own_robot(words, tmp_path, monkeypatch)
    chosen = [w for w in words if re.fullmatch(rf"({_GROUPS})=[\w-]+", w)]
    dotted = [w for w in words if DOTTED.match(w)]
    targets = [w for w in dotted if w.split("=")[0].endswith("._target_")]
    cfg = compose(chosen + targets)
    keys = [w.split("=")[0] + "=0" for w in dotted if w not in targets]  # the key only: values may be <...>
    for o in _parse(_legacy(keys)):
        try:
            _check_key(o, cfg)
        except ConfigError as exc:
            pytest.fail(f"{path.relative_to(ROOT)}:{line}: `{span}`: {exc}")


def test_inline_spans_are_checked():
    assert INLINE_TRAIN and len(INLINE_KEYS) >= 10
    assert any("network.rate=0.3" in s for _, _, s in INLINE_KEYS)


# ---------------------------------------------------------------------------------------------- yaml
QUOTES = [b for b in ALL if b.lang == "yaml" and b.mark.startswith("quote:")]


def _assert_subset(doc, real, where: str, key: str = "") -> None:
    if isinstance(doc, dict):
        assert isinstance(real, dict), f"{where}: {key or 'top'} is not a mapping in the file"
        for k, v in doc.items():
            assert k in real, f"{where}: key {key}{k} is not in the file (it has {list(real)})"
            _assert_subset(v, real[k], where, f"{key}{k}.")
    else:
        assert doc == real, f"{where}: {key.rstrip('.')} is {doc!r} in the doc but {real!r} in the file"


@pytest.mark.parametrize("block", QUOTES, ids=[b.where() for b in QUOTES])
def test_yaml_quotes_match_files(block):
    words = block.mark.split()[1:]
    file, key_path = ROOT / words[0], words[1] if len(words) > 1 else ""
    real = yaml.safe_load(file.read_text())
    for k in filter(None, key_path.split(".")):
        real = real[k]
    _assert_subset(yaml.safe_load(block.text), real, f"{block.where()} quoting {words[0]}")


def test_touch_quotes_are_checked():
    assert sum("touch" in b.text for b in QUOTES) >= 2  # README and docs/train.md


# ---------------------------------------------------------------------------------------------- tables
def _table(path: Path, anchor: str) -> list[list[str]]:
    """The rows (cells stripped, header and rule excluded) of the first table after ``<a id=anchor>``."""
    text = path.read_text(encoding="utf-8")
    start = text.index(f'<a id="{anchor}"></a>')
    rows, seen = [], False
    for line in text[start:].splitlines():
        if line.startswith("|"):
            seen = True
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif seen:
            break
    return rows[2:]


def _config_values() -> dict[str, object]:
    from dataclasses import fields

    from omegaconf import OmegaConf

    from curiotorch.agent import AgentConfig
    from curiotorch.config import compose

    cfg = OmegaConf.to_container(compose([]), resolve=True)
    groups = ("agent", "network", "novelty", "motivation", "policy", "logging", "env")
    flat = {f"{g}.{k}": v for g in groups for k, v in cfg[g].items()}
    for f in fields(AgentConfig):  # the agent's defaults must say the same as configs/agent/paper.yaml
        if f"agent.{f.name}" in flat:
            default, got = f.default, flat[f"agent.{f.name}"]
            same = default == got or (isinstance(default, tuple) and list(default) == got)
            assert same, f"AgentConfig.{f.name}={default!r} but configs/agent/paper.yaml has {got!r}"
    return flat


NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _numbers(text: str) -> list[float]:
    return [float(x) for x in NUMBER.findall(text.replace(" 000", "000"))]


def test_paper_parameters_table():
    rows = _table(ROOT / "docs" / "equations.md", "parameters")
    values = _config_values()
    checked = 0
    for symbol, _, paper, key in rows:
        key = key.strip("`")
        if key not in values:
            continue
        v = values[key]
        if isinstance(v, str):
            assert paper == v, f"docs/equations.md parameters: {symbol} is {paper} there, {key}={v!r}"
        else:
            assert _numbers(paper) == [float(v)], f"docs/equations.md: {symbol} = {paper} there, {key}={v}"
        checked += 1
    assert checked >= 14
    steps = yaml.safe_load((ROOT / "envs/arm/schedules/paper.yaml").read_text())["steps"]
    assert [r[2] for r in rows if "run length" in r[1]] == [str(steps)]


def test_choices_table():
    values = _config_values()
    checked = 0
    for _, default, key in _table(ROOT / "docs" / "equations.md", "choices"):
        key = key.strip("`")
        if key not in values or isinstance(values[key], bool):
            continue
        v = values[key]
        if isinstance(v, str):
            assert v in default, f"docs/equations.md choices: {key}={v!r} but the doc says {default!r}"
        else:
            want = [float(x) for x in (v if isinstance(v, list) else [v])]
            got = _numbers(default)[: len(want)]
            assert got == want, f"docs/equations.md choices: {key}={v!r} but the doc says {default!r}"
        checked += 1
    assert checked >= 7


def test_wundt_values_table():
    import torch

    from curiotorch.curiosity import wundt

    n_row, r_row = _wundt_rows()
    for n, r in zip(n_row, r_row, strict=True):
        got = float(wundt(torch.tensor(float(n), dtype=torch.float64)))
        assert f"{got:.4f}" == r, f"docs/equations.md: R({n}) = {r} there, {got:.6f} computed"


def _wundt_rows() -> tuple[list[str], list[str]]:
    text = (ROOT / "docs" / "equations.md").read_text(encoding="utf-8")
    section = text[text.index('<a id="wundt"></a>') :]
    rows = [line for line in section.splitlines() if line.startswith("|")][:3]
    n = [c.strip() for c in rows[0].strip("|").split("|")][1:]
    r = [c.strip() for c in rows[2].strip("|").split("|")][1:]
    return n, r


# ---------------------------------------------------------------------------------------------- links
LINK = re.compile(r"\]\(([^)#\s]+)(?:#([\w-]+))?\)")


@pytest.mark.parametrize("path", DOCS, ids=_ids(DOCS))
def test_relative_links_lead_somewhere(path):
    for target, anchor in LINK.findall(path.read_text(encoding="utf-8")):
        if "://" in target:
            continue
        dest = (path.parent / target).resolve()
        assert dest.exists(), f"{path.relative_to(ROOT)}: link to {target}, which does not exist"
        text = dest.read_text(encoding="utf-8") if dest.suffix == ".md" else ""
        if anchor and "<a id=" in text:  # a file with stable anchors: the anchor must be one of them
            assert f'<a id="{anchor}">' in text, f"{path.relative_to(ROOT)}: no anchor {target}#{anchor}"


@pytest.mark.skipif((ROOT / "CITATIONS.txt").exists(), reason="the sweep of CITATIONS.txt is pending")
def test_nothing_cites_files_outside_the_repository():
    pattern = re.compile(r"DESIGN §|DESIGN\.md|PLATFORM\.md|NXT\.md|shared/")
    bad = []
    for folder in ("curiotorch", "tests", "configs", "envs", "docs", "benches"):
        for f in (ROOT / folder).rglob("*"):
            if f.suffix in (".py", ".md", ".yaml", ".xml", ".c") and f.name != "test_docs.py":
                bad += [f"{f.relative_to(ROOT)}:{i}" for i, line in enumerate(f.read_text().splitlines(), 1)
                        if pattern.search(line)]
    bad += [f"README.md:{i}" for i, line in enumerate((ROOT / "README.md").read_text().splitlines(), 1)
            if pattern.search(line)]
    assert not bad, f"citations of files that are not in this repository: {bad}"


# ---------------------------------------------------------------------------------------------- README
def test_readme_python_and_torch_ranges_are_pyprojects():
    from packaging.specifiers import SpecifierSet

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"Python (\d+\.\d+)–(\d+\.\d+)", readme)
    assert m, "the README states the supported Python range as 'Python X.Y–X.Z'"
    lo, hi = (tuple(map(int, v.split("."))) for v in m.groups())
    spec = SpecifierSet(project["requires-python"])
    minors = [f"{lo[0]}.{n}" for n in range(lo[1] - 1, hi[1] + 2)]
    assert [v for v in minors if spec.contains(f"{v}.0")] == [f"{lo[0]}.{n}" for n in range(lo[1], hi[1] + 1)]
    m = re.search(r"any torch (\d+\.\d+)–(\d+\.\d+) works", readme)
    assert m, "the README states the supported torch range as 'any torch X.Y–X.Z works'"
    torch_pin = next(d for d in project["dependencies"] if d.startswith("torch"))
    spec = SpecifierSet(torch_pin[len("torch"):])
    lo_t, hi_t = m.groups()
    assert spec.contains(f"{lo_t}.0") and spec.contains(f"{hi_t}.0")
    major, minor = map(int, hi_t.split("."))
    assert not spec.contains(f"{major}.{minor + 1}.0")
