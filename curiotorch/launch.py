"""Jobs through Hydra's launcher plugins (docs/ablate.md): ``train -m`` and ``curiotorch.ablate`` share it.

Each job is a list of curiotorch overrides, checked and composed by :func:`curiotorch.config.compose`
in the parent before anything is launched (one-line errors). The jobs then go to the launcher that
``hydra/launcher=<name>`` selects (``joblib``: local processes, the default; ``basic``: one after the other
in this process; ``submitit_local``, ``submitit_slurm``: submitit jobs; ``ray``: a Ray cluster, with the
``ray`` extra). The launcher is composed from ``configs/launch.yaml``; it sees each job as
``job=<index> name=<label>`` and the task function, a picklable :class:`Jobs`, turns the index back into
the job's overrides. Hydra writes nothing but the sweep folder (``hydra.sweep.dir``: the runs folder for
``train -m``, ``runs/ablate-<time>/`` for an ablation) and what a launcher keeps there (``.submitit/``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from curiotorch.config import ConfigError, _parse, config_dir

LAUNCHER_KEYS = ("hydra/launcher", "hydra.launcher")  # the only hydra overrides curiotorch takes


def split_launcher_overrides(overrides: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(launcher overrides, the rest)``: ``hydra/launcher=…`` and ``hydra.launcher.<key>=…`` go to Hydra.

    Any other ``hydra.*`` override is refused: curiotorch decides where Hydra writes.
    """
    launcher, rest = [], []
    for o in _parse(overrides):
        key = o.key_or_group
        if key == "hydra/launcher" or key.startswith("hydra.launcher."):
            launcher.append(o.input_line)
        elif o.is_hydra_override() or key.startswith("hydra"):
            raise ConfigError(f"{o.input_line!r}: hydra.* settings are fixed (curiotorch writes only runs/); "
                              f"hydra/launcher=<name> and hydra.launcher.<key>=<value> choose the launcher")
        else:
            rest.append(o.input_line)
    return launcher, rest


@dataclass
class Jobs:
    """The task function handed to Hydra's launcher: job ``i`` runs ``function(overrides[i])``.

    ``function`` must be importable by name in a worker (a module-level function), so that the launchers
    that pickle their task (joblib, submitit, ray) can send it.
    """

    overrides: list[list[str]]
    function: Callable[[list[str]], Any]
    env: dict[str, str] = field(default_factory=dict)

    def __call__(self, cfg) -> Any:
        from hydra.core.global_hydra import GlobalHydra

        os.environ.update(self.env)
        holder = GlobalHydra.instance()
        saved = holder.hydra  # the launcher's; the job composes its own config (config.compose)
        holder.clear()
        try:
            return self.function(list(self.overrides[int(cfg.job)]))
        finally:
            holder.clear()
            if saved is not None:
                holder.initialize(saved)


def _instantiate(launcher_overrides: Sequence[str], sweep_dir: str | Path, task: Callable[..., Any]):
    """Compose ``configs/launch.yaml`` with the launcher overrides and instantiate the launcher (nothing is
    written); a launcher that does not exist or cannot load raises a one-line ConfigError. The caller
    clears GlobalHydra afterwards."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException, MissingConfigException
    from omegaconf.errors import OmegaConfBaseException

    from curiotorch.hydracompat import instantiate_launcher

    overrides = [*launcher_overrides, f"hydra.sweep.dir={_quote(str(sweep_dir))}"]
    GlobalHydra.instance().clear()
    try:
        return instantiate_launcher(str(config_dir()), "launch", overrides, task)
    except MissingConfigException as exc:
        raise ConfigError(_missing_launcher(exc, launcher_overrides)) from None
    except (HydraException, OmegaConfBaseException, ImportError) as exc:
        raise ConfigError(f"launcher: {str(exc).splitlines()[0]}") from None


def check_launcher(launcher_overrides: Sequence[str], sweep_dir: str | Path = "runs") -> None:
    """Refuse a launcher that does not exist, lacks its extra or has a bad key, before anything is written:
    the launcher is composed and instantiated as :func:`launch` does, and nothing is launched."""
    from hydra.core.global_hydra import GlobalHydra

    try:
        _instantiate(launcher_overrides, sweep_dir, Jobs([], _no_job))
    finally:
        GlobalHydra.instance().clear()


def _no_job(overrides: list[str]) -> None:  # the task of check_launcher's launcher, which runs nothing
    raise RuntimeError("check_launcher's launcher runs no job")


def launch(
    jobs: Sequence[Sequence[str]],
    function: Callable[[list[str]], Any],
    sweep_dir: str | Path,
    launcher_overrides: Sequence[str] = (),
    labels: Sequence[str] | None = None,
) -> list[Any]:
    """Run ``function(job)`` for every job through the selected Hydra launcher; return their JobReturns.

    A job that raised has ``status`` FAILED; :func:`failures` gives their exceptions.
    """
    from hydra.core.global_hydra import GlobalHydra

    labels = list(labels) if labels is not None else [f"job{i}" for i in range(len(jobs))]
    task = Jobs([list(j) for j in jobs], function, {"PYTHONPATH": os.environ.get("PYTHONPATH", "")})
    try:
        launcher = _instantiate(launcher_overrides, Path(sweep_dir), task)
        batch = [[f"job={i}", f"name={_quote(labels[i])}"] for i in range(len(jobs))]
        return list(launcher.launch(batch, initial_job_idx=0))
    finally:
        GlobalHydra.instance().clear()


def failures(returns: Sequence[Any]) -> list[BaseException]:
    """The exceptions of the jobs that failed (JobReturn status FAILED)."""
    from curiotorch.hydracompat import job_exception

    return [exc for exc in map(job_exception, returns) if exc is not None]


def available_launchers() -> list[str]:
    """The names ``hydra/launcher=`` accepts here (those of the installed Hydra plugins)."""
    from hydra.core.config_store import ConfigStore
    from hydra.core.plugins import Plugins

    Plugins.instance()  # imports the plugins, which register their configs
    return sorted(n.removesuffix(".yaml") for n in ConfigStore.instance().list("hydra/launcher"))


def _missing_launcher(exc: Exception, launcher_overrides: Sequence[str]) -> str:
    chosen = next((o for o in launcher_overrides if o.startswith("hydra/launcher=")), "hydra/launcher")
    hint = " (pip install 'curiotorch[ray]')" if chosen.endswith("=ray") else ""
    return f"{chosen}: no such launcher{hint}; valid choices: {', '.join(available_launchers())}"


def _quote(value: str) -> str:
    """A value for Hydra's override grammar (quoted when it holds characters the grammar reads)."""
    if value and all(c.isalnum() or c in "/._-+" for c in value):
        return value
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"
