"""Policies (paper §2.2 "Activation"): choosing a(t) from the Q-values of the actions available now.

:class:`Policy` is the part's interface; :class:`EpsilonGreedy` (the paper's) and :func:`epsilon_greedy`, its
batched function, are the one implementation of ε-greedy. Random numbers come from the agent's
:class:`~curiotorch.rng.CounterRNG` streams (docs/equations.md#epsilon-greedy): the draw ``j`` of step ``t``
of robot ``b`` is a pure function of (seed_b, t, j), so a batch of robots behaves exactly like the same robots
run one by one.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch
from torch import Tensor

from curiotorch.parts import check_number

_MINUS_ONE = torch.tensor(-1.0, dtype=torch.float64)
_ZERO = torch.tensor(0.0, dtype=torch.float64)


@runtime_checkable
class Policy(Protocol):
    """The policy part's interface (docs/agent.md), as :class:`~curiotorch.learning.QNetwork` is the
    network's: built as ``cls(**params)`` (``batch_size``, ``dtype``, ``seeds`` too if it takes them)."""

    def draws(self, n_actions: int) -> int:
        """Uniform numbers in [0, 1) it needs per robot and step when ``n_actions`` actions are known."""
        ...

    def __call__(self, q: Tensor, additive_mask: Tensor, uniforms: Tensor, available: Tensor) -> Tensor:
        """The chosen action per robot (``[B]`` int64, −1 where none is available) from Q ``[B, M]``.

        ``available`` is the bool ``[B, M]`` availability, ``additive_mask`` the same as 0 (available) /
        −inf (not); ``uniforms`` ``[B, draws(M)]`` are this step's numbers of each robot's stream.
        """
        ...


def epsilon_greedy(
    q: Tensor,
    additive_mask: Tensor,
    uniforms: Tensor,
    epsilon: float | Tensor,
    available: Tensor | None = None,
) -> Tensor:
    """ε-greedy choice among the available actions, ties broken at random (docs/equations.md#epsilon-greedy).

    ``additive_mask`` is 0 where an action is available, −inf where not (``available``, the same as a bool
    ``[B, M]``, may be passed when the caller has it). ``uniforms`` is ``[B, 1 + M]``: column 0 decides
    exploration (u < ε), columns 1.. are random keys; the choice is the available action (exploring) or the
    maximal-Q available action (exploiting) with the largest key, which is uniform among the candidates.
    Robots with no available action get −1.
    """
    if not isinstance(epsilon, Tensor):
        epsilon = torch.tensor(epsilon, dtype=uniforms.dtype)
    if q.shape[1] == 0:  # no action known yet (no motor seen): nothing to choose
        return torch.full(q.shape[:1], -1, dtype=torch.long, device=q.device)
    if available is None:
        available = additive_mask == 0
    qm = q + additive_mask
    greedy = qm == qm.amax(1, keepdim=True)  # −inf == −inf only when nothing is available
    keys = torch.where(available, uniforms[:, 1:], _MINUS_ONE)  # −1: not a candidate
    key, choice = torch.where(greedy | (uniforms[:, :1] < epsilon), keys, _MINUS_ONE).max(1)
    return choice.masked_fill_(key < _ZERO, -1)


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

    def __call__(self, q: Tensor, additive_mask: Tensor, uniforms: Tensor, available: Tensor) -> Tensor:
        """The chosen action per robot (``[B]`` int64, −1 where none is available).

        ``additive_mask`` is 0 where available, −inf where not; ``available`` the same as bool ``[B, M]``.
        """
        return epsilon_greedy(q, additive_mask, uniforms, self._epsilon, available)
