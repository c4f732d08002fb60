"""Experiment configs (docs/train.md): Hydra-composed YAML groups under ``configs/``, ``key=value`` overrides.

Composition uses Hydra's compose API and override grammar (``key=value``, ``+key=value``, sweeps such as
``seed=0,1,2`` or ``seed=range(4)`` with ``-m``), so Hydra itself writes nothing: no ``outputs/`` or
``multirun/`` folders, only ``runs/<name>/``. Every override is checked before anything runs: an unknown
key or group option, or a bad value, raises :class:`ConfigError` naming it and listing the valid choices.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from curiotorch.resources import data_dir_candidates

GROUPS = ("env", "schedule", "agent", "network", "novelty", "motivation", "policy", "perception", "logging")
#: The agent's parts (curiotorch/parts.py).
PART_GROUPS = ("network", "novelty", "motivation", "policy", "perception")


class ConfigError(ValueError):
    """A config problem found before anything is written (names the key, lists valid choices)."""


def config_dir() -> Path:
    """``$CURIOTORCH_CONFIGS``, else the installed or the repository's ``configs/``, else ``./configs``."""
    env = os.environ.get("CURIOTORCH_CONFIGS")
    candidates = [Path(env)] if env else []
    candidates += [*data_dir_candidates("configs"), Path.cwd() / "configs"]
    for c in candidates:
        if (c / "config.yaml").is_file():
            return c.resolve()
    raise ConfigError(f"no configs/config.yaml found (looked in {', '.join(map(str, candidates))})")


def group_options(group: str, root: Path | None = None) -> list[str]:
    """The choices of a config group: the YAML files in ``configs/<group>/``."""
    root = root or config_dir()
    return sorted(p.stem for p in (root / group).glob("*.yaml"))


def _choices(values: Sequence[Any]) -> str:
    return ", ".join(str(v) for v in values)


def _parse(overrides: Sequence[str]):
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    parser = OverridesParser.create()
    parsed = []
    for o in overrides:
        try:
            parsed.extend(parser.parse_overrides([o]))
        except OverrideParseException as exc:
            raise ConfigError(f"cannot parse override {o!r}: {str(exc).splitlines()[0]}") from None
    return parsed


def expand_sweeps(overrides: Sequence[str], multirun: bool) -> list[list[str]]:
    """Turn overrides into one override list per job (the cartesian product of the sweeps with ``-m``).

    ``hydra/launcher=...`` and ``hydra.launcher.<key>=...`` choose how the jobs run, not what they are:
    with ``-m`` they are left out of the jobs (:func:`curiotorch.launch.split_launcher_overrides`).
    """
    axes: list[list[str]] = []
    for o in _parse(overrides):
        launcher = o.key_or_group == "hydra/launcher" or o.key_or_group.startswith("hydra.launcher.")
        if multirun and launcher:
            continue
        if o.is_hydra_override():
            raise ConfigError(f"{o.input_line!r}: hydra.* settings are fixed (curiotorch writes only runs/)")
        key = o.get_key_element()
        if o.is_sweep_override():
            if not multirun:
                raise ConfigError(f"{o.input_line!r} is a sweep: add -m (--multirun) for one job per value")
            if not o.is_discrete_sweep() or o.value_type.name == "GLOB_CHOICE_SWEEP":
                raise ConfigError(f"{o.input_line!r}: only choice (a,b,c) and range() sweeps work")
            axes.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            axes.append([o.input_line])
    return [list(combo) for combo in itertools.product(*axes)] if axes else [[]]


def _env_factory_params(env_name: str) -> list[str] | None:
    """Keyword parameters of the env factory registered as ``env_name`` (None if it takes **kwargs)."""
    from curiotorch.envs.registry import available_envs, env_params

    if env_name not in available_envs():
        return []
    try:
        return env_params(env_name)
    except ImportError as exc:
        raise ConfigError(f"env {env_name!r} cannot be loaded: {exc}") from exc


#: Keys of the env group that are not keywords of the env class: what names it, and the run-level keywords
#: that the env group may set itself (``schedule: null``: a real NXT has none; curiotorch.train.env_kwargs).
ENV_RESERVED = ("_target_", "name")
ENV_RUN_LEVEL = ("batch_size", "seed", "schedule")


def _env_head(value_ov, base) -> dict[str, Any]:
    """What builds the env: ``{"_target_": ..., "name": ...}`` after the overrides. ``env.name=<name>``
    alone picks the env registered as that name (the group file's ``_target_`` is dropped);
    ``env._target_=pkg.Class`` picks a class by import path (named after the class unless ``env.name``
    is given too)."""
    over = {o.key_or_group[4:]: o.value() for o in value_ov if o.key_or_group in ("env.name", "env._target_")}
    head = {"_target_": base.env.get("_target_"), "name": base.env.get("name")}
    if "name" in over:
        head = {"_target_": None, "name": over["name"]}
    if over.get("_target_") is not None and over["_target_"] != base.env.get("_target_"):
        head["_target_"] = str(over["_target_"])
        if "name" not in over:
            head["name"] = str(over["_target_"]).replace(":", ".").rsplit(".", 1)[-1]
    return head


def env_keywords(head: dict[str, Any]) -> list[str] | None:
    """The keywords of the env class or factory that ``head`` names (None: it takes ``**kwargs``)."""
    from curiotorch.envs.registry import available_envs, env_class, factory_params

    if not head.get("_target_") and head.get("name") not in available_envs():
        return []
    try:
        return factory_params(env_class(head))
    except (ValueError, ImportError) as exc:
        what = f"env._target_={head['_target_']}" if head.get("_target_") else f"env {head.get('name')!r}"
        raise ConfigError(f"{what} cannot be loaded: {exc}") from None


def _resolve_env(cfg, head: dict[str, Any], given: set[str]) -> None:
    """Write ``head`` into ``cfg.env``; a class given by ``env._target_`` keeps only the group file's keys
    it takes (the file's keys were the old class's), besides those given on the command line."""
    from omegaconf import open_dict

    with open_dict(cfg):
        if head.get("_target_"):
            cfg.env["_target_"] = head["_target_"]
        else:
            cfg.env.pop("_target_", None)
        cfg.env["name"] = head["name"]
        if "env._target_" in given and "env.name" not in given:
            params = env_keywords(head)
            if params is not None:
                for k in list(cfg.env.keys()):
                    if k not in (*ENV_RESERVED, *ENV_RUN_LEVEL, *params) and f"env.{k}" not in given:
                        cfg.env.pop(k)


def compose(overrides: Sequence[str] = ()):
    """Compose ``configs/config.yaml`` with ``overrides`` and validate it; returns an OmegaConf DictConfig."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import open_dict
    from omegaconf.errors import OmegaConfBaseException

    root = config_dir()
    parsed = _parse(_legacy(overrides))
    group_ov, value_ov = [], []
    for o in parsed:
        key = o.key_or_group
        if o.is_sweep_override():
            raise ConfigError(f"{o.input_line!r} is a sweep: add -m (--multirun)")
        if o.is_delete():
            raise ConfigError(f"{o.input_line!r}: deleting config entries is not supported")
        if key in GROUPS:
            opts = group_options(key, root)
            value = o.value()
            if key == "schedule" and value not in opts:
                # any schedule of the env by name (or a path): schedule=full is schedule.name=full,
                # checked against the env's schedules folder by validate (_check_schedule)
                value_ov.extend(_parse([f"schedule.name={o.input_line.partition('=')[2]}"]))
                continue
            if not isinstance(value, str) or value not in opts:
                raise ConfigError(f"{key}={value!r}: no such {key} config; valid choices: {_choices(opts)}")
            group_ov.append(o.input_line)
        else:
            value_ov.append(o)
    def hydra(ovs: list[str]):
        import yaml

        from curiotorch.yamlerror import describe

        try:
            with initialize_config_dir(config_dir=str(root), version_base=None, job_name="curiotorch"):
                return hydra_compose(config_name="config", overrides=ovs)
        except (HydraException, OmegaConfBaseException) as exc:
            raise ConfigError(str(exc)) from None
        except yaml.YAMLError as exc:  # a config file of configs/ (or $CURIOTORCH_CONFIGS) is not YAML
            raise ConfigError(describe(exc)) from None

    # Compose the groups first so that dotted keys can be checked against the chosen group files (a
    # composition of the same files and group overrides is read from the cache: compose_cache_dir).
    base = _cached_groups(root, group_ov, hydra)
    targets = {o.key_or_group.split(".")[0]: o.value() for o in value_ov
               if o.key_or_group.endswith("._target_") and o.key_or_group.count(".") == 1}
    head = _env_head(value_ov, base)
    checked = [_check_key(o, base, targets, head) for o in value_ov]
    # no value overrides: the groups' composition is the config (one Hydra compose, not two)
    cfg = _apply_values(base, checked, lambda: hydra(group_ov + checked)) if checked else base
    with open_dict(cfg):
        cfg.pop("hydra", None)
    given = {o.key_or_group for o in value_ov}
    _resolve_env(cfg, head, given)
    _resolve_parts(cfg, targets, given)
    validate(cfg)
    return cfg


#: Bumped when what the compose cache holds changes meaning (its entries are then composed again).
COMPOSE_CACHE_VERSION = 1


def compose_cache_dir() -> Path | None:
    """The folder of the compose cache: ``$CURIOTORCH_COMPOSE_CACHE`` (``0``: no cache), else
    ``$XDG_CACHE_HOME/curiotorch/compose`` or ``~/.cache/curiotorch/compose`` (None without a home)."""
    env = os.environ.get("CURIOTORCH_COMPOSE_CACHE")
    if env == "0":
        return None
    if env:
        return Path(env)
    try:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    except RuntimeError:  # no home folder
        return None
    return Path(base) / "curiotorch" / "compose"


def _config_files_digest(root: Path) -> str | None:
    """A hash of every file under ``root`` (names and contents; linked folders followed once), or None
    when Hydra might read configs from elsewhere (a ``searchpath``), which the hash could not see."""
    import hashlib

    h = hashlib.sha256()
    seen: set[str] = set()
    for top, dirs, files in os.walk(root, followlinks=True):
        real = os.path.realpath(top)
        if real in seen:
            dirs[:] = []
            continue
        seen.add(real)
        dirs.sort()
        for name in sorted(files):
            path = Path(top, name)
            data = path.read_bytes()
            if b"searchpath" in data:
                return None
            rel = str(path.relative_to(root)).encode()
            h.update(b"%d:%s%d:" % (len(rel), rel, len(data)))
            h.update(data)
    return h.hexdigest()


def _hydra_plugins() -> list[str]:
    """The installed Hydra plugins (``hydra_plugins.*``, by name and modification time): a plugin may add
    to Hydra's search path, so installing, removing or updating one starts the cache afresh."""
    import importlib.util

    spec = importlib.util.find_spec("hydra_plugins")
    found = []
    for folder in (spec.submodule_search_locations or []) if spec is not None else []:
        with os.scandir(folder) as it:
            found += [f"{e.name}@{e.stat().st_mtime_ns}" for e in it if not e.name.startswith((".", "__"))]
    return sorted(found)


def _compose_cache_key(root: Path, group_ov: Sequence[str]) -> str | None:
    """The cache key of composing ``group_ov`` under ``root``: the files' hash, the overrides, the config
    folder, the versions of Python, Hydra and OmegaConf. None (compose, do not cache) when configs are
    registered in code (Hydra's ConfigStore holds more than Hydra's own) or the files cannot be hashed."""
    import hashlib
    import sys

    import hydra
    import omegaconf

    from curiotorch.hydracompat import configs_registered_in_code

    if configs_registered_in_code():
        return None
    files = _config_files_digest(root)
    if files is None:
        return None
    what = [COMPOSE_CACHE_VERSION, sys.version, hydra.__version__, omegaconf.__version__, _hydra_plugins(),
            str(root), files, list(group_ov)]
    return hashlib.sha256(repr(what).encode()).hexdigest()


#: The most entries the compose cache keeps (the oldest go first); one entry is ~10 KB.
COMPOSE_CACHE_ENTRIES = 256


def _prune_compose_cache(folder: Path) -> None:
    """Remove the oldest entries of the compose cache beyond :data:`COMPOSE_CACHE_ENTRIES` (after each
    new entry)."""
    keep = COMPOSE_CACHE_ENTRIES
    entries = [(e.stat().st_mtime, e.path) for e in os.scandir(folder) if e.name.endswith(".pkl")]
    for _, path in sorted(entries)[:-keep] if len(entries) > keep else ():
        with contextlib.suppress(OSError):  # removed by a parallel run
            os.unlink(path)


def _cached_groups(root: Path, group_ov: list[str], compose_groups):
    """``compose_groups(group_ov)`` (Hydra's composition of the groups), read from the compose cache when
    it holds the same composition; any problem with the cache (unreadable, corrupt, not writable) is
    silent and the groups are composed. The cached object is the pickled DictConfig Hydra returned, so
    the config, its flags and its types are the same."""
    import pickle

    from omegaconf import DictConfig

    from curiotorch.hydracompat import clear_resolver_cache

    folder = compose_cache_dir()
    try:
        key = _compose_cache_key(root, group_ov) if folder is not None else None
    except Exception:  # a file that cannot be read, a broken plugin folder: compose, no cache
        key = None
    if key is None:
        return compose_groups(group_ov)
    path = folder / f"{key[:32]}.pkl"
    try:
        saved_key, cfg = pickle.loads(path.read_bytes())
        if saved_key == key and isinstance(cfg, DictConfig):
            # Resolvers' cached values (``${now:...}``: the time Hydra composed the entry) are computed
            # again, on first use, as in a config composed now.
            clear_resolver_cache(cfg)
            return cfg
    except Exception:  # missing, truncated, corrupt, from another version: compose it again
        pass
    cfg = compose_groups(group_ov)
    try:
        import tempfile

        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(pickle.dumps((key, cfg), protocol=pickle.HIGHEST_PROTOCOL))
            os.replace(tmp, path)  # atomic: parallel runs read a whole entry or none
        except BaseException:
            os.unlink(tmp)
            raise
        _prune_compose_cache(folder)
    except Exception:  # a read-only or full disk: no cache, same config
        pass
    return cfg


def _apply_values(base, checked: list[str], compose_again):
    """``base`` (the groups' composition) with the value overrides ``checked`` applied, as Hydra's compose
    applies them after composing the same defaults list (value overrides do not change it): one Hydra
    compose instead of two, the same config. ``compose_again()`` where this Hydra lacks that step."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from curiotorch.hydracompat import apply_value_overrides

    try:
        applied = apply_value_overrides(_parse(checked), base)
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(str(exc)) from None
    return base if applied else compose_again()


def _legacy(overrides: Sequence[str]) -> list[str]:
    """Old spellings ``agent.<key>=v`` (``agent.epsilon=0.2``) as the owning part's (``policy.epsilon``)."""
    from curiotorch.agent_config import LEGACY_KEYS

    out = []
    for o in overrides:
        head, eq, rest = o.partition("=")
        key = head.lstrip("+")
        if eq and key.startswith("agent.") and key[6:] in LEGACY_KEYS:
            group, name = LEGACY_KEYS[key[6:]]
            o = f"{group}.{name}={rest}"
        out.append(o)
    return out


def _resolve_parts(cfg, targets: dict[str, Any], given: set[str]) -> None:
    """Write every part's resolved parameters into ``cfg`` (defaults of its class filled in).

    A part whose ``_target_`` was overridden keeps only the keys its new class takes (the group file's
    keys were the old class's), besides those given on the command line.
    """
    from omegaconf import OmegaConf, open_dict

    from curiotorch import parts

    with open_dict(cfg):
        for group in PART_GROUPS:
            spec = OmegaConf.to_container(cfg[group], resolve=True)
            if group in targets:
                try:
                    accepted = parts.parameters(parts.locate(str(targets[group])))
                except ValueError as exc:
                    raise ConfigError(f"{group}.{exc}") from None
                if accepted is not None:
                    spec = {k: v for k, v in spec.items() if k in parts.RESERVED or k in accepted
                            or f"{group}.{k}" in given}
                spec.pop("name", None)
            try:
                resolved = parts.resolve(group, spec)
            except ValueError as exc:
                raise ConfigError(_part_message(group, exc)) from None
            cfg[group] = {"_target_": resolved.pop("_target_"), "_partial_": True, **resolved}


def _part_message(group: str, exc: Exception) -> str:
    """A part's error message with the group in front of the key it names (``network.alpha=-1: ...``)."""
    import re

    text = str(exc)
    return f"{group}.{text}" if re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", text) else f"{group}: {text}"


def _check_key(o, base, targets: dict[str, Any] | None = None, env_head: dict[str, Any] | None = None) -> str:
    """Check a ``key=value`` override against the composed groups; return the override to apply.

    ``env.<param>`` may name any keyword of the env's factory, ``<part>.<param>`` any parameter of the
    part's class (the overridden ``_target_``'s, if given): it is then added (``+env.<param>``);
    ``+key`` adds new keys under ``env.`` and the parts only.
    """
    from omegaconf import OmegaConf

    key = o.key_or_group
    parts = key.split(".")
    adding = o.is_add() or o.is_force_add()
    node: Any = base
    for i, part in enumerate(parts):
        if OmegaConf.is_dict(node) and part in node:
            node = node[part]
            continue
        here = f"in {'.'.join(parts[:i])}" if i else "at the top level"
        valid = _choices(node.keys()) if OmegaConf.is_dict(node) else "(not a mapping)"
        if adding:
            if parts[0] in ("env", *PART_GROUPS) and len(parts) == 2:
                return o.input_line
            raise ConfigError(f"+{key}: new keys may only be added as env.<key> or <part>.<key> "
                              f"(valid keys {here}: {valid})")
        if parts[0] in PART_GROUPS and len(parts) == 2:
            from curiotorch import parts as agent_parts

            target = (targets or {}).get(parts[0]) or base[parts[0]].get("_target_")
            try:
                params = agent_parts.parameters(agent_parts.locate(str(target)))
            except ValueError as exc:
                raise ConfigError(f"{parts[0]}.{exc}") from None
            if params is None or part in params:
                return "+" + o.input_line
            raise ConfigError(f"unknown key {key!r} for {parts[0]} {target}; valid keys: "
                              f"{_choices(['_target_', *params])}")
        if parts[0] == "env" and len(parts) == 2:
            head = env_head or {"_target_": base.env.get("_target_"), "name": base.env.name}
            if part in ENV_RESERVED:
                return "+" + o.input_line
            params = env_keywords(head)
            if params is None or part in params:
                return "+" + o.input_line
            valid = _choices(sorted(set(params) | set(base.env.keys()) | set(ENV_RESERVED)))
            raise ConfigError(f"unknown key {key!r} for env {_env_what(head)}; valid keys: {valid}")
        raise ConfigError(f"unknown key {key!r}; valid keys {here}: {valid}")
    return o.input_line


def _env_what(head: dict[str, Any]) -> str:
    return str(head["_target_"]) if head.get("_target_") else repr(head.get("name"))


def _check_env(cfg) -> None:
    """The env group names an env (``_target_``, else a registered ``name``) whose class takes every key
    the group sets (besides ``name`` and the run-level ``batch_size``, ``seed``, ``schedule``)."""
    from omegaconf import OmegaConf

    from curiotorch.envs.registry import available_envs

    head = {"_target_": cfg.env.get("_target_"), "name": cfg.env.get("name")}
    if not head["_target_"] and head["name"] not in available_envs():
        raise ConfigError(f"env.name={cfg.env.name!r}: valid choices: {_choices(available_envs())} "
                          f"(or env._target_=pkg.module.Class for an env class of your own)")
    params = env_keywords(head)
    if params is None:
        return
    keys = OmegaConf.to_container(cfg.env, resolve=True)
    unknown = [k for k in keys if k not in (*ENV_RESERVED, *ENV_RUN_LEVEL, *params)]
    if unknown:
        raise ConfigError(f"unknown key 'env.{unknown[0]}' for env {_env_what(head)}; valid keys: "
                          f"{_choices([*ENV_RESERVED, *params])}")


def _int(cfg, key: str, lo: int | None = None, hi: int | None = None) -> None:
    v = cfg[key]
    bad = isinstance(v, bool) or not isinstance(v, int)
    if bad or (lo is not None and v < lo) or (hi is not None and v > hi):
        span = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(f"{key}={v!r}: expected an integer {span}")


def _bool(cfg, key: str, where: str) -> None:
    if not isinstance(cfg[key], bool):
        raise ConfigError(f"{where}.{key}={cfg[key]!r}: expected true or false")


# Upper bounds of run-level sizes: far beyond any real run, low enough that no count overflows an int64.
MAX_STEPS = 10**12
MAX_SEED = 2**62
MAX_BATCH = 10**8


def _finite_numbers(node, where: str) -> None:
    """Every number under ``node`` (a config group; lists included) must be finite (no nan / inf)."""
    from omegaconf import OmegaConf

    items = node.items() if OmegaConf.is_dict(node) else enumerate(node) if OmegaConf.is_list(node) else ()
    for k, v in items:
        key = f"{where}.{k}" if OmegaConf.is_dict(node) else f"{where}[{k}]"
        if OmegaConf.is_config(v):
            _finite_numbers(v, key)
        elif isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{key}={v!r}: expected a finite number")


def validate(cfg) -> None:
    """Check every value (types, ranges, choices, finiteness); raise ConfigError naming the first bad one."""
    from omegaconf import OmegaConf

    if cfg.steps is not None:  # null: the run length is the schedule's (curiotorch.train.run_length)
        _int(cfg, "steps", 1, MAX_STEPS)
    for key, lo, hi in (("seed", 0, MAX_SEED), ("batch_size", 1, MAX_BATCH)):
        _int(cfg, key, lo, hi)
    for group in ("env", "schedule", "agent", *PART_GROUPS, "logging"):
        _finite_numbers(cfg[group], group)
    for key in ("name", "resume"):
        v = cfg[key]
        if v is not None and (not isinstance(v, str) or not v):
            raise ConfigError(f"{key}={v!r}: expected a non-empty string or null")
    restart = cfg.get("restart", False)
    if not isinstance(restart, bool):
        raise ConfigError(f"restart={restart!r}: expected true or false")
    if restart and cfg.resume is None:
        raise ConfigError("restart=true goes with resume=runs/<name>: it says how to resume a run whose "
                          "checkpoints cannot all be used (docs/train.md, Resume)")
    if cfg.name is not None and ("/" in cfg.name or cfg.name in (".", "..")):
        raise ConfigError(f"name={cfg.name!r}: a run name is a single folder name (no '/')")
    if not isinstance(cfg.runs_dir, str) or not cfg.runs_dir:
        raise ConfigError(f"runs_dir={cfg.runs_dir!r}: expected a folder path")
    log = cfg.logging
    for key in ("tensorboard", "trace", "progress"):
        _bool(log, key, "logging")
    for key, lo in (("log_every", 1), ("checkpoint_every", 0), ("keep_checkpoints", 1), ("window", 1),
                    ("robot_images", 0)):
        v = log[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < lo or v > MAX_STEPS:
            raise ConfigError(f"logging.{key}={v!r}: expected an integer in [{lo}, {MAX_STEPS}]")
    extra = log.get("trace_extra")  # absent in run folders of older versions
    names_ok = OmegaConf.is_list(extra) and all(isinstance(k, str) and k for k in extra)
    if extra is not None and not names_ok:
        raise ConfigError(f"logging.trace_extra={extra!r}: expected a list of observation keys, e.g. [raw]")
    for group in ("env", "schedule"):
        if not isinstance(cfg[group].get("name"), str):
            raise ConfigError(f"{group}.name={cfg[group].get('name')!r}: expected a string")
    _check_env(cfg)
    _check_schedule(cfg)
    validate_agent(cfg)


def _check_schedule(cfg) -> None:
    """``schedule.name`` names a schedule of the env: a file of its schedules folder, or a path to one (a
    ``.yaml`` path is read, and a missing file named, when the env loads it, as ``env.catalogue`` is).

    The folder is the env's (:func:`curiotorch.envs.registry.schedules_folder`; the arm's:
    ``envs/arm/schedules/``, or ``schedules/`` beside ``env.catalogue``). Envs without named schedules, and
    an env group that sets ``schedule`` itself (``env=nxt``: null), are not checked.
    """
    from omegaconf import OmegaConf

    from curiotorch.envs.registry import schedules_folder
    from curiotorch.envs.schedule import resolve_schedule_path, schedule_names

    if "schedule" in cfg.env:
        return
    folder = schedules_folder(cfg.env.name, OmegaConf.to_container(cfg.env, resolve=True))
    if folder is None:
        return
    name = cfg.schedule.name
    try:
        resolve_schedule_path(name, folder)  # a path is read (and checked) when the env loads it
    except ValueError:
        raise ConfigError(
            f"schedule={name!r}: no such schedule of env {cfg.env.name!r}; valid names: "
            f"{_choices(schedule_names(folder))} (the files in {folder}), or a path to a schedule .yaml file"
        ) from None


def validate_agent(cfg) -> None:
    """Ask the agent and each of its parts to check their own parameters (curiotorch/parts.py)."""
    import torch
    from omegaconf import OmegaConf

    from curiotorch import parts
    from curiotorch.agent_config import AgentConfig

    try:
        AgentConfig.from_params(OmegaConf.to_container(cfg.agent, resolve=True))
    except ValueError as exc:
        raise ConfigError(_part_message("agent", exc)) from None
    for group in PART_GROUPS:
        try:
            parts.build(group, cfg[group], batch_size=1, dtype=torch.float32, seeds=[0])
        except (ValueError, TypeError) as exc:
            raise ConfigError(_part_message(group, exc)) from None


# Memory a run needs, roughly (measured on the arm: ~13 KB of MuJoCo data per robot, ~3 KB of agent state at
# 12 labels x 6 actions, ~180 bytes per robot-step of a collector batch, held about three times over while a
# batch is stacked, traced and logged), and what the interpreter, torch and MuJoCo take before the first step.
BYTES_PER_ROBOT = 16_000
BYTES_PER_ROBOT_STEP_HELD = 600
BASE_BYTES = 600 * 2**20


def memory_estimate(cfg) -> int:
    """Bytes a run of ``cfg`` needs at least: per robot, per robot-step of one batch, and a fixed base."""
    b = int(cfg.batch_size)
    return BASE_BYTES + b * BYTES_PER_ROBOT + b * int(cfg.logging.log_every) * BYTES_PER_ROBOT_STEP_HELD


def available_memory() -> int | None:
    """``MemAvailable`` of /proc/meminfo in bytes (None where it cannot be read)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_memory(cfg, available: int | None = None) -> None:
    """Raise ConfigError, with the estimate, when a run of ``cfg`` cannot fit in the available memory.

    Called before the env or the agent allocate anything (``batch_size=1000000000`` stops here, at once).
    """
    need = memory_estimate(cfg)
    have = available if available is not None else available_memory()
    if have is not None and need > have:
        gib = 2**30
        raise ConfigError(
            f"batch_size={cfg.batch_size} with logging.log_every={cfg.logging.log_every} needs about "
            f"{need / gib:.1f} GiB (~{BYTES_PER_ROBOT // 1000} KB per robot + "
            f"{BYTES_PER_ROBOT_STEP_HELD} bytes per robot-step of a batch + {BASE_BYTES // 2**20} MiB), "
            f"{have / gib:.1f} GiB are available; lower batch_size or logging.log_every"
        )


def help_text() -> str:
    """The ``--help`` text: groups with their choices and the top-level keys."""
    root = config_dir()
    lines = [
        "usage: python -m curiotorch.train [-m] [--cfg] [key=value ...]",
        "",
        "Runs the paper's experiment (arm, paper schedule, 10 000 steps, B = 1, seed 0) unless overridden.",
        "  -m, --multirun   one run per combination of sweeps (seed=0,1,2 network=perceptron,tabular)",
        "  --cfg            print the composed config and exit",
        "  --debug          show a failure's traceback (also CURIOTORCH_DEBUG=1); otherwise one line, exit 2",
        "  resume=runs/<name>  continue a run from its last checkpoint (steps=N to extend it)",
        "  resume=runs/<name> restart=true  when no checkpoint after step 0 can be used: start again from",
        "                   step 0, first moving what it would overwrite into runs/<name>/set-aside-<n>/",
        "  steps=N          run length (default: the schedule's own steps; 10 000 for the paper's)",
        "",
        "config groups (configs/<group>/<choice>.yaml):",
    ]
    from curiotorch.envs.registry import schedules_folder
    from curiotorch.envs.schedule import schedule_names

    arm = _choices(schedule_names(schedules_folder("arm")))  # schedule=<name>: the env's schedules
    lines += [f"  schedule: {arm} (envs/arm/schedules/; or schedule=path/to/my.yaml)" if g == "schedule"
              else f"  {g}: {_choices(group_options(g, root))}" for g in GROUPS]
    lines += ["", "top-level keys: steps, seed, batch_size, name, runs_dir, resume, restart",
              "group keys: e.g. policy.epsilon=0.2 network.alpha=0.3 logging.window=100",
              "a part from your own package: network._target_=mypkg.MyQ (docs/agent.md)"]
    return "\n".join(lines)
