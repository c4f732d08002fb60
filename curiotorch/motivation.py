"""Motivations (paper §2.2 "Curiosity", §5.1): the intrinsic reward R(t) computed from novelty.

Every motivation is an ``nn.Module`` called as ``motivation(novelty, error) -> reward``, all ``[B]``:
``novelty`` is N(t), the winner's efficacy before habituation (the novelty part, docs/agent.md), ``error``
the winner's quantisation error e(t) = ‖E(t) − w_c‖² before the SOM learns. A motivation with ``senses =
True`` (pain, §5.1) is called ``motivation(novelty, error, sensation, present, labels)``: the normalised
sensation ``[B, n]`` and its presence in the agent's label order, and those labels. State, if any, lives in
buffers (saved with the agent's state dict). Equations: docs/equations.md and docs/agent.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor, nn

from curiotorch.curiosity import WundtCurve
from curiotorch.parts import check_choice, check_number


@runtime_checkable
class Motivation(Protocol):
    """The motivation part's interface (docs/agent.md), as :class:`~curiotorch.learning.QNetwork` is the
    network's: ``motivation(novelty, error) -> reward``, all ``[B]`` (a class with ``senses = True`` is
    also given ``sensation``, ``present`` and ``labels`` as keywords, above); its state in its
    ``state_dict``."""

    def __call__(self, novelty: Tensor, error: Tensor | None = None, **sensed: Any) -> Tensor: ...

    def state_dict(self) -> Mapping[str, Any]: ...

    def load_state_dict(self, state_dict: Mapping[str, Any]) -> Any: ...


class WundtMotivation(nn.Module):
    """The paper's reward: the Wundt curve of novelty (Saunders 2001; paper §2.2).

    R = F⁺max·sig(ρ⁺(sN − F⁺min)) − F⁻max·sig(ρ⁻(sN − F⁻min)), with s = ``novelty_scale``. The curve's
    folded tensors are :attr:`curve` (``slope``, ``offset``, ``height``: read by the native kernel).
    """

    def __init__(
        self,
        f_plus_max: float = 1.0,
        f_minus_max: float = 1.0,
        rho_plus: float = 10.0,
        rho_minus: float = 10.0,
        f_plus_min: float = 0.5,
        f_minus_min: float = 1.5,
        novelty_scale: float = 2.0,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        values = dict(
            f_plus_max=f_plus_max,
            f_minus_max=f_minus_max,
            rho_plus=rho_plus,
            rho_minus=rho_minus,
            f_plus_min=f_plus_min,
            f_minus_min=f_minus_min,
        )
        params = {k: check_number(k, v) for k, v in values.items()}
        params["novelty_scale"] = check_number("novelty_scale", novelty_scale, 0.0, lo_open=True)
        self.params = params
        self.curve = WundtCurve(**params, dtype=dtype)

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        return self.curve(novelty)


class NoveltyMotivation(nn.Module):
    """Raw novelty as reward: R(t) = ``scale`` · N(t)."""

    def __init__(self, scale: float = 1.0, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        self.scale = check_number("scale", scale)

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        return novelty * self.scale


class NoMotivation(nn.Module):
    """No intrinsic reward: R(t) = 0 (the agent is driven by its ε-exploration alone)."""

    def __init__(self, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        return torch.zeros_like(novelty)


class ProgressMotivation(nn.Module):
    """Learning progress (in the spirit of intelligent adaptive curiosity): reward the decrease of the
    novelty detector's recent quantisation error.

    With e(t) = ‖E(t) − w_c‖² the winner's quantisation error, two exponential averages::

        ē_fast(t) = ē_fast(t−1) + λ_fast (e(t) − ē_fast(t−1))
        ē_slow(t) = ē_slow(t−1) + λ_slow (e(t) − ē_slow(t−1))      (λ_slow < λ_fast)
        R(t) = scale · (ē_slow(t) − ē_fast(t))

    so R > 0 while the recent error is below the longer-run one (the SOM is getting better at the events
    it sees) and R < 0 when it rises (something new it cannot yet represent). Both averages start at a
    robot's first error, so its first reward is 0.
    """

    def __init__(
        self,
        fast: float = 0.2,
        slow: float = 0.02,
        scale: float = 10.0,
        batch_size: int = 1,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.fast = check_number("fast", fast, 0.0, 1.0, lo_open=True)
        self.slow = check_number("slow", slow, 0.0, 1.0, lo_open=True)
        if self.slow >= self.fast:
            raise ValueError(f"slow={slow!r}: expected a rate below fast={fast!r} (a longer average)")
        self.scale = check_number("scale", scale)
        self.register_buffer("error_fast", torch.zeros(batch_size, dtype=dtype))
        self.register_buffer("error_slow", torch.zeros(batch_size, dtype=dtype))
        self.register_buffer("started", torch.zeros(batch_size, dtype=torch.bool))

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        if error is None:
            raise ValueError("the progress motivation needs the novelty part's quantisation error")
        first = ~self.started
        fast = torch.where(first, error, self.error_fast + self.fast * (error - self.error_fast))
        slow = torch.where(first, error, self.error_slow + self.slow * (error - self.error_slow))
        self.error_fast.copy_(fast)
        self.error_slow.copy_(slow)
        self.started.fill_(True)
        return self.scale * (slow - fast)


#: Shapes f of the pain motivation (docs/agent.md "Pain"): x is the strain normalised to [0, 1].
PAIN_SHAPES = ("linear", "square", "hinge")


class PainMotivation(nn.Module):
    """Pain when a part is pushed past its structural limit (paper §5.1): R(t) = −w · f(x(t)).

    x(t) is the largest normalised strain over the present labels whose name starts with one of ``labels``
    (default ``strain``: the ``strainN`` labels, the torque motor N pushes into a stop as a share of its
    stall torque, docs/arm.md), 0 when none is present. f is ``shape``: ``linear`` f(x) = x (the default:
    pain in proportion to the torque in the stop), ``square`` f(x) = x² (small strains hardly hurt) or
    ``hinge`` f(x) = max(0, x − θ) / (1 − θ) with θ = ``threshold`` (strains up to θ do not hurt).
    ``weight`` w = 1 (the default) makes a motor stalled with its full torque in a stop cost as much as the
    most rewarding novelty of the paper's Wundt curve earns (its peak is about 1), so no curiosity can pay
    for the pain. Batched: one max and one elementwise f over ``[B, labels]``. It reads the sensation, so
    the agent calls it with ``(novelty, error, sensation, present, labels)`` (:attr:`senses`).
    """

    senses = True

    def __init__(
        self,
        weight: float = 1.0,
        shape: str = "linear",
        threshold: float = 0.1,
        labels: list[str] | tuple[str, ...] = ("strain",),
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.weight = check_number("weight", weight, 0.0)
        self.shape = check_choice("shape", shape, PAIN_SHAPES)
        self.threshold = check_number("threshold", threshold, 0.0, 1.0, hi_open=True)
        if isinstance(labels, str) or not labels or not all(isinstance(p, str) and p for p in labels):
            raise ValueError(f"labels={labels!r}: expected a list of label name prefixes, e.g. [strain]")
        self.prefixes = tuple(labels)
        self._cols: tuple[int, Tensor] = (-1, torch.zeros(0, dtype=torch.long))

    def strain(self, sensation: Tensor, present: Tensor, labels: Sequence[str]) -> Tensor:
        """x(t) ``[B]``: the largest present strain, 0 without one (``sensation`` in ``labels``' order)."""
        n = len(labels)
        if self._cols[0] != n:  # the vocabulary only grows: recompute the columns when it did
            cols = [i for i, name in enumerate(labels) if str(name).startswith(self.prefixes)]
            self._cols = (n, torch.tensor(cols, dtype=torch.long))
        cols = self._cols[1]
        if cols.numel() == 0:
            return sensation.new_zeros(sensation.shape[0])
        x = torch.where(present[:, cols], sensation[:, cols], sensation.new_zeros(()))
        return x.amax(1)

    def forward(
        self,
        novelty: Tensor,
        error: Tensor | None = None,
        sensation: Tensor | None = None,
        present: Tensor | None = None,
        labels: Sequence[str] | None = None,
    ) -> Tensor:
        if sensation is None or present is None or labels is None:
            raise ValueError("the pain motivation needs the sensation (the agent passes it: senses = True)")
        x = self.strain(sensation, present, labels).to(novelty.dtype)
        if self.shape == "square":
            f = x * x
        elif self.shape == "hinge":
            f = (x - self.threshold).clamp_min(0.0) / (1.0 - self.threshold)
        else:
            f = x
        return -self.weight * f


class SumMotivation(nn.Module):
    """The sum of motivations: R(t) = Σₖ Rₖ(t), each term a motivation part with its own keys.

    ``terms`` maps a term's name to its spec (as ``motivation=`` takes: ``name`` or ``_target_`` and the
    part's parameters), e.g. ``{curiosity: {name: wundt}, pain: {name: pain, weight: 0.5}}``: curiosity −
    pain (configs/motivation/curiosity_pain.yaml, and the default when ``terms`` is not given);
    ``motivation.terms.pain.weight=0.25`` overrides one key. Every term is built with the agent's sizes and
    checked like a part of its own; its state lives in :attr:`terms` (saved with the agent). Batched as its
    terms are.
    """

    def __init__(
        self,
        terms: Mapping[str, Mapping[str, Any]] | None = None,
        batch_size: int = 1,
        dtype: torch.dtype = torch.float32,
        seeds: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        from curiotorch import parts

        if terms is None:  # the default: curiosity - pain (configs/motivation/curiosity_pain.yaml)
            terms = {"curiosity": {"name": "wundt"}, "pain": {"name": "pain"}}
        if not isinstance(terms, Mapping) or not terms:
            raise ValueError(
                f"terms={terms!r}: expected a mapping of term name -> motivation spec, e.g. "
                "{curiosity: {name: wundt}, pain: {name: pain}}"
            )
        built = {}
        for key, spec in terms.items():
            if not isinstance(spec, Mapping):
                raise ValueError(f"terms.{key}={spec!r}: expected a motivation spec (name or _target_, keys)")
            try:
                resolved = parts.resolve("motivation", spec)
            except ValueError as e:
                raise ValueError(f"terms.{key}: {e}") from None
            if resolved["_target_"] == f"{SumMotivation.__module__}.{SumMotivation.__qualname__}":
                raise ValueError(f"terms.{key}: a sum inside a sum; list its terms here instead")
            sizes = {"batch_size": batch_size, "dtype": dtype}
            if seeds is not None:
                sizes["seeds"] = list(seeds)
            built[str(key)] = parts.build("motivation", resolved, **sizes)
        self.terms = nn.ModuleDict(built)
        self.senses = any(getattr(t, "senses", False) for t in self.terms.values())

    def forward(
        self,
        novelty: Tensor,
        error: Tensor | None = None,
        sensation: Tensor | None = None,
        present: Tensor | None = None,
        labels: Sequence[str] | None = None,
    ) -> Tensor:
        total = None
        for term in self.terms.values():
            if getattr(term, "senses", False):
                r = term(novelty, error, sensation, present, labels)
            else:
                r = term(novelty, error)
            total = r if total is None else total + r
        return total
