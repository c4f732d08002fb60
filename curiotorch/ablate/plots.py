"""The sweep's pictures: ``bifurcation_grid.png`` (a representative seed and the seed average per
variant) and ``metrics.png`` (a bar per variant with its 95 % interval)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from curiotorch.ablate.results import _counts, summary_metrics
from curiotorch.analysis.stats import mean_ci

__all__ = ["plot_bars", "plot_grid", "representative"]


def representative(counts: np.ndarray) -> int:
    """The robot whose window shares are closest (L2) to the seed average: the variant's typical picture."""
    from curiotorch.analysis.attention import shares

    sh = shares(counts)
    return int(((sh - sh.mean(0, keepdims=True)) ** 2).sum((1, 2)).argmin())


def plot_grid(sweep_dir: Path, variants: Sequence[str]) -> Path:
    """``bifurcation_grid.png``: per variant, a representative seed's diagram and the seed-averaged one."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from curiotorch.analysis.bifurcation import draw, save

    n = len(variants)
    height = 1.0 + 1.9 * n  # inches; fixed margins (a constrained layout costs seconds at 20 panels)
    fig = Figure(figsize=(13, height), dpi=90)
    axes = fig.subplots(n, 2, squeeze=False, gridspec_kw=dict(
        left=0.06, right=0.9, top=1 - 0.3 / height, bottom=0.55 / height, hspace=0.5, wspace=0.1))
    im = None
    for i, v in enumerate(variants):
        counts, meta = _counts(sweep_dir / v)
        r = representative(counts)
        recon = meta["reconfiguration_steps"]
        for j, (c, what) in enumerate(((counts[r], f"seed {r} (representative)"),
                                       (counts.mean(0), f"mean of {counts.shape[0]} seeds"))):
            ax = axes[i, j]
            im = draw(ax, c, meta["actions"], meta["window"], sorted({s for x in recon for s in x}),
                      meta["steps"], legend=False) or im
            ax.set_title(f"{v}: {what}", fontsize="medium")
            if i < n - 1:
                ax.set_xlabel("")
            if j:
                ax.set_ylabel("")
    if im is not None:
        fig.colorbar(im, cax=fig.add_axes((0.92, 0.3, 0.012, 0.4)), label="count / largest count")
    return save(fig, sweep_dir / "bifurcation_grid.png")


def plot_bars(df, sweep_dir: Path) -> Path:
    """``metrics.png``: one panel per summary metric, a bar per variant with its 95 % CI."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from curiotorch.analysis.bifurcation import save

    cols = summary_metrics(df)
    variants = list(dict.fromkeys(df["variant"]))
    ncol = 3
    nrow = max(1, math.ceil(len(cols) / ncol))
    height = 0.6 + 2.6 * nrow  # inches; fixed margins (a constrained layout costs seconds)
    fig = Figure(figsize=(4.2 * ncol, height), dpi=90)
    axes = fig.subplots(nrow, ncol, squeeze=False, gridspec_kw=dict(
        left=0.05, right=0.99, top=1 - 0.3 / height, bottom=1.0 / height, hspace=1.0, wspace=0.25)).ravel()
    x = np.arange(len(variants))
    for ax, c in zip(axes, cols, strict=False):
        stats = [mean_ci(df[df["variant"] == v][c]) for v in variants]
        means = [s[0] for s in stats]
        errs = [0 if math.isnan(s[1]) else s[1] for s in stats]
        ax.bar(x, means, yerr=errs, capsize=3, color="tab:orange")
        ax.set_xticks(x, variants, rotation=45, ha="right", fontsize="small")
        ax.set_title(c, fontsize="medium")
    for ax in axes[len(cols):]:
        ax.set_visible(False)
    return save(fig, sweep_dir / "metrics.png")
