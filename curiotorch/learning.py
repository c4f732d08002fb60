"""Learning (paper §2.2 "Learning"): neural-network Q-learning with networks that grow.

Every network type implements :class:`QNetwork` — ``grow``, ``q_values``, ``observe``, ``learn`` and the
``nn.Module`` ``state_dict`` — so that the agent can swap them by config (docs/agent.md). This module holds
the interface and the paper's network, :class:`GrowingPerceptronQ`; the others are in
:mod:`curiotorch.networks`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import torch
from torch import Tensor, nn

from curiotorch import portable
from curiotorch.parts import check_choice, check_number

ACTIVATIONS = ("linear", "sigmoid", "tanh")
DERIVATIVES = ("stepwise", "analytic")


def activate(x: Tensor, kind: str) -> Tensor:
    """Output activation g: linear g(in) = (in + 1)/2 (paper §2.2), or sigmoid / tanh.

    sigmoid and tanh are :mod:`curiotorch.portable`'s (the same bits on every CPU, as the C kernel's).
    """
    if kind == "linear":
        return (x + 1) / 2
    if kind == "sigmoid":
        return portable.sigmoid(x)
    if kind == "tanh":
        return portable.tanh(x)
    raise ValueError(f"unknown activation {kind!r}; valid choices: {list(ACTIVATIONS)}")


def activate_derivative(x: Tensor, kind: str) -> Tensor:
    """Analytic g'(in) for the activations above."""
    if kind == "linear":
        return torch.full_like(x, 0.5)
    if kind == "sigmoid":
        s = portable.sigmoid(x)
        return s * (1.0 - s)
    if kind == "tanh":
        return 1.0 - portable.tanh(x).square()
    raise ValueError(f"unknown activation {kind!r}; valid choices: {list(ACTIVATIONS)}")


def stepwise_derivative(
    in_t: Tensor,
    in_prev: Tensor,
    kind: str,
    tolerance: float | Tensor = 1e-6,
    g_t: Tensor | None = None,
    g_prev: Tensor | None = None,
) -> Tensor:
    """The paper's stepwise derivative g' = (g(in_t) − g(in_{t−1})) / (in_t − in_{t−1}) (§2.2).

    Where |in_t − in_{t−1}| < ``tolerance`` (or is NaN) it falls back to the analytic g'(in_{t−1}).
    ``g_t``/``g_prev`` may pass g(in_t)/g(in_{t−1}) when the caller already has them.
    """
    g_t = activate(in_t, kind) if g_t is None else g_t
    g_prev = activate(in_prev, kind) if g_prev is None else g_prev
    delta = in_t - in_prev
    if not isinstance(tolerance, Tensor):
        tolerance = torch.tensor(tolerance, dtype=delta.dtype)
    return torch.where(delta.abs() >= tolerance, (g_t - g_prev) / delta, activate_derivative(in_prev, kind))


@torch.compiler.assume_constant_result  # backend=compile: a constant of the trace, not a graph break
def _rounded(value: float, dtype: torch.dtype) -> float:
    """``value`` rounded to ``dtype`` (what torch does to a scalar argument such as ``alpha=``)."""
    return _rounded_cached(value, dtype)


@lru_cache(maxsize=64)
def _rounded_cached(value: float, dtype: torch.dtype) -> float:
    return torch.tensor(value, dtype=dtype).item()


#: torch's bmm runs its own loop (in = 0; in += s_n·w_na in label order, in the agent's dtype) while
#: L·M is below this; above, it hands the product to BLAS, whose order and fusion are the CPU's.
BMM_OWN_LOOP_BELOW = 400


class QNetwork(nn.Module, ABC):
    """The interface every Q-network type implements (perceptron, MLP, tabular, random).

    Inputs are the agent's label vocabulary (``n_inputs``), outputs its action vocabulary (``n_actions``);
    both only grow, and growth must leave the Q-values of old labels and actions unchanged.

    The agent builds a network as ``cls(batch_size=B, dtype=..., **params)`` (``seeds``, one per robot, too if
    the class takes it) and runs it under ``torch.no_grad``; a network that trains by autograd sets
    :attr:`needs_grad` and enables gradients itself (docs/agent.md). Every tensor state is in the module's
    ``state_dict``; :meth:`load_state_dict` first resizes buffers to the saved shapes (a network may grow by
    what it sees, e.g. the tabular one), after the agent grew the network to its saved vocabulary.
    """

    n_inputs: int
    n_actions: int
    needs_grad: bool = False  # True: the agent must not run it under torch.inference_mode

    def load_state_dict(self, state_dict: Mapping[str, Any], strict: bool = True, assign: bool = False):
        """``nn.Module.load_state_dict``, after giving buffers the saved shapes."""
        for name, buf in list(self.named_buffers()):
            saved = state_dict.get(name)
            if isinstance(saved, Tensor) and buf is not None and saved.shape != buf.shape:
                owner = self.get_submodule(name.rpartition(".")[0]) if "." in name else self
                setattr(owner, name.rpartition(".")[2], buf.new_empty(saved.shape))  # resized, then copied
        return super().load_state_dict(state_dict, strict, assign)

    @abstractmethod
    def grow(self, n_inputs: int, n_actions: int) -> None:
        """Add inputs (new labels) and outputs (new actions) up to the given sizes."""

    @abstractmethod
    def q_values(self, sensation: Tensor) -> Tensor:
        """Q(S, a) for every known action: ``[B, L] -> [B, M]`` (no learning, no side effects)."""

    def observe(self, sensation: Tensor) -> Tensor:
        """Q(S, ·) of the first sensation of a trajectory (no update); networks with memory override it."""
        return self.q_values(sensation)

    @abstractmethod
    def learn(
        self,
        previous: Tensor,
        action: Tensor,
        reward: Tensor,
        sensation: Tensor,
        additive_mask: Tensor,
        active: Tensor,
    ) -> tuple[Tensor, Tensor]:
        """One Q-learning step for the transition (S = ``previous``, a = ``action``, R, S' = ``sensation``).

        ``additive_mask`` ``[B, M]`` is 0 for the actions available at S' and −inf for the others (the max
        of the target runs over the available ones);
        ``active`` ``[B]`` marks robots that have a previous step (others are not updated). Returns
        (Q(S', ·) after the update ``[B, M]``, TD error X ``[B]``, NaN where not active).
        """


class GrowingPerceptronQ(QNetwork):
    """The paper's perceptron Q-network (§2.2 "Learning", Figure 4), batched over B robots.

    One input per sensation label, one output per action, one weight per pair, starting with no neurons.
    ``in_a = Σ_n s_n w_na``, ``Q(S, a) = g(in_a)``; target ``T = R + γ max_a' Q(S', a')`` over the actions
    available at S' (0 when none is); error ``X = T − Q(S, a)``; update ``w_na ← w_na + α X g' s_n``.

    ``g'`` with ``derivative="stepwise"`` (the paper's choice) is the secant through the output neuron's two
    latest net inputs. We take those to be in_a(S) and in_a(S') under the current weights, i.e. the neuron's
    inputs on the two latest sensations (the paper does not say which two; this is the pair around the
    update). Below ``tolerance`` it falls back to the analytic derivative at in_a(S).
    New weights are zero, so growth leaves every old Q-value bit-identical.
    """

    def __init__(
        self,
        batch_size: int,
        alpha: float = 0.5,
        gamma: float = 0.9,
        activation: str = "linear",
        derivative: str = "stepwise",
        tolerance: float = 1e-6,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.activation = check_choice("activation", activation, ACTIVATIONS)
        self.derivative = check_choice("derivative", derivative, DERIVATIVES)
        self.alpha = check_number("alpha", alpha, 0.0, 1.0, lo_open=True)
        self.gamma = check_number("gamma", gamma, 0.0, 1.0)
        self.tolerance = check_number("tolerance", tolerance, 0.0, lo_open=True)
        self.register_buffer("weight", torch.zeros(batch_size, 0, 0, dtype=dtype))
        # in_a(S) of the latest sensation S under the current weights (the stepwise derivative's in_{t−1}).
        self.register_buffer("last_input", torch.zeros(batch_size, 0, dtype=dtype))

    @property
    def n_inputs(self) -> int:  # type: ignore[override]
        return self.weight.shape[1]

    @property
    def n_actions(self) -> int:  # type: ignore[override]
        return self.weight.shape[2]

    def grow(self, n_inputs: int, n_actions: int) -> None:
        b, li, mi = self.weight.shape
        if n_inputs < li or n_actions < mi:
            raise ValueError(f"cannot shrink the network from ({li}, {mi}) to ({n_inputs}, {n_actions})")
        if (n_inputs, n_actions) != (li, mi):
            w = self.weight.new_zeros(b, n_inputs, n_actions)
            w[:, :li, :mi] = self.weight
            self.weight = w
            last = self.last_input.new_zeros(b, n_actions)
            last[:, :mi] = self.last_input
            self.last_input = last

    def net_input(self, sensation: Tensor) -> Tensor:
        """in_a = Σ_n s_n w_na for every action: ``[B, L] -> [B, M]``, summed from 0 in label order (the
        same bits on every CPU; the C kernel's order)."""
        b, n_in, n_out = self.weight.shape
        if n_in * n_out < BMM_OWN_LOOP_BELOW:  # torch's own bmm loop: that order (tests/test_portable.py)
            return torch.bmm(sensation.unsqueeze(1), self.weight).squeeze(1)
        net = sensation.new_zeros(b, n_out)
        for n in range(n_in):  # larger: written out, not BLAS
            net = net + sensation[:, n : n + 1] * self.weight[:, n]
        return net

    def q_values(self, sensation: Tensor) -> Tensor:
        return activate(self.net_input(sensation), self.activation)

    def observe(self, sensation: Tensor) -> Tensor:
        """Q(S, ·) of a sensation that starts a trajectory (no update); remembers its net inputs."""
        net = self.net_input(sensation)
        self.last_input.copy_(net)
        return activate(net, self.activation)

    def learn(
        self,
        previous: Tensor,
        action: Tensor,
        reward: Tensor,
        sensation: Tensor,
        additive_mask: Tensor,
        active: Tensor,
    ) -> tuple[Tensor, Tensor]:
        g = self.activation
        in_prev = self.last_input  # in_a(S) under the current weights
        in_next = self.net_input(sensation)  # in_a(S')
        q_prev, q_next = activate(in_prev, g), activate(in_next, g)  # Q(S, ·), Q(S', ·)
        if q_next.shape[1]:
            best = (q_next + additive_mask).amax(1).nan_to_num(neginf=0.0)  # max over available; none: 0
        else:  # no action known yet
            best = q_next.new_zeros(q_next.shape[0])
        # T = R + γ max_a' Q(S', a') (product and sum in float64, one rounding to float32, as the C)
        target = portable.mul_add(best, _rounded(self.gamma, best.dtype), reward)
        td = target.unsqueeze(1) - q_prev  # X = T − Q(S, a), for every a: [B, M]
        if self.derivative == "stepwise":
            slope = stepwise_derivative(in_next, in_prev, g, self.tolerance, q_next, q_prev)
        else:
            slope = activate_derivative(in_prev, g)
        # Only the column of the action a taken in S is updated (none for inactive robots).
        taken = (torch.arange(td.shape[1]) == action.unsqueeze(1)) & active.unsqueeze(1)  # one-hot of a
        step = torch.where(taken, td * slope * self.alpha, 0.0)  # α X g' in a's column, 0 elsewhere
        # w_na ← w_na + α X g' s_n (product, then sum, as C: addcmul_ may fuse them into one rounding)
        self.weight.add_(previous.unsqueeze(2) * step.unsqueeze(1))
        in_after = self.net_input(sensation)
        self.last_input.copy_(in_after)
        td_taken = torch.where(taken, td, 0.0).sum(1)
        return activate(in_after, g), torch.where(active, td_taken, float("nan"))
