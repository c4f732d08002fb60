"""The run's checkpoints ``checkpoints/ckpt-<step>.pt`` (:class:`Checkpoints`), written atomically."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from curiotorch.runlog import files
from curiotorch.runlog.files import CorruptFileError, torch_load

__all__ = ["Checkpoints"]


class Checkpoints:
    """Periodic and final checkpoints ``checkpoints/ckpt-<step>.pt`` (atomic; the newest ``keep`` kept)."""

    def __init__(self, run_dir: Path, keep: int = 2) -> None:
        self.dir = Path(run_dir) / "checkpoints"
        self.trace_dir = self.dir / "trace"
        self.keep = keep

    def paths(self) -> list[tuple[int, Path]]:
        out = []
        for p in self.dir.glob("ckpt-*.pt") if self.dir.is_dir() else []:
            m = re.fullmatch(r"ckpt-(\d+)\.pt", p.name)
            if m:
                out.append((int(m.group(1)), p))
        return sorted(out)

    def save(self, step: int, state: dict[str, Any]) -> Path:
        self.dir.mkdir(parents=True, exist_ok=True)
        path = files.atomic_torch_save(state, self.dir / f"ckpt-{step:09d}.pt")
        for _, old in self.paths()[: -self.keep]:
            old.unlink(missing_ok=True)
        return path

    def latest(self) -> tuple[int, Path] | None:
        paths = self.paths()
        return paths[-1] if paths else None

    def load(self, step: int, path: Path) -> dict[str, Any]:
        """Checkpoint ``path`` (of ``step``) as a dict; :class:`CorruptFileError` naming it if not one."""
        try:
            state = torch_load(path)
        except Exception as exc:  # truncated, empty, garbage: named by its type
            why = type(exc).__name__
            raise CorruptFileError(f"{path}: unreadable checkpoint ({why})", path, why) from exc
        why = None
        if not isinstance(state, dict):
            why = "not a checkpoint"
        elif state.get("step") != step:
            why = f"holds step {state.get('step')!r}, its name says {step}"
        if why is not None:
            raise CorruptFileError(f"{path}: {why}", path, why)
        return state
