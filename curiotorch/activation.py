"""Activation (paper §2.2, docs/equations.md#epsilon-greedy): ε-greedy over the actions available now.

Random numbers come from :class:`~curiotorch.rng.CounterRNG`, a counter-based generator (SplitMix64,
defined in :mod:`curiotorch.rng`): the draw ``j`` of step ``t`` of robot ``b`` is a pure function of
(seed_b, t, j). Every robot thus has its own stream, a batch of robots behaves exactly like the same robots
run one by one, and the generator's whole state is (seeds, t) — trivially saved and restored — with no
Python loop over robots.
"""

from __future__ import annotations

import torch
from torch import Tensor

from curiotorch.rng import CounterRNG, splitmix64_reference  # noqa: F401 (re-exported: the agent's streams)

_MINUS_ONE = torch.tensor(-1.0, dtype=torch.float64)
_ZERO = torch.tensor(0.0, dtype=torch.float64)


def epsilon_greedy(
    q: Tensor, mask: Tensor, uniforms: Tensor, epsilon: float | Tensor, available: Tensor | None = None
) -> Tensor:
    """ε-greedy choice among the available actions, ties broken at random (docs/equations.md#epsilon-greedy).

    ``mask`` is additive: 0 where an action is available, −inf where not (``available``, the same as a bool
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
        available = mask == 0
    qm = q + mask
    greedy = qm == qm.amax(1, keepdim=True)  # −inf == −inf only when nothing is available
    keys = torch.where(available, uniforms[:, 1:], _MINUS_ONE)  # −1: not a candidate
    key, choice = torch.where(greedy | (uniforms[:, :1] < epsilon), keys, _MINUS_ONE).max(1)
    return choice.masked_fill_(key < _ZERO, -1)
