"""A small TorchRL env obeying docs/interfaces.md, for collector/train tests without MuJoCo.

Three label slots and four action slots. At ``reconfigure_at`` steps (keyed on ``step_count``) a third
label and a fourth action appear. Dynamics: the chosen action moves a per-robot position; values are
seeded-noisy so that exact resume is a real check (the generator state is part of ``state_dict``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

LABELS = ["pos", "vel", "extra"]
ACTIONS = ["A1", "A2", "A3", "A4"]


class ToyEnv(EnvBase):
    """Toy reconfigurable robot: configuration 0 = labels pos, vel / actions A1-A3; 1 adds extra / A4."""

    _has_frame_skip = True

    def __init__(self, batch_size: int = 1, seed: int = 0, reconfigure_at: int = 50, total_steps=None):
        super().__init__(batch_size=torch.Size([batch_size]))
        self.reconfigure_at = reconfigure_at
        self.step_count = 0
        self.generator = torch.Generator().manual_seed(seed)
        self.slot_labels: list[str | None] = ["pos", "vel", None]
        self.action_names: list[str] = list(ACTIONS)
        self.label_ranges = {"pos": (0.0, 1.0), "vel": (-1.0, 1.0), "extra": (0.0, 1.0)}
        self._pos = torch.full((batch_size,), 0.5)
        self._vel = torch.zeros(batch_size)
        self._config = 0
        b, c, m = batch_size, len(LABELS), len(ACTIONS)
        self.observation_spec = Composite(
            sensation=Bounded(0.0, 1.0, shape=(b, c)),
            present=Binary(n=c, shape=(b, c), dtype=torch.bool),
            raw=Unbounded(shape=(b, c)),
            action_mask=Binary(n=m, shape=(b, m), dtype=torch.bool),
            configuration=Unbounded(shape=(b,), dtype=torch.int64),
            shape=(b,),
        )
        self.action_spec = Categorical(m, shape=(b,), dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(b, 1))

    @property
    def configuration_name(self) -> str:
        return "base" if self._config == 0 else "base+extra"

    def _mask(self) -> torch.Tensor:
        mask = torch.tensor([True, True, True, self._config == 1])
        return mask.expand(self.batch_size[0], -1).clone()

    def _sync_mask(self) -> None:
        self.action_spec.update_mask(self._mask())

    def _obs(self) -> TensorDict:
        b = self.batch_size[0]
        extra = (self._pos * 3.0) % 1.0
        raw = torch.stack([self._pos, self._vel, extra], 1)
        present = torch.tensor([True, True, self._config == 1]).expand(b, -1).clone()
        sens = torch.stack([self._pos, (self._vel + 1) / 2, extra], 1) * present
        return TensorDict(
            sensation=sens,
            present=present,
            raw=raw * present,
            action_mask=self._mask(),
            configuration=torch.full((b,), self._config, dtype=torch.int64),
            done=torch.zeros(b, 1, dtype=torch.bool),
            terminated=torch.zeros(b, 1, dtype=torch.bool),
            batch_size=self.batch_size,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        self.step_count = 0
        self._config = 0
        self.slot_labels[2] = None
        self._pos.fill_(0.5)
        self._vel.zero_()
        self._sync_mask()
        return self._obs()

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict.get("action")
        mask = self._mask()
        if not bool(mask.gather(1, action[:, None]).all()):
            raise ValueError(f"unavailable action {self.action_names[int(action.max())]}")
        delta = torch.tensor([0.05, -0.05, 0.0, 0.1])[action]
        noise = torch.rand(self.batch_size[0], generator=self.generator) * 0.01
        self._vel = (delta + noise).clamp(-1, 1)
        self._pos = (self._pos + self._vel).clamp(0, 1)
        self.step_count += 1
        if self.step_count == self.reconfigure_at:
            self.attach("extra")
        out = self._obs()
        out.set("reward", torch.zeros(self.batch_size[0], 1))
        return out

    def attach(self, module: str) -> None:
        self._config = 1
        self.slot_labels[2] = "extra"
        self._sync_mask()

    def detach(self, module: str) -> None:
        self._config = 0
        self._sync_mask()

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.generator.manual_seed(seed)

    def sensation_strings(self, td) -> list[str]:
        out = []
        for b in range(self.batch_size[0]):
            parts = [
                f"({lab}:{float(td['raw'][b, i]):g})"
                for i, lab in enumerate(self.slot_labels)
                if lab is not None and bool(td["present"][b, i])
            ]
            out.append("S(" + "".join(parts) + ")")
        return out

    def action_strings(self, td) -> list[str]:
        return [
            " ".join(a for a, m in zip(self.action_names, td["action_mask"][b].tolist(), strict=True) if m)
            for b in range(self.batch_size[0])
        ]

    def state_dict(self) -> dict:
        return {
            "step_count": self.step_count,
            "config": self._config,
            "pos": self._pos.clone(),
            "vel": self._vel.clone(),
            "generator": self.generator.get_state(),
            "slot_labels": list(self.slot_labels),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.step_count = int(sd["step_count"])
        self._config = int(sd["config"])
        self._pos = sd["pos"].clone()
        self._vel = sd["vel"].clone()
        self.generator.set_state(sd["generator"])
        self.slot_labels = list(sd["slot_labels"])
        self._sync_mask()
