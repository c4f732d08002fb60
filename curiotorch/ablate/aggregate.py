"""Aggregating a sweep folder: whatever finished is written as ``results.csv``, ``summary.md``, the plots
and the TensorBoard folder."""

from __future__ import annotations

from pathlib import Path

from curiotorch.ablate.markdown import summary_markdown
from curiotorch.ablate.plots import plot_bars, plot_grid
from curiotorch.ablate.results import results
from curiotorch.ablate.tensorboard_log import log_tensorboard

__all__ = ["aggregate"]


def aggregate(sweep_dir: str | Path) -> dict[str, Path]:
    """Aggregate whatever finished under the sweep folder; return the written files."""
    from curiotorch.runlog import atomic_write_text

    sweep = Path(sweep_dir)
    df = results(sweep)
    out = {"results": atomic_write_text(sweep / "results.csv", df.to_csv(index=False))}
    out["summary"] = atomic_write_text(sweep / "summary.md", summary_markdown(df, f"Ablation {sweep.name}"))
    if not df.empty:
        variants = list(dict.fromkeys(df["variant"]))
        out["grid"] = plot_grid(sweep, variants)
        out["bars"] = plot_bars(df, sweep)
        log_tensorboard(df, sweep)
        out["tensorboard"] = sweep / "tensorboard"
    return out
