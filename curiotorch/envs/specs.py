"""TorchRL spec pieces shared by the environments."""

from __future__ import annotations

import torch
from torchrl.data import Categorical

NO_ACTION = -1  # the action of a robot that has none available (no motor attached); the agent's convention


class LiveMaskCategorical(Categorical):
    """A masked ``Categorical`` whose clones share its mask tensor, with "no action" for empty masks.

    The env updates the mask *in place* on every reconfiguration, so policies holding a clone of the action
    spec (TorchRL's ``RandomPolicy`` clones it, e.g. inside ``Collector``) sample only the actions available
    now, without being rebuilt. A robot whose mask row is all False (no motor attached) has exactly one
    valid action, :data:`NO_ACTION` (−1): ``rand`` returns it and ``is_in`` accepts it (TorchRL's
    ``Categorical`` would fail to sample there).
    """

    def clone(self) -> LiveMaskCategorical:
        return self.__class__(
            n=self.space.n, shape=self.shape, device=self.device, dtype=self.dtype, mask=self.mask
        )

    def rand(self, shape: torch.Size | None = None) -> torch.Tensor:
        mask = self.mask
        if mask is None or bool(mask.any(-1).all()):
            return super().rand(shape)
        empty = ~mask.any(-1)
        mask = mask | empty[..., None]  # sample anything there, then replace it by NO_ACTION
        full = Categorical(n=self.space.n, shape=self.shape, device=self.device, dtype=self.dtype, mask=mask)
        out = full.rand(shape)
        return out.masked_fill(empty.expand(out.shape), NO_ACTION)

    def is_in(self, val: torch.Tensor) -> bool:
        mask = self.mask
        if mask is None or bool(mask.any(-1).all()):
            return super().is_in(val)
        if val.dtype != self.dtype:
            return False
        shape = torch.Size([*torch.broadcast_shapes(mask.shape[:-1], val.shape), mask.shape[-1]])
        m = mask.expand(shape)
        idx = val.expand(shape[:-1]).to(torch.long)
        inside = (idx >= 0) & (idx < m.shape[-1])
        picked = m.gather(-1, idx.clamp(0, m.shape[-1] - 1).unsqueeze(-1)).squeeze(-1) & inside
        empty = ~m.any(-1)
        return bool(torch.where(empty, idx == NO_ACTION, picked).all())
