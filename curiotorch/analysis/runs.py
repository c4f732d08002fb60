"""A finished run folder read back whole: its config, metrics and saved trace rows (:class:`Run`).

Shared by the reports (:mod:`curiotorch.analysis.fidelity`, ``.metrics``, ``.memory``), so that none of them
imports another to read a run.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

__all__ = ["Run", "load_run"]


@dataclass
class Run:
    """A run folder's config, metrics and saved trace rows (``[T, B, ...]`` numpy arrays)."""

    path: Path
    cfg: object
    metrics: dict
    rows: dict[str, np.ndarray]

    @property
    def actions(self) -> list[str]:
        return list(self.metrics["actions"])

    @property
    def slot_labels(self) -> list[str | None]:
        return list(self.metrics["slot_labels"])

    @property
    def label_index(self) -> dict[str, int]:
        return {lab: i for i, lab in enumerate(self.slot_labels) if lab is not None}

    @property
    def reconfigurations(self) -> list[int]:
        return sorted({s for r in self.metrics["reconfiguration_steps"] for s in r})

    def spans_after(self, module: str = "motor2") -> list[tuple[int, int]]:
        """The configuration spans ``[start, end)`` from the first one with ``module`` attached to the end
        (the paper schedule: motor 2 at 4000, the touch sensor at 6000 → [(4000, 6000), (6000, 10000)])."""
        conf = self.rows["configuration"][:, 0]
        names = {int(k): v.split("+") for k, v in self.metrics["configurations"].items()}
        with_module = np.flatnonzero([module in names.get(int(c), []) for c in conf])
        if not with_module.size:
            raise ValueError(f"{self.path}: no step has {module} attached")
        t = len(conf)
        cuts = [int(with_module[0])] + [s for s in self.reconfigurations if s > with_module[0]] + [t]
        return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


def load_run(path: str | Path) -> Run:
    """Read ``config.yaml``, ``metrics.json`` and the trace segments of a finished run."""
    from omegaconf import OmegaConf

    from curiotorch.runlog import Trace

    path = Path(path)
    for f in ("config.yaml", "metrics.json"):
        if not (path / f).is_file():
            raise FileNotFoundError(f"{path} has no {f}: not a finished run folder")
    cfg = OmegaConf.load(path / "config.yaml")
    metrics = json.loads((path / "metrics.json").read_text())
    folder, steps = path / "checkpoints" / "trace", int(metrics["steps"])
    trace = Trace(full=bool(cfg.logging.trace))  # a light trace (logging.trace=false): no sensations
    trace.load_segments(folder, steps, prune=False)  # read only: never delete a run's segments
    parts = [rows for _, rows in trace.iter_rows()]
    arrays = {k: torch.cat([p[k] for p in parts]).numpy() for k in trace.keys}
    return Run(path, cfg, metrics, arrays)
