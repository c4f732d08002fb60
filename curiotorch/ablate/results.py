"""A sweep's results table: one row per robot and finished variant, with its metrics, seed and the
variant's resolved parameters; the summary's metric columns."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from curiotorch.ablate.plan import SWEEP_FILE, _load_yaml

__all__ = ["PREFIXED_METRICS", "SUMMARY_METRICS", "finished_variants", "results", "summary_metrics"]


SUMMARY_METRICS = ("entropy", "window_entropy", "dwell_mean", "focus_switches", "lz", "cycle_share",
                   "td_abs", "q_range", "jsd_within")
PREFIXED_METRICS = ("jsd_ratio_", "shift_latency_", "relearn_", "limit_share", "strain_integral", "fault_")


def _flat_params(run_dir: Path) -> dict[str, Any]:
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(OmegaConf.load(run_dir / "config.yaml"), resolve=True)
    out: dict[str, Any] = {}

    def walk(prefix: str, node: Any) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(node, list):
            out[f"param.{prefix}"] = json.dumps(node)
        else:
            out[f"param.{prefix}"] = node

    walk("", {k: v for k, v in cfg.items() if k not in ("logging", "name", "runs_dir", "resume")})
    return out


def finished_variants(sweep_dir: Path) -> list[str]:
    """Variant folders under the sweep folder that finished (have metrics.json), in the plan's order."""
    plan_file = sweep_dir / SWEEP_FILE
    order = list(_load_yaml(plan_file).get("variants", {})) if plan_file.is_file() else []
    found = [p.name for p in sorted(sweep_dir.iterdir()) if (p / "metrics.json").is_file()]
    return [v for v in order if v in found] + [v for v in found if v not in order]


def results(sweep_dir: str | Path):
    """One row per robot and finished variant: every metric, the seed and the variant's resolved params."""
    import pandas as pd

    from curiotorch.analysis.metrics import cached_metrics_for_run

    sweep = Path(sweep_dir)
    frames = []
    for v in finished_variants(sweep):
        run_dir = sweep / v
        df = cached_metrics_for_run(run_dir)
        params = _flat_params(run_dir)
        head = pd.DataFrame({"variant": v, "run": df["run"],
                             "seed": int(params.get("param.seed", 0)) + df["robot"]}, index=df.index)
        cols = pd.DataFrame({k: [val] * len(df) for k, val in params.items()}, index=df.index)
        # variant, run, seed, the metrics, the params: one concat (inserting column by column fragments it)
        frames.append(pd.concat([head, df.drop(columns="run"), cols], axis=1))
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True, sort=False)


def summary_metrics(df) -> list[str]:
    cols = [c for c in SUMMARY_METRICS if c in df.columns and df[c].notna().any()]
    cols += [c for c in df.columns if c.startswith(PREFIXED_METRICS) and df[c].notna().any()]
    return cols


def _counts(run_dir: Path) -> tuple[np.ndarray, dict]:
    meta = json.loads((run_dir / "metrics.json").read_text())
    m = len(meta["actions"])
    counts = np.asarray(meta["windows"]["histograms"], float).reshape(meta["batch_size"], -1, m)
    return counts, meta
