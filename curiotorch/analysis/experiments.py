"""The tables of docs/experiments.md, printed from a sweep folder (paper §5.1 pain, §5.2 faults).

``python -m curiotorch.analysis.experiments runs/ablate-<time>`` prints, per variant, the mean ± half-width
of the 95 % Student-t interval over the seeds of the strain metrics (a sweep whose runs have a strain
label: ``configs/ablate/pain.yaml``) or of the fault-response metrics (a sweep whose runs have faults:
``configs/ablate/faults.yaml``), with the attention metrics beside them and the shares of seeds for which
the paper's Figure 6 statements hold (95 % Wilson interval). Definitions: :mod:`curiotorch.analysis.metrics`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from curiotorch.analysis.metrics import PAPER_STATEMENTS

PAIN_COLUMNS = ("limit_share", "strain_integral", "p3_share_A4", "p3_share_A5", "p3_share_A6", "entropy",
                "window_entropy", "focus_switches", "lz", "shift_latency_4000")
FAULT_COLUMNS = ("fault_share_before", "fault_share_after", "fault_latency", "fault_refocus",
                 "jsd_ratio_6000", "entropy", "p4_entropy")
#: the Figure 6 statements as results.csv names them (curiotorch/analysis/metrics.py PAPER_STATEMENTS)
FIG6 = tuple(f"fig6_{s}" for s in PAPER_STATEMENTS)


def table(df, columns: Sequence[str], shares: Sequence[str] = ()) -> str:
    """A markdown table: one row per variant, mean ± CI of ``columns``, Wilson shares of ``shares``."""
    from curiotorch.analysis.stats import mean_ci, wilson

    cols = [c for c in columns if c in df.columns]
    bools = [c for c in shares if c in df.columns]
    head = ["variant", "n", *cols, *(c.removeprefix("fig6_") for c in bools)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for v in dict.fromkeys(df["variant"]):
        d = df[df["variant"] == v]
        cells = []
        for c in cols:
            m, h, _ = mean_ci(d[c])
            cells.append("–" if math.isnan(m) else f"{m:.3g}" + ("" if math.isnan(h) else f" ± {h:.2g}"))
        for c in bools:
            vals = d[c].dropna().astype(bool)
            p, lo, hi = wilson(int(vals.sum()), len(vals))
            cells.append("–" if math.isnan(p) else f"{100 * p:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]")
        lines.append(f"| {v} | {len(d)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tables(sweep_dir: str | Path) -> str:
    """The strain table, the fault table, or both, of a sweep folder's finished variants."""
    from curiotorch.ablate import results

    df = results(sweep_dir)
    if df.empty:
        return "No variant has finished yet."
    out = []
    if "limit_share" in df.columns:
        out.append(table(df, PAIN_COLUMNS, FIG6))
    if "fault_step" in df.columns:
        out.append(table(df, FAULT_COLUMNS))
    if not out:
        out.append(table(df, PAIN_COLUMNS, FIG6))  # the columns it has (a crank-arm sweep: no strain)
    return "\n\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m curiotorch.analysis.experiments",
                                     description="The tables of docs/experiments.md from a sweep folder.")
    parser.add_argument("sweep", help="a sweep folder runs/ablate-<time>")
    args = parser.parse_args(argv)
    if not Path(args.sweep).is_dir():
        print(f"{args.sweep}: no such sweep folder", file=sys.stderr)
        return 2
    print(tables(args.sweep))
    return 0


if __name__ == "__main__":
    sys.exit(main())
