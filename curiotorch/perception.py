"""Perception (paper §2.2 "Perception"), a part of the agent: how a new sensation becomes event(s).

The paper's event is E(t) = S(t) − S(t−1) over the labels present in both (:class:`Perception`, config
``perception=difference``, the default). §5.1 asks whether "limiting the number of event elements in a
single event" helps the agent "focus on learning to control individual stimuli"; the other options answer
it (docs/agent.md, docs/experiments.md "Events"):

* ``absolute`` (:class:`AbsoluteEvent`): |S(t) − S(t−1)|, how much each label changed, not in which direction;
* ``largest`` (:class:`LargestEvent`): only the element that changed most, the others zero;
* ``topk`` (:class:`TopKEvent`): the ``k`` elements that changed most;
* ``per_label`` (:class:`PerLabelEvent`): each changed label its own event, presented to the novelty
  detector one after another; the step's reward combines the events' rewards (``combine``).

Every option keeps S(t−1) and hands the network the sensation S(t) itself, as the paper's learner sees it:
only what the novelty detector (the HSOM) is shown differs. Batched over B robots; the label dimension grows
with the vocabulary (new labels start absent). Ties between equal changes go to the lower label index.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch import Tensor

from curiotorch.parts import check_choice, check_number

EVENT_KINDS = ("difference", "absolute", "largest", "topk", "per_label")  # the registered options' names


def event(previous: Tensor, previous_present: Tensor, current: Tensor, current_present: Tensor) -> Tensor:
    """E(t) = S(t) − S(t−1) for labels present at both t−1 and t; 0 elsewhere (paper §2.2).

    All arguments are ``[B, L]``; values are normalised sensations, masks are bool.
    """
    return (current - previous) * (previous_present & current_present)


class Perception:
    """The paper's perception: keeps S(t−1) in memory and turns each new sensation into E = S(t) − S(t−1).

    On a robot's first step nothing is remembered, so its event is empty (all zeros): every label has just
    appeared, and labels that appeared or vanished contribute nothing. (A plain class, not an
    ``nn.Module``: it has no parameters, and rebinding its memory every step must stay cheap.) Subclasses
    change :meth:`shape` (one event from E) or :meth:`curiosity` (how events become novelty and reward).
    The native kernel computes this class only (curiotorch/native.py).
    """

    kind = "difference"

    def __init__(self, batch_size: int, dtype: torch.dtype = torch.float32) -> None:
        self.previous = torch.zeros(batch_size, 0, dtype=dtype)
        self.previous_present = torch.zeros(batch_size, 0, dtype=torch.bool)

    @property
    def n_labels(self) -> int:
        return self.previous.shape[1]

    def grow(self, n_labels: int) -> None:
        """Extend to ``n_labels`` inputs; new labels count as absent at t−1."""
        extra = n_labels - self.n_labels
        if extra < 0:
            raise ValueError(f"cannot shrink perception from {self.n_labels} to {n_labels} labels")
        if extra:
            b = self.previous.shape[0]
            self.previous = torch.cat([self.previous, self.previous.new_zeros(b, extra)], 1)
            self.previous_present = torch.cat(
                [self.previous_present, self.previous_present.new_zeros(b, extra)], 1
            )

    def shape(self, e: Tensor) -> Tensor:
        """The event the novelty detector sees, from E = S(t) − S(t−1) (the paper's: E itself)."""
        return e

    def __call__(self, values: Tensor, present: Tensor) -> Tensor:
        """Return the event for S(t) = ``values`` (masked by ``present``) and remember S(t).

        The tensors are kept, not copied (the old S(t−1) is rebound, never written, so a caller may hold
        it): pass tensors that nobody writes to afterwards.
        """
        e = self.shape(event(self.previous, self.previous_present, values, present))
        self.previous, self.previous_present = values, present
        return e

    def curiosity(
        self, novelty: Callable, motivation: Callable, e: Tensor, **sensed: Any
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(novelty ``[B]``, winner ``[B]``, reward ``[B]``) of the step's event ``e`` (paper §2.2
        "Curiosity"): the novelty detector sees ``e`` once, the motivation turns its novelty into reward.
        ``sensed``: keywords for a motivation that reads the sensation too (``senses = True``: pain)."""
        n, winner = novelty(e)
        return n, winner, motivation(n, novelty.error, **sensed)

    def state_dict(self) -> dict[str, Tensor]:
        """S(t−1) and its mask (the tensors themselves: the caller copies if it keeps them)."""
        return {"previous": self.previous, "previous_present": self.previous_present}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        self.previous = state["previous"].clone()
        self.previous_present = state["previous_present"].clone()


class AbsoluteEvent(Perception):
    """E = |S(t) − S(t−1)|: how much each label changed, not in which direction (not the paper's)."""

    kind = "absolute"

    def shape(self, e: Tensor) -> Tensor:
        return e.abs()


class TopKEvent(Perception):
    """Only the ``k`` elements of E = S(t) − S(t−1) with the largest |change| (signed), the others zero.

    Fewer than ``k`` labels changed: all of them. Ties go to the lower label index (a stable sort).
    """

    kind = "topk"

    def __init__(self, batch_size: int, k: int = 2, dtype: torch.dtype = torch.float32) -> None:
        super().__init__(batch_size, dtype)
        self.k = check_number("k", k, 1, integer=True)

    def shape(self, e: Tensor) -> Tensor:
        if e.shape[1] <= self.k:
            return e
        order = torch.sort(e.abs(), dim=1, descending=True, stable=True).indices[:, : self.k]
        keep = torch.zeros_like(e, dtype=torch.bool).scatter_(1, order, True)
        return torch.where(keep, e, e.new_zeros(()))


class LargestEvent(TopKEvent):
    """Only the element of E = S(t) − S(t−1) that changed most (signed), the others zero (``topk``, k = 1)."""

    kind = "largest"

    def __init__(self, batch_size: int, dtype: torch.dtype = torch.float32) -> None:
        super().__init__(batch_size, 1, dtype)


COMBINE = ("mean", "max", "sum")


class PerLabelEvent(Perception):
    """Each changed label its own event: E_j = (S_j(t) − S_j(t−1)) on label j alone, zero elsewhere.

    The novelty detector sees a robot's events one after another in label order and learns (habituates,
    moves its weights) from each, so one step can habituate several neurons. The step's reward is the
    ``combine`` of the events' rewards: ``mean`` (default; the step is worth what its average stimulus is
    worth), ``max`` (the most interesting stimulus) or ``sum``; the reported novelty is the mean of the
    events' novelties and the winner is the winner of the largest change. A step in which no label changed
    shows the detector the empty event once, as the paper's perception does. Robots of a batch that have no
    event on label j keep their detector's and motivation's state while the others see E_j (their state
    tensors are restored), so robot b of a batch is the single robot b.
    """

    kind = "per_label"

    def __init__(self, batch_size: int, combine: str = "mean", dtype: torch.dtype = torch.float32) -> None:
        super().__init__(batch_size, dtype)
        self.combine = check_choice("combine", combine, COMBINE)

    def curiosity(
        self, novelty: Callable, motivation: Callable, e: Tensor, **sensed: Any
    ) -> tuple[Tensor, Tensor, Tensor]:
        b = e.shape[0]
        changed = e != 0  # [B, L]
        none = ~changed.any(1)
        n_sum, r_sum = e.new_zeros(b), e.new_zeros(b)
        r_max = e.new_full((b,), float("-inf"))
        count = e.new_zeros(b)
        winner = torch.zeros(b, dtype=torch.long)
        largest = e.abs().argmax(1) if e.shape[1] else torch.zeros(b, dtype=torch.long)
        presentations = [(none, e.new_zeros(e.shape), None)] if bool(none.any()) else []
        for j in torch.nonzero(changed.any(0)).flatten().tolist():
            only = torch.zeros_like(e)
            only[:, j] = e[:, j]
            presentations.append((changed[:, j], only, j))
        for mask, ej, j in presentations:
            n, w, r = _masked(mask, novelty, motivation, ej, **sensed)
            n_sum = torch.where(mask, n_sum + n, n_sum)
            r_sum = torch.where(mask, r_sum + r, r_sum)
            r_max = torch.where(mask, torch.maximum(r_max, r), r_max)
            count = count + mask.to(e.dtype)
            pick = mask & (none if j is None else largest == j)
            winner = torch.where(pick, w, winner)
        reward = {"mean": r_sum / count, "max": r_max, "sum": r_sum}[self.combine]
        return n_sum / count, winner, reward


def _state_tensors(part: Any, b: int) -> list[Tensor]:
    """A part's state tensors with the batch as first dimension (its state dict's and its ``error``)."""
    sd = part.state_dict() if hasattr(part, "state_dict") else {}
    out = [v for v in sd.values() if isinstance(v, Tensor) and v.dim() and v.shape[0] == b]
    err = getattr(part, "error", None)
    if isinstance(err, Tensor) and err.dim() and err.shape[0] == b:
        out.append(err)
    return out


def _masked(
    mask: Tensor, novelty: Callable, motivation: Callable, e: Tensor, **sensed: Any
) -> tuple[Tensor, Tensor, Tensor]:
    """Present ``e`` to the novelty detector and the motivation for the robots of ``mask`` only: the other
    robots' state tensors are put back as they were (outputs for them are computed and ignored)."""
    b = e.shape[0]
    if bool(mask.all()):
        n, w = novelty(e)
        return n, w, motivation(n, novelty.error, **sensed)
    parts = (novelty, motivation)
    before = [[t.clone() for t in _state_tensors(p, b)] for p in parts]
    n, w = novelty(e)
    r = motivation(n, novelty.error, **sensed)
    for p, old in zip(parts, before, strict=True):
        for t, o in zip(_state_tensors(p, b), old, strict=True):
            keep = mask.view(b, *([1] * (t.dim() - 1)))
            t.copy_(torch.where(keep, t, o))
    return n, w, r
