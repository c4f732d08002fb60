"""A tiny agent obeying the agent contract of docs/interfaces.md, for collector tests only.

It learns a running mean reward per action slot (reward = |sensation change|); seeded ε-greedy.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor


class StepOutput(NamedTuple):
    action: Tensor
    novelty: Tensor
    reward: Tensor
    td_error: Tensor
    q: Tensor


class ToyAgent:
    def __init__(self, batch_size: int = 1, seed: int = 0, n_actions: int = 4) -> None:
        self.batch_size = batch_size
        self.generator = torch.Generator().manual_seed(seed)
        self.q = torch.zeros(batch_size, n_actions)
        self.previous = None
        self.last_action = None
        self.labels: list[str] = []
        self.actions: list[str] = []

    def step(self, values, present, labels, available, actions) -> StepOutput:
        b = self.batch_size
        for name in labels:
            if name is not None and name not in self.labels:
                self.labels.append(name)
        for name in actions:
            if name not in self.actions:
                self.actions.append(name)
        if self.previous is None:
            novelty = torch.ones(b)
            td = torch.full((b,), float("nan"))
        else:
            novelty = (values - self.previous).abs().sum(1)
        reward = novelty / (1 + novelty)
        if self.previous is not None:
            rows = torch.arange(b)
            td = reward - self.q[rows, self.last_action]
            self.q[rows, self.last_action] += 0.5 * td
        self.previous = values.clone()
        q = self.q.masked_fill(~available, float("nan"))
        greedy = self.q.masked_fill(~available, -1e9).argmax(1)
        explore = torch.rand(b, generator=self.generator) < 0.3
        noise = torch.rand(b, available.shape[1], generator=self.generator).masked_fill(~available, -1)
        action = torch.where(explore, noise.argmax(1), greedy)
        self.last_action = action
        return StepOutput(action, novelty, reward, td, q)

    def state_dict(self) -> dict:
        return {
            "generator": self.generator.get_state(),
            "q": self.q.clone(),
            "previous": self.previous,
            "last_action": self.last_action,
            "labels": list(self.labels),
            "actions": list(self.actions),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.generator.set_state(sd["generator"])
        self.q = sd["q"].clone()
        self.previous = sd["previous"]
        self.last_action = sd["last_action"]
        self.labels = list(sd["labels"])
        self.actions = list(sd["actions"])
