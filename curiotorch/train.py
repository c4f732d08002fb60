"""``python -m curiotorch.train``: the paper's experiment in simulation (DESIGN §6).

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

from curiotorch.config import ConfigError, compose, expand_sweeps, factory_params, help_text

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
    from curiotorch.envs.registry import _REGISTRY, make_env

    kwargs = env_kwargs(cfg)
    factory = _REGISTRY[cfg.env.name]
    if isinstance(factory, str):
        import importlib

        module, attr = factory.split(":")
        factory = getattr(importlib.import_module(module), attr)
    params = factory_params(factory)
    if params is not None:
        for key in ("schedule", "seed"):
            if key not in params and key not in cfg.env:
                kwargs.pop(key, None)
    return make_env(cfg.env.name, **kwargs)


def agent_kwargs(cfg) -> dict[str, Any]:
    """Keyword arguments for ``CuriousAgent``: the agent group's keys and one resolved spec per part."""
    from omegaconf import OmegaConf

    from curiotorch.config import PART_GROUPS

    params = OmegaConf.to_container(cfg.agent, resolve=True)
    specs = {g: OmegaConf.to_container(cfg[g], resolve=True) for g in PART_GROUPS}
    return {"batch_size": cfg.batch_size, "seed": cfg.seed, **specs, **params}


def make_agent(cfg):
    """The agent a config describes; says once which backend computes it and why (docs/native.md)."""
    from curiotorch.agent import CuriousAgent

    agent = CuriousAgent(**agent_kwargs(cfg))
    print(f"agent: {agent.describe()}", file=sys.stderr)
    return agent


# ---------------------------------------------------------------------------------------------- metrics
def build_metrics(name: str, arrays: dict, env, collector, window: int) -> dict[str, Any]:
    """metrics.json: window histograms, reconfiguration steps and attention shares per phase (paper §3.1)."""
    import numpy as np

    from curiotorch.analysis.attention import phases, reconfiguration_steps, window_histograms

    actions, conf = arrays["action"], arrays["configuration"]
    t, b = actions.shape
    m = len(env.action_names)
    counts = window_histograms(actions, m, window)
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
        "reconfiguration_steps": [reconfiguration_steps(conf[:, r]) for r in range(b)],
        "windows": {"start": list(range(0, t, window)), "histograms": counts.tolist()},
        "phases": [phases(conf[:, r], actions[:, r], m) for r in range(b)],
        "mean_reward": round(float(np.mean(arrays["reward"])), 6) if t else 0.0,
    }
    if b > 1 and bool((conf == conf[:, :1]).all()):
        out["population_phases"] = phases(conf[:, 0], actions, m)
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
    for key in ("env", "schedule", *PART_GROUPS):
        flat[key] = cfg[key].name
    for group in ("agent", *PART_GROUPS):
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
    old = OmegaConf.load(saved)
    new = OmegaConf.merge(old, {"resume": str(run_dir)})
    given = {o.key_or_group for o in _parse(overrides)}
    if "steps" in given:
        new.steps = cfg.steps
    if "logging.progress" in given:
        new.logging.progress = cfg.logging.progress
    validate(new)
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
    from curiotorch.runlog import Checkpoints, Trace, atomic_write_text, create_run_dir, run_name, torch_load

    torch.set_num_threads(1)  # MuJoCo threads and torch's pool would fight over the cores (PLATFORM.md)
    t_start = time.perf_counter()
    resume_state = None
    env_cfg = cfg
    if cfg.resume is not None:
        old, cfg = _resume_config(cfg, overrides)
        env_cfg = old  # the env is rebuilt exactly as it was built for the original run
        run_dir = Path(cfg.resume)
        latest = Checkpoints(run_dir).latest()
        if latest is None:
            raise ConfigError(f"resume={cfg.resume!r}: no checkpoint in {run_dir / 'checkpoints'}")
        resume_state = torch_load(latest[1])
        if resume_state.get("version") != CHECKPOINT_VERSION:
            raise ConfigError(f"{latest[1]}: unknown checkpoint version {resume_state.get('version')!r}")
        if resume_state["step"] >= cfg.steps:
            raise ConfigError(
                f"resume={cfg.resume!r}: the run already reached step {resume_state['step']} "
                f"(steps={cfg.steps}); pass steps=N with N > {resume_state['step']} to extend it"
            )
    own_env = env is None
    try:
        env = env if env is not None else make_env(env_cfg)
        agent = agent if agent is not None else make_agent(cfg)
    except (ValueError, TypeError, FileNotFoundError, KeyError, ImportError) as exc:
        raise ConfigError(f"{type(exc).__name__}: {exc}") from exc
    log = cfg.logging
    b = cfg.batch_size
    collector = CuriousCollector(env, agent, frames_per_batch=log.log_every * b, total_frames=cfg.steps * b)
    trace = Trace(full=log.trace)
    if resume_state is not None:
        agent.load_state_dict(resume_state["agent"])
        env.load_state_dict(resume_state["env"])
        collector.load_state_dict(resume_state["collector"])
        torch.set_rng_state(resume_state["torch_rng"])
        trace.load_segments(Checkpoints(run_dir).trace_dir, resume_state["step"])
        for stale in [*run_dir.glob(".*.tmp"), *run_dir.glob("checkpoints/**/.*.tmp")]:
            stale.unlink(missing_ok=True)  # half-written files of a killed run
    else:
        name = cfg.name or run_name(cfg.env.name, cfg.network.name, cfg.seed)
        run_dir = create_run_dir(cfg.runs_dir, name)
    atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(cfg))
    ckpts = Checkpoints(run_dir, keep=log.keep_checkpoints)
    tb = None
    if log.tensorboard:
        from curiotorch.runlog import TensorBoardLog

        # Events at the checkpoint's step were written before it; later ones (a killed run's) are purged.
        tb = TensorBoardLog(run_dir, purge_step=collector.step + 1 if resume_state is not None else None)
    logged = resume_state["tb_logged"] if resume_state is not None else 0
    guard = getattr(agent, "guard", None)  # the agent's sensation guard: health counts (curiotorch/guard.py)
    if guard is not None and resume_state is not None and "guard" in resume_state:
        guard.load_state_dict(resume_state["guard"])

    def checkpoint() -> None:
        trace.save_segment(ckpts.trace_dir)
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
    print(f"Inspect: tensorboard --logdir {run_dir.parent}  (picture: {picture})", file=out)
    return run_dir


def finish(cfg, run_dir: Path, env, collector, trace, tb) -> dict[str, Any]:
    """Write trace.csv.gz, the bifurcation images and the TensorBoard image/hparams; return the metrics."""
    import numpy as np

    from curiotorch.analysis.bifurcation import draw_run

    log = cfg.logging
    arrays = trace.arrays()
    if log.trace:
        trace.write_csv(run_dir / "trace.csv.gz", env.slot_labels, env.action_names)
    metrics = build_metrics(run_dir.name, arrays, env, collector, log.window)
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
def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point (``curiotorch-train``); returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(help_text())
        return 0
    multirun = any(a in ("-m", "--multirun") for a in args)
    show = "--cfg" in args
    flags = [a for a in args if a.startswith("-")]
    unknown = [a for a in flags if a not in ("-m", "--multirun", "--cfg")]
    if unknown:
        print(f"config error: unknown option {unknown[0]!r}; valid options: -m/--multirun, --cfg, -h/--help",
              file=sys.stderr)
        return 2
    overrides = [a for a in args if not a.startswith("-")]
    try:
        jobs = expand_sweeps(overrides, multirun)
        configs = [compose(job) for job in jobs]
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    if show:
        from omegaconf import OmegaConf

        for cfg in configs:
            print(OmegaConf.to_yaml(cfg))
        return 0
    for i, (job, cfg) in enumerate(zip(jobs, configs, strict=True)):
        if multirun:
            print(f"[{i + 1}/{len(jobs)}] {' '.join(job)}", flush=True)
        try:
            run(cfg, job)
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
