"""``python -m curiotorch.ablate``: variants of the experiment over many seeds, through Hydra's launchers.

A sweep file ``configs/ablate/<file>.yaml`` names variants as lists of train overrides. Each variant is one
job (one process): its seeds are the ``B = seeds`` robots of one batched run (robot ``b`` has seed
``seed + b``), written to ``runs/ablate-<time>/<variant>/``. The jobs go through the Hydra launcher that
``hydra/launcher=`` selects (:mod:`curiotorch.launch`); afterwards whatever finished under the sweep folder
is aggregated: ``results.csv`` (one row per robot and variant), ``summary.md`` (means with 95 % confidence
intervals; the share of seeds for which each of the paper's Figure 6 statements holds), plots, and
TensorBoard events (one run per variant). ``resume=runs/ablate-<time>`` finishes an interrupted sweep.
See docs/ablate.md.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from curiotorch.analysis.stats import mean_ci, wilson
from curiotorch.analysis.stats import t975 as t975  # re-exported: the statistics live in analysis.stats
from curiotorch.config import ConfigError, _parse, compose, config_dir, group_options

OWN_KEYS = ("ablate", "seeds", "steps", "seed", "preset", "resume", "runs_dir", "name")
SWEEP_FILE = "sweep.yaml"
DEFAULT_SWEEP = "default"  # configs/ablate/default.yaml
SUMMARY_METRICS = ("entropy", "window_entropy", "dwell_mean", "focus_switches", "lz", "cycle_share",
                   "td_abs", "q_range", "jsd_within")
PREFIXED_METRICS = ("jsd_ratio_", "shift_latency_", "relearn_", "limit_share", "strain_integral", "fault_")


# ---------------------------------------------------------------------------------------------- plan
def _load_yaml(path: Path) -> dict[str, Any]:
    import yaml

    from curiotorch.yamlerror import describe

    try:
        data = yaml.safe_load(path.read_bytes()) or {}
    except yaml.YAMLError as exc:  # file, line and column on one line
        raise ConfigError(describe(exc, path)) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping")
    return data


def load_sweep_file(name: str) -> dict[str, Any]:
    """``configs/ablate/<name>.yaml`` (or a path to a YAML file), checked: ``variants`` maps names to lists
    of overrides."""
    path = Path(name)
    if not (path.suffix in (".yaml", ".yml") and path.is_file()):
        choices = group_options("ablate")
        if name not in choices:
            raise ConfigError(f"ablate={name!r}: no such sweep file; valid choices: {', '.join(choices)} "
                              f"(or a path to a .yaml file)")
        path = config_dir() / "ablate" / f"{name}.yaml"
    data = _load_yaml(path)
    variants = data.get("variants")
    if not isinstance(variants, dict) or not variants:
        raise ConfigError(f"{path}: 'variants' must map variant names to lists of overrides")
    for v, ov in variants.items():
        if not isinstance(v, str) or not v or "/" in v or v.startswith("."):
            raise ConfigError(f"{path}: variant name {v!r} must be a folder name")
        if ov is None:
            variants[v] = []
        elif not isinstance(ov, list) or not all(isinstance(x, str) for x in ov):
            raise ConfigError(f"{path}: variant {v!r}: expected a list of key=value overrides")
    common = data.get("overrides") or []
    if not isinstance(common, list) or not all(isinstance(x, str) for x in common):
        raise ConfigError(f"{path}: 'overrides' must be a list of key=value overrides")
    unknown = set(data) - {"description", "variants", "overrides", "seeds", "steps"}
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {sorted(unknown)}; valid: description, variants, "
                          f"overrides, seeds, steps")
    return {**data, "path": str(path), "overrides": common}


def _dedupe(overrides: Sequence[str]) -> list[str]:
    """Keep the last override of each key or group (a later one wins, as on the train command line)."""
    last: dict[str, str] = {}
    for o in _parse(overrides):
        key = o.key_or_group
        last.pop(key, None)
        last[key] = o.input_line
    return list(last.values())


def _positive_int(key: str, value: Any) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        v = 0
    if str(value).strip() != str(v) or v < 1:
        raise ConfigError(f"{key}={value}: expected an integer >= 1")
    return v


def plan(args: Sequence[str]) -> dict[str, Any]:
    """Parse the command line into a sweep plan (nothing is written): variants with their full overrides."""
    from curiotorch.launch import split_launcher_overrides

    launcher, rest = split_launcher_overrides(args)
    own: dict[str, str] = {}
    train: list[str] = []
    for o in _parse(rest):
        if o.key_or_group in OWN_KEYS:
            if o.is_sweep_override():
                raise ConfigError(f"{o.input_line!r}: sweeps are variants here (list them in an ablate file)")
            own[o.key_or_group] = str(o.value())
        else:
            train.append(o.input_line)
    if "resume" in own:
        extra = sorted(set(own) - {"resume"}) + train
        if extra:
            raise ConfigError(f"resume={own['resume']!r}: a resumed sweep keeps its plan; only "
                              f"hydra/launcher overrides may be given with it (got {extra[0]!r})")
        return {**_read_plan(Path(own["resume"])), "launcher": launcher, "resumed": True}
    preset: dict[str, Any] = {}
    if "preset" in own:
        choices = group_options("preset")
        if own["preset"] not in choices:
            valid = ", ".join(choices)
            raise ConfigError(f"preset={own['preset']!r}: no such preset; valid choices: {valid}")
        preset = _load_yaml(config_dir() / "preset" / f"{own['preset']}.yaml")
    sweep = load_sweep_file(own.get("ablate", preset.get("ablate", DEFAULT_SWEEP)))
    seeds = _positive_int("seeds", own.get("seeds", preset.get("seeds", sweep.get("seeds", 32))))
    steps = _positive_int("steps", own.get("steps", preset.get("steps", sweep.get("steps", 10_000))))
    seed = int(own.get("seed", 0))
    if seed < 0:
        raise ConfigError(f"seed={seed}: expected an integer >= 0")
    runs_dir = own.get("runs_dir", "runs")
    name = own.get("name") or time.strftime("ablate-%Y%m%d-%H%M%S")
    if "/" in name:
        raise ConfigError(f"name={name!r}: a sweep name is a single folder name (no '/')")
    sweep_dir = Path(runs_dir) / name
    if sweep_dir.exists():
        raise ConfigError(f"{sweep_dir} exists: resume it with resume={sweep_dir}, or pick another name=")
    _refuse_relabelling(sweep["variants"], train)
    variants = {}
    for v, ov in sweep["variants"].items():
        job = _dedupe([*sweep["overrides"], f"steps={steps}", f"batch_size={seeds}", f"seed={seed}", *ov,
                       *train, f"name={v}", f"runs_dir={sweep_dir}", "logging.progress=false"])
        try:
            compose(job)  # every variant is checked before anything runs
        except ConfigError as exc:
            raise ConfigError(f"variant {v!r}: {exc}") from None
        variants[v] = job
    return {"sweep_dir": str(sweep_dir), "ablate": sweep["path"], "seeds": seeds, "steps": steps,
            "seed": seed, "train_overrides": train, "variants": variants, "launcher": launcher,
            "resumed": False}


def _refuse_relabelling(variants: dict[str, list[str]], train: Sequence[str]) -> None:
    """A command-line override that gives a key another value than a variant sets would run that variant
    under a name that no longer says what it is: refused, naming the variants (docs/ablate.md)."""
    given = {o.key_or_group: o for o in _parse(train)}
    clash: dict[str, list[str]] = {}
    for v, ov in variants.items():
        for o in _parse(ov):
            c = given.get(o.key_or_group)
            if c is not None and (c.value() != o.value() or c.is_delete() or o.is_delete()):
                clash.setdefault(o.key_or_group, []).append(f"{v} ({o.input_line})")
    if clash:
        key, names = next(iter(clash.items()))
        raise ConfigError(f"{given[key].input_line!r} changes what variant(s) {', '.join(names)} set, so the "
                          f"sweep would mislabel them; drop it, or write the change into a sweep file "
                          f"(ablate=path/to/file.yaml)")


def _read_plan(sweep_dir: Path) -> dict[str, Any]:
    path = sweep_dir / SWEEP_FILE
    if not path.is_file():
        raise ConfigError(f"resume={str(sweep_dir)!r}: {path} not found (not an ablation sweep folder)")
    data = _load_yaml(path)
    data["sweep_dir"] = str(sweep_dir)
    return data


def _write_plan(p: dict[str, Any]) -> None:
    import yaml

    from curiotorch.runlog import atomic_write_text

    keep = {k: p[k] for k in ("ablate", "seeds", "steps", "seed", "train_overrides", "variants")}
    atomic_write_text(Path(p["sweep_dir"]) / SWEEP_FILE, yaml.safe_dump(keep, sort_keys=False))


# ---------------------------------------------------------------------------------------------- state
def variant_state(run_dir: Path, steps: int) -> tuple[str, int]:
    """``("done" | "partial" | "new", steps reached)`` of a variant's run folder."""
    from curiotorch.runlog import Checkpoints

    metrics = run_dir / "metrics.json"
    if metrics.is_file():
        try:
            if json.loads(metrics.read_text()).get("steps") == steps:
                return "done", steps
        except (OSError, ValueError):
            pass
    latest = Checkpoints(run_dir).latest() if run_dir.is_dir() else None
    if latest is not None and latest[0] < steps:
        return "partial", latest[0]
    return "new", 0


def jobs_to_run(p: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The variants still to run and their jobs: new ones from scratch, half-finished ones resumed."""
    names, jobs = [], []
    for v, job in p["variants"].items():
        run_dir = Path(p["sweep_dir"]) / v
        state, _ = variant_state(run_dir, p["steps"])
        if state == "done":
            continue
        if state == "partial":
            job = [f"resume={run_dir}", "logging.progress=false"]
        elif run_dir.exists():
            shutil.rmtree(run_dir)  # started but no checkpoint yet: nothing to keep
        names.append(v)
        jobs.append(job)
    return names, jobs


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


class Progress:
    """A progress bar over the whole sweep, fed by the variants' checkpoints (works for any launcher)."""

    def __init__(self, p: dict[str, Any], enabled: bool = True, every: float = 1.0) -> None:
        from tqdm import tqdm

        self.p, self.every = p, every
        total = p["steps"] * p["seeds"] * len(p["variants"])
        self.bar = tqdm(total=total, unit="robot-step", unit_scale=True, disable=not enabled,
                        desc=Path(p["sweep_dir"]).name, dynamic_ncols=True, mininterval=0.5)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.finished: set[str] = set()
        self.started = False

    def done(self) -> int:
        n = 0
        for v in self.p["variants"]:
            state, steps = variant_state(Path(self.p["sweep_dir"]) / v, self.p["steps"])
            n += steps
            if state == "done" and v not in self.finished:
                self.finished.add(v)
                if self.bar.disable and self.started:  # no terminal: one line per finished variant
                    print(f"variant {v} finished ({len(self.finished)}/{len(self.p['variants'])})",
                          file=sys.stderr, flush=True)
        return n * self.p["seeds"]

    def _loop(self) -> None:
        while not self.stop.wait(self.every):
            self.update()

    def update(self) -> None:
        n = self.done()
        self.bar.update(n - self.bar.n)

    def __enter__(self) -> Progress:
        self.update()
        self.started = True
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()
        self.update()
        self.bar.close()


# ---------------------------------------------------------------------------------------------- aggregation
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


def _counts(run_dir: Path) -> tuple[np.ndarray, dict]:
    meta = json.loads((run_dir / "metrics.json").read_text())
    m = len(meta["actions"])
    counts = np.asarray(meta["windows"]["histograms"], float).reshape(meta["batch_size"], -1, m)
    return counts, meta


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


# ---------------------------------------------------------------------------------------------- CLI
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


if __name__ == "__main__":
    raise SystemExit(main())
