"""Resuming a sweep: which variants finished, which stopped half-way (resumed from their last checkpoint)
and which start from scratch."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

__all__ = ["jobs_to_run", "variant_state"]


def variant_state(run_dir: Path, steps: int) -> tuple[str, int]:
    """``("done" | "partial" | "new", steps reached)`` of a variant's run folder."""
    from curiotorch.runlog import Checkpoints

    metrics = run_dir / "metrics.json"
    if metrics.is_file():
        try:
            if json.loads(metrics.read_text()).get("steps") == steps:
                return "done", steps
        except (OSError, ValueError):
            pass
    latest = Checkpoints(run_dir).latest() if run_dir.is_dir() else None
    if latest is not None and latest[0] < steps:
        return "partial", latest[0]
    return "new", 0


def jobs_to_run(p: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The variants still to run and their jobs: new ones from scratch, half-finished ones resumed."""
    names, jobs = [], []
    for v, job in p["variants"].items():
        run_dir = Path(p["sweep_dir"]) / v
        state, _ = variant_state(run_dir, p["steps"])
        if state == "done":
            continue
        if state == "partial":
            job = [f"resume={run_dir}", "logging.progress=false"]
        elif run_dir.exists():
            shutil.rmtree(run_dir)  # started but no checkpoint yet: nothing to keep
        names.append(v)
        jobs.append(job)
    return names, jobs
