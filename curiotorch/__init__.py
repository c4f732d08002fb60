"""curiotorch: curious, reconfigurable robots in PyTorch."""

from curiotorch.envs.registry import make_env

__version__ = "0.1.0"
__all__ = ["make_env"]
