"""Environment registry: ``make_env(name, **overrides)`` (Gymnasium-style entry point), and env classes by
import path (``configs/env/*.yaml`` ``_target_``, :func:`env_class`).

Factories are registered by dotted path so that importing curiotorch does not import MuJoCo or pyserial.
:func:`env_factory` is the one place a name becomes a factory (``make_env``, the config checks and the
training script all ask it); :func:`env_params` lists the keywords a factory takes, and
:func:`schedules_folder` where an env's named schedules are.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

_REGISTRY: dict[str, str | Callable[..., Any]] = {
    "arm": "curiotorch.envs.arm:ArmEnv",
    "nxt": "curiotorch.envs.nxt.env:make_nxt_env",
    "nxt_twin": "curiotorch.envs.nxt.twin:make_twin_env",
}


def _arm_schedules(kwargs: dict[str, Any]) -> Path:
    from curiotorch.envs.schedule import schedules_dir

    return schedules_dir(kwargs.get("catalogue"))


def _twin_schedules(kwargs: dict[str, Any]) -> Path:
    return _arm_schedules(dict(kwargs.get("arm") or {}))  # the twin's arm takes its catalogue in ``arm``


#: Where the named schedules of an env are (``schedule=<name>``), from the env's keyword arguments.
_SCHEDULES: dict[str, Callable[[dict[str, Any]], Path]] = {"arm": _arm_schedules, "nxt_twin": _twin_schedules}


def register(
    name: str, factory: str | Callable[..., Any], schedules: Callable[[dict[str, Any]], Path] | None = None
) -> None:
    """Register an environment factory (a callable or ``"module:attr"``) under ``name``.

    ``schedules``: for an env that takes a ``schedule`` name, the folder of its named schedules as a
    function of its keyword arguments (``schedule=<name>`` picks ``<folder>/<name>.yaml``).
    """
    _REGISTRY[name] = factory
    if schedules is not None:
        _SCHEDULES[name] = schedules
    else:
        _SCHEDULES.pop(name, None)


def schedules_folder(name: str, kwargs: dict[str, Any] | None = None) -> Path | None:
    """The folder of the named schedules of the env registered as ``name`` built with ``kwargs``; None for
    an env without named schedules."""
    find = _SCHEDULES.get(name)
    return None if find is None else find(dict(kwargs or {}))


def available_envs() -> list[str]:
    return sorted(_REGISTRY)


def env_factory(name: str) -> Callable[..., Any]:
    """The factory registered as ``name``, imported if it was registered by dotted path.

    Raises ``ValueError`` for an unknown name (listing the valid ones) and ``ImportError`` when the
    factory's module or attribute cannot be loaded.
    """
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown env {name!r}; valid choices: {available_envs()}") from None
    if isinstance(factory, str):
        module, attr = factory.split(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except AttributeError as exc:
            raise ImportError(f"{module} has no {attr!r}") from exc
        _REGISTRY[name] = factory  # resolved once
    return factory


def factory_params(factory: Callable[..., Any]) -> list[str] | None:
    """Keyword parameter names of a function or class (its ``__init__``); None if it takes ``**kwargs``.

    Classes are read through ``__init__``: TorchRL's env metaclass hides the signature behind ``*args``.
    """
    target = factory.__init__ if inspect.isclass(factory) else factory
    params = list(inspect.signature(target).parameters.values())
    if inspect.isclass(factory):
        params = params[1:]  # self
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    return [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def env_params(name: str) -> list[str] | None:
    """Keyword parameters of the env factory registered as ``name`` (None if it takes ``**kwargs``)."""
    return factory_params(env_factory(name))


def locate_env(target: str) -> Callable[..., Any]:
    """The env class or factory at import path ``target`` (``pkg.module.Class`` or ``pkg.module:Class``);
    ``ValueError`` in one line saying why it cannot be had."""
    path = str(target).replace(":", ".")
    names = path.split(".")
    why = "not a dotted path"
    for i in range(len(names) - 1, 0, -1):
        module_name = ".".join(names[:i])
        try:
            obj: Any = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            why = f"{type(exc).__name__}: {exc}"
            if exc.name is not None and not module_name.startswith(exc.name):
                break  # the module exists but imports something missing
            continue
        except Exception as exc:  # the module itself fails to import
            why = f"{type(exc).__name__}: {exc}"
            break
        try:
            for attr in names[i:]:
                obj = getattr(obj, attr)
        except AttributeError as exc:
            why = f"AttributeError: {exc}"
            break
        if not callable(obj):
            why = f"{path} is a {type(obj).__name__}, not an env class or factory"
            break
        return obj
    raise ValueError(f"_target_={target!r} cannot be imported ({why})")


def env_class(spec: Any) -> Callable[..., Any]:
    """The class (or factory) of an env config ``spec`` (a mapping): its ``_target_`` if it has one, else
    the factory registered as its ``name``."""
    target = spec.get("_target_")
    if target:
        return locate_env(str(target))
    return env_factory(str(spec.get("name")))


def make_env(name: str, **overrides: Any):
    """Build the environment registered as ``name`` with keyword overrides (e.g. ``batch_size=64``)."""
    return env_factory(name)(**overrides)
