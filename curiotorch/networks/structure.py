"""A structure-aware perceptron (paper §5.1: "robots that ... return often to old structures may benefit
from a form of hierarchical learning"; docs/agent.md, docs/experiments.md "Memory").

:class:`StructureQ` is the paper's perceptron with its weights split in two levels: weights shared by every
structure the robot has had, and one residual per structure (a structure = the set of labels present and
actions available). Q(S, a) = g(Σ_n s_n (w_na + r_kna)) for the current structure k; each update
α X g' s_n goes a ``share`` to the shared weights and the rest to k's residual. When a structure returns,
its residual comes back on top of shared weights that kept learning in between (unlike
``agent.structure_memory``, which puts back the whole network as it was left); a new structure starts
from the shared weights alone. ``share=1`` is the paper's perceptron bit for bit; ``share=0`` one
independent perceptron per structure.
"""

from __future__ import annotations

import torch
from torch import Tensor

from curiotorch.learning import GrowingPerceptronQ, activate, activate_derivative, stepwise_derivative
from curiotorch.parts import check_number


class StructureQ(GrowingPerceptronQ):
    """Shared weights plus one residual per structure (see the module docstring), batched over B robots.

    The agent tells it each step's structure with :meth:`structure` (present labels and available actions,
    in vocabulary order) before the update of a(t−1). Structures are numbered as they first appear in any
    robot of the batch (the numbers do not change any robot's values, so robot b of a batch is the single
    robot b); at most ``max_structures``. State: ``shared`` ``[B, L, M]``, ``residual`` ``[B, S, L, M]``,
    ``current`` ``[B]`` and the structures' masks ``known_labels`` ``[S, L]``, ``known_actions`` ``[S, M]``;
    ``weight`` (read by the perceptron's equations) is shared + the current residual.
    """

    def __init__(
        self,
        batch_size: int,
        share: float = 0.5,
        max_structures: int = 64,
        alpha: float = 0.5,
        gamma: float = 0.9,
        activation: str = "linear",
        derivative: str = "stepwise",
        tolerance: float = 1e-6,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__(batch_size, alpha, gamma, activation, derivative, tolerance, dtype)
        self.share = check_number("share", share, 0.0, 1.0)
        self.max_structures = check_number("max_structures", max_structures, 1, integer=True)
        self.register_buffer("shared", torch.zeros(batch_size, 0, 0, dtype=dtype))
        self.register_buffer("residual", torch.zeros(batch_size, 0, 0, 0, dtype=dtype))
        self.register_buffer("current", torch.full((batch_size,), -1, dtype=torch.long))
        self.register_buffer("known_labels", torch.zeros(0, 0, dtype=torch.bool))
        self.register_buffer("known_actions", torch.zeros(0, 0, dtype=torch.bool))
        self._changed = torch.zeros(batch_size, dtype=torch.bool)  # structure changed since the last update

    @property
    def n_structures(self) -> int:
        return self.known_labels.shape[0]

    def grow(self, n_inputs: int, n_actions: int) -> None:
        super().grow(n_inputs, n_actions)
        b, s, li, mi = self.residual.shape
        if (n_inputs, n_actions) != (li, mi):
            shared = self.shared.new_zeros(b, n_inputs, n_actions)
            shared[:, :li, :mi] = self.shared
            self.shared = shared
            res = self.residual.new_zeros(b, s, n_inputs, n_actions)
            res[:, :, :li, :mi] = self.residual
            self.residual = res
            kl = self.known_labels.new_zeros(s, n_inputs)  # new labels: absent in the structures known
            kl[:, :li] = self.known_labels
            ka = self.known_actions.new_zeros(s, n_actions)
            ka[:, :mi] = self.known_actions
            self.known_labels, self.known_actions = kl, ka

    def structure(self, present: Tensor, available: Tensor) -> None:
        """Each robot's structure now (``present`` ``[B, L]``, ``available`` ``[B, M]`` bool, vocabulary
        order): a robot whose structure changed gets shared + that structure's residual as its weights."""
        match = (present.unsqueeze(1) == self.known_labels).all(2) & (
            available.unsqueeze(1) == self.known_actions
        ).all(2)  # [B, S]
        found = match.any(1)
        if not bool(found.all()):
            new = torch.unique(torch.cat([present, available], 1)[~found], dim=0)
            s = self.n_structures + new.shape[0]
            if s > self.max_structures:
                raise ValueError(f"more than max_structures={self.max_structures} structures: raise it")
            li = present.shape[1]
            self.known_labels = torch.cat([self.known_labels, new[:, :li]])
            self.known_actions = torch.cat([self.known_actions, new[:, li:]])
            b, _, n, m = self.residual.shape
            self.residual = torch.cat([self.residual, self.residual.new_zeros(b, new.shape[0], n, m)], 1)
            return self.structure(present, available)
        index = match.to(torch.int8).argmax(1)
        changed = index != self.current
        if bool(changed.any()):
            self.current = torch.where(changed, index, self.current)
            self.weight = self.shared + self._current_residual()
            self._changed |= changed

    def _current_residual(self) -> Tensor:
        b = self.residual.shape[0]
        if not self.n_structures:
            return torch.zeros_like(self.shared)
        return self.residual[torch.arange(b), self.current.clamp(min=0)]

    def learn(self, previous, action, reward, sensation, available, active) -> tuple[Tensor, Tensor]:
        """The perceptron's update (learning.GrowingPerceptronQ.learn), split between the two levels."""
        if bool(self._changed.any()):  # in_a(S) under the weights of the structure now in place
            fresh = self.net_input(previous)
            self.last_input = torch.where(self._changed.unsqueeze(1), fresh, self.last_input)
            self._changed = torch.zeros_like(self._changed)
        g = self.activation
        in_prev, in_next = self.last_input, self.net_input(sensation)
        q_prev, q_next = activate(in_prev, g), activate(in_next, g)
        if q_next.shape[1]:
            best = (q_next + available).amax(1).nan_to_num(neginf=0.0)
        else:
            best = q_next.new_zeros(q_next.shape[0])
        target = torch.add(reward, best, alpha=self.gamma)
        td = target.unsqueeze(1) - q_prev
        if self.derivative == "stepwise":
            slope = stepwise_derivative(in_next, in_prev, g, self.tolerance, q_next, q_prev)
        else:
            slope = activate_derivative(in_prev, g)
        taken = (torch.arange(td.shape[1]) == action.unsqueeze(1)) & active.unsqueeze(1)
        step = torch.where(taken, td * slope * self.alpha, 0.0)
        update = previous.unsqueeze(2) * step.unsqueeze(1)  # α X g' s_n in a's column
        if self.share == 1.0:
            self.shared.add_(update)
        else:
            self.shared.add_(update * self.share)
            if self.n_structures:
                rows = torch.arange(update.shape[0])
                cur = self.current.clamp(min=0)
                self.residual[rows, cur] = self.residual[rows, cur] + update * (1.0 - self.share)
        self.weight = self.shared + self._current_residual()
        in_after = self.net_input(sensation)
        self.last_input.copy_(in_after)
        td_taken = torch.where(taken, td, 0.0).sum(1)
        return activate(in_after, g), torch.where(active, td_taken, float("nan"))
