"""The sweep's TensorBoard folder ``tensorboard/<variant>/``: hparams, seed-averaged shares, the picture."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from curiotorch.ablate.results import _counts, summary_metrics

__all__ = ["log_tensorboard"]


def _pooled_picture(run_dir: Path, counts: np.ndarray, meta: dict) -> np.ndarray:
    """The seed-averaged bifurcation diagram as ``[H, W, 3]`` uint8: the run's own ``bifurcation.png`` (its
    robots pooled, normalised to the largest count: the same image as their mean), drawn if missing."""
    picture = run_dir / "bifurcation.png"
    if picture.is_file():
        from matplotlib.image import imread

        try:
            return (imread(picture)[..., :3] * 255).round().astype(np.uint8)
        except (OSError, ValueError, SyntaxError):  # unreadable: draw it again
            pass
    from curiotorch.analysis.bifurcation import figure, figure_rgb

    recon = sorted({s for x in meta["reconfiguration_steps"] for s in x})
    fig = figure(counts.mean(0), meta["actions"], meta["window"], recon, f"{run_dir.name}, mean of seeds",
                 meta["steps"])
    return figure_rgb(fig)


def log_tensorboard(df, sweep_dir: Path) -> None:
    """``tensorboard/<variant>/``: hparams (the variant's parameters → metric means), the seed-averaged window
    shares as curves over time, and the seed-averaged bifurcation diagram."""
    from torch.utils.tensorboard import SummaryWriter
    from torch.utils.tensorboard.summary import hparams as hp_summary

    from curiotorch import tbcompat
    from curiotorch.analysis.attention import shares

    root = sweep_dir / "tensorboard"
    cols = summary_metrics(df)
    for v in dict.fromkeys(df["variant"]):
        d = df[df["variant"] == v]
        folder = root / v
        if folder.exists():
            shutil.rmtree(folder)  # rewritten whole each time the sweep is aggregated
        w = SummaryWriter(log_dir=str(folder))
        counts, meta = _counts(sweep_dir / v)
        sh = shares(counts).mean(0)  # [W, M]
        for k in range(sh.shape[0]):
            for j, a in enumerate(meta["actions"]):
                w.add_scalar(f"attention/share/{a}", float(sh[k, j]), (k + 1) * meta["window"])
        w.add_image("attention/bifurcation", _pooled_picture(sweep_dir / v, counts, meta), meta["steps"],
                    dataformats="HWC")
        params = {k.removeprefix("param."): (val if isinstance(val, int | float | str | bool) else str(val))
                  for k, val in d.iloc[0].items() if k.startswith("param.")}
        params["variant"] = v
        values = {f"ablate/{c}": float(np.nanmean(d[c])) for c in cols if d[c].notna().any()}
        for s in hp_summary(params, values):
            tbcompat.add_summary(w, s)
        for k, val in values.items():
            w.add_scalar(k, val, meta["steps"])
        w.close()
