"""Environments: the device layer (paper §2.1). See docs/interfaces.md for the contract."""

from curiotorch.envs.registry import available_envs, make_env, register

__all__ = ["available_envs", "make_env", "register"]
