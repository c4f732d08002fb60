"""The arm's native read-out: ``csrc/arm_readout.c`` built into a library of its own, for the arm only.

:class:`~curiotorch.envs.arm.readout.Readout` calls its ``arm_readout`` (the ctypes binding and the plan's
mirror :class:`~curiotorch.envs.arm.readout.CPlan` live with the read-out); the agent's kernel is a separate
library (:mod:`curiotorch.native`). Both are built by :mod:`curiotorch.cbuild` (cache folder, hashing,
``CURIOTORCH_NATIVE=0``); without a C compiler :func:`library` is None and the arm reads out in numpy, with
the same bits.
"""

from __future__ import annotations

import ctypes

from curiotorch import cbuild

__all__ = ["SOURCES", "library", "unavailable_reason"]

SOURCES = (cbuild.CSRC / "arm_readout.c",)
HEADERS = (cbuild.CSRC / "arm_readout.h",)  # included: part of the cache key

_KERNEL = cbuild.Kernel("curiotorch_arm_readout", SOURCES, HEADERS)


def _build() -> ctypes.CDLL:
    """Build (or load the cached build of) the read-out library; raises RuntimeError when it cannot."""
    return _KERNEL.build()


def library() -> ctypes.CDLL | None:
    """The compiled read-out (built on first call), or None when unavailable (:func:`unavailable_reason`)."""
    return _KERNEL.library(_build)


def unavailable_reason() -> str | None:
    """Why :func:`library` is None (None when it is available or was not asked for yet)."""
    return _KERNEL.unavailable_reason()
