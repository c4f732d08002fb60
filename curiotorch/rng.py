"""Counter-based random streams (SplitMix64): the one definition shared by the agent, the env noise and tests.

A stream is a seed; its draw at counter ``c`` is a pure function of the two, so every robot has its own
stream, a batch of robots draws exactly what the same robots draw one by one, and a generator's whole state
is (seeds, counter) — trivially saved and restored — with no Python loop over robots:

- ``key = mix(seed + GOLDEN)`` (:func:`stream_key`, once per stream);
- ``U(c) = (mix(key + c · GOLDEN) >> 11) · 2⁻⁵³``, a uniform in [0, 1) with 53 random bits;

where ``mix`` is SplitMix64's output function (:func:`mix64`) and arithmetic wraps modulo 2⁶⁴. The agent
(:class:`CounterRNG`, paper §2.2 "Activation": ε-greedy exploration and tie breaks) uses counter
``t · DRAWS_PER_STEP + j`` for draw ``j`` of step ``t``; the arm's sensor noise
(:mod:`curiotorch.envs.noise`) turns the uniforms at counters ``2n`` and ``2n + 1`` into normal ``n``.

One definition per language: Python ints here (:func:`mix64`, :func:`uniform_reference`, the reference),
numpy (:func:`uniforms`), torch (:func:`splitmix64_mix`, :class:`CounterRNG`), and C
(``curiotorch/csrc/splitmix.h``, included by the native kernels); tests/test_rng.py checks that they agree.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "DRAWS_PER_STEP",
    "GOLDEN",
    "MIX1",
    "MIX2",
    "CounterRNG",
    "mix64",
    "splitmix64_mix",
    "splitmix64_reference",
    "stream_key",
    "uniform_reference",
    "uniforms",
]

GOLDEN = 0x9E3779B97F4A7C15  # 2^64 / golden ratio: the counter increment
MIX1 = 0xBF58476D1CE4E5B9
MIX2 = 0x94D049BB133111EB
DRAWS_PER_STEP = 1 << 20  # the agent's counter: t * DRAWS_PER_STEP + j
_M64 = (1 << 64) - 1


# ---------------------------------------------------------------------------------------- Python reference
def mix64(z: int) -> int:
    """SplitMix64's output function on a Python int (mod 2⁶⁴)."""
    z &= _M64
    z = ((z ^ (z >> 30)) * MIX1) & _M64
    z = ((z ^ (z >> 27)) * MIX2) & _M64
    return z ^ (z >> 31)


def stream_key(seed: int) -> int:
    """A stream's key: its seed pushed through SplitMix64 once (unsigned 64-bit)."""
    return mix64(seed + GOLDEN)


def uniform_reference(seed: int, counter: int) -> float:
    """Uniform ``U(counter)`` of the stream ``seed``, in pure Python (the reference of every fast path)."""
    return (mix64(stream_key(seed) + counter * GOLDEN) >> 11) * 2.0**-53


def splitmix64_reference(seed: int, t: int, j: int) -> float:
    """The agent's draw ``j`` of step ``t`` (:class:`CounterRNG`), in pure Python."""
    return uniform_reference(seed, t * DRAWS_PER_STEP + j)


# ---------------------------------------------------------------------------------------- numpy
_U64 = np.uint64


def uniforms(keys: np.ndarray, counters: np.ndarray) -> np.ndarray:
    """Uniforms ``U(c)``: ``keys [B, 1]`` (:func:`stream_key`) x ``counters [n]``, uint64 -> ``[B, n]``"""
    with np.errstate(over="ignore"):
        z = keys + counters * _U64(GOLDEN)
        z ^= z >> _U64(30)
        z *= _U64(MIX1)
        z ^= z >> _U64(27)
        z *= _U64(MIX2)
        z ^= z >> _U64(31)
    z >>= _U64(11)
    return z.astype(np.float64) * 2.0**-53


# ---------------------------------------------------------------------------------------- torch
def _s64(x: int) -> int:
    """An unsigned 64-bit constant as the signed int64 with the same bits (torch has no uint64 maths)."""
    x &= _M64
    return x - (1 << 64) if x >= 1 << 63 else x


def _shr(x: Tensor, k: int) -> Tensor:
    """Logical right shift of int64 bits (torch's >> is arithmetic)."""
    return (x >> k) & ((1 << (64 - k)) - 1)


def splitmix64_mix(z: Tensor) -> Tensor:
    """SplitMix64's output function on int64 tensors (wrapping arithmetic)."""
    z = (z ^ _shr(z, 30)) * _s64(MIX1)
    z = (z ^ _shr(z, 27)) * _s64(MIX2)
    return z ^ _shr(z, 31)


class CounterRNG:
    """Independent, seeded uniform streams for B robots: ``uniform(t, n) -> [B, n]`` in [0, 1).

    Draw ``j`` of step ``t`` of robot ``b`` is ``U(t · DRAWS_PER_STEP + j)`` of stream ``seeds[b]``. Draws
    are computed ``block`` steps at a time (one batched hash) and served as views, so that a step costs one
    slice; the values do not depend on the block size.
    """

    def __init__(self, seeds: Sequence[int], block: int = 256) -> None:
        self.seeds = [int(s) for s in seeds]
        self.keys = torch.tensor([_s64(stream_key(s)) for s in self.seeds], dtype=torch.int64).view(-1, 1, 1)
        self.block = int(block)
        self._start, self._n, self._cache = -1, -1, torch.zeros(0)

    def draws(self, t: int, steps: int, n: int) -> Tensor:
        """Draws j = 0..n−1 of steps t..t+steps−1 for every robot, float64 ``[B, steps, n]``."""
        if n > DRAWS_PER_STEP:
            raise ValueError(f"at most {DRAWS_PER_STEP} draws per step, asked for {n}")
        counter = torch.arange(t, t + steps, dtype=torch.int64).unsqueeze(1) * DRAWS_PER_STEP + torch.arange(
            n, dtype=torch.int64
        )
        z = splitmix64_mix(self.keys + counter * _s64(GOLDEN))
        return _shr(z, 11).to(torch.float64).mul_(2.0**-53)

    def uniform(self, t: int, n: int) -> Tensor:
        """Draws j = 0..n−1 of step ``t`` for every robot, float64 ``[B, n]``."""
        i = t - self._start
        if n != self._n or not 0 <= i < self.block:
            self._start, self._n, i = t, n, 0
            self._cache = self.draws(t, self.block, n)
        return self._cache[:, i]
