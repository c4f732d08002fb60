"""``python -m curiotorch.ablate``: variants of the experiment over many seeds, through Hydra's launchers.

A sweep file ``configs/ablate/<file>.yaml`` names variants as lists of train overrides. Each variant is one
job (one process): its seeds are the ``B = seeds`` robots of one batched run (robot ``b`` has seed
``seed + b``), written to ``runs/ablate-<time>/<variant>/``. The jobs go through the Hydra launcher that
``hydra/launcher=`` selects (:mod:`curiotorch.launch`); afterwards whatever finished under the sweep folder
is aggregated: ``results.csv`` (one row per robot and variant), ``summary.md`` (means with 95 % confidence
intervals; the share of seeds for which each of the paper's Figure 6 statements holds), plots, and
TensorBoard events (one run per variant). ``resume=runs/ablate-<time>`` finishes an interrupted sweep.
See docs/ablate.md.

One job per module: :mod:`.plan` (command line and sweep file), :mod:`.resume` (which variants still run),
:mod:`.progress` (the progress bar), :mod:`.results` (the results table), :mod:`.markdown` (``summary.md``),
:mod:`.plots`, :mod:`.tensorboard_log`, :mod:`.aggregate` and :mod:`.cli`; the statistics are
:mod:`curiotorch.analysis.stats`. Their names are re-exported here."""

from curiotorch.ablate.aggregate import aggregate
from curiotorch.ablate.cli import HELP, main, run_variant
from curiotorch.ablate.markdown import _share_cell, summary_markdown
from curiotorch.ablate.plan import (
    DEFAULT_SWEEP,
    OWN_KEYS,
    SWEEP_FILE,
    _dedupe,
    _load_yaml,
    _positive_int,
    _read_plan,
    _refuse_relabelling,
    _write_plan,
    load_sweep_file,
    plan,
)
from curiotorch.ablate.plots import plot_bars, plot_grid, representative
from curiotorch.ablate.progress import Progress
from curiotorch.ablate.results import (
    PREFIXED_METRICS,
    SUMMARY_METRICS,
    _counts,
    _flat_params,
    finished_variants,
    results,
    summary_metrics,
)
from curiotorch.ablate.resume import jobs_to_run, variant_state
from curiotorch.ablate.tensorboard_log import _pooled_picture, log_tensorboard
from curiotorch.analysis.stats import mean_ci, t975, wilson

__all__ = [
    "DEFAULT_SWEEP",
    "HELP",
    "OWN_KEYS",
    "PREFIXED_METRICS",
    "SUMMARY_METRICS",
    "SWEEP_FILE",
    "Progress",
    "_counts",
    "_dedupe",
    "_flat_params",
    "_load_yaml",
    "_pooled_picture",
    "_positive_int",
    "_read_plan",
    "_refuse_relabelling",
    "_share_cell",
    "_write_plan",
    "aggregate",
    "finished_variants",
    "jobs_to_run",
    "load_sweep_file",
    "log_tensorboard",
    "main",
    "mean_ci",
    "plan",
    "plot_bars",
    "plot_grid",
    "representative",
    "results",
    "run_variant",
    "summary_markdown",
    "summary_metrics",
    "t975",
    "variant_state",
    "wilson",
]
