"""A growing multi-layer perceptron Q-network trained online by autograd (docs/agent.md).

One MLP per robot, batched (every weight has a leading robot dimension, layers are ``bmm``), so robot b of a
batch learns exactly what it would learn alone (up to float rounding of the batched kernels).

Two paths compute the same bits: the reference (:meth:`GrowingMLPQ.loss`, autograd and ``torch.optim``'s
``step``) and the default fast one (:attr:`GrowingMLPQ.fast`): the backward pass written out with the aten
kernels autograd calls for these layers, and the optimiser's update as ``torch._foreach_*`` calls over the
parameters with the optimiser's own state tensors (so its ``state_dict`` is the same). The autograd engine
and ``Optimizer.step`` cost more than the small layers themselves; tests/test_learning.py checks that both
paths give equal bits.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from curiotorch.learning import QNetwork
from curiotorch.parts import check_choice, check_number, check_sizes
from curiotorch.rng import CounterRNG

HIDDEN_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu, "sigmoid": torch.sigmoid}
#: d act / d input from the activation's output, by the aten kernels autograd uses for each (same bits)
ACTIVATION_BACKWARD = {
    "tanh": torch.ops.aten.tanh_backward,
    "relu": lambda grad, out: torch.ops.aten.threshold_backward(grad, out, 0),
    "sigmoid": torch.ops.aten.sigmoid_backward,
}
OPTIMIZERS = {"sgd": torch.optim.SGD, "adam": torch.optim.Adam}


def _scalar_dtype() -> torch.dtype:
    """The dtype torch.optim.Adam gives its ``step`` counters."""
    return torch.float64 if torch.get_default_dtype() == torch.float64 else torch.float32


class GrowingMLPQ(QNetwork):
    """Q(S, ·) = W_n·h_{n−1} + b_n, h_i = act(W_i·h_{i−1} + b_i), h_0 = S (paper §5.1: other approximators).

    The input layer has one column per label and the output layer one row per action, both growing with
    zeros, so growth leaves every old Q-value unchanged; hidden widths are fixed (``hidden``). Hidden
    weights and biases start uniform in ±``init_scale``/√fan_in (the robot's seed decides them); input and
    output weights start at zero. Each step takes one ``torch.optim`` step (``optimizer``, ``lr``) on
    ½·(T − Q(S, a))², T = R + γ max_a' Q(S', a') over the actions available at S' (0 when none), T held
    fixed. It enables gradients itself (:attr:`needs_grad`), also inside ``torch.inference_mode``.
    """

    needs_grad = True
    #: learn by the written-out backward pass and update (True) or by autograd and ``Optimizer.step``
    fast: bool = True

    def __init__(
        self,
        batch_size: int,
        hidden: Sequence[int] = (16,),
        activation: str = "tanh",
        optimizer: str = "sgd",
        lr: float = 0.05,
        gamma: float = 0.9,
        init_scale: float = 1.0,
        dtype: torch.dtype = torch.float32,
        seeds: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        self.hidden = check_sizes("hidden", hidden, 1, 1 << 16)  # layer widths
        self.activation = check_choice("activation", activation, list(HIDDEN_ACTIVATIONS))
        self.optimizer_name = check_choice("optimizer", optimizer, list(OPTIMIZERS))
        self.lr = check_number("lr", lr, 0.0, lo_open=True)
        self.gamma = check_number("gamma", gamma, 0.0, 1.0)
        self.init_scale = check_number("init_scale", init_scale, 0.0)
        seeds = list(range(batch_size)) if seeds is None else [int(s) for s in seeds]
        if len(seeds) != batch_size:
            raise ValueError(f"seeds: got {len(seeds)} for batch_size {batch_size}")
        self.batch_size = int(batch_size)
        rng = CounterRNG([s * 1_000_003 + 0x4D4C50 for s in seeds])  # a stream apart from the policy's
        widths = [0, *self.hidden, 0]
        weights, biases = [], []
        with torch.inference_mode(False):
            for i, (n_in, n_out) in enumerate(itertools.pairwise(widths)):
                bound = self.init_scale / max(n_in, 1) ** 0.5
                u = rng.draws(2 * i, 1, n_in * n_out + n_out)[:, 0].to(dtype) * (2 * bound) - bound
                w, b = u[:, : n_in * n_out].reshape(batch_size, n_in, n_out), u[:, n_in * n_out :]
                weights.append(nn.Parameter(w.clone()))
                biases.append(nn.Parameter(b.clone() if i < len(widths) - 2 else b.new_zeros(batch_size, 0)))
        self.weights = nn.ParameterList(weights)
        self.biases = nn.ParameterList(biases)
        self._cache_parameters()
        self._act = HIDDEN_ACTIVATIONS[self.activation]
        self._act_backward = ACTIVATION_BACKWARD[self.activation]
        self.optimizer = self._make_optimizer()

    # ----------------------------------------------------------------------------------------- shape
    def _cache_parameters(self) -> None:
        """Plain tuples of the parameters (``ParameterList`` indexing costs more than a small layer), renewed
        whenever :meth:`grow` replaces them; updates are in place, so the tuples stay current between."""
        self._w, self._b = tuple(self.weights), tuple(self.biases)
        self._params = [*self._w, *self._b]  # the order of self.parameters()

    @property
    def n_inputs(self) -> int:  # type: ignore[override]
        return self._w[0].shape[1]

    @property
    def n_actions(self) -> int:  # type: ignore[override]
        return self._w[-1].shape[2]

    def _make_optimizer(self) -> torch.optim.Optimizer:
        return OPTIMIZERS[self.optimizer_name](self.parameters(), lr=self.lr)

    def grow(self, n_inputs: int, n_actions: int) -> None:
        li, mi = self.n_inputs, self.n_actions
        if n_inputs < li or n_actions < mi:
            raise ValueError(f"cannot shrink the network from ({li}, {mi}) to ({n_inputs}, {n_actions})")
        if (n_inputs, n_actions) == (li, mi):
            return
        old = list(self.parameters())
        with torch.inference_mode(False), torch.no_grad():
            self._grow_params(self.weights, self.biases, n_inputs, n_actions)
        self._cache_parameters()
        self._regrow_optimizer(old)

    @staticmethod
    def _pad(t: Tensor, shape: Sequence[int]) -> Tensor:
        """``t`` in the leading block of a zero tensor of ``shape``."""
        out = t.new_zeros(tuple(shape))
        out[tuple(slice(0, n) for n in t.shape)] = t
        return out

    def _grow_params(self, weights, biases, n_inputs: int, n_actions: int) -> None:
        """Pad the input layer's columns and the output layer's rows (``weights``, ``biases``) with zeros."""
        first = weights[0]
        weights[0] = nn.Parameter(self._pad(first.data, (first.shape[0], n_inputs, first.shape[2])))
        last = weights[-1]
        weights[-1] = nn.Parameter(self._pad(last.data, (*last.shape[:2], n_actions)))
        biases[-1] = nn.Parameter(self._pad(biases[-1].data, (biases[-1].shape[0], n_actions)))

    def _regrow_optimizer(self, old: list[Tensor]) -> None:
        """A new optimiser over the grown parameters, its state (e.g. Adam's moments) padded with zeros."""
        state = self.optimizer.state
        self.optimizer = self._make_optimizer()
        for before, after in zip(old, self.parameters(), strict=True):
            if before in state:
                self.optimizer.state[after] = {
                    k: self._pad(v, after.shape) if isinstance(v, Tensor) and v.shape == before.shape else v
                    for k, v in state[before].items()
                }

    # ----------------------------------------------------------------------------------------- compute
    def forward(self, sensation: Tensor, weights=None, biases=None) -> Tensor:
        """Q for ``[B, L]`` or ``[B, n, L]`` sensations (``[B, M]`` / ``[B, n, M]``)."""
        if weights is None:
            weights, biases = self._w, self._b
        h = sensation if sensation.dim() == 3 else sensation.unsqueeze(1)
        for w, b in zip(weights[:-1], biases[:-1], strict=True):
            h = self._act(torch.baddbmm(b.unsqueeze(1), h, w))
        h = torch.baddbmm(biases[-1].unsqueeze(1), h, weights[-1])
        return h if sensation.dim() == 3 else h.squeeze(1)

    def q_values(self, sensation: Tensor) -> Tensor:
        with torch.no_grad():
            return self(sensation)

    @staticmethod
    def best(q: Tensor, available: Tensor) -> Tensor:
        """max over the available actions (additive mask), 0 where none is available or known."""
        if q.shape[-1] == 0:
            return q.new_zeros(q.shape[:-1])
        return (q + available).amax(-1).nan_to_num(neginf=0.0)

    def loss(self, previous, action, reward, sensation, available, active) -> Tensor:
        """Σ over robots of ½(T − Q(S, a))² for this step's transition (T without gradient)."""
        with torch.no_grad():
            target = reward + self.gamma * self.best(self(sensation), available)
        q = self(previous).gather(1, action.clamp(min=0).unsqueeze(1)).squeeze(1)
        return (0.5 * (target - q).square() * active).sum(), (target - q).detach()

    def learn(self, previous, action, reward, sensation, available, active) -> tuple[Tensor, Tensor]:
        if self.n_actions == 0:
            q = self.q_values(sensation)
            return q, torch.where(active, torch.zeros_like(reward), float("nan"))
        if self.fast:
            with torch.inference_mode(False), torch.no_grad():
                td = self._learn_fast(previous, action, reward, sensation, available, active & (action >= 0))
        else:
            with torch.inference_mode(False), torch.enable_grad():
                # own copies: tensors made under inference_mode cannot be saved for backward
                args = [t.clone() for t in (previous, action, reward, sensation, available, active)]
                args[-1] = args[-1] & (args[1] >= 0)
                loss, td = self.loss(*args)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
        return self.q_values(sensation), torch.where(active, td, float("nan"))

    # ----------------------------------------------------------------------------------------- fast path
    def _learn_fast(self, previous, action, reward, sensation, available, active) -> Tensor:
        """:meth:`loss`, its backward pass and the optimiser step without autograd: returns the TD error."""
        target = reward + self.gamma * self.best(self(sensation), available)
        hs = self._layers(previous.unsqueeze(1))
        a = action.clamp(min=0).unsqueeze(1)
        q = hs[-1].squeeze(1).gather(1, a).squeeze(1)
        diff = target - q
        grad_q = self._loss_grad(diff, active)
        self._step(self._backward(hs, grad_q.new_zeros(hs[-1].shape[0], hs[-1].shape[2]).scatter_add_(
            1, a, grad_q.unsqueeze(1)).unsqueeze(1)))
        return diff

    def _layers(self, h: Tensor) -> list[Tensor]:
        """Every layer's output for ``[B, n, L]`` inputs (the input first): what the backward pass reads."""
        return self._run_layers(h, self._w, [b.unsqueeze(1) for b in self._b])

    def _run_layers(self, h: Tensor, weights: Sequence[Tensor], biases: Sequence[Tensor]) -> list[Tensor]:
        """:meth:`_layers` with the given weights and ``[B, 1, ·]`` bias views (DQN: its target network)."""
        hs, last = [h], len(weights) - 1
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            h = self._act(h) if i < last else h
            hs.append(h)
        return hs

    @staticmethod
    def _loss_grad(diff: Tensor, weight: Tensor) -> Tensor:
        """d/dQ of Σ ½(T − Q)²·weight, in autograd's order of operations (sum, mul, mul ½, square, sub)."""
        w = weight if weight.dtype == diff.dtype else weight.to(diff.dtype)
        return -((w * 0.5) * (diff * 2.0))

    def _backward(self, hs: list[Tensor], grad: Tensor) -> list[Tensor]:
        """Gradients of every parameter (in :meth:`parameters` order) from d loss / d output ``[B, n, M]``:
        autograd's formulas for ``baddbmm`` and the activations, by the same kernels."""
        n_layers = len(self._w)
        gw: list[Tensor] = [grad] * n_layers
        gb: list[Tensor] = [grad] * n_layers
        for i in range(n_layers - 1, -1, -1):
            if i < n_layers - 1:
                grad = self._act_backward(grad, hs[i + 1])
            gw[i] = hs[i].transpose(1, 2).bmm(grad)
            gb[i] = grad.squeeze(1) if grad.shape[1] == 1 else grad.sum(1)
            if i > 0:
                grad = grad.bmm(self._w[i].transpose(1, 2))
        return [*gw, *gb]

    def _step(self, grads: list[Tensor]) -> None:
        """``self.optimizer.step()`` for these gradients, as torch.optim's single-tensor SGD or Adam computes
        it (same bits), by ``torch._foreach_*`` calls on the optimiser's own state."""
        params = self._params
        group = self.optimizer.param_groups[0]
        lr = group["lr"]
        if self.optimizer_name == "sgd":
            torch._foreach_add_(params, grads, alpha=-lr)
            return
        beta1, beta2 = group["betas"]
        state = self.optimizer.state
        for p in params:
            if len(state[p]) == 0:  # Adam's lazy state, as torch.optim.Adam makes it
                state[p]["step"] = torch.tensor(0.0, dtype=_scalar_dtype())
                state[p]["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                state[p]["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        states = [state[p] for p in params]
        steps = [st["step"] for st in states]
        exp_avgs, exp_avg_sqs = [st["exp_avg"] for st in states], [st["exp_avg_sq"] for st in states]
        torch._foreach_add_(steps, 1)
        torch._foreach_lerp_(exp_avgs, grads, 1 - beta1)
        torch._foreach_mul_(exp_avg_sqs, beta2)
        torch._foreach_addcmul_(exp_avg_sqs, grads, grads, value=1 - beta2)
        step = steps[0].item()  # every parameter is stepped together: one count for all
        denom = torch._foreach_sqrt(exp_avg_sqs)
        torch._foreach_div_(denom, (1 - beta2**step) ** 0.5)
        torch._foreach_add_(denom, group["eps"])
        torch._foreach_addcdiv_(params, exp_avgs, denom, value=-(lr / (1 - beta1**step)))

    # ----------------------------------------------------------------------------------------- state
    def get_extra_state(self) -> dict:
        return {"optimizer": self.optimizer.state_dict()}

    def set_extra_state(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
