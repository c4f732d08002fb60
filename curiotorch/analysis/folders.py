"""Finding finished runs: a run folder, or the run folders of a sweep folder (docs/train.md "Outputs")."""

from __future__ import annotations

from pathlib import Path


def finished_runs(path: str | Path) -> list[Path]:
    """``[path]`` if ``path`` is a finished run (it holds ``metrics.json``), else its finished run
    sub-folders in name order (a sweep folder); empty when there are none."""
    path = Path(path)
    if (path / "metrics.json").is_file():
        return [path]
    return sorted(p for p in path.iterdir() if (p / "metrics.json").is_file())
