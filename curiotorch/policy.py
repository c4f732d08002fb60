"""Policies (paper §2.2 "Activation"): choosing a(t) from the Q-values of the actions available now."""

from __future__ import annotations

import torch
from torch import Tensor

from curiotorch.activation import epsilon_greedy
from curiotorch.parts import check_number


class EpsilonGreedy:
    """ε-greedy among the available actions, ties broken at random (paper §2.2; docs/equations.md).

    ``epsilon`` in [0, 1] is the probability of a uniformly random available action. The random numbers
    come from the agent's counter-based streams: :meth:`draws` of them per step (docs/agent.md).
    """

    def __init__(self, epsilon: float = 0.1) -> None:
        self.epsilon = check_number("epsilon", epsilon, 0.0, 1.0)
        self._epsilon = torch.tensor(self.epsilon, dtype=torch.float64)  # 0-dim: no per-step conversion

    @staticmethod
    def draws(n_actions: int) -> int:
        """Uniforms needed per robot and step: one to decide exploration, one key per action."""
        return 1 + n_actions

    def __call__(self, q: Tensor, mask: Tensor, uniforms: Tensor, available: Tensor) -> Tensor:
        """The chosen action per robot (``[B]`` int64, −1 where none is available).

        ``mask`` is additive (0 available, −inf not), ``available`` the same as bool ``[B, M]``.
        """
        return epsilon_greedy(q, mask, uniforms, self._epsilon, available)
