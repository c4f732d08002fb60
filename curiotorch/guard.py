"""What a sensation value may be when it enters the agent (paper §2.1; docs/interfaces.md).

The agent works on normalised sensations: every value is mapped to [0, 1] by its label's declared range
before it reaches the agent (the envs do it; :class:`~curiotorch.sensation.Normaliser` for strings). A value
that is not in [0, 1] can only come from a faulty sensor, a device outside its declared range or a bug, and
left alone it drives the SOM's and the perceptron's weights to inf/NaN within a few steps. One policy,
applied by :class:`SensationGuard` before either backend sees the values (so both behave the same):

* a **finite value outside [0, 1]** is clamped to [0, 1] (``1e6`` -> 1, ``-3e38`` -> 0): counted ``clamped``;
* a **non-finite value** (NaN, ±inf) makes its label absent for that step (``present`` False, value 0):
  counted ``dropped``; the label comes back the next step it is finite again;
* in a slot that is not present, a value outside [0, 1] is replaced silently (0 if non-finite, else
  clamped): the agent ignores absent slots, but NaN * 0 is NaN.

Counts are kept per label (:attr:`SensationGuard.counts`, reported as TensorBoard ``health/clamped/<label>``
and ``health/dropped/<label>``) and the first occurrence per label and kind is warned once
(``warnings.warn``, category :class:`SensationWarning`).

The check costs one pass over the values (a C loop when the native library is built) and changes nothing when
every value is in [0, 1]: the zero-argument run's numbers are untouched.
"""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

__all__ = ["GrowthLimitError", "SensationGuard", "SensationWarning"]


class SensationWarning(RuntimeWarning):
    """A sensation value outside [0, 1] or non-finite reached the agent (warned once per label and kind)."""


class GrowthLimitError(ValueError):
    """A step would give the agent more labels or actions than its ``max_labels`` / ``max_actions``."""


def check_growth(kind: str, have: int, new: int, limit: int) -> None:
    """Raise :class:`GrowthLimitError` when ``have + new`` names exceed ``limit`` (nothing was added yet)."""
    if have + new > limit:
        key = "max_labels" if kind == "label" else "max_actions"
        raise GrowthLimitError(
            f"{kind}s: this step would make {have + new} (the agent has {have}, {new} new), above "
            f"{key}={limit}; raise agent.{key} if the robot really has that many"
        )


class SensationGuard:
    """Applies the module's policy to ``values``/``present`` ``[B, C]`` before an agent step.

    ``lib`` is the native library (its ``first_outside_unit`` does the fast check) or None (numpy does it).
    """

    def __init__(self, lib: Any = None) -> None:
        self.lib = lib
        self.counts: dict[str, Counter] = {"clamped": Counter(), "dropped": Counter()}
        self._warned: set[tuple[str, str]] = set()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["lib"] = None  # a ctypes library does not pickle; the agent sets it again
        return state

    def in_unit(self, values: Tensor) -> bool:
        """True when every value lies in [0, 1] (NaN does not)."""
        lib = self.lib
        if lib is not None and values.dtype is torch.float32 and values.is_cpu and values.is_contiguous():
            return not lib.first_outside_unit(values.data_ptr(), values.numel())
        if values.is_cpu and values.dtype in (torch.float32, torch.float64, torch.float16):
            a = values.numpy()
            return a.size == 0 or bool(a.min() >= 0 and a.max() <= 1)  # NaN propagates: False
        return bool(((values >= 0) & (values <= 1)).all())

    def __call__(
        self, values: Tensor, present: Tensor, labels: Sequence[str | None]
    ) -> tuple[Tensor, Tensor]:
        """``(values, present)`` as the agent may take them: the same tensors when nothing is wrong."""
        if self.in_unit(values):
            return values, present
        return self.repair(values, present, labels)

    def repair(self, values: Tensor, present: Tensor, labels: Sequence[str | None]) -> tuple[Tensor, Tensor]:
        """The policy's slow path: new tensors, counts and warnings (shapes are checked by the agent)."""
        if values.ndim != 2 or present.shape != values.shape or len(labels) != values.shape[1]:
            return values, present  # the agent's shape check names the problem
        pres = present.to(torch.bool)
        finite = torch.isfinite(values)
        outside = finite & ((values < 0) | (values > 1))
        clamped = (outside & pres).sum(0).tolist()
        dropped = (~finite & pres).sum(0).tolist()
        for kind, per_slot in (("clamped", clamped), ("dropped", dropped)):
            for slot, n in enumerate(per_slot):
                if n:
                    self._count(kind, labels[slot], n, values, slot)
        fixed = torch.where(finite, values.clamp(0, 1), torch.zeros((), dtype=values.dtype))
        return fixed, pres & finite if present.dtype == torch.bool else (pres & finite).to(present.dtype)

    def _count(self, kind: str, label: str | None, n: int, values: Tensor, slot: int) -> None:
        name = str(label)
        self.counts[kind][name] += n
        if (kind, name) not in self._warned:
            self._warned.add((kind, name))
            col = values[:, slot]
            bad = col[~torch.isfinite(col)] if kind == "dropped" else col[(col < 0) | (col > 1)]
            what = (
                "clamped to [0, 1]" if kind == "clamped" else "made absent for that step (non-finite)"
            )
            warnings.warn(
                f"sensation {name!r} = {float(bad[0])!r} is outside [0, 1] and was {what}; further cases "
                "are counted, not warned (TensorBoard health/...)",
                SensationWarning,
                stacklevel=4,
            )

    def totals(self) -> dict[str, int]:
        """``{"health/clamped/<label>": n, "health/dropped/<label>": n}`` for every label with a case."""
        return {f"health/{k}/{lab}": n for k, c in self.counts.items() for lab, n in sorted(c.items())}

    def state_dict(self) -> dict[str, Any]:
        return {k: dict(c) for k, c in self.counts.items()}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.counts = {k: Counter({str(a): int(n) for a, n in sd.get(k, {}).items()}) for k in self.counts}


def finite_state(agent: Any) -> list[str]:
    """Names of the agent's state tensors holding a non-finite value (NaN kept as 'undefined' excluded).

    Checks the learned state of every part (perception's last sensation, the novelty part's weights and
    efficacies, the network's parameters, the motivation's state); an empty list means every parameter and
    buffer is finite.
    """
    sd = agent.state_dict()
    bad = []
    for group in ("perception", "novelty", "network", "motivation"):
        for key, v in (sd.get(group) or {}).items():
            if isinstance(v, Tensor) and v.is_floating_point():
                vals = v if key != "last" else v[~torch.isnan(v)]  # 'last' holds NaN for "no previous"
                if not bool(torch.isfinite(vals).all()):
                    bad.append(f"{group}.{key}")
    return bad
