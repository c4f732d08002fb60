"""Activation (paper §2.2 "Activation", DESIGN §2): ε-greedy over the actions available now.

Random numbers come from :class:`CounterRNG`, a counter-based generator (SplitMix64): the draw ``j`` of
step ``t`` of robot ``b`` is a pure function of (seed_b, t, j). Every robot thus has its own stream, a batch
of robots behaves exactly like the same robots run one by one, and the generator's whole state is
(seeds, t) — trivially saved and restored — with no Python loop over robots.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

_GOLDEN = 0x9E3779B97F4A7C15
_MIX1 = 0xBF58476D1CE4E5B9
_MIX2 = 0x94D049BB133111EB
_DRAWS_PER_STEP = 1 << 20


def _s64(x: int) -> int:
    """An unsigned 64-bit constant as the signed int64 with the same bits."""
    x &= (1 << 64) - 1
    return x - (1 << 64) if x >= 1 << 63 else x


def _shr(x: Tensor, k: int) -> Tensor:
    """Logical right shift of int64 bits (torch's >> is arithmetic)."""
    return (x >> k) & ((1 << (64 - k)) - 1)


def splitmix64_mix(z: Tensor) -> Tensor:
    """SplitMix64's output function on int64 tensors (wrapping arithmetic)."""
    z = (z ^ _shr(z, 30)) * _s64(_MIX1)
    z = (z ^ _shr(z, 27)) * _s64(_MIX2)
    return z ^ _shr(z, 31)


def splitmix64_reference(seed: int, t: int, j: int) -> float:
    """Pure-Python reference of one draw (used by the tests and the numpy bench)."""
    m = (1 << 64) - 1
    z = (_key(seed) + (t * _DRAWS_PER_STEP + j) * _GOLDEN) & m
    z = ((z ^ (z >> 30)) * _MIX1) & m
    z = ((z ^ (z >> 27)) * _MIX2) & m
    z ^= z >> 31
    return (z >> 11) * 2.0**-53


def _key(seed: int) -> int:
    """Per-robot stream key: the seed pushed through SplitMix64 once."""
    m = (1 << 64) - 1
    z = ((seed & m) + _GOLDEN) & m
    z = ((z ^ (z >> 30)) * _MIX1) & m
    z = ((z ^ (z >> 27)) * _MIX2) & m
    return z ^ (z >> 31)


class CounterRNG:
    """Independent, seeded uniform streams for B robots: ``uniform(t, n) -> [B, n]`` in [0, 1).

    Draws are computed ``block`` steps at a time (one batched hash) and served as views, so that a step
    costs one slice; the values do not depend on the block size.
    """

    def __init__(self, seeds: Sequence[int], block: int = 256) -> None:
        self.seeds = [int(s) for s in seeds]
        self.keys = torch.tensor([_s64(_key(s)) for s in self.seeds], dtype=torch.int64).view(-1, 1, 1)
        self.block = int(block)
        self._start, self._n, self._cache = -1, -1, torch.zeros(0)

    def draws(self, t: int, steps: int, n: int) -> Tensor:
        """Draws j = 0..n−1 of steps t..t+steps−1 for every robot, float64 ``[B, steps, n]``."""
        if n > _DRAWS_PER_STEP:
            raise ValueError(f"at most {_DRAWS_PER_STEP} draws per step, asked for {n}")
        counter = torch.arange(t, t + steps, dtype=torch.int64).unsqueeze(1) * _DRAWS_PER_STEP + torch.arange(
            n, dtype=torch.int64
        )
        z = splitmix64_mix(self.keys + counter * _s64(_GOLDEN))
        return _shr(z, 11).to(torch.float64).mul_(2.0**-53)

    def uniform(self, t: int, n: int) -> Tensor:
        """Draws j = 0..n−1 of step ``t`` for every robot, float64 ``[B, n]``."""
        i = t - self._start
        if n != self._n or not 0 <= i < self.block:
            self._start, self._n, i = t, n, 0
            self._cache = self.draws(t, self.block, n)
        return self._cache[:, i]


_MINUS_ONE = torch.tensor(-1.0, dtype=torch.float64)
_ZERO = torch.tensor(0.0, dtype=torch.float64)


def epsilon_greedy(
    q: Tensor, mask: Tensor, uniforms: Tensor, epsilon: float | Tensor, available: Tensor | None = None
) -> Tensor:
    """ε-greedy choice among the available actions, ties broken at random (DESIGN §2 "Activation").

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
