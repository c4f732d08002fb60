"""``summary.md``: means with 95 % intervals per variant, and the shares of robots meeting the paper's
Figure 6 statements (Wilson intervals)."""

from __future__ import annotations

import math

from curiotorch.ablate.results import summary_metrics
from curiotorch.analysis.stats import mean_ci, wilson

__all__ = ["summary_markdown"]


def _share_cell(values) -> str:
    """``share % [Wilson 95 %] k/n`` over the robots for which a statement is decided (NaN: not reached)."""
    vals = values.dropna().astype(bool)
    p, lo, hi = wilson(int(vals.sum()), len(vals))
    if math.isnan(p):
        return "–"
    return f"{100 * p:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] {int(vals.sum())}/{len(vals)}"


def summary_markdown(df, title: str) -> str:
    """``summary.md``: per variant, mean ± 95 % CI of the main metrics (with the n of each cell that averages
    fewer robots than the variant has) and the shares of robots meeting the Figure 6 statements."""
    lines = [f"# {title}", ""]
    if df.empty:
        return "\n".join([*lines, "No variant has finished yet.", ""])
    variants = list(dict.fromkeys(df["variant"]))
    cols = summary_metrics(df)
    lines += ["Mean ± half-width of the 95 % confidence interval (Student's t) over the robots (seeds); "
              "n = robots of the variant. A cell over fewer robots says so, `(n = k)`: a latency is averaged "
              "over the robots whose focus shifted, a ratio over those with a non-zero baseline "
              "(docs/ablate.md).", ""]
    lines += ["| variant | n | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for v in variants:
        d = df[df["variant"] == v]
        cells = []
        for c in cols:
            m, h, k = mean_ci(d[c])
            cell = "–" if math.isnan(m) else f"{m:.3g}" + ("" if math.isnan(h) else f" ± {h:.2g}")
            cells.append(cell + (f" (n = {k})" if 0 < k < len(d) else ""))
        lines.append(f"| {v} | {len(d)} | " + " | ".join(cells) + " |")
    for prefix, text in (
        ("fig6_", "Share of robots for which each of the paper's Figure 6 statements (§4.2, one sentence "
                  "each) holds, with its 95 % Wilson interval and k/n (n = robots that reached the "
                  "statement's span; – where none did); definitions in docs/ablate.md."),
        ("loose_", "Looser readings of Figure 6 (not what §4.2 says; earlier versions reported them under "
                   "the statements' names), for comparison only."),
    ):
        keys = [c for c in df.columns if c.startswith(prefix)]
        if not keys:
            continue
        lines += ["", text, ""]
        lines += ["| variant | " + " | ".join(c.removeprefix(prefix) for c in keys) + " |",
                  "|---|" + "---|" * len(keys)]
        for v in variants:
            d = df[df["variant"] == v]
            lines.append(f"| {v} | " + " | ".join(_share_cell(d[c]) for c in keys) + " |")
    return "\n".join([*lines, ""])
