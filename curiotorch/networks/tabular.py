"""A Q-table over discretised sensations: the table-based motivated RL the paper's network replaced
(docs/agent.md)."""

from __future__ import annotations

import torch
from torch import Tensor

from curiotorch.learning import QNetwork
from curiotorch.parts import check_number


class TabularQ(QNetwork):
    """Tabular Q-learning, batched: each robot has its own table of visited states.

    A state is the sensation with every label's normalised value cut into ``bins`` equal bins of [0, 1]
    (bin(s) = min(⌊s·bins⌋, bins − 1)); its code is Σ_n bin_n·K_n (wrapping int64) with a fixed random key
    K_n per label, so a new label reading 0 leaves every old state's code, and so its Q-values, unchanged.
    Update: Q(S, a) ← Q(S, a) + α(R + γ max_a' Q(S', a') − Q(S, a)) over the actions available at S'.

    The table grows as states are seen (rows double, from 64) up to ``max_states`` rows per robot. At the
    bound a new state takes the row of the robot's least recently visited state (its Q-values restart at
    0): memory stays bounded and what is visited often is kept.
    """

    def __init__(
        self,
        batch_size: int,
        alpha: float = 0.5,
        gamma: float = 0.9,
        bins: int = 4,
        max_states: int = 4096,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.alpha = check_number("alpha", alpha, 0.0, 1.0, lo_open=True)
        self.gamma = check_number("gamma", gamma, 0.0, 1.0)
        self.bins = check_number("bins", bins, 1, 1 << 20, integer=True)
        self.max_states = check_number("max_states", max_states, 2, 1 << 24, integer=True)
        b, rows = int(batch_size), min(64, self.max_states)
        self.register_buffer("q", torch.zeros(b, rows, 0, dtype=dtype))  # Q per (state row, action)
        self.register_buffer("codes", torch.zeros(b, rows, dtype=torch.long))  # state code of each row
        self.register_buffer("visited", torch.full((b, rows), -1, dtype=torch.long))  # last visit; −1: free
        self.register_buffer("keys", torch.zeros(0, dtype=torch.long))  # K_n per label
        self.register_buffer("clock", torch.zeros((), dtype=torch.long))
        self.register_buffer("last_row", torch.zeros(b, dtype=torch.long))  # row of S(t−1)

    @property
    def n_inputs(self) -> int:  # type: ignore[override]
        return self.keys.numel()

    @property
    def n_actions(self) -> int:  # type: ignore[override]
        return self.q.shape[2]

    @property
    def n_states(self) -> Tensor:
        """States in each robot's table, ``[B]``."""
        return (self.visited >= 0).sum(1)

    def grow(self, n_inputs: int, n_actions: int) -> None:
        li, mi = self.n_inputs, self.n_actions
        if n_inputs < li or n_actions < mi:
            raise ValueError(f"cannot shrink the table from ({li}, {mi}) to ({n_inputs}, {n_actions})")
        if n_inputs > li:
            new = [_label_key(n) for n in range(li, n_inputs)]
            self.keys = torch.cat([self.keys, torch.tensor(new, dtype=torch.long)])
        if n_actions > mi:
            q = self.q.new_zeros(*self.q.shape[:2], n_actions)
            q[..., :mi] = self.q
            self.q = q

    def code(self, sensation: Tensor) -> Tensor:
        """The state code of each robot's sensation, ``[B]`` int64."""
        bins = (sensation * self.bins).floor().clamp(0, self.bins - 1).long()
        return (bins * self.keys).sum(1)

    def _hits(self, code: Tensor) -> Tensor:
        return (self.codes == code.unsqueeze(1)) & (self.visited >= 0)

    def _rows(self, sensation: Tensor) -> Tensor:
        """The table row of each robot's state, adding states not seen before (``[B]``)."""
        code = self.code(sensation)
        hit = self._hits(code)
        found = hit.any(1)
        self.clock += 1
        if not bool(found.all()):
            full = ~(self.visited < 0).any(1)
            if bool((full & ~found).any()) and self.codes.shape[1] < self.max_states:
                self._double()
            b = (~found).nonzero().squeeze(1)
            rows = self.visited[b].argmin(1)  # a free row (visit −1) first, else the least recently visited
            self.codes[b, rows] = code[b]
            self.q[b, rows] = 0
            self.visited[b, rows] = self.clock
            hit = self._hits(code)
        row = hit.long().argmax(1)
        self.visited[torch.arange(row.numel()), row] = self.clock
        return row

    def _double(self) -> None:
        b, rows, m = self.q.shape
        grown = min(2 * rows, self.max_states)
        q = self.q.new_zeros(b, grown, m)
        q[:, :rows] = self.q
        codes = self.codes.new_zeros(b, grown)
        codes[:, :rows] = self.codes
        visited = self.visited.new_full((b, grown), -1)
        visited[:, :rows] = self.visited
        self.q, self.codes, self.visited = q, codes, visited

    def q_values(self, sensation: Tensor) -> Tensor:
        code = self.code(sensation)
        hit = (self.codes == code.unsqueeze(1)) & (self.visited >= 0)
        q = self.q[torch.arange(code.numel()), hit.long().argmax(1)]
        return torch.where(hit.any(1, keepdim=True), q, torch.zeros_like(q))

    def observe(self, sensation: Tensor) -> Tensor:
        self.last_row = self._rows(sensation)
        return self.q[torch.arange(self.last_row.numel()), self.last_row]

    def learn(self, previous, action, reward, sensation, available, active) -> tuple[Tensor, Tensor]:
        robots = torch.arange(reward.numel())
        row = self._rows(sensation)  # may reuse a row: S(t−1)'s is the most recently visited, never taken
        q_next = self.q[robots, row]
        if self.n_actions == 0:
            self.last_row = row
            return q_next, torch.where(active, torch.zeros_like(reward), float("nan"))
        best = (q_next + available).amax(1).nan_to_num(neginf=0.0)
        target = reward + self.gamma * best
        a = action.clamp(min=0)
        taken = active & (action >= 0)
        q_sa = self.q[robots, self.last_row, a]
        td = target - q_sa
        self.q[robots, self.last_row, a] = torch.where(taken, q_sa + self.alpha * td, q_sa)
        self.last_row = row
        return self.q[robots, row], torch.where(active, td, float("nan"))


def _label_key(n: int) -> int:
    """K_n: a fixed pseudo-random int64 for label n (the same in every run and robot)."""
    g = torch.Generator().manual_seed(0x7AB1E + n)
    return int(torch.randint(-(1 << 62), 1 << 62, (1,), generator=g))
