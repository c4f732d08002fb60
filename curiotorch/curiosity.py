"""Curiosity (paper §2.2 "Curiosity"): novelty from a habituated SOM, reward from the Wundt curve.

* :class:`HabituatedSOM` — the real-time novelty detector of Marsland et al. (2000): a Kohonen SOM over
  events whose neurons each have a habituating synapse with efficacy N_i. The novelty of an event is the
  winner's efficacy *before* this step's habituation.
* :func:`wundt` — Saunders' (2001) Wundt curve turning novelty into the intrinsic reward R(t).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor, nn

from curiotorch import portable
from curiotorch.parts import check_number, check_sizes


def habituation_step(efficacy: Tensor, stimulus: Tensor, tau: float, beta: float, n0: float) -> Tensor:
    """One Euler step of τ dN/dt = β[N0 − N] − S (docs/equations.md#hsom): N + (β(N0 − N) − S)/τ."""
    return efficacy + (beta * (n0 - efficacy) - stimulus) / tau


def wundt(
    novelty: Tensor,
    f_plus_max: float = 1.0,
    f_minus_max: float = 1.0,
    rho_plus: float = 10.0,
    rho_minus: float = 10.0,
    f_plus_min: float = 0.5,
    f_minus_min: float = 1.5,
    novelty_scale: float = 2.0,
) -> Tensor:
    """Wundt curve (paper §2.2, Saunders 2001; docs/equations.md#wundt).

    R = F⁺max / (1 + exp(−ρ⁺(2N − F⁺min))) − F⁻max / (1 + exp(−ρ⁻(2N − F⁻min))).

    The paper's text leaves the novelty scale implicit; with its parameters the peak sits at 2N = 1, so the
    novelty is multiplied by ``novelty_scale`` (default 2) before the two sigmoids. The sigmoid is
    :func:`curiotorch.portable.sigmoid` (the same bits on every CPU).
    """
    x = novelty * novelty_scale
    return f_plus_max * portable.sigmoid(rho_plus * (x - f_plus_min)) - f_minus_max * portable.sigmoid(
        rho_minus * (x - f_minus_min)
    )


def grid_distances(rows: int, cols: int) -> Tensor:
    """Squared Euclidean distances between the K = rows·cols neurons of a SOM grid, ``[K, K]``."""
    r, c = torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij")
    pos = torch.stack([r.flatten(), c.flatten()], 1).double()
    return ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)


@runtime_checkable
class NoveltyDetector(Protocol):
    """The novelty part's interface (docs/agent.md), as :class:`~curiotorch.learning.QNetwork` is the
    network's: built as ``cls(batch_size=B, dtype=..., **params)`` (``seeds`` too if it takes them).

    Called once per step with the event ``[B, L]`` (L grows with the label vocabulary, :meth:`grow` first),
    it returns (novelty N(t) ``[B]``, winner ``[B]`` int64) and learns; :attr:`error` then holds the step's
    quantisation error ``[B]`` (what some motivations read). Its tensor state is in its ``state_dict``.
    """

    error: Tensor

    def __call__(self, event: Tensor) -> tuple[Tensor, Tensor]: ...

    def grow(self, n_inputs: int) -> None: ...

    def state_dict(self) -> Mapping[str, Any]: ...

    def load_state_dict(self, state_dict: Mapping[str, Any]) -> Any: ...


class HabituatedSOM(nn.Module):
    """A habituated self-organising map (Marsland et al. 2000), batched over B robots.

    Parameters (docs/equations.md#hsom): τ = 14.3, β = 1.05, N0 = 1; SOM learning rate ``lr`` and a
    Gaussian neighbourhood of width ``sigma`` grid cells (``sigma = 0``: the winner alone). The SOM learns
    online for the robot's whole life, so rate and neighbourhood stay fixed (a choice: Marsland's detector
    does not anneal either).

    Per step, for each robot: the winner c = argmin_i ‖E − w_i‖² (ties: lowest index); novelty = N_c before
    the update; the winner (and, with ``habituate_neighbours``, its 8 grid neighbours) gets stimulus S_i = 1,
    all others 0, and every synapse takes the Euler step of τ dN/dt = β[N0 − N] − S; the weights move
    w_i ← w_i + lr·h(c, i)·(E − w_i) with h(c, i) = exp(−d²(c, i) / (2σ²)).

    Weights start at zero and the input dimension grows with the label vocabulary: new labels extend every
    weight vector with zeros, which leaves every distance, and so every winner, unchanged.

    After each step :attr:`error` holds the winner's quantisation error ‖E − w_c‖² (before learning), for
    motivations that use it. Accessors the native kernel reads (docs/native.md): ``weights`` ``[B, K, L]``,
    ``efficacy`` ``[B, K]``, ``rate_table`` ``[K, K, 1]``, ``recovery_table`` ``[K, K]``, ``decay`` (0-dim).
    """

    def __init__(
        self,
        batch_size: int,
        shape: Sequence[int] = (6, 6),
        lr: float = 0.25,
        sigma: float = 1.0,
        tau: float = 14.3,
        beta: float = 1.05,
        n0: float = 1.0,
        habituate_neighbours: bool = False,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        rows, cols = check_sizes("shape", shape, 1, 1 << 16, length=2, example="[6, 6]")
        self.shape = (rows, cols)
        self.lr = check_number("lr", lr, 0.0, 1.0, lo_open=True)
        self.sigma = check_number("sigma", sigma, 0.0)
        self.tau = check_number("tau", tau, 0.0, lo_open=True)
        self.beta = check_number("beta", beta, 0.0, lo_open=True)
        self.n0 = check_number("n0", n0)
        if not isinstance(habituate_neighbours, bool):
            raise ValueError(f"habituate_neighbours={habituate_neighbours!r}: expected true or false")
        self.habituate_neighbours = habituate_neighbours
        k = rows * cols
        d2 = grid_distances(rows, cols)
        # h(c, i) = exp(−d²/(2σ²)) in float64 (portable.exp: the same table on every CPU)
        h = portable.exp(-d2 / (2 * self.sigma**2)) if self.sigma > 0 else torch.eye(k, dtype=torch.float64)
        stim = (d2 <= 2.0) if self.habituate_neighbours else torch.eye(k, dtype=torch.bool)
        # Lookup tables indexed by the winner c, so that one step costs a handful of fused ops:
        # row c of rate_table ([K, K, 1]) is lr·h(c, ·); row c of recovery_table is β·N0/τ − S(c, ·)/τ,
        # because N + (β(N0 − N) − S)/τ == N·(1 − β/τ) + (β·N0 − S)/τ.
        self.register_buffer("rate_table", (self.lr * h).to(dtype).unsqueeze(2), persistent=False)
        self.register_buffer(
            "recovery_table", ((self.beta * self.n0 - stim.double()) / self.tau).to(dtype), persistent=False
        )
        self.register_buffer("decay", torch.tensor(1.0 - self.beta / self.tau, dtype=dtype), persistent=False)
        self.register_buffer("weights", torch.zeros(batch_size, k, 0, dtype=dtype))
        self.register_buffer("efficacy", torch.full((batch_size, k), self.n0, dtype=dtype))
        self.error = torch.zeros(batch_size, dtype=dtype)  # ‖E − w_c‖² of the latest step

    @property
    def n_neurons(self) -> int:
        return self.weights.shape[1]

    @property
    def n_inputs(self) -> int:
        return self.weights.shape[2]

    def grow(self, n_inputs: int) -> None:
        """Extend every weight vector with zeros up to ``n_inputs`` dimensions."""
        extra = n_inputs - self.n_inputs
        if extra < 0:
            raise ValueError(f"cannot shrink the SOM from {self.n_inputs} to {n_inputs} inputs")
        if extra:
            b, k, _ = self.weights.shape
            self.weights = torch.cat([self.weights, self.weights.new_zeros(b, k, extra)], 2)

    def forward(self, event: Tensor) -> tuple[Tensor, Tensor]:
        """Present one event per robot (``[B, L]``); returns (novelty ``[B]``, winner ``[B]``) and learns."""
        w, n = self.weights, self.efficacy
        diff = event.unsqueeze(1) - w  # E − w_i, [B, K, L]
        # ‖E − w_i‖²; cumsum: label order, float64 sum, one rounding, at any B (as the native kernel)
        d2 = diff.square().cumsum(2)[:, :, -1] if diff.shape[2] else w.new_zeros(w.shape[:2])  # no label: 0
        winner = d2.argmin(1)  # best-matching unit c, [B] (ties: lowest index)
        self.error = d2.gather(1, winner.unsqueeze(1)).squeeze(1)
        novelty = n.gather(1, winner.unsqueeze(1)).squeeze(1)  # N_c before this step's habituation
        # N + (β(N0 − N) − S)/τ, written N·(1 − β/τ) + (βN0 − S)/τ (the tables; the native kernel's order)
        n.mul_(self.decay).add_(self.recovery_table[winner])
        # w_i += lr·h(c, i)·(E − w_i) (product and sum in float64, one rounding to float32, as the C)
        w.copy_(portable.mul_add(self.rate_table[winner], diff, w))
        return novelty, winner

    def bounds(self) -> tuple[float, float]:
        """The interval [N0 − 1/β, N0] that the efficacies never leave (docs/equations.md#hsom)."""
        return self.n0 - 1.0 / self.beta, self.n0

    @staticmethod
    def exact_efficacy(t: int | Tensor, stimulus: float, tau: float, beta: float, n0: float = 1.0):
        """Closed form of the Euler recurrence under constant S: N∞ + (N0 − N∞)(1 − β/τ)^t, N∞ = N0 − S/β."""
        n_inf = n0 - stimulus / beta
        if isinstance(t, Tensor):
            return n_inf + (n0 - n_inf) * (1 - beta / tau) ** t
        return n_inf + (n0 - n_inf) * math.pow(1 - beta / tau, t)


class WundtCurve:
    """:func:`wundt` with its parameters folded into three tensors for the hot loop.

    ρ(sN − F_min) == (ρs)·N − ρF_min, so R = F⁺max·sig(N·ρ⁺s − ρ⁺F⁺min) − F⁻max·sig(N·ρ⁻s − ρ⁻F⁻min), both
    sigmoids at once (``slope``, ``offset``, ``height`` = [F⁺max, −F⁻max] hold the pairs). The multiply-add
    and the sigmoid are :mod:`curiotorch.portable`'s, the last sum two products and an add, so that the
    reward has the same bits on every CPU (a BLAS dot product's order and fusion are the CPU's).
    """

    def __init__(
        self,
        f_plus_max: float = 1.0,
        f_minus_max: float = 1.0,
        rho_plus: float = 10.0,
        rho_minus: float = 10.0,
        f_plus_min: float = 0.5,
        f_minus_min: float = 1.5,
        novelty_scale: float = 2.0,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.params = dict(
            f_plus_max=f_plus_max,
            f_minus_max=f_minus_max,
            rho_plus=rho_plus,
            rho_minus=rho_minus,
            f_plus_min=f_plus_min,
            f_minus_min=f_minus_min,
            novelty_scale=novelty_scale,
        )
        self.slope = torch.tensor([rho_plus * novelty_scale, rho_minus * novelty_scale], dtype=dtype)
        self.offset = torch.tensor([-rho_plus * f_plus_min, -rho_minus * f_minus_min], dtype=dtype)
        self.height = torch.tensor([f_plus_max, -f_minus_max], dtype=dtype)

    def __call__(self, novelty: Tensor) -> Tensor:
        sig = portable.sigmoid(portable.mul_add(novelty.unsqueeze(1), self.slope, self.offset))  # [B, 2]
        return sig[:, 0] * self.height[0] + sig[:, 1] * self.height[1]  # F⁺max·sig⁺ − F⁻max·sig⁻
