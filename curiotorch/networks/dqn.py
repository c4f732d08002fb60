"""Deep Q-learning: the growing MLP with a replay buffer and a target network (docs/agent.md)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from curiotorch.networks.mlp import GrowingMLPQ
from curiotorch.parts import check_number
from curiotorch.rng import CounterRNG


@dataclass
class _Host:
    """What :class:`DQN` reads and writes every step, as plain Python objects outside the module's
    attributes (assigning one costs ``nn.Module.__setattr__``, reading a 0-dim buffer a tensor call)."""

    stored: int = 0  # DQN.stored and DQN.updates as Python ints (the buffers hold the same, set in place)
    updates: int = 0
    memo: tuple | None = None  # the last q_values() call: see DQN._q_before
    online: tuple = ((), ())  # the online network's biases and their [B, 1, ·] views: DQN._layers
    target: tuple = ((), (), ())  # the target network's weights, biases, and their views
    rows: tuple = (0, 0, None)  # the first update, stored − updates, the replayed rows: DQN._replay_rows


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

    The TD error reported for this step's own transition needs Q(S(t−1), ·) under the weights before the
    update: the Q-values :meth:`q_values` returned for S(t−1) on the step before, under the same weights,
    so they are reused when nothing they depend on changed since (the same sensation tensor, the same
    parameters, no in-place change to either or to the Q-values: the same bits as computing them again).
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
        # steps stored and learn() calls so far, counted in self._host and set here in place at every change,
        # read back when a state is loaded (not inference tensors: those stay read-only)
        with torch.inference_mode(False):
            self.register_buffer("stored", torch.zeros((), dtype=torch.long))
            self.register_buffer("updates", torch.zeros((), dtype=torch.long))
        self._host = _Host()
        self._padding_key, self._padding = (-1, -1), (self.table, self.table)  # see _pads
        # a replayed transition's weight in the loss, stored in its row: 1/minibatch if active, else 0
        self._loss_weights = (torch.ones((), dtype=dtype) / self.minibatch, torch.zeros((), dtype=dtype))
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
        available at S' (``max_actions``: 0 available, −inf not), R, active (as the transition's weight in
        the loss: 1/``minibatch``, or 0), a: one column each (in the order of the saved state's fields)."""
        lw, mw = self.max_labels, self.max_actions
        end = 2 * lw + mw
        return {"s": slice(0, lw), "s2": slice(lw, 2 * lw), "avail2": slice(2 * lw, end),
                "r": slice(end, end + 1), "a": slice(end + 2, end + 3), "active": slice(end + 1, end + 2)}

    def _pads(self, li: int, mi: int) -> tuple[Tensor, Tensor]:
        """What fills a row after ``li`` labels (zeros, ``[B, max_labels − li]``) and after ``mi`` actions
        (−inf: not known yet, so not available, ``[B, max_actions − mi]``); made again only after a growth."""
        if self._padding_key != (li, mi):
            b, dtype = self.batch_size, self.dtype
            self._padding_key = (li, mi)
            self._padding = (torch.zeros(b, self.max_labels - li, dtype=dtype),
                             torch.full((b, self.max_actions - mi), float("-inf"), dtype=dtype))
        return self._padding

    def _store(self, previous, action, reward, sensation, available, active) -> None:
        """Write this step's B transitions into their rows, padded (``active`` is already false where no
        action was taken: :meth:`learn` passes it so)."""
        b, lw, mw = self.batch_size, self.max_labels, self.max_actions
        if self.table.shape[0] == 0:  # every row allocated once, so that any row index can be read back
            self.table = torch.zeros(self.capacity * b, 2 * lw + mw + 3, dtype=self.dtype)
        slot = self._host.stored % self.capacity
        zeros, unknown = self._pads(previous.shape[1], available.shape[1])
        # R, the weight, a (as the table's dtype: cat's own cast costs more)
        last = torch.stack([reward, torch.where(active, *self._loss_weights), action.to(self.dtype)], 1)
        torch.cat([previous, zeros, sensation, zeros, available, unknown, last], 1,
                  out=self.table[slot * b : (slot + 1) * b])  # one copy into the rows
        self._host.stored += 1
        self.stored.fill_(self._host.stored)  # the buffer kept equal, in place (no Module.__setattr__)

    def _sample(self) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``minibatch`` of each robot's stored transitions: S, S' ``[B, k, L]``, the additive mask of the
        actions available at S' ``[B, k, M]``, R and the weight in the loss (1/k if active, else 0)
        ``[B, k]``, and a as an index ``[B, k, 1]`` (int64, 0 where no action was taken)."""
        batch = self.table.index_select(0, self._replay_rows()).view(self.batch_size, self.minibatch, -1)
        li, mi, lw, mw = self._w[0].shape[1], self._w[-1].shape[2], self.max_labels, self.max_actions
        widths = [li, lw - li, li, lw - li, mi, mw - mi, 2, 1]  # the fields and their padding (_columns)
        s, _, s2, _, avail, _, rw, a = batch.split_with_sizes(widths, 2)
        return s, s2, avail, *rw.unbind(2), a.clamp(min=0).long()

    def _replay_rows(self) -> Tensor:
        """The rows this update replays, ``[B·k]`` robot by robot: draw j of update t of robot r, u in [0, 1),
        picks step ``stored − n + ⌊u·n⌋`` of the n = min(stored, capacity) kept, in row (step mod capacity)·B
        + r. Computed for a block of updates at once, as one store per update (what :meth:`learn` does)
        makes ``stored`` known ahead; a block is made again when that does not hold."""
        host = self._host
        t, stored = host.updates, host.stored
        start, offset, rows = host.rows
        if rows is None or not (0 <= t - start < rows.shape[0] and stored - t == offset):
            b, k, capacity = self.batch_size, self.minibatch, self.capacity
            steps = max(1, min(256, (1 << 16) // (b * k)))
            u = self.replay_rng.draws(t, steps, k)  # [B, steps, k] in [0, 1), as uniform(t + i, k) draws
            counts = torch.arange(stored, stored + steps)  # stored at each update of the block
            n = counts.clamp(max=capacity)
            # u ≤ 1 − 2⁻⁵³, so u·n rounds below n (n < 2⁵³): ⌊u·n⌋ needs no clamp
            picked = (u * n.to(torch.float64).unsqueeze(1)).long().add_((counts - n).unsqueeze(1)) % capacity
            rows = (picked * b + self._robots.unsqueeze(2)).transpose(0, 1).reshape(steps, b * k)
            start, host.rows = t, (t, stored - t, rows)
        return rows[t - start]

    def _layers(self, h: Tensor, target: bool = False) -> list[Tensor]:
        """Every layer's output for ``[B, n, L]`` inputs, of the online network or the ``target`` one: what
        :meth:`forward` computes, by the same kernels on the same tensors, with the biases' ``[B, 1, ·]``
        views made once (per growth, per target refresh) instead of at every call."""
        host = self._host
        if target:
            weights, biases, views = host.target
            if weights is not self.target_weights or biases is not self.target_biases:
                weights, biases = self.target_weights, self.target_biases
                views = [b.unsqueeze(1) for b in biases]
                host.target = (weights, biases, views)
        else:
            weights, (biases, views) = self._w, host.online
            if biases is not self._b:  # the parameters are updated in place: their views stay current
                views = [b.unsqueeze(1) for b in self._b]
                host.online = (self._b, views)
        return self._run_layers(h, weights, views)

    def _own_td(self, previous, action, reward, sensation, available) -> Tensor:
        """This step's own TD error (reported in the trace), under the weights before the update."""
        q_next = self._layers(sensation.unsqueeze(1), target=True)[-1].squeeze(1)
        own = reward + self.gamma * self.best(q_next, available)
        return own - self._q_before(previous).gather(1, action.clamp(min=0).unsqueeze(1)).squeeze(1)

    def _versions(self) -> tuple[int, ...]:
        """The parameters' version counters (torch bumps them at every in-place change)."""
        return tuple([p._version for p in self._params])

    def q_values(self, sensation: Tensor) -> Tensor:
        with torch.no_grad():
            q = self._layers(sensation.unsqueeze(1))[-1].squeeze(1)  # as self(sensation), same bits
        versioned = not (torch.is_inference_mode_enabled() or sensation.is_inference())  # those have none
        self._host.memo = (sensation, sensation._version, self._params, self._versions(), q, q._version) \
            if versioned else None
        return q

    def _q_before(self, previous: Tensor) -> Tensor:
        """Q(previous, ·) under the current weights: the last :meth:`q_values` result when it was for this
        very tensor and neither it, the parameters nor the result changed since; computed otherwise."""
        memo = self._host.memo
        if (memo is not None and memo[0] is previous and memo[1] == previous._version
                and memo[2] is self._params and memo[3] == self._versions() and memo[5] == memo[4]._version):
            return memo[4]
        return self._layers(previous.unsqueeze(1))[-1].squeeze(1)

    def _after_update(self) -> None:
        self._host.updates += 1
        self.updates.fill_(self._host.updates)
        if self._host.updates % self.target_every == 0:
            self.target_weights = [w.detach().clone() for w in self._w]
            self.target_biases = [b.detach().clone() for b in self._b]

    def loss(self, previous, action, reward, sensation, available, active):
        self._store(previous, action, reward, sensation, available, active)
        s, s2, avail, r, weight, a = self._sample()
        with torch.no_grad():
            q2 = self(s2, self.target_weights, self.target_biases)
            target = r + self.gamma * self.best(q2, avail)
        q = self(s).gather(2, a).squeeze(2)
        loss = (0.5 * (target - q).square() * weight).sum()
        with torch.no_grad():
            td = self._own_td(previous, action, reward, sensation, available)
        self._after_update()
        return loss, td

    def _learn_fast(self, previous, action, reward, sensation, available, active) -> Tensor:
        """:meth:`loss`, its backward pass and the optimiser step without autograd (same bits)."""
        self._store(previous, action, reward, sensation, available, active)
        s, s2, avail, r, weight, a = self._sample()
        target = r + self.gamma * self.best(self._layers(s2, target=True)[-1], avail)
        hs = self._layers(s)
        q = hs[-1].gather(2, a).squeeze(2)
        grad_q = self._loss_grad(target - q, weight)
        td = self._own_td(previous, action, reward, sensation, available)
        self._after_update()  # as in the reference: a target refresh copies the weights before this update
        self._step(self._backward(hs, torch.zeros_like(hs[-1]).scatter_add_(2, a, grad_q.unsqueeze(2))))
        return td

    # ----------------------------------------------------------------------------------------- state
    def get_extra_state(self) -> dict:
        n = min(self._host.stored, self.capacity) * self.batch_size
        replay = None
        if n:  # field by field, as TorchRL's storage kept them
            rows = self.table[:n]
            replay = {k: rows[:, c].clone() for k, c in self._columns().items()}
            replay.update(a=replay["a"][:, 0].long(), r=replay["r"][:, 0], avail2=replay["avail2"] == 0,
                          active=replay["active"][:, 0] > 0)
        return {
            **super().get_extra_state(),
            "target_weights": [w.clone() for w in self.target_weights],
            "target_biases": [b.clone() for b in self.target_biases],
            "replay": replay,
        }

    def set_extra_state(self, state: dict) -> None:
        super().set_extra_state(state)
        # load_state_dict copies the buffers before it calls this: the counters, and no stale caches
        self._host = _Host(int(self.stored), int(self.updates))
        self.target_weights = [w.clone() for w in state["target_weights"]]
        self.target_biases = [b.clone() for b in state["target_biases"]]
        self.table = torch.zeros(0, dtype=self.dtype)
        replay = state["replay"]
        if replay is not None:  # the saved rows back at row indices 0..n−1, the rest allocated
            lw, mw = self.max_labels, self.max_actions
            self.table = torch.zeros(self.capacity * self.batch_size, 2 * lw + mw + 3, dtype=self.dtype)
            n = replay["s"].shape[0]
            fill = {"avail2": lambda v: torch.where(v, 0.0, float("-inf")),
                    "active": lambda v: torch.where(v, *self._loss_weights)}
            for k, c in self._columns().items():
                v = replay[k].reshape(n, -1)
                self.table[:n, c] = fill[k](v) if k in fill else v.to(self.dtype)
