"""A growing multi-layer perceptron Q-network trained online by autograd (docs/agent.md).

One MLP per robot, batched (every weight has a leading robot dimension, layers are ``bmm``), so robot b of a
batch learns exactly what it would learn alone (up to float rounding of the batched kernels).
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
OPTIMIZERS = {"sgd": torch.optim.SGD, "adam": torch.optim.Adam}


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
        self._act = HIDDEN_ACTIVATIONS[self.activation]
        self.optimizer = self._make_optimizer()

    # ----------------------------------------------------------------------------------------- shape
    @property
    def n_inputs(self) -> int:  # type: ignore[override]
        return self.weights[0].shape[1]

    @property
    def n_actions(self) -> int:  # type: ignore[override]
        return self.weights[-1].shape[2]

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
        weights = self.weights if weights is None else weights
        biases = self.biases if biases is None else biases
        h = sensation if sensation.dim() == 3 else sensation.unsqueeze(1)
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            h = torch.baddbmm(b.unsqueeze(1), h, w)
            if i < len(weights) - 1:
                h = self._act(h)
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
        with torch.inference_mode(False), torch.enable_grad():
            # own copies: tensors made under inference_mode cannot be saved for backward
            args = [t.clone() for t in (previous, action, reward, sensation, available, active)]
            args[-1] = args[-1] & (args[1] >= 0)
            loss, td = self.loss(*args)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
        return self.q_values(sensation), torch.where(active, td, float("nan"))

    # ----------------------------------------------------------------------------------------- state
    def get_extra_state(self) -> dict:
        return {"optimizer": self.optimizer.state_dict()}

    def set_extra_state(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
