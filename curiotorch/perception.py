"""Perception (paper §2.2 "Perception"): the event E(t) = S(t) − S(t−1) over labels present in both.

Batched over B robots; the label dimension grows with the vocabulary (new labels start absent).
``kind="absolute"`` (not the paper's) uses |S(t) − S(t−1)|: an event that says how much each label changed,
not in which direction (docs/fidelity.md).
"""

from __future__ import annotations

import torch
from torch import Tensor

EVENT_KINDS = ("difference", "absolute")  # E = S(t) − S(t−1) (paper §2.2) | |S(t) − S(t−1)|


def event(previous: Tensor, previous_present: Tensor, current: Tensor, current_present: Tensor) -> Tensor:
    """E(t) = S(t) − S(t−1) for labels present at both t−1 and t; 0 elsewhere (paper §2.2).

    All arguments are ``[B, L]``; values are normalised sensations, masks are bool.
    """
    return (current - previous) * (previous_present & current_present)


class Perception:
    """Keeps S(t−1) in memory and turns each new sensation into an event.

    On a robot's first step nothing is remembered, so its event is empty (all zeros): every label has just
    appeared, and labels that appeared or vanished contribute nothing. (A plain class, not an
    ``nn.Module``: it has no parameters, and rebinding its memory every step must stay cheap.)
    """

    def __init__(self, batch_size: int, dtype: torch.dtype = torch.float32, kind: str = "difference") -> None:
        if kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {kind!r}; valid choices: {list(EVENT_KINDS)}")
        self.kind = kind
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

    def __call__(self, values: Tensor, present: Tensor) -> Tensor:
        """Return E(t) for S(t) = ``values`` (masked by ``present``) and remember S(t).

        The tensors are kept, not copied (the old S(t−1) is rebound, never written, so a caller may hold
        it): pass tensors that nobody writes to afterwards.
        """
        e = event(self.previous, self.previous_present, values, present)
        if self.kind == "absolute":
            e = e.abs()
        self.previous, self.previous_present = values, present
        return e

    def state_dict(self) -> dict[str, Tensor]:
        """S(t−1) and its mask (the tensors themselves: the caller copies if it keeps them)."""
        return {"previous": self.previous, "previous_present": self.previous_present}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        self.previous = state["previous"].clone()
        self.previous_present = state["previous_present"].clone()
