"""``python -m curiotorch.ablate``: plan the sweep, run its variants through Hydra's launcher, aggregate."""

from __future__ import annotations

import io
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from curiotorch.ablate.aggregate import aggregate
from curiotorch.ablate.plan import _write_plan, plan
from curiotorch.ablate.progress import Progress
from curiotorch.ablate.resume import jobs_to_run
from curiotorch.config import ConfigError, compose

__all__ = ["HELP", "main", "run_variant"]


def run_variant(overrides: list[str]) -> str:
    """One variant, in a launcher's worker: a quiet train run; its summary goes to ``<variant>/run.txt``."""
    from curiotorch.analysis.metrics import metrics_for_run
    from curiotorch.runlog import atomic_write_text
    from curiotorch.train import run

    out = io.StringIO()
    run_dir = run(compose(overrides), overrides, out=out)
    atomic_write_text(run_dir / "run.txt", out.getvalue())
    # the metrics are computed here, in the worker, so the aggregation only reads them
    atomic_write_text(run_dir / "robot_metrics.csv", metrics_for_run(run_dir).to_csv(index=False))
    return str(run_dir)


HELP = """usage: python -m curiotorch.ablate [key=value ...]

Runs every variant of a sweep file (configs/ablate/<file>.yaml) with `seeds` robots each, one job per
variant through Hydra's launcher, then aggregates runs/ablate-<time>/ (results.csv, summary.md, plots,
tensorboard/). Keys:
  ablate=<file>      sweep file (default: default) or a path to a .yaml file
  seeds=N steps=N    robots per variant (default 32) and steps (default 10000)
  seed=N             seed of robot 0 (robot b has seed + b)
  preset=quick       4 seeds, 2000 steps
  name=<folder>      sweep folder name under runs_dir (default ablate-<time>)
  resume=runs/ablate-<time>   finish an interrupted sweep (finished variants are kept)
  hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray  hydra.launcher.<key>=<value>
  any train override (e.g. env.noise_scale=2 network.alpha=0.3) applies to every variant; one that
  gives a key another value than a variant sets is refused (it would mislabel that variant)
"""


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point (``curiotorch-ablate``); returns the exit status."""
    from curiotorch.launch import check_launcher, failures, launch

    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(HELP)
        return 0
    flags = [a for a in args if a.startswith("-")]
    if flags:
        print(f"config error: unknown option {flags[0]!r}; valid options: -h/--help", file=sys.stderr)
        return 2
    try:
        p = plan(args)
        check_launcher(p["launcher"], p["sweep_dir"])  # a bad launcher is refused before anything is written
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    sweep = Path(p["sweep_dir"])
    sweep.mkdir(parents=True, exist_ok=True)
    if not p["resumed"]:
        _write_plan(p)
    names, jobs = jobs_to_run(p)
    done = len(p["variants"]) - len(names)
    print(f"Sweep {sweep}: {len(p['variants'])} variant(s) × {p['seeds']} seed(s) × {p['steps']} steps"
          + (f"; {done} finished already" if done else ""), flush=True)
    t0 = time.perf_counter()
    failed: list[BaseException] = []
    if jobs:
        try:
            with Progress(p, enabled=sys.stderr.isatty()):
                returns = launch(jobs, run_variant, sweep, p["launcher"], labels=names)
            failed = failures(returns)
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"\nInterrupted. Finish the sweep with:\n  python -m curiotorch.ablate resume={sweep}",
                  file=sys.stderr)
            return 130
    wall = time.perf_counter() - t0
    for exc in failed:
        print(f"variant failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    files = aggregate(sweep)
    print(f"Ran {len(jobs)} variant(s) in {wall:.1f} s.")
    print(Path(files["summary"]).read_text())
    for key in ("results", "summary", "grid", "bars", "tensorboard"):
        if key in files:
            print(f"{key}: {files[key]}")
    if failed:
        print(f"{len(failed)} variant(s) failed; rerun them with: python -m curiotorch.ablate resume={sweep}",
              file=sys.stderr)
        return 1
    return 0

