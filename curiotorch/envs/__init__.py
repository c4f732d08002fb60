"""Environments: the device layer (paper §2.1). See docs/interfaces.md for the contract.

:class:`ReconfigurableEnv` (``curiotorch/envs/base.py``) holds the contract; it is imported on first use,
so that importing curiotorch does not import TorchRL's env machinery.
"""

from typing import Any

from curiotorch.envs.registry import available_envs, make_env, register

__all__ = ["ReconfigurableEnv", "available_envs", "make_env", "register"]


def __getattr__(name: str) -> Any:
    if name == "ReconfigurableEnv":
        from curiotorch.envs.base import ReconfigurableEnv

        return ReconfigurableEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
