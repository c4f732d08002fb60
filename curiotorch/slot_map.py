"""The map from an env's fixed-width slots (docs/interfaces.md) onto an agent's growing vocabulary."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from curiotorch.sensation import LabelVocabulary


class SlotMap:
    """Maps an env's fixed slots (names) onto a growing vocabulary's order."""

    def __init__(self) -> None:
        self.names: tuple | None = None  # None: not built yet (an env may have no slots at all)
        self.unknown: list[int] = []  # slot indices whose name is not in the vocabulary yet
        self.gather: Tensor | None = None  # vocab order -> slot index (C = a zero pad column)
        self.identity = False  # vocab index i lives in slot i for all i < len(vocab)
        self.padded = False
        # the presence mask's bytes when it last showed no unknown slot (the same mask: nothing to look at)
        self.quiet: bytes | None = None

    def rebuild(self, names: Sequence[str | None], vocab: LabelVocabulary) -> None:
        self.names = tuple(names)
        self.quiet = None
        pos = {n: i for i, n in enumerate(self.names) if n is not None}
        self.unknown = [i for i, n in enumerate(self.names) if n is not None and n not in vocab]
        order = [pos.get(n, len(self.names)) for n in vocab]
        self.padded = any(i == len(self.names) for i in order)
        self.identity = not self.padded and order == list(range(len(order)))
        self.gather = torch.tensor(order, dtype=torch.long)

    def to_vocab(self, x: Tensor, fill: float | bool = 0) -> Tensor:
        """``[B, C] -> [B, len(vocab)]``."""
        if self.identity:
            n = self.gather.numel()
            return x if n == x.shape[1] else x[:, :n]
        if self.padded:
            x = torch.cat([x, x.new_full((x.shape[0], 1), fill)], 1)
        return x.index_select(1, self.gather)
