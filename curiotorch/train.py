"""``python -m curiotorch.train``: the paper's experiment in simulation (docs/train.md).

With no arguments: the MuJoCo arm, the paper's reconfiguration schedule, 10 000 steps, one robot, seed 0.
``key=value`` overrides select env, schedule, agent, network and logging (see ``configs/`` and ``--help``);
``-m`` runs one job per combination of sweeps (``seed=0,1,2``); ``resume=runs/<name>`` continues a run from
its last checkpoint exactly as if it had never stopped.

A run writes ``runs/<name>/`` (see :mod:`curiotorch.runlog`) and ends by printing where it is and a
one-paragraph summary of attention per configuration phase (paper §3.1).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from curiotorch.config import ConfigError, compose, expand_sweeps, help_text

CHECKPOINT_VERSION = 1
RESUMABLE_KEYS = ("steps", "resume", "logging.progress")  # what a resumed run may change


# ---------------------------------------------------------------------------------------------- building
def env_kwargs(cfg) -> dict[str, Any]:
    """Keyword arguments for ``make_env(cfg.env.name, ...)``: the env group's keys plus run-level ones.

    Run-level keys (``batch_size``, ``seed``, ``schedule``) come from the top level and the schedule group
    unless the env group sets them itself; one the env group sets to null is not passed at all (a real
    NXT has no schedule: ``configs/env/nxt.yaml`` has ``schedule: null``).
    """
    from omegaconf import OmegaConf

    group = {k: v for k, v in OmegaConf.to_container(cfg.env, resolve=True).items() if k != "name"}
    run_level = {"batch_size": cfg.batch_size, "seed": cfg.seed, "schedule": cfg.schedule.name}
    kwargs = {**run_level, **group}
    return {k: v for k, v in kwargs.items() if not (k in run_level and v is None)}


def make_env(cfg):
    """Build the env; run-level keywords its factory does not take are dropped (e.g. ``schedule``)."""
    from curiotorch.envs.registry import env_params, make_env

    kwargs = env_kwargs(cfg)
    params = env_params(cfg.env.name)
    if params is not None:
        for key in ("schedule", "seed"):
            if key not in params and key not in cfg.env:
                kwargs.pop(key, None)
    return make_env(cfg.env.name, **kwargs)


PAPER_STEPS = 10000  # the run length of an env without a schedule (a real NXT): the paper's (§4.1)


def run_length(cfg, env) -> int:
    """The run's length in agent steps: ``steps=`` if given, else the env schedule's ``steps``.

    An env without a schedule (no ``total_steps``, e.g. a real NXT, reconfigured by hand) runs the
    paper's 10 000 steps unless ``steps=`` says otherwise.
    """
    if cfg.steps is not None:
        return int(cfg.steps)
    return int(getattr(env, "total_steps", None) or PAPER_STEPS)


def agent_kwargs(cfg) -> dict[str, Any]:
    """Keyword arguments for ``CuriousAgent``: the agent group's keys and one resolved spec per part."""
    from omegaconf import OmegaConf

    from curiotorch.config import PART_GROUPS

    params = OmegaConf.to_container(cfg.agent, resolve=True)
    specs = {g: OmegaConf.to_container(cfg[g], resolve=True) for g in PART_GROUPS if g in cfg}
    return {"batch_size": cfg.batch_size, "seed": cfg.seed, **specs, **params}


def make_agent(cfg):
    """The agent a config describes; says once which backend computes it and why (docs/native.md)."""
    from curiotorch.agent import CuriousAgent

    agent = CuriousAgent(**agent_kwargs(cfg))
    print(f"agent: {agent.describe()}", flush=True)
    return agent


# ---------------------------------------------------------------------------------------------- metrics
def build_metrics(name: str, attention, env, collector, window: int) -> dict[str, Any]:
    """metrics.json: window histograms, reconfiguration steps and attention shares per phase (paper §3.1).

    ``attention`` is the run's :class:`curiotorch.runlog.AttentionStream` (it followed every row).
    """
    t, b = attention.t, attention.b
    m = len(env.action_names)
    counts = attention.histograms(m)
    phases = attention.phases(m)
    out: dict[str, Any] = {
        "name": name,
        "steps": int(t),
        "batch_size": int(b),
        "window": int(window),
        "actions": list(env.action_names),
        "labels": [lab for lab in env.slot_labels if lab is not None],
        "slot_labels": list(env.slot_labels),
        "configurations": {str(k): v for k, v in sorted(collector.configuration_names.items())},
        "reconfigurations": collector.reconfigurations,
        "reconfiguration_steps": [[ph["start"] for ph in robot[1:]] for robot in phases],
        "windows": {"start": list(range(0, t, window)), "histograms": counts.tolist()},
        "phases": phases,
        "mean_reward": round(attention.mean_reward(), 6) if t else 0.0,
    }
    population = attention.population_phases(m)
    if population is not None:
        out["population_phases"] = population
    return out


def summary(metrics: dict[str, Any]) -> str:
    from curiotorch.analysis.attention import describe, summary_paragraph

    names = describe(metrics)
    if metrics["batch_size"] == 1:
        return summary_paragraph(metrics["phases"][0], metrics["actions"], names)
    if "population_phases" in metrics:
        text = summary_paragraph(metrics["population_phases"], metrics["actions"], names)
        return text.replace("The robot went", f"All {metrics['batch_size']} robots together went", 1)
    return summary_paragraph(metrics["phases"][0], metrics["actions"], names, robot=0)


def _hparams(cfg) -> dict[str, Any]:
    """Flat hparams for TensorBoard: run keys, group names and every resolved agent and part parameter."""
    from omegaconf import OmegaConf

    from curiotorch.config import PART_GROUPS

    flat: dict[str, Any] = {}
    for key in ("steps", "seed", "batch_size"):
        flat[key] = cfg[key]
    groups = [g for g in PART_GROUPS if g in cfg]  # run folders of older versions have no perception
    for key in ("env", "schedule", *groups):
        flat[key] = cfg[key].name
    for group in ("agent", *groups):
        for key, v in OmegaConf.to_container(cfg[group], resolve=True).items():
            if key not in ("_partial_", "name"):
                flat[f"{group}.{key}"] = v if isinstance(v, int | float | str | bool) else str(v)
    return flat


# ---------------------------------------------------------------------------------------------- the run
def _resume_config(cfg, overrides: Sequence[str]):
    """The saved config of ``cfg.resume`` with the allowed overrides (``steps``) applied."""
    from omegaconf import OmegaConf

    from curiotorch.config import _parse, validate

    run_dir = Path(cfg.resume)
    saved = run_dir / "config.yaml"
    if not saved.is_file():
        raise ConfigError(f"resume={cfg.resume!r}: {saved} not found (not a curiotorch run folder)")
    for o in _parse(overrides):
        if o.key_or_group not in RESUMABLE_KEYS:
            raise ConfigError(
                f"{o.input_line!r}: a resumed run keeps its saved config; only {', '.join(RESUMABLE_KEYS)} "
                f"may be given with resume= (steps=N extends the run)"
            )
    try:
        old = OmegaConf.load(saved)
        if not OmegaConf.is_dict(old):
            raise ValueError("not a mapping")
    except Exception as exc:  # unreadable, not YAML, not a config: one line naming the file
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"resume={cfg.resume!r}: cannot read {saved} ({why})") from None
    if "perception" not in old:  # a run folder of a version without the perception part: the paper's
        old = OmegaConf.merge(old, {"perception": {"_target_": "curiotorch.perception.Perception",
                                                   "_partial_": True, "name": "difference"}})
    new = OmegaConf.merge(old, {"resume": str(run_dir)})
    given = {o.key_or_group for o in _parse(overrides)}
    if "steps" in given:
        new.steps = cfg.steps
    if "logging.progress" in given:
        new.logging.progress = cfg.logging.progress
    try:
        validate(new)
    except (KeyError, AttributeError, TypeError) as exc:  # a config.yaml that lacks keys or has odd types
        raise ConfigError(f"resume={cfg.resume!r}: {saved} is not a complete run config ({exc})") from None
    return old, new


def run(cfg, overrides: Sequence[str] = (), *, env=None, agent=None, out=None) -> Path:
    """Run one experiment described by ``cfg``; return the run folder.

    ``env`` and ``agent`` may be given ready-made (then ``cfg.env``/``cfg.agent`` are only recorded).
    Everything that can fail on bad input (config, env, agent) fails before the run folder is created.
    """
    out = out if out is not None else sys.stdout  # looked up now: redirections of sys.stdout apply
    import torch
    from omegaconf import OmegaConf

    from curiotorch.collector import CuriousCollector
    from curiotorch.runlog import Checkpoints, Trace, atomic_write_text, create_run_dir, run_name

    torch.set_num_threads(1)  # MuJoCo threads and torch's pool would fight over the cores
    t_start = time.perf_counter()
    resume_state = None
    env_cfg = cfg
    if cfg.resume is not None:
        old, cfg = _resume_config(cfg, overrides)
        env_cfg = old  # the env is rebuilt exactly as it was built for the original run
        run_dir = Path(cfg.resume)
        if finished(run_dir, cfg.steps):
            print(f"{run_dir}: the run is complete (steps={cfg.steps}); pass steps=N to extend it", file=out)
            return run_dir
        resume_state, trace = resume_point(run_dir, cfg)
    # killed while writing its first checkpoint: no state to resume, the run starts again in its folder
    restart = cfg.resume is not None and resume_state is None
    own_env = env is None
    from curiotorch.config import check_memory

    check_memory(cfg)  # before anything is allocated
    try:
        env = env if env is not None else make_env(env_cfg)
        agent = agent if agent is not None else make_agent(cfg)
    except (ValueError, TypeError, FileNotFoundError, KeyError, ImportError) as exc:
        raise ConfigError(f"{type(exc).__name__}: {exc}") from exc
    _note_backend(cfg, agent)
    if cfg.steps is None:  # one run length from here on: the schedule's, recorded in config.yaml
        cfg = OmegaConf.merge(cfg, {"steps": run_length(cfg, env)})
    log = cfg.logging
    b = cfg.batch_size
    collector = CuriousCollector(env, agent, frames_per_batch=log.log_every * b, total_frames=cfg.steps * b)
    if resume_state is not None:
        try:
            agent.load_state_dict(resume_state["agent"])
            env.load_state_dict(resume_state["env"])
            collector.load_state_dict(resume_state["collector"])
            torch.set_rng_state(resume_state["torch_rng"])
        except (ValueError, KeyError, TypeError, RuntimeError) as exc:
            raise ConfigError(
                f"resume={cfg.resume!r}: its checkpoint does not fit this run: {str(exc).splitlines()[0]}"
            ) from exc
        trace.prune(resume_state["step"])  # segments a killed run wrote past its checkpoint
        for stale in [*run_dir.glob(".*.tmp"), *run_dir.glob("checkpoints/**/.*.tmp")]:
            stale.unlink(missing_ok=True)  # half-written files of a killed run
    else:
        if restart:
            _clear_run_outputs(run_dir)
        else:
            name = cfg.name or run_name(cfg.env.name, cfg.network.name, cfg.seed)
            run_dir = create_run_dir(cfg.runs_dir, name)
        trace = Trace(Checkpoints(run_dir).trace_dir, full=log.trace, window=log.window,
                      extra_keys=trace_extra(cfg))
    ckpts = Checkpoints(run_dir, keep=log.keep_checkpoints)
    tb = None
    logged = resume_state["tb_logged"] if resume_state is not None else 0
    guard = getattr(agent, "guard", None)  # the agent's sensation guard: health counts (curiotorch/guard.py)
    if guard is not None and resume_state is not None and "guard" in resume_state:
        guard.load_state_dict(resume_state["guard"])

    def checkpoint() -> None:
        trace.save_segment(ckpts.trace_dir)
        if tb is not None:
            tb.flush()  # every step up to the checkpoint is on disk before it
        ckpts.save(
            collector.step,
            {
                "version": CHECKPOINT_VERSION,
                "step": collector.step,
                "agent": agent.state_dict(),
                "env": env.state_dict(),
                "collector": collector.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "tb_logged": logged,
                **({"guard": guard.state_dict()} if guard is not None else {}),
            },
        )

    # The outputs' libraries are loaded before the loop, not at its end: memory held while writing them is
    # then the same as in the loop (benches/memory_soak.py).
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import matplotlib.image  # noqa: F401

    fresh = resume_state is None  # a restart too: its folder and config.yaml exist, nothing is removed
    try:  # a fresh run folder becomes resumable (a checkpoint at step 0) or is removed
        if not restart:
            atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(cfg))
        if log.tensorboard:
            from curiotorch.runlog import TensorBoardLog

            if not fresh:  # drop what a killed run logged past its checkpoint: each step is shown once
                TensorBoardLog.truncate(run_dir, collector.step, reconfigurations=logged)
            tb = TensorBoardLog(run_dir)
        if fresh:
            checkpoint()
    except BaseException:
        if tb is not None:
            tb.close()
        if fresh and not restart:
            import shutil

            shutil.rmtree(run_dir, ignore_errors=True)
        raise

    from tqdm import tqdm

    bar = tqdm(
        total=cfg.steps,
        initial=collector.step,
        unit="step",
        disable=not log.progress,
        mininterval=0.5,
        dynamic_ncols=True,
        desc=run_dir.name,
    )
    t_loop = time.perf_counter()
    start_step = collector.step
    last_ckpt = collector.step
    every = log.checkpoint_every

    def _on_batch(batch) -> None:
        nonlocal logged, last_ckpt
        trace.append(batch)
        if tb is not None:
            tb.batch(batch, env.action_names)
            if guard is not None:
                tb.health(guard.totals(), collector.step)
            for rec in collector.reconfigurations[logged:]:
                tb.reconfiguration(rec)
            logged = len(collector.reconfigurations)
        n = batch.batch_size[0]
        bar.update(n)
        if log.progress:
            reward = float(batch["reward"].float().mean())
            bar.set_postfix_str(f"{env.configuration_name} | mean reward {reward:.3f}", refresh=False)
        if every and collector.step < cfg.steps and collector.step // every > last_ckpt // every:
            checkpoint()
            last_ckpt = collector.step

    try:
        for batch in collector:
            _on_batch(batch)
    except BaseException as exc:  # Ctrl-C, or a fault (bad sensor value, lost link, ...): keep what is saved
        bar.close()
        if tb is not None:
            tb.close()
        if own_env:
            env.close()
        done = ckpts.latest()
        where = f"step {done[0]}" if done else "the start (no checkpoint yet)"
        what = "Interrupted" if isinstance(exc, KeyboardInterrupt) else f"Stopped by {type(exc).__name__}"
        print(f"\n{what} at step {collector.step}. The run folder keeps everything up to its last checkpoint."
              f"\nResume from {where} with:\n  python -m curiotorch.train resume={run_dir}", file=out)
        raise
    bar.close()
    loop_s = time.perf_counter() - t_loop
    checkpoint()
    metrics = finish(cfg, run_dir, env, collector, trace, tb)
    if own_env:
        env.close()  # e.g. the arm's MuJoCo rollout threads
    metrics["timing"] = {
        "setup_s": round(t_loop - t_start, 3),
        "loop_s": round(loop_s, 3),
        "finish_s": round(time.perf_counter() - t_loop - loop_s, 3),
        "steps_this_session": collector.step - start_step,
        "steps_per_s": round((collector.step - start_step) / loop_s, 1) if loop_s > 0 else None,
        "run_s": round(time.perf_counter() - t_start, 3),
        "agent_backend": getattr(agent, "backend", None),  # who computed the steps (docs/native.md)
    }
    metrics["agent"] = agent.hparams() if hasattr(agent, "hparams") else None  # every part's parameters
    if guard is not None:
        metrics["health"] = guard.totals()  # sensation values clamped / dropped per label (guard.py)
    from curiotorch.runlog import write_json

    write_json(run_dir / "metrics.json", metrics)
    print(f"\nRun folder: {run_dir}", file=out)
    print(summary(metrics), file=out)
    picture = run_dir / "bifurcation.png"
    if cfg.logging.tensorboard:
        print(f"Inspect: tensorboard --logdir {run_dir.parent}  (picture: {picture})", file=out)
    else:  # no events were written
        print(f"Picture: {picture}", file=out)
    return run_dir


def trace_extra(cfg) -> list[str]:
    """``logging.trace_extra``: observation keys beyond the standard ones written to trace.csv.gz."""
    return list(cfg.logging.get("trace_extra", ["link_up"]))


_NOTED: set[str] = set()


def _note_backend(cfg, agent) -> None:
    """Say once per process when ``backend=auto`` falls back to the slower torch path, and why."""
    from curiotorch import native

    why = native.unavailable_reason()
    asked = cfg.agent.get("backend", "auto") if "agent" in cfg else "auto"
    if asked == "auto" and getattr(agent, "backend", None) == "torch" and why and why not in _NOTED:
        _NOTED.add(why)
        print(f"note: the native agent kernel is unavailable ({why}); the agent runs on the slower torch "
              "path (docs/native.md)", file=sys.stderr)


def finished(run_dir: Path, steps: int) -> bool:
    """True when ``run_dir`` holds the outputs of a run of ``steps`` steps (metrics.json is written last)."""
    import json

    try:
        return json.loads((run_dir / "metrics.json").read_text()).get("steps") == steps
    except (OSError, ValueError, AttributeError):
        return False


def resume_point(run_dir: Path, cfg) -> tuple[dict[str, Any] | None, Any]:
    """The newest intact checkpoint of ``run_dir`` and the trace up to its step; ``(None, None)`` when the
    run has no checkpoint at all (killed while writing its first, at step 0: it starts again).

    A checkpoint that cannot be read, or whose trace segments cannot, is named in a one-line warning on
    stderr and set aside (``*.corrupt``); the next older one is tried.
    """
    from curiotorch.runlog import Checkpoints, CorruptFileError, Trace

    ckpts = Checkpoints(run_dir)
    found: dict[str, Any] = {}

    def check(step: int, state: dict[str, Any]) -> None:
        if state.get("version") != CHECKPOINT_VERSION:
            raise CorruptFileError(f"unknown checkpoint version {state.get('version')!r}")
        if state.get("step") != step:
            raise CorruptFileError(f"holds step {state.get('step')!r}, its name says {step}")
        trace = Trace(ckpts.trace_dir, full=cfg.logging.trace, window=cfg.logging.window,
                      extra_keys=trace_extra(cfg))
        try:
            trace.load_segments(ckpts.trace_dir, step, prune=False)
        except ValueError as exc:
            raise CorruptFileError(str(exc).splitlines()[0]) from exc
        found["trace"] = trace

    def warn(msg: str) -> None:
        print(f"warning: {msg}", file=sys.stderr)

    had = bool(ckpts.paths())
    if not had:  # killed while writing its first checkpoint (step 0): the run starts again in its folder
        print(f"warning: resume={str(run_dir)!r}: no checkpoint yet; the run starts again from step 0",
              file=sys.stderr)
        return None, None
    hit = ckpts.load_intact(check, warn)
    if hit is None:
        raise ConfigError(f"resume={str(run_dir)!r}: no intact checkpoint in {ckpts.dir}")
    step, _, state = hit
    if step > cfg.steps:
        raise ConfigError(f"resume={str(run_dir)!r}: its checkpoint is at step {step} > steps={cfg.steps}")
    return state, found["trace"]


def _clear_run_outputs(run_dir: Path) -> None:
    """What a run killed before its first checkpoint left in its folder (config.yaml stays)."""
    import shutil

    from curiotorch.runlog import Checkpoints

    shutil.rmtree(Checkpoints(run_dir).dir, ignore_errors=True)
    for stale in [*run_dir.glob("events.out.tfevents.*"), *run_dir.glob(".*.tmp")]:
        stale.unlink(missing_ok=True)


def finish(cfg, run_dir: Path, env, collector, trace, tb) -> dict[str, Any]:
    """Write trace.csv.gz, the bifurcation images and the TensorBoard image/hparams; return the metrics."""
    import numpy as np

    from curiotorch.analysis.bifurcation import draw_run

    log = cfg.logging
    if log.trace:
        trace.write_csv(run_dir / "trace.csv.gz", env.slot_labels, env.action_names)
    metrics = build_metrics(run_dir.name, trace.attention, env, collector, log.window)
    m = len(env.action_names)
    counts = np.asarray(metrics["windows"]["histograms"]).reshape(cfg.batch_size, -1, m)
    paths = draw_run(
        run_dir, counts, env.action_names, log.window, metrics["reconfiguration_steps"], metrics["steps"],
        log.robot_images, run_dir.name,
    )
    if tb is not None:
        from matplotlib.image import imread

        rgb = (imread(paths[0])[..., :3] * 255).astype(np.uint8)
        tb.image(rgb, metrics["steps"])
        final = metrics.get("population_phases", metrics["phases"][0])
        tb.hparams(
            _hparams(cfg),
            {"hparam/mean_reward": metrics["mean_reward"],
             "hparam/last_phase_entropy": final[-1]["entropy"] if final else 0.0},
        )
        tb.close()
    return metrics


# ---------------------------------------------------------------------------------------------- CLI
DEBUG_HINT = "--debug or CURIOTORCH_DEBUG=1 shows the traceback"


def debug_wanted(args: Sequence[str]) -> bool:
    """``--debug`` on the command line or ``CURIOTORCH_DEBUG`` set (not 0): failures show their traceback."""
    import os

    return "--debug" in args or os.environ.get("CURIOTORCH_DEBUG", "0") not in ("", "0")


def report_failure(exc: BaseException, debug: bool = False) -> int:
    """Print a failure as one line on stderr (the traceback first with ``debug``); return exit status 2.

    A :class:`ConfigError` is the user's input (``config error: ...``); anything else is named by its type,
    with the hint that ``--debug`` shows where it came from.
    """
    if debug:
        import traceback

        traceback.print_exception(exc)
    text = " ".join(str(exc).split("\n")[0].split()) or type(exc).__name__
    if isinstance(exc, ConfigError):
        print(f"config error: {text}", file=sys.stderr)
    else:
        print(f"error: {type(exc).__name__}: {text} ({DEBUG_HINT})", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point (``curiotorch-train``); returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(help_text())
        return 0
    multirun = any(a in ("-m", "--multirun") for a in args)
    show = "--cfg" in args
    debug = debug_wanted(args)
    flags = [a for a in args if a.startswith("-")]
    unknown = [a for a in flags if a not in ("-m", "--multirun", "--cfg", "--debug")]
    if unknown:
        print(f"config error: unknown option {unknown[0]!r}; valid options: -m/--multirun, --cfg, --debug, "
              "-h/--help", file=sys.stderr)
        return 2
    overrides = [a for a in args if not a.startswith("-")]
    try:
        from curiotorch.launch import split_launcher_overrides

        launcher, overrides = split_launcher_overrides(overrides)
        if launcher and not multirun:
            raise ConfigError(f"{launcher[0]!r} chooses the launcher of a sweep: add -m (--multirun)")
        jobs = expand_sweeps(overrides, multirun)
        configs = [compose(job) for job in jobs]
    except Exception as exc:  # every failure: one line, exit status 2 (report_failure)
        return report_failure(exc, debug)
    if show:
        from omegaconf import OmegaConf

        for cfg in configs:
            print(OmegaConf.to_yaml(cfg))
        return 0
    if multirun:
        return _multirun(jobs, configs, launcher)
    try:
        run(configs[0], jobs[0])
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # every failure: one line, exit status 2 (report_failure)
        return report_failure(exc, debug)
    return 0


def run_job(overrides: list[str]) -> str:
    """One job of a sweep, in a launcher's worker: compose ``overrides`` and run; returns what the run
    printed (the parent prints it, so parallel jobs do not interleave their summaries)."""
    import io

    out = io.StringIO()
    run(compose(overrides), overrides, out=out)
    return out.getvalue()


def _multirun(jobs: list[list[str]], configs: list, launcher: list[str]) -> int:
    """``-m``: every job through Hydra's launcher (joblib processes unless ``hydra/launcher=`` says else)."""
    from curiotorch.launch import failures, launch

    sweep_dir = configs[0].runs_dir  # the launcher's folder; every run writes its own folder under runs_dir
    for i, job in enumerate(jobs):
        print(f"[{i + 1}/{len(jobs)}] {' '.join(job)}", flush=True)
    try:
        returns = launch(jobs, run_job, sweep_dir, launcher, labels=[" ".join(j) or "default" for j in jobs])
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # one line, exit status 2 (report_failure)
        return report_failure(exc)
    from hydra.core.utils import JobStatus

    for r in returns:
        if r.status == JobStatus.COMPLETED and isinstance(r.return_value, str):
            print(r.return_value, end="", flush=True)
    failed = failures(returns)
    for exc in failed:
        what = "config error" if isinstance(exc, ConfigError) else f"job failed: {type(exc).__name__}"
        print(f"{what}: {exc}", file=sys.stderr)
    if not failed:
        print(f"{len(jobs)} run(s) under {sweep_dir}", flush=True)
    return 0 if not failed else (2 if all(isinstance(e, ConfigError) for e in failed) else 1)


if __name__ == "__main__":
    raise SystemExit(main())
