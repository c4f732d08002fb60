"""Which stimuli the robots learn to control, per variant of a sweep (paper §5.1; docs/experiments.md
"Events").

``python -m curiotorch.analysis.control runs/<sweep or run>`` prints, for each run folder with a full trace,
the mean number of labels each robot controls in each configuration phase and the information of its
best-controlled label (:func:`curiotorch.analysis.metrics.control_table`: bias-corrected mutual
information between the action and the sign of the label's change, ≥ ``CONTROL_BITS`` over a phase's
windows = controlled), and the share of robots that control each label over the last phase.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from curiotorch.analysis.folders import finished_runs


def variant_control(
    run_dir: str | Path, robots: int | None = None, steps: int | None = None
) -> dict[str, Any]:
    """``phases`` (span starts), per phase ``(mean, ci95)`` of labels controlled and of the best label's bits
    over robots, and per label the share of robots that control it over the last phase. ``robots`` keeps
    the first robots only (robot b of a batch is the single robot b, so a larger run's first robots are a
    smaller run's robots), ``steps`` the phases that start before it."""
    from curiotorch.analysis.metrics import control_for_run
    from curiotorch.analysis.stats import mean_ci

    table = control_for_run(run_dir)
    if robots is not None:
        table = table[table["robot"] < robots]
    if steps is not None:
        table = table[table["start"] < steps]
    starts = sorted(table["start"].unique())
    per = table.groupby(["start", "robot"])
    count = per["controls"].sum()
    best = per["bits"].max()
    last = table[table["start"] == starts[-1]]
    return {
        "phases": [int(s) for s in starts],
        "controlled": {int(s): mean_ci(count.loc[s].to_numpy(float)) for s in starts},
        "best_bits": {int(s): mean_ci(best.loc[s].to_numpy(float)) for s in starts},
        "labels_last": last.groupby("label")["controls"].mean().to_dict(),
        "robots": int(table["robot"].nunique()),
    }


def _cell(m: float, ci: float, nd: int = 2) -> str:
    if math.isnan(m):
        return "–"
    return f"{m:.{nd}f}" if math.isnan(ci) else f"{m:.{nd}f} ± {ci:.{nd}f}"


def markdown(results: dict[str, dict[str, Any]]) -> str:
    """Two tables: labels controlled (and the best label's bits) per phase; robots controlling each label."""
    first = next(iter(results.values()))
    phases = first["phases"]
    head = " | ".join(f"from {s}" for s in phases)
    bits = " | ".join(f"bits from {s}" for s in phases)
    lines = [f"| variant | robots | {head} | {bits} |",
             "|---|---|" + "---|" * (2 * len(phases))]
    for name, r in results.items():
        cells = [_cell(*r["controlled"].get(s, (math.nan, math.nan, 0))[:2], 1) for s in phases]
        cells += [_cell(*r["best_bits"].get(s, (math.nan, math.nan, 0))[:2], 2) for s in phases]
        lines.append(f"| {name} | {r['robots']} | " + " | ".join(cells) + " |")
    labels = sorted({lab for r in results.values() for lab in r["labels_last"]})
    lines += ["", f"Share of robots controlling each label from step {phases[-1]} on:", "",
              "| variant | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for name, r in results.items():
        shares = [r["labels_last"].get(lab, math.nan) for lab in labels]
        lines.append(f"| {name} | " + " | ".join("–" if math.isnan(x) else f"{100 * x:.0f} %" for x in shares)
                     + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m curiotorch.analysis.control",
                                     description="Which labels the robots control, per run of a sweep.")
    parser.add_argument("path", help="a run folder, or a sweep folder of runs, with a full trace")
    parser.add_argument("--robots", type=int, default=None, help="only the first N robots of each run")
    parser.add_argument("--steps", type=int, default=None, help="only the phases that start before step T")
    args = parser.parse_args(argv)
    path = Path(args.path)
    runs = finished_runs(path)
    if not runs:
        print(f"error: {path} holds no finished run folder", file=sys.stderr)
        return 2
    try:
        results = {p.name: variant_control(p, args.robots, args.steps) for p in runs}
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("Labels each robot controls per phase (mean ± 95 % CI over robots), then the best-controlled "
          "label's bits (the phase's columns start at the steps shown):\n")
    print(markdown(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
