"""Environment registry: ``make_env(name, **overrides)`` (Gymnasium-style entry point).

Factories are registered by dotted path so that importing curiotorch does not import MuJoCo or pyserial.
:func:`env_factory` is the one place a name becomes a factory (``make_env``, the config checks and the
training script all ask it); :func:`env_params` lists the keywords a factory takes.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from typing import Any

_REGISTRY: dict[str, str | Callable[..., Any]] = {
    "arm": "curiotorch.envs.arm:ArmEnv",
    "nxt": "curiotorch.envs.nxt.env:make_nxt_env",
    "nxt_twin": "curiotorch.envs.nxt.twin:make_twin_env",
}


def register(name: str, factory: str | Callable[..., Any]) -> None:
    """Register an environment factory (a callable or ``"module:attr"``) under ``name``."""
    _REGISTRY[name] = factory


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


def make_env(name: str, **overrides: Any):
    """Build the environment registered as ``name`` with keyword overrides (e.g. ``batch_size=64``)."""
    return env_factory(name)(**overrides)
