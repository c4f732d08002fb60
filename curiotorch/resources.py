"""Where the project's data folders are: ``envs/`` (robots as data) and ``configs/`` (experiments).

In a source checkout (and an editable install) they are the top-level folders beside ``curiotorch/``; a
wheel carries copies as ``curiotorch/_data/envs`` and ``curiotorch/_data/configs`` (see pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir_candidates(name: str) -> list[Path]:
    """Where the folder ``name`` may be, in order: the installed copy, then the checkout's."""
    return [_PACKAGE / "_data" / name, _PACKAGE.parent / name]


def data_dir(name: str) -> Path:
    """The folder ``name`` ("envs" or "configs"): the installed copy if there is one, else the checkout's."""
    for candidate in data_dir_candidates(name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"curiotorch's {name!r} folder is neither installed ({_PACKAGE / '_data' / name}) nor beside the "
        f"package ({_PACKAGE.parent / name}); reinstall curiotorch"
    )
