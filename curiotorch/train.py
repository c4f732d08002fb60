"""``python -m curiotorch.train``: the paper's experiment in simulation (docs/train.md).

With no arguments: the MuJoCo arm, the paper's reconfiguration schedule, 10 000 steps, one robot, seed 0.
``key=value`` overrides select env, schedule, agent, network and logging (see ``configs/`` and ``--help``);
``-m`` runs one job per combination of sweeps (``seed=0,1,2``); ``resume=runs/<name>`` continues a run from
its last checkpoint exactly as if it had never stopped.

A run writes ``runs/<name>/`` (see :mod:`curiotorch.runlog`) and ends by printing where it is and a
one-paragraph summary of attention per configuration phase (paper §3.1).
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from curiotorch.config import ConfigError, compose, expand_sweeps, help_text

CHECKPOINT_VERSION = 1
RESUMABLE_KEYS = ("steps", "resume", "restart", "logging.progress")  # what a resumed run may change


# ---------------------------------------------------------------------------------------------- building
def env_kwargs(cfg) -> dict[str, Any]:
    """Keyword arguments for ``make_env(cfg.env.name, ...)``: the env group's keys plus run-level ones.

    Run-level keys (``batch_size``, ``seed``, ``schedule``) come from the top level and the schedule group
    unless the env group sets them itself; one the env group sets to null is not passed at all (a real
    NXT has no schedule: ``configs/env/nxt.yaml`` has ``schedule: null``).
    """
    from omegaconf import OmegaConf

    group = OmegaConf.to_container(cfg.env, resolve=True)
    group = {k: v for k, v in group.items() if k not in ("name", "_target_")}
    run_level = {"batch_size": cfg.batch_size, "seed": cfg.seed, "schedule": cfg.schedule.name}
    kwargs = {**run_level, **group}
    return {k: v for k, v in kwargs.items() if not (k in run_level and v is None)}


def make_env(cfg):
    """Build the env (its ``_target_`` class, else the one registered as its ``name``); run-level keywords
    its class does not take are dropped (e.g. ``schedule``)."""
    from curiotorch.envs.registry import env_class, factory_params

    kwargs = env_kwargs(cfg)
    factory = env_class(cfg.env)
    params = factory_params(factory)
    if params is not None:
        for key in ("schedule", "seed"):
            if key not in params and key not in cfg.env:
                kwargs.pop(key, None)
    return factory(**kwargs)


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
    """Keyword arguments for ``CuriousAgent`` (:func:`curiotorch.agent_config.agent_kwargs`)."""
    from curiotorch.agent_config import agent_kwargs

    return agent_kwargs(cfg)


def make_agent(cfg):
    """The agent a config describes (:func:`curiotorch.agent.build_agent`); says once which backend
    computes it and why (docs/native.md)."""
    from curiotorch.agent import build_agent

    agent = build_agent(cfg)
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
        import yaml

        from curiotorch.yamlerror import problem, where

        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, yaml.YAMLError):
            why = f"{where(exc)}: {problem(exc)}" if where(exc) else problem(exc)
        raise ConfigError(f"resume={cfg.resume!r}: cannot read {saved} ({why})") from None
    if "perception" not in old:  # a run folder of a version without the perception part: the paper's
        old = OmegaConf.merge(old, {"perception": {"_target_": "curiotorch.perception.Perception",
                                                   "_partial_": True, "name": "difference"}})
    new = OmegaConf.merge(old, {"resume": str(run_dir), "restart": bool(cfg.get("restart", False))})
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
    The steps are :class:`Run`'s, in order: where to start (resume), build, restore, open the outputs, the
    loop, close.
    """
    out = out if out is not None else sys.stdout  # looked up now: redirections of sys.stdout apply
    import torch

    torch.set_num_threads(1)  # MuJoCo threads and torch's pool would fight over the cores
    r = Run(cfg, overrides, env, agent, out)
    if r.complete:
        print(f"{r.run_dir}: the run is complete (steps={r.cfg.steps}); pass steps=N to extend it", file=out)
        return r.run_dir
    r.build()
    r.restore()
    r.open_outputs()
    r.loop()
    return r.close()


class Run:
    """One experiment in progress, one method per step of :func:`run`.

    ``__init__`` finds where it starts (a resumed run's config, folder and checkpoint; ``complete`` when the
    folder holds the whole run already); :meth:`build` makes the env, agent and collector (every error of bad
    input is raised here, before a folder exists); :meth:`restore` loads the checkpoint, or makes the run
    folder and its trace; :meth:`open_outputs` writes ``config.yaml``, opens TensorBoard and saves the
    step-0 checkpoint; :meth:`loop` runs the collector (:meth:`_on_batch` per batch, :meth:`checkpoint`
    when one is due); :meth:`close` writes the outputs and ``metrics.json`` and returns the run folder.
    """

    def __init__(self, cfg, overrides: Sequence[str], env, agent, out) -> None:
        self.out = out
        self.t_start = time.perf_counter()
        self.cfg = self.env_cfg = cfg
        self.run_dir: Path | None = None
        self.point: ResumePoint | None = None
        self.resume_state: dict[str, Any] | None = None
        self.trace = None
        self.complete = False
        if cfg.resume is not None:
            old, self.cfg = _resume_config(cfg, overrides)
            self.env_cfg = old  # the env is rebuilt exactly as it was built for the original run
            self.run_dir = Path(self.cfg.resume)
            if finished(self.run_dir, self.cfg.steps):
                self.complete = True
                return
            self.point = resume_point(self.run_dir, self.cfg)
            self.resume_state, self.trace = self.point.state, self.point.trace
        # no checkpoint to continue from (killed while writing its first, or restart=true): the run starts
        # again from step 0 in its folder
        self.restart = self.point is not None and self.resume_state is None
        self.own_env = env is None
        self.env, self.agent = env, agent
        self.tb = None

    def build(self) -> None:
        """The env, the agent, the video clips and the collector; bad input is a ConfigError here."""
        from omegaconf import OmegaConf

        from curiotorch.collector import CuriousCollector
        from curiotorch.config import check_memory

        cfg = self.cfg
        check_memory(cfg)  # before anything is allocated
        try:
            self.env = self.env if self.env is not None else make_env(self.env_cfg)
            self.agent = self.agent if self.agent is not None else make_agent(cfg)
            self.clips = video_clips(cfg, self.env)  # logging.video: None when off (nothing watches the env)
        except (ValueError, TypeError, FileNotFoundError, KeyError, ImportError) as exc:
            raise ConfigError(f"{type(exc).__name__}: {exc}") from exc
        check_trace_extra(cfg, self.env)
        _note_backend(cfg, self.agent)
        if cfg.steps is None:  # one run length from here on: the schedule's, recorded in config.yaml
            self.cfg = cfg = OmegaConf.merge(cfg, {"steps": run_length(cfg, self.env)})
        b = cfg.batch_size
        self.collector = CuriousCollector(
            self.env, self.agent, frames_per_batch=cfg.logging.log_every * b, total_frames=cfg.steps * b
        )

    def restore(self) -> None:
        """A resumed run: the checkpoint's states loaded, later trace segments pruned. Otherwise a new run
        folder (or the restarted one) and an empty trace. Then the checkpoints and the guard's counts."""
        import torch

        from curiotorch.runlog import Checkpoints, Trace, create_run_dir, run_name

        cfg, log, state = self.cfg, self.cfg.logging, self.resume_state
        if state is not None:
            try:
                self.agent.load_state_dict(state["agent"])
                self.env.load_state_dict(state["env"])
                self.collector.load_state_dict(state["collector"])
                torch.set_rng_state(state["torch_rng"])
            except (ValueError, KeyError, TypeError, RuntimeError) as exc:
                raise ConfigError(
                    f"resume={cfg.resume!r}: its checkpoint does not fit this run: {str(exc).splitlines()[0]}"
                ) from exc
            print(self.point.apply(), file=self.out)  # where it resumes from (what it set aside, going back)
            self.trace.prune(state["step"])  # segments a killed run wrote past its checkpoint
        else:
            if self.restart:
                print(self.point.apply(), file=self.out)
            else:
                name = cfg.name or run_name(cfg.env.name, cfg.network.name, cfg.seed)
                self.run_dir = create_run_dir(cfg.runs_dir, name)
            self.trace = Trace(Checkpoints(self.run_dir).trace_dir, full=log.trace, window=log.window,
                               extra_keys=trace_extra(cfg))
        self.ckpts = Checkpoints(self.run_dir, keep=log.keep_checkpoints)
        self.logged = state["tb_logged"] if state is not None else 0  # reconfiguration texts in TensorBoard
        self.guard = getattr(self.agent, "guard", None)  # the agent's sensation guard: health counts
        if self.guard is not None and state is not None and "guard" in state:
            self.guard.load_state_dict(state["guard"])

    def checkpoint(self) -> None:
        """The trace's new segment, pending TensorBoard events, then ``ckpt-<step>.pt``."""
        import torch

        self.trace.save_segment(self.ckpts.trace_dir)
        if self.tb is not None:
            self.tb.flush()  # every step up to the checkpoint is on disk before it
        collector, guard = self.collector, self.guard
        self.ckpts.save(
            collector.step,
            {
                "version": CHECKPOINT_VERSION,
                "step": collector.step,
                "agent": self.agent.state_dict(),
                "env": self.env.state_dict(),
                "collector": collector.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "tb_logged": self.logged,
                **({"guard": guard.state_dict()} if guard is not None else {}),
            },
        )

    def open_outputs(self) -> None:
        """``config.yaml``, the TensorBoard log (truncated to the checkpoint on resume) and, for a fresh run,
        the env's reset and the step-0 checkpoint; a fresh folder that fails here is removed."""
        from omegaconf import OmegaConf

        from curiotorch.analysis import bifurcation_worker

        if not bifurcation_worker.waiting():
            # The outputs' libraries are loaded before the loop, not at its end: memory held while writing
            # them is then the same as in the loop (benches/memory_soak.py). The command line's run has a
            # child process that loaded them instead (curiotorch/analysis/bifurcation_worker.py).
            import matplotlib.backends.backend_agg
            import matplotlib.figure  # noqa: F401

        from curiotorch.runlog import atomic_write_text

        run_dir, log = self.run_dir, self.cfg.logging
        fresh = self.resume_state is None  # a restart too: its folder and config.yaml exist, nothing removed
        try:  # a fresh run folder becomes resumable (a checkpoint at step 0) or is removed
            atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(_saved_config(self.cfg)))
            if log.tensorboard:
                from curiotorch.runlog import TensorBoardLog

                if not fresh:  # drop what a killed run logged past its checkpoint: each step is shown once
                    TensorBoardLog.truncate(run_dir, self.collector.step, reconfigurations=self.logged)
                self.tb = TensorBoardLog(run_dir)
            if fresh:
                self.collector.start()  # the env's reset first: the step-0 checkpoint holds the state after
                self.checkpoint()
        except BaseException:
            if self.tb is not None:
                self.tb.close()
            if fresh and not self.restart:
                import shutil

                shutil.rmtree(run_dir, ignore_errors=True)
            raise

    def loop(self) -> None:
        """The collector's batches through :meth:`_on_batch`; a stop (Ctrl-C, a fault) keeps what is saved,
        says how to resume and raises again."""
        from tqdm import tqdm

        cfg, collector, out = self.cfg, self.collector, self.out
        self.bar = tqdm(
            total=cfg.steps,
            initial=collector.step,
            unit="step",
            disable=not cfg.logging.progress,
            mininterval=0.5,
            dynamic_ncols=True,
            desc=self.run_dir.name,
        )
        # the settings each batch reads, out of the config once (an OmegaConf lookup is ~20 µs)
        log = cfg.logging
        self._every, self._progress = int(log.checkpoint_every or 0), bool(log.progress)
        self._steps = int(cfg.steps)
        self.t_loop = time.perf_counter()
        self.start_step = collector.step
        self.last_ckpt = collector.step
        try:
            for batch in collector:
                self._on_batch(batch)
        except BaseException as exc:  # Ctrl-C, or a fault (bad sensor value, lost link): keep what is saved
            self.bar.close()
            if self.tb is not None:
                self.tb.close()
            close_error = _close_env(self.env) if self.own_env else None
            done = self.ckpts.latest()
            where = f"step {done[0]}" if done else "the start (no checkpoint yet)"
            what = "Interrupted" if isinstance(exc, KeyboardInterrupt) else f"Stopped by {type(exc).__name__}"
            print(f"\n{what} at step {collector.step}. The run folder keeps everything up to its last "
                  f"checkpoint.\nResume from {where} with:\n"
                  f"  python -m curiotorch.train resume={self.run_dir}", file=out)
            if close_error is not None:  # e.g. the NXT's motors not confirmed stopped: that error first
                raise close_error from exc
            raise
        self.bar.close()
        self.loop_s = time.perf_counter() - self.t_loop

    def _on_batch(self, batch) -> None:
        """One collector batch: the trace, TensorBoard, the progress bar, and a checkpoint when one is due."""
        from curiotorch.collector import time_major
        env, collector = self.env, self.collector
        tb, clips, guard, bar = self.tb, self.clips, self.guard, self.bar
        batch = time_major(batch)  # the collector's [B, T] (TorchRL's layout) as the log's [T, B] rows
        self.trace.append(batch)
        if tb is not None:
            tb.batch(batch, env.action_names)
            if clips is not None:
                clips.batch(batch, tb)
            if guard is not None:
                tb.health(guard.totals(), collector.step)
            for rec in collector.reconfigurations[self.logged:]:
                tb.reconfiguration(rec)
            self.logged = len(collector.reconfigurations)
        n = batch.batch_size[0]
        bar.update(n)
        if self._progress:
            reward = float(batch["reward"].float().mean())
            bar.set_postfix_str(f"{env.configuration_name} | mean reward {reward:.3f}", refresh=False)
        every = self._every
        if every and collector.step < self._steps and collector.step // every > self.last_ckpt // every:
            self.checkpoint()
            self.last_ckpt = collector.step

    def close(self) -> Path:
        """The final checkpoint, the outputs (:func:`finish`), ``metrics.json`` with the timings, the
        summary printed; an env that failed to close is raised once all is written."""
        from curiotorch.runlog import write_json

        cfg, run_dir, collector, agent, guard, out = (
            self.cfg, self.run_dir, self.collector, self.agent, self.guard, self.out)
        self.checkpoint()
        metrics = finish(cfg, run_dir, self.env, collector, self.trace, self.tb)
        close_error = _close_env(self.env) if self.own_env else None  # e.g. the arm's MuJoCo rollout threads
        t_loop, loop_s, steps = self.t_loop, self.loop_s, collector.step - self.start_step
        metrics["timing"] = {
            "setup_s": round(t_loop - self.t_start, 3),
            "loop_s": round(loop_s, 3),
            "finish_s": round(time.perf_counter() - t_loop - loop_s, 3),
            "steps_this_session": steps,
            "steps_per_s": round(steps / loop_s, 1) if loop_s > 0 else None,
            "run_s": round(time.perf_counter() - self.t_start, 3),
            "agent_backend": getattr(agent, "backend", None),  # who computed the steps (docs/native.md)
        }
        metrics["agent"] = agent.hparams() if hasattr(agent, "hparams") else None  # every part's parameters
        if guard is not None:
            metrics["health"] = guard.totals()  # sensation values clamped / dropped per label (guard.py)
        write_json(run_dir / "metrics.json", metrics)
        print(f"\nRun folder: {run_dir}", file=out)
        print(summary(metrics), file=out)
        picture = run_dir / "bifurcation.png"
        if cfg.logging.tensorboard:
            print(f"Inspect: tensorboard --logdir {run_dir.parent}  (picture: {picture})", file=out)
        else:  # no events were written
            print(f"Picture: {picture}", file=out)
        if close_error is not None:  # the outputs are written; the run still fails (exit status 2)
            raise close_error
        return run_dir


def _close_env(env) -> Exception | None:
    """Close an env the run made; its failure (e.g. the NXT brick not confirming that the motors stopped,
    docs/nxt.md) is returned, to be raised once the run's outputs are written."""
    try:
        env.close()
    except Exception as exc:
        return exc
    return None


def trace_extra(cfg) -> list[str]:
    """``logging.trace_extra``: observation keys beyond the standard ones written to trace.csv.gz."""
    return list(cfg.logging.get("trace_extra", ["link_up"]))


#: The observation keys beyond the standard ones that curiotorch's envs emit (the arm: ``raw``; the NXT
#: env and its twin: ``raw``, ``link_up``, ``step_time``): always valid in ``logging.trace_extra``, which
#: keeps them where the run's env has them (the default ``[link_up]`` serves every env).
TRACE_EXTRA_KEYS = ("link_up", "raw", "step_time")


def check_trace_extra(cfg, env) -> None:
    """Refuse a ``logging.trace_extra`` key that neither ``env`` nor curiotorch's envs emit (a typo would
    leave its column out of the trace, silently); the error lists the valid keys."""
    from curiotorch.runlog import _KNOWN

    own = [k for k in env.observation_spec.keys() if isinstance(k, str) and k not in _KNOWN]  # noqa: SIM118
    valid = sorted({*TRACE_EXTRA_KEYS, *own})
    unknown = [k for k in trace_extra(cfg) if k not in valid]
    if unknown:
        emits = ", ".join(sorted(own)) or "none of them"
        raise ConfigError(
            f"logging.trace_extra={trace_extra(cfg)}: unknown observation key(s) {', '.join(unknown)}; valid "
            f"keys: {', '.join(valid)} (env {cfg.env.name!r} emits {emits})"
        )


def video_clips(cfg, env):
    """``logging.video``'s TensorBoard clips (:class:`curiotorch.video.ClipRecorder`); None when it is off."""
    if not cfg.logging.get("video"):
        return None
    from curiotorch.video import ClipRecorder

    return ClipRecorder.from_config(env, cfg.logging, steps=cfg.steps)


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


def _saved_config(cfg):
    """The config as ``config.yaml`` records it: without ``restart``, which says how one resume goes."""
    from omegaconf import OmegaConf

    return OmegaConf.masked_copy(cfg, [k for k in cfg if k != "restart"])


@dataclass
class ResumePoint:
    """Where ``resume=`` continues a run (:func:`resume_point`), and what it changes in the folder first.

    ``state`` is the checkpoint's content and ``trace`` the rows up to its step; both None when the run starts
    again from step 0. :meth:`apply` makes the changes (once the checkpoint has loaded into the env and the
    agent) and returns the line the run prints.
    """

    run_dir: Path
    state: dict[str, Any] | None
    trace: Any
    path: Path | None
    move: list[Path] = field(default_factory=list)  # what the run would overwrite: into set-aside-<n>/
    copy: list[Path] = field(default_factory=list)  # copied there (TensorBoard events, which resume rewrites)
    went_back: str = ""  # why it does not continue from the newest checkpoint

    def apply(self) -> str:
        from curiotorch.runlog import set_aside

        run_dir = self.run_dir
        for stale in [*run_dir.glob(".*.tmp"), *run_dir.glob("checkpoints/**/.*.tmp")]:
            stale.unlink(missing_ok=True)  # half-written files of a killed run
        if self.state is None:  # from step 0: what the folder holds (no data: checked) goes too
            for p in run_dir.glob("events.out.tfevents.*"):
                if p not in self.move:
                    p.unlink()
            if not self.move:
                shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)  # empty folders only
        what = _inventory(self.move, run_dir)
        dest = set_aside(run_dir, self.move, self.copy)
        moved = f"; moved {what} to {dest}/" if dest is not None else ""
        if self.state is None:
            return f"Starting {run_dir} again from step 0{self.went_back}{moved}"
        return f"Resuming {run_dir} from {self.path} (step {self.state['step']}){self.went_back}{moved}"


def _inventory(paths: Sequence[Path], run_dir: Path) -> str:
    """``2 checkpoints, 3 trace segments, the TensorBoard events, metrics.json`` for the paths given."""
    files: list[Path] = []
    for p in paths:
        files += sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    kinds = {"ckpt-": ("checkpoint", "checkpoints"), "seg-": ("trace segment", "trace segments"),
             ".corrupt": ("file renamed .corrupt", "files renamed .corrupt")}
    counts = dict.fromkeys(kinds, 0)
    named: list[str] = []
    for f in files:
        if ".corrupt" in f.name:
            counts[".corrupt"] += 1
        elif f.name.startswith(("ckpt-", "seg-")):
            counts[f.name[: f.name.index("-") + 1]] += 1
        elif not f.name.endswith(".tmp"):
            named.append("the TensorBoard events" if f.name.startswith("events.out.tfevents.") else f.name)
    parts = [f"{n} {kinds[k][n > 1]}" for k, n in counts.items() if n] + list(dict.fromkeys(named))
    return ", ".join(parts) or "nothing"


def resume_point(run_dir: Path, cfg) -> ResumePoint:
    """Where ``resume=`` continues ``run_dir``: its newest checkpoint that can be used (docs/train.md).

    A checkpoint can be used when it loads and every trace segment up to its step is there and loads. A file
    that does not load is named in a one-line warning on stderr and renamed ``*.corrupt`` (only that file:
    a bad segment, not the checkpoints that need it; an earlier ``.corrupt`` is never replaced); a missing
    segment is named. The next older checkpoint is tried, and the run goes back to it, moving what it would
    overwrite (the later checkpoints and segments, the outputs; a copy of the TensorBoard events) into
    ``set-aside-<n>/``. Going back to step 0 past checkpoints set aside or passed over needs ``restart=true``;
    without it this raises a one-line :class:`ConfigError` saying what was found and what ``restart=true``
    would do, and changes nothing else. A folder with no checkpoint and nothing else of value (a run killed
    while writing its first, at step 0) starts again from step 0 on its own.
    """
    from curiotorch.runlog import (
        Checkpoints,
        CorruptFileError,
        TensorBoardLog,
        Trace,
        TraceGapError,
        mark_corrupt,
    )

    ckpts = Checkpoints(run_dir)
    run = str(run_dir)
    paths = ckpts.paths()
    found: list[str] = []  # what is wrong, for the final line
    passed: list[Path] = []  # intact checkpoints a bad or missing trace segment makes unusable
    gap: int | None = None  # the first step whose saved trace rows cannot be read
    chosen = None
    warnings: list[str] = []  # printed when the run goes on (a refusal's one line says it all)
    warn = warnings.append

    for i in reversed(range(len(paths))):
        step, path = paths[i]
        then = f"trying {paths[i - 1][1].name}" if i else "no older checkpoint"
        if gap is not None and step > gap:
            passed.append(path)
            continue
        try:
            state = ckpts.load(step, path)
            if state.get("version") != CHECKPOINT_VERSION:
                why = f"unknown checkpoint version {state.get('version')!r}"
                raise CorruptFileError(f"{path}: {why}", path, why)
        except CorruptFileError as exc:
            why = exc.reason
            new = mark_corrupt(path)
            warn(f"checkpoint {path} is unreadable ({why}); renamed {new.name}; {then}")
            found.append(f"{path.name} is unreadable (renamed {new.name})")
            continue
        trace = Trace(ckpts.trace_dir, full=cfg.logging.trace, window=cfg.logging.window,
                      extra_keys=trace_extra(cfg))
        try:
            trace.load_segments(ckpts.trace_dir, step, prune=False)
        except CorruptFileError as exc:  # a segment: that file is the bad one
            seg, why = exc.path, exc.reason
            new = mark_corrupt(seg)
            gap = int(seg.name.split("-")[1])
            then = f"trying a checkpoint at step {gap} or before" if i else then
            warn(f"trace segment {seg} is unreadable ({why}); renamed {new.name}; {path.name} needs it, "
                 f"{then}")
            found.append(f"trace segment {seg.name} is unreadable (renamed {new.name})")
            passed.append(path)
            continue
        except TraceGapError as exc:
            gap = exc.start
            name = f"seg-{exc.start:09d}-{exc.end:09d}.pt"
            earlier = sorted(ckpts.trace_dir.glob(f"seg-{exc.start:09d}-*.pt.corrupt*"))
            aside = f", set aside earlier as {earlier[0].name}" if earlier else ""
            then = f"trying a checkpoint at step {gap} or before" if i else then
            warn(f"trace segment {ckpts.trace_dir / name} is missing (the rows of steps {exc.start}-{exc.end}"
                 f"{aside}); {path.name} needs it, {then}")
            found.append(f"the trace rows of steps {exc.start}-{exc.end} are missing (no {name}{aside})")
            passed.append(path)
            continue
        chosen = (step, path, state, trace)
        break
    if passed:
        found.append(f"{', '.join(p.name for p in sorted(passed))} (intact) need those rows")
    restart = bool(cfg.get("restart", False))

    def go(point: ResumePoint) -> ResumePoint:
        if point.state is not None and point.state["step"] > cfg.steps:
            raise ConfigError(f"resume={run!r}: its checkpoint is at step {point.state['step']} > "
                              f"steps={cfg.steps}")
        for msg in warnings:
            print(f"warning: {msg}", file=sys.stderr)
        return point

    if chosen is not None and chosen[1] == paths[-1][1]:  # the newest: what a kill leaves
        return go(ResumePoint(run_dir, chosen[2], chosen[3], chosen[1]))
    outputs = [p for p in (run_dir / "trace.csv.gz", run_dir / "metrics.json") if p.is_file()]
    outputs += sorted(run_dir.glob("bifurcation*.png"))
    events = sorted(run_dir.glob("events.out.tfevents.*"))
    back = f", going back: {'; '.join(found)}" if found else ""
    if chosen is not None:  # an older checkpoint: what the run would overwrite from its step on goes aside
        step, path, state, trace = chosen
        move = [*passed, *(p for _, e, p in trace.segments() if e > step), *outputs]
        if step > 0 or restart:
            return go(ResumePoint(run_dir, state, trace, path, move=move, copy=events, went_back=back))
        what = f"go back to {path.name} (step 0)"
        keep = ", and copying the TensorBoard events there" if events else ""
    else:  # from step 0: everything in the folder but config.yaml would be overwritten
        held = [p for p in ckpts.dir.rglob("*") if p.is_file() and not p.name.endswith(".tmp")] \
            if ckpts.dir.is_dir() else []
        logged = TensorBoardLog.has_steps(run_dir)
        if not paths and not held and not logged and not outputs:  # killed while writing its first checkpoint
            print(f"warning: resume={run!r}: no checkpoint yet; the run starts again from step 0",
                  file=sys.stderr)
            return ResumePoint(run_dir, None, None, None)
        move = ([ckpts.dir] if held else []) + (events if logged else []) + outputs
        if restart:
            return go(ResumePoint(run_dir, None, None, None, move=move, went_back=back))
        if not paths:
            found.append(f"no checkpoint in {ckpts.dir}, which holds {_inventory(move, run_dir)}")
        what, keep = "start the run again from step 0 in its folder", ""
    head = "no intact checkpoint" if paths and not passed else "no checkpoint it can continue from"
    renamed = any("renamed" in f for f in found)
    raise ConfigError(
        f"resume={run!r}: {head}{' after step 0' if chosen else ''}: {'; '.join(found)}; nothing "
        f"{'else ' if renamed else ''}was changed. `resume={run} restart=true` would {what}, first moving "
        f"{_inventory(move, run_dir)} into {run}/set-aside-<n>/{keep} (nothing is deleted)"
    )


def finish(cfg, run_dir: Path, env, collector, trace, tb) -> dict[str, Any]:
    """Write trace.csv.gz, the bifurcation images and the TensorBoard image/hparams; return the metrics."""
    import numpy as np

    from curiotorch.analysis import bifurcation_worker
    from curiotorch.analysis.bifurcation import draw_run

    log = cfg.logging
    metrics = build_metrics(run_dir.name, trace.attention, env, collector, log.window)
    m = len(env.action_names)
    counts = np.asarray(metrics["windows"]["histograms"]).reshape(cfg.batch_size, -1, m)
    args = (run_dir, counts, env.action_names, log.window, metrics["reconfiguration_steps"], metrics["steps"],
            log.robot_images, run_dir.name)
    worker = bifurcation_worker.take()  # the command line's child process, which loaded matplotlib early
    pictures = worker.request(*args) if worker is not None else None  # it draws while the trace is written
    if log.trace:
        trace.write_csv(run_dir / "trace.csv.gz", env.slot_labels, env.action_names)
    paths = pictures() if pictures is not None else draw_run(*args)
    if tb is not None:
        tb.image(bifurcation_worker.read_rgb(paths[0]), metrics["steps"])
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


def settle_heap() -> None:
    """Take every object alive now out of the cyclic garbage collector's scans (:func:`gc.freeze`).

    The command line calls it once torch and TensorDict are loaded, again once the configs are composed
    (TorchRL and the env are loaded: millions of objects that live as long as the process) and when it is
    done. The collections of the run then scan only what it makes itself, and the interpreter's last
    collection at exit skips what is frozen (together about 0.9 s of a one-step run on a 2-core machine,
    docs/train.md "Start-up"). Reference counting frees objects as before; only cycles made before a
    freeze are never collected, which a process that ends anyway can afford. :func:`run` itself never
    calls it: tests and scripts that run in-process keep their collector as it was.
    """
    import gc

    gc.freeze()


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point (``curiotorch-train``); returns the exit status.

    With ``argv`` None (the command line) the heap is settled after composing and at the end
    (:func:`settle_heap`), and a single run's bifurcation pictures are drawn by a child process started
    first thing (curiotorch/analysis/bifurcation_worker.py); a call with arguments (tests, scripts) leaves
    the garbage collector alone and draws in its own process.
    """
    from curiotorch.analysis import bifurcation_worker

    try:
        code = _main(argv)
    finally:
        bifurcation_worker.discard()  # a run that drew nothing (failed, or was complete) stops the child
    if argv is None:
        settle_heap()  # what the run made: skipped by the interpreter's collection at exit
    return code


def _main(argv: Sequence[str] | None) -> int:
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
    if argv is None and not (multirun or show):  # a single run of the command line, before torch loads
        from curiotorch.analysis import bifurcation_worker

        bifurcation_worker.prestart()  # a child loads matplotlib for the pictures while this run starts
    overrides = [a for a in args if not a.startswith("-")]
    try:
        from curiotorch.launch import split_launcher_overrides

        launcher, overrides = split_launcher_overrides(overrides)
        if launcher and not multirun:
            raise ConfigError(f"{launcher[0]!r} chooses the launcher of a sweep: add -m (--multirun)")
        jobs = expand_sweeps(overrides, multirun)
        if argv is None:  # torch and TensorDict, which composing loads anyway, out of later collections
            import tensordict  # noqa: F401
            import torch  # noqa: F401

            settle_heap()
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
    if argv is None:
        settle_heap()  # the libraries' objects, loaded by composing: out of the run's collections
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
