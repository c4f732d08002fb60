"""Deep Q-learning: the growing MLP with a replay buffer and a target network (docs/agent.md)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from curiotorch.networks.mlp import GrowingMLPQ
from curiotorch.parts import check_number
from curiotorch.rng import CounterRNG


class DQN(GrowingMLPQ):
    """DQN (Mnih et al. 2015) on the growing MLP: every step stores the transition and replays a minibatch.

    Transitions (S, a, R, S', actions available at S', active) go into a replay storage of ``capacity · B``
    rows, robot b of step k in row ``(k mod capacity)·B + b``: one preallocated tensor (:attr:`table`, every
    field in the agent's dtype, see :meth:`_columns`) written and read by index (TorchRL's ``ReplayBuffer``
    cost more in its TensorDict indexing than the whole MLP step; the rows and their order are the same).
    Rows are padded to ``max_labels`` labels and ``max_actions`` actions, so a transition stored before a
    growth stays usable: a label that appeared later reads 0 in it (as in the agent's masked sensation), an
    action that appeared later was not available. Each step replays ``minibatch`` of robot b's stored
    transitions, drawn from the robot's own counter-based stream (so a batch learns what its robots learn
    alone, and a resumed run replays what the uninterrupted run would; TorchRL's samplers use torch's global
    generator). Loss: mean over the minibatch of ½(T − Q(S, a))², T = R + γ max_a' Q_target(S', a'); the
    target network is a copy of the online one, refreshed every ``target_every`` steps.
    """

    def __init__(
        self,
        batch_size: int,
        hidden: Sequence[int] = (16,),
        activation: str = "tanh",
        optimizer: str = "sgd",
        lr: float = 0.05,
        gamma: float = 0.9,
        init_scale: float = 1.0,
        capacity: int = 1000,
        minibatch: int = 8,
        target_every: int = 50,
        max_labels: int = 32,
        max_actions: int = 16,
        dtype: torch.dtype = torch.float32,
        seeds: Sequence[int] | None = None,
    ) -> None:
        super().__init__(batch_size, hidden, activation, optimizer, lr, gamma, init_scale, dtype, seeds)
        self.capacity = check_number("capacity", capacity, 1, 1 << 24, integer=True)
        self.minibatch = check_number("minibatch", minibatch, 1, 1 << 16, integer=True)
        self.target_every = check_number("target_every", target_every, 1, integer=True)
        self.max_labels = check_number("max_labels", max_labels, 1, 1 << 16, integer=True)
        self.max_actions = check_number("max_actions", max_actions, 1, 1 << 16, integer=True)
        seeds = list(range(batch_size)) if seeds is None else [int(s) for s in seeds]
        self.replay_rng = CounterRNG([s * 1_000_003 + 0x52504C for s in seeds])
        self.table = torch.zeros(0, dtype=dtype)  # [capacity·B, row], allocated at the first store
        self._robots = torch.arange(self.batch_size).unsqueeze(1)
        self.register_buffer("stored", torch.zeros((), dtype=torch.long))  # steps stored so far
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))  # learn() calls so far
        self.dtype = dtype
        self.target_weights = [w.detach().clone() for w in self.weights]
        self.target_biases = [b.detach().clone() for b in self.biases]

    def grow(self, n_inputs: int, n_actions: int) -> None:
        if n_inputs > self.max_labels or n_actions > self.max_actions:
            raise ValueError(
                f"dqn: {n_inputs} labels / {n_actions} actions exceed max_labels={self.max_labels} / "
                f"max_actions={self.max_actions} (the replay rows' width): raise them in the network config"
            )
        super().grow(n_inputs, n_actions)
        with torch.inference_mode(False), torch.no_grad():
            w, b = list(self.target_weights), list(self.target_biases)
            w[0] = self._pad(w[0], (w[0].shape[0], n_inputs, w[0].shape[2]))
            w[-1] = self._pad(w[-1], (*w[-1].shape[:2], n_actions))
            b[-1] = self._pad(b[-1], (b[-1].shape[0], n_actions))
            self.target_weights, self.target_biases = w, b

    def _columns(self) -> dict[str, slice]:
        """Each field's columns in a replay row: S, S' (``max_labels`` each), the additive mask of the actions
        available at S' (``max_actions``: 0 available, −inf not), R, a, active (1 or 0): one column each."""
        lw, mw = self.max_labels, self.max_actions
        end = 2 * lw + mw
        return {"s": slice(0, lw), "s2": slice(lw, 2 * lw), "avail2": slice(2 * lw, end),
                "r": slice(end, end + 1), "a": slice(end + 1, end + 2), "active": slice(end + 2, end + 3)}

    def _store(self, previous, action, reward, sensation, available, active) -> None:
        """Write this step's B transitions into their rows, padded with zeros."""
        b, lw, mw = self.batch_size, self.max_labels, self.max_actions
        if self.table.shape[0] == 0:  # every row allocated once, so that any row index can be read back
            self.table = torch.zeros(self.capacity * b, 2 * lw + mw + 3, dtype=self.dtype)
        slot = int(self.stored) % self.capacity
        rows = self.table[slot * b : (slot + 1) * b]
        li, mi, end = previous.shape[1], available.shape[1], 2 * lw + mw
        rows.zero_()
        rows[:, 2 * lw + mi : end] = float("-inf")  # actions not known yet: not available
        rows[:, :li] = previous
        rows[:, lw : lw + li] = sensation
        rows[:, 2 * lw : 2 * lw + mi] = available
        rows[:, end] = reward
        rows[:, end + 1] = action
        rows[:, end + 2] = active & (action >= 0)
        self.stored += 1

    def _sample(self) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``minibatch`` of each robot's stored transitions: S, S' ``[B, k, L]``, the additive mask of the
        actions available at S' ``[B, k, M]``, R, a, active (1 or 0, the agent's dtype) ``[B, k]``."""
        b, n = self.batch_size, min(int(self.stored), self.capacity)
        u = self.replay_rng.uniform(int(self.updates), self.minibatch)  # [B, k] in [0, 1)
        oldest = int(self.stored) - n
        steps = oldest + (u * n).long().clamp_(max=n - 1)
        rows = ((steps % self.capacity) * b + self._robots).flatten()
        batch = self.table.index_select(0, rows).reshape(b, self.minibatch, -1)
        li, mi, lw = self.n_inputs, self.n_actions, self.max_labels
        end = 2 * lw + self.max_actions
        return (batch[..., :li], batch[..., lw : lw + li], batch[..., 2 * lw : 2 * lw + mi], batch[..., end],
                batch[..., end + 1].long(), batch[..., end + 2])

    def _own_td(self, previous, action, reward, sensation, available) -> Tensor:
        """This step's own TD error (reported in the trace), under the weights before the update."""
        q_next = self(sensation, self.target_weights, self.target_biases)
        own = reward + self.gamma * self.best(q_next, available)
        return own - self(previous).gather(1, action.clamp(min=0).unsqueeze(1)).squeeze(1)

    def _after_update(self) -> None:
        self.updates += 1
        if int(self.updates) % self.target_every == 0:
            self.target_weights = [w.detach().clone() for w in self._w]
            self.target_biases = [b.detach().clone() for b in self._b]

    def loss(self, previous, action, reward, sensation, available, active):
        self._store(previous, action, reward, sensation, available, active)
        s, s2, avail, r, a, taken = self._sample()
        with torch.no_grad():
            q2 = self(s2, self.target_weights, self.target_biases)
            target = r + self.gamma * self.best(q2, avail)
        q = self(s).gather(2, a.clamp(min=0).unsqueeze(2)).squeeze(2)
        weight = taken / self.minibatch
        loss = (0.5 * (target - q).square() * weight).sum()
        with torch.no_grad():
            td = self._own_td(previous, action, reward, sensation, available)
        self._after_update()
        return loss, td

    def _learn_fast(self, previous, action, reward, sensation, available, active) -> Tensor:
        """:meth:`loss`, its backward pass and the optimiser step without autograd (same bits)."""
        self._store(previous, action, reward, sensation, available, active)
        s, s2, avail, r, a, taken = self._sample()
        target = r + self.gamma * self.best(self(s2, self.target_weights, self.target_biases), avail)
        hs = self._layers(s)
        a = a.clamp(min=0).unsqueeze(2)
        q = hs[-1].gather(2, a).squeeze(2)
        grad_q = self._loss_grad(target - q, taken / self.minibatch)
        td = self._own_td(previous, action, reward, sensation, available)
        self._after_update()  # as in the reference: a target refresh copies the weights before this update
        self._step(self._backward(hs, torch.zeros_like(hs[-1]).scatter_add_(2, a, grad_q.unsqueeze(2))))
        return td

    # ----------------------------------------------------------------------------------------- state
    def get_extra_state(self) -> dict:
        n = min(int(self.stored), self.capacity) * self.batch_size
        replay = None
        if n:  # field by field, as TorchRL's storage kept them
            rows = self.table[:n]
            replay = {k: rows[:, c].clone() for k, c in self._columns().items()}
            replay.update(a=replay["a"][:, 0].long(), r=replay["r"][:, 0], avail2=replay["avail2"] == 0,
                          active=replay["active"][:, 0] > 0.5)
        return {
            **super().get_extra_state(),
            "target_weights": [w.clone() for w in self.target_weights],
            "target_biases": [b.clone() for b in self.target_biases],
            "replay": replay,
        }

    def set_extra_state(self, state: dict) -> None:
        super().set_extra_state(state)
        self.target_weights = [w.clone() for w in state["target_weights"]]
        self.target_biases = [b.clone() for b in state["target_biases"]]
        self.table = torch.zeros(0, dtype=self.dtype)
        replay = state["replay"]
        if replay is not None:  # the saved rows back at row indices 0..n−1, the rest allocated
            lw, mw = self.max_labels, self.max_actions
            self.table = torch.zeros(self.capacity * self.batch_size, 2 * lw + mw + 3, dtype=self.dtype)
            n = replay["s"].shape[0]
            for k, c in self._columns().items():
                v = replay[k].reshape(n, -1)
                self.table[:n, c] = torch.where(v, 0.0, float("-inf")) if k == "avail2" else v.to(self.dtype)
