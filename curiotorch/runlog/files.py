"""Atomic files and run folders: every file of a run is written to a temporary file, then renamed.

A run killed at any moment leaves either the old or the new version of a file, never a torn one; a file a
resume finds bad is renamed ``*.corrupt`` (:func:`mark_corrupt`) and kept; what a resume that goes back
would overwrite is moved to ``set-aside-<n>/`` (:func:`set_aside`).
"""

from __future__ import annotations

import itertools
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

__all__ = [
    "CorruptFileError",
    "TraceGapError",
    "atomic_torch_save",
    "atomic_write_bytes",
    "atomic_write_text",
    "create_run_dir",
    "mark_corrupt",
    "run_name",
    "set_aside",
    "torch_load",
    "write_json",
]


class CorruptFileError(ValueError):
    """A checkpoint or trace segment that cannot be read (truncated, empty, garbage); names the file.

    ``path``: the bad file, where known (resume renames that file, and only that one: :func:`mark_corrupt`);
    ``reason``: what is wrong with it, without its name (e.g. ``UnpicklingError``).
    """

    def __init__(self, msg: str, path: Path | None = None, reason: str | None = None) -> None:
        super().__init__(msg)
        self.path = Path(path) if path is not None else None
        self.reason = reason if reason is not None else msg


class TraceGapError(ValueError):
    """The saved trace segments lack the rows of steps ``[start, end)`` (a segment file is missing)."""

    def __init__(self, msg: str, start: int, end: int) -> None:
        super().__init__(msg)
        self.start, self.end = int(start), int(end)


def mark_corrupt(path: Path) -> Path:
    """Rename a bad file ``<name>.corrupt`` (``.corrupt-2``, ... if taken: an earlier one is never replaced);
    it is kept for inspection and no longer read. Returns the new path."""
    path = Path(path)
    for i in itertools.count(1):
        new = path.with_name(f"{path.name}.corrupt" + (f"-{i}" if i > 1 else ""))
        if not new.exists():
            path.rename(new)
            return new
    raise AssertionError("unreachable")


def set_aside(run_dir: Path, move: Sequence[Path] = (), copy: Sequence[Path] = ()) -> Path | None:
    """Move ``move`` (and copy ``copy``) into ``run_dir/set-aside-<n>/`` (the first free n), keeping their
    paths relative to the run folder; returns that folder (None when both are empty). Nothing is deleted:
    a resume that goes back past a checkpoint puts here what the run would overwrite (docs/train.md)."""
    import shutil

    run_dir = Path(run_dir)
    if not move and not copy:
        return None
    for n in itertools.count(1):
        dest = run_dir / f"set-aside-{n}"
        try:
            dest.mkdir()
            break
        except FileExistsError:
            continue
    for src, how in [*((p, shutil.copy2) for p in copy), *((p, shutil.move) for p in move)]:
        target = dest / Path(src).relative_to(run_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        how(str(src), str(target))
    return dest


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj: Any, path: Path) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def torch_load(path: Path) -> Any:
    """Load a checkpoint or trace segment safely (``weights_only=True``: tensors and plain containers)."""
    return torch.load(path, map_location="cpu", weights_only=True)


def run_name(env: str, network: str, seed: int, now: float | None = None) -> str:
    """``<YYYYmmdd-HHMMSS>-<env>-<network>-s<seed>`` (local time)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return f"{stamp}-{env}-{network}-s{seed}"


def create_run_dir(runs_dir: str | Path, name: str) -> Path:
    """Create ``runs_dir/name`` (``name-2``, ``name-3``, ... if it exists) and return it."""
    root = Path(runs_dir)
    root.mkdir(parents=True, exist_ok=True)
    for i in range(1, 10_000):
        path = root / (name if i == 1 else f"{name}-{i}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise RuntimeError(f"cannot create a run folder for {name!r} in {root}")


def write_json(path: Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")
