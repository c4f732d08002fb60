"""The random network: Q ≡ 0, so the policy's random tie-break chooses uniformly among the available
actions (with the ε-greedy policy, at any ε); it learns nothing (docs/agent.md)."""

from __future__ import annotations

import torch
from torch import Tensor

from curiotorch.learning import QNetwork


class RandomQ(QNetwork):
    """Q(S, a) = 0 for every action; the TD error reported is X = R (T = R + γ·0, Q = 0)."""

    def __init__(self, batch_size: int, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        self.batch_size, self.dtype = int(batch_size), dtype
        self._sizes = (0, 0)

    @property
    def n_inputs(self) -> int:  # type: ignore[override]
        return self._sizes[0]

    @property
    def n_actions(self) -> int:  # type: ignore[override]
        return self._sizes[1]

    def grow(self, n_inputs: int, n_actions: int) -> None:
        if n_inputs < self._sizes[0] or n_actions < self._sizes[1]:
            raise ValueError(f"cannot shrink the network from {self._sizes} to ({n_inputs}, {n_actions})")
        self._sizes = (n_inputs, n_actions)

    def q_values(self, sensation: Tensor) -> Tensor:
        return sensation.new_zeros(sensation.shape[0], self.n_actions)

    def learn(self, previous, action, reward, sensation, available, active) -> tuple[Tensor, Tensor]:
        return self.q_values(sensation), torch.where(active, reward, float("nan"))
