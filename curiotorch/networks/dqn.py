"""Deep Q-learning: the growing MLP with a TorchRL replay buffer and a target network (docs/agent.md)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict

from curiotorch.networks.mlp import GrowingMLPQ
from curiotorch.parts import check_number
from curiotorch.rng import CounterRNG


class DQN(GrowingMLPQ):
    """DQN (Mnih et al. 2015) on the growing MLP: every step stores the transition and replays a minibatch.

    Transitions (S, a, R, S', actions available at S', active) go into a TorchRL
    ``ReplayBuffer(storage=LazyTensorStorage(capacity · B))``, robot b of step k in row
    ``(k mod capacity)·B + b``. Rows are padded to ``max_labels`` labels and ``max_actions`` actions, so a
    transition stored before a growth stays usable: a label that appeared later reads 0 in it (as in the
    agent's masked sensation), an action that appeared later was not available. Each step replays
    ``minibatch`` of robot b's stored transitions, drawn from the robot's own counter-based stream (so a
    batch learns what its robots learn alone, and a resumed run replays what the uninterrupted run would;
    the buffer's own samplers use torch's global generator). Loss: mean over the minibatch of
    ½(T − Q(S, a))², T = R + γ max_a' Q_target(S', a'); the target network is a copy of the online one,
    refreshed every ``target_every`` steps.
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
        from torchrl.data import LazyTensorStorage, ReplayBuffer

        self.capacity = check_number("capacity", capacity, 1, 1 << 24, integer=True)
        self.minibatch = check_number("minibatch", minibatch, 1, 1 << 16, integer=True)
        self.target_every = check_number("target_every", target_every, 1, integer=True)
        self.max_labels = check_number("max_labels", max_labels, 1, 1 << 16, integer=True)
        self.max_actions = check_number("max_actions", max_actions, 1, 1 << 16, integer=True)
        seeds = list(range(batch_size)) if seeds is None else [int(s) for s in seeds]
        self.replay_rng = CounterRNG([s * 1_000_003 + 0x52504C for s in seeds])
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(self.capacity * self.batch_size))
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

    def _rows(self, previous, action, reward, sensation, available, active) -> TensorDict:
        """This step's transitions as B padded rows."""
        b, lw, mw = self.batch_size, self.max_labels, self.max_actions
        return TensorDict(
            {
                "s": self._pad(previous, (b, lw)),
                "a": action.clone(),
                "r": reward.clone(),
                "s2": self._pad(sensation, (b, lw)),
                "avail2": self._pad(available == 0, (b, mw)),
                "active": active & (action >= 0),
            },
            batch_size=[b],
        )

    def _store(self, rows: TensorDict) -> None:
        storage, b = self.buffer.storage, self.batch_size
        if len(storage) == 0:  # allocate every row once, so that any row index can be read back
            total = self.capacity * b
            storage.set(torch.arange(total), rows[torch.zeros(total, dtype=torch.long)])
        slot = int(self.stored) % self.capacity
        storage.set(torch.arange(slot * b, (slot + 1) * b), rows)
        self.stored += 1

    def _sample(self) -> TensorDict:
        """``minibatch`` of each robot's stored transitions: a ``[B, minibatch]`` TensorDict."""
        b, n = self.batch_size, min(int(self.stored), self.capacity)
        u = self.replay_rng.uniform(int(self.updates), self.minibatch)  # [B, k] in [0, 1)
        oldest = int(self.stored) - n
        steps = oldest + (u * n).long().clamp_(max=n - 1)
        rows = (steps % self.capacity) * b + torch.arange(b).unsqueeze(1)
        return self.buffer[rows.flatten()].reshape(b, self.minibatch)

    def loss(self, previous, action, reward, sensation, available, active):
        self._store(self._rows(previous, action, reward, sensation, available, active))
        batch = self._sample()
        li, mi = self.n_inputs, self.n_actions
        s, s2 = batch["s"][..., :li].to(self.dtype), batch["s2"][..., :li].to(self.dtype)
        avail = torch.where(batch["avail2"][..., :mi], 0.0, float("-inf")).to(self.dtype)
        with torch.no_grad():
            q2 = self(s2, self.target_weights, self.target_biases)
            target = batch["r"] + self.gamma * self.best(q2, avail)
        q = self(s).gather(2, batch["a"].clamp(min=0).unsqueeze(2)).squeeze(2)
        weight = batch["active"].to(self.dtype) / self.minibatch
        loss = (0.5 * (target - q).square() * weight).sum()
        with torch.no_grad():  # this step's own TD error, reported in the trace
            q_next = self(sensation, self.target_weights, self.target_biases)
            own = reward + self.gamma * self.best(q_next, available)
            td = own - self(previous).gather(1, action.clamp(min=0).unsqueeze(1)).squeeze(1)
        self.updates += 1
        if int(self.updates) % self.target_every == 0:
            self.target_weights = [w.detach().clone() for w in self.weights]
            self.target_biases = [b.detach().clone() for b in self.biases]
        return loss, td

    # ----------------------------------------------------------------------------------------- state
    def get_extra_state(self) -> dict:
        n = min(int(self.stored), self.capacity) * self.batch_size
        rows = self.buffer.storage.get(torch.arange(n)) if n else None
        return {
            **super().get_extra_state(),
            "target_weights": [w.clone() for w in self.target_weights],
            "target_biases": [b.clone() for b in self.target_biases],
            "replay": {k: v.clone() for k, v in rows.items()} if rows is not None else None,
        }

    def set_extra_state(self, state: dict) -> None:
        super().set_extra_state(state)
        self.target_weights = [w.clone() for w in state["target_weights"]]
        self.target_biases = [b.clone() for b in state["target_biases"]]
        self.buffer.empty()
        replay = state["replay"]
        if replay is not None:
            rows = TensorDict(replay, batch_size=[next(iter(replay.values())).shape[0]])
            self._store_rows(rows)

    def _store_rows(self, rows: TensorDict) -> None:
        """Put saved rows back at the same row indices (0..n−1), the rest allocated."""
        total = self.capacity * self.batch_size
        full = rows[torch.zeros(total, dtype=torch.long)].clone()
        full[: rows.shape[0]] = rows
        self.buffer.storage.set(torch.arange(total), full)

