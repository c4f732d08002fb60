"""Modified bifurcation diagram (paper §3.1) and ``python -m curiotorch.analysis.bifurcation runs/<name>``.

The action time series is cut into windows of ``window`` steps (200 in the paper); each window gives one
histogram of actions, i.e. one column of the image. The whole image is normalised to its largest count and
drawn in false colour ("hot": white/yellow = strong attention focus, black = never chosen), time in steps on
the x axis, actions on the y axis. Reconfigurations are marked by vertical lines.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from curiotorch.analysis.attention import window_histograms


def normalised(counts: np.ndarray) -> np.ndarray:
    """The image of paper §3.1: counts divided by the largest count of the whole image (0 if empty)."""
    c = np.asarray(counts, dtype=np.float64)
    peak = c.max() if c.size else 0.0
    return c / peak if peak > 0 else np.zeros_like(c)


def figure(
    counts: np.ndarray,
    action_names: Sequence[str],
    window: int,
    reconfigurations: Sequence[int] = (),
    title: str = "Modified bifurcation diagram",
    total_steps: int | None = None,
):
    """Draw counts ``[W, M]`` and return the matplotlib figure (Agg backend, no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    counts = np.asarray(counts)
    m = counts.shape[1] if counts.ndim == 2 else len(action_names)
    fig = Figure(figsize=(8, 1.2 + 0.35 * max(m, 1)), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    im = draw(ax, counts, action_names, window, reconfigurations, total_steps)
    if im is not None:
        fig.colorbar(im, ax=ax, label="count / largest count", pad=0.01)
    # Centred on the figure, not on the (narrower) axes, so that a long run name is not cut at the edge.
    fig.suptitle(f"{title} (window = {window} steps)", fontsize="medium")
    return fig


def draw(
    ax,
    counts: np.ndarray,
    action_names: Sequence[str],
    window: int,
    reconfigurations: Sequence[int] = (),
    total_steps: int | None = None,
    legend: bool = True,
):
    """Draw counts ``[W, M]`` on matplotlib axes ``ax``; return the image (None if empty) for a colour bar."""
    counts = np.asarray(counts)
    w, m = counts.shape if counts.ndim == 2 else (0, len(action_names))
    img = normalised(counts).T  # [M, W]
    steps = total_steps if total_steps is not None else w * window
    im = None
    if w and m:
        im = ax.imshow(
            img,
            aspect="auto",
            origin="lower",
            cmap="hot",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
            extent=(0, w * window, -0.5, m - 0.5),
        )
    for s in reconfigurations:
        ax.axvline(s, color="cyan", linestyle="--", linewidth=1.2)
    if reconfigurations and legend:
        ax.plot([], [], color="cyan", linestyle="--", label="reconfiguration")
        ax.legend(loc="upper left", fontsize="small", framealpha=0.6)
    ax.set_xlim(0, max(steps, 1))
    ax.set_yticks(range(m), list(action_names)[:m])
    ax.set_ylim(-0.5, m - 0.5)
    ax.set_xlabel("time (steps)")
    ax.set_ylabel("action")
    return im


def save(fig, path: str | Path) -> Path:
    """Write the figure as PNG atomically (temp file + rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png")
    tmp.replace(path)
    return path


def figure_rgb(fig) -> np.ndarray:
    """The rendered figure as an ``[H, W, 3]`` uint8 array (for TensorBoard's ``add_image``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def read_trace_actions(trace: str | Path, action_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read ``(actions [T, B], configuration [T, B])`` (action slot indices) from a ``trace.csv.gz``."""
    index = {a: i for i, a in enumerate(action_names)}
    steps, robots, acts, confs = [], [], [], []
    with gzip.open(trace, "rt", newline="") as f:
        reader = csv.DictReader(f)
        for row in reader:
            steps.append(int(row["step"]))
            robots.append(int(row["robot"]))
            acts.append(index.get(row["action"], -1))
            confs.append(int(row["configuration"]))
    if not steps:
        return np.zeros((0, 1), np.int64), np.zeros((0, 1), np.int64)
    s, r = np.asarray(steps), np.asarray(robots)
    s0 = s.min()
    t, b = s.max() - s0 + 1, r.max() + 1
    a = np.full((t, b), -1, np.int64)
    c = np.full((t, b), -1, np.int64)
    a[s - s0, r] = acts
    c[s - s0, r] = confs
    return a, c


def redraw(run_dir: str | Path, window: int | None = None, max_robots: int = 16) -> list[Path]:
    """Redraw ``bifurcation.png`` (and ``bifurcation_r{b}.png`` for B > 1) from a run folder.

    Uses the histograms stored in ``metrics.json`` when ``window`` is the run's, otherwise recomputes them
    from ``trace.csv.gz`` and writes ``bifurcation_w{window}.png`` (the run's own picture is kept).
    For B > 1 the summary image sums all robots' histograms.
    """
    run = Path(run_dir)
    metrics_path = run / "metrics.json"
    if not metrics_path.is_file():
        raise FileNotFoundError(f"{metrics_path} not found: is {run} a finished curiotorch run folder?")
    meta = json.loads(metrics_path.read_text())
    names = meta["actions"]
    w = int(window or meta["window"])
    if w == meta["window"]:
        counts = np.asarray(meta["windows"]["histograms"], dtype=np.int64).reshape(
            meta["batch_size"], -1, len(names)
        )
    else:
        trace = run / "trace.csv.gz"
        if not trace.is_file():
            raise FileNotFoundError(f"{trace} not found (needed to recompute windows of {w} steps)")
        actions, _ = read_trace_actions(trace, names)
        counts = window_histograms(actions, len(names), w).reshape(actions.shape[1], -1, len(names))
    recon = meta["reconfiguration_steps"]
    stem = "bifurcation" if w == meta["window"] else f"bifurcation_w{w}"
    return draw_run(run, counts, names, w, recon, meta["steps"], max_robots, meta.get("name", run.name), stem)


def draw_run(
    run: Path,
    counts: np.ndarray,
    names: Sequence[str],
    window: int,
    recon: Sequence[Sequence[int]],
    steps: int,
    max_robots: int,
    title: str,
    stem: str = "bifurcation",
) -> list[Path]:
    """Write ``<stem>.png`` (all robots) and, when B > 1, ``<stem>_r{b}.png`` for the first ``max_robots``."""
    b = counts.shape[0]
    written = []
    all_recon = sorted({s for r in recon for s in r})
    title = f"Modified bifurcation diagram\n{title}"
    label = title if b == 1 else f"{title}, all {b} robots"
    fig = figure(counts.sum(0), names, window, all_recon, label, steps)
    written.append(save(fig, run / f"{stem}.png"))
    if b > 1:
        for r in range(min(b, max_robots)):
            fig = figure(counts[r], names, window, recon[r], f"{title}, robot {r}", steps)
            written.append(save(fig, run / f"{stem}_r{r}.png"))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m curiotorch.analysis.bifurcation",
        description="Redraw the modified bifurcation diagram (paper §3.1) of a run folder.",
    )
    parser.add_argument("run", help="run folder, e.g. runs/<name>")
    parser.add_argument("--window", type=int, default=None, help="window in steps (default: the run's)")
    parser.add_argument("--max-robots", type=int, default=16, help="per-robot images for at most this many")
    args = parser.parse_args(argv)
    if args.window is not None and args.window <= 0:
        parser.error(f"--window must be positive, got {args.window}")
    try:
        paths = redraw(args.run, args.window, args.max_robots)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
