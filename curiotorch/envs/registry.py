"""Environment registry: ``make_env(name, **overrides)`` (Gymnasium-style entry point).

Factories are registered by dotted path so that importing curiotorch does not import MuJoCo or pyserial.
"""

from __future__ import annotations

import importlib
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


def make_env(name: str, **overrides: Any):
    """Build the environment registered as ``name`` with keyword overrides (e.g. ``batch_size=64``)."""
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown env {name!r}; valid choices: {available_envs()}") from None
    if isinstance(factory, str):
        module, attr = factory.split(":")
        factory = getattr(importlib.import_module(module), attr)
    return factory(**overrides)
