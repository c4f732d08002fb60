"""The env contract in one class: :class:`ReconfigurableEnv` (docs/interfaces.md, "Environment contract").

A reconfigurable robot is a TorchRL ``EnvBase`` with ``batch_size=[B]`` whose labels and actions come and
go while it runs, without a reset and without a spec changing shape: labels live in ``C`` fixed slots with
a presence mask, actions in ``M`` fixed slots with an availability mask. This class holds that contract
once (specs, slots, masks, configuration indices, ``step_count``, the paper's strings, ``attach``/
``detach``, ``state_dict``); a robot of one's own implements what it reads and what an action does:

- ``_read() -> {label: value}``: the labels present now and their values in device units (a float, or a
  tensor ``[B]``; NaN marks the label absent on that robot). Each label needs a declared range
  (``label_ranges``), which maps it to [0, 1].
- ``_available() -> mask``: the actions available now, bool ``[M]`` (all robots) or ``[B, M]``.
- ``_act(action)``: carry out ``action`` (int64 ``[B]``, already checked against the mask; ``-1`` on a
  robot that has no action available).

and, where it has them: ``_restart()`` (back to the start of the run, at ``reset``), ``_attach(module)`` /
``_detach(module)`` (reconfigure by a call), ``_robot_state()`` / ``_load_robot_state(state)`` (what an
exact resume needs beyond the slots and the step count), ``_configuration()`` (the configuration's name;
default: the labels present and the actions available). The arm and the NXT envs keep their own fast
``_reset``/``_step`` and state dicts, and use the rest.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from curiotorch.envs.specs import NO_ACTION, LiveMaskCategorical
from curiotorch.sensation import format_actions, format_sensation

log = logging.getLogger(__name__)

__all__ = ["ReconfigurableEnv", "batch_of"]

#: The observation keys every env emits (docs/interfaces.md).
CONTRACT_KEYS = ("sensation", "present", "raw", "action_mask", "configuration")


def batch_of(batch_size: int | Sequence[int] | torch.Size) -> int:
    """B of ``batch_size`` (an int or ``[B]``, B >= 1), or ``ValueError`` saying what is wrong."""
    if isinstance(batch_size, int):
        b = batch_size
    else:
        bs = tuple(batch_size)
        if len(bs) != 1:
            raise ValueError(f"batch_size must be an int or [B], got {batch_size!r}")
        b = int(bs[0])
    if b < 1:
        raise ValueError(f"batch_size must be >= 1, got {b}")
    return b


class ReconfigurableEnv(EnvBase):
    """Base class of curiotorch's envs: B robots whose labels and actions change while they run.

    Args:
        slots: C, the number of label slots.
        actions: the action slots' names (``A1``, ``A2``, ...), or their number M (then named ``A1``...).
        batch_size: B, the number of independent robots (an int or ``[B]``).
        label_ranges: declared ``label -> (low, high)`` in device units.
        reserve: labels that own the first slots, in order (the others take free slots as they appear).
        observations: extra observation specs beyond the contract's keys (shapes with leading B).
        device: the env's device.

    A subclass implements ``_read``, ``_available`` and ``_act`` (module docstring), or its own
    ``_reset``/``_step``.
    """

    batch_locked = True

    def __init__(
        self,
        *,
        slots: int,
        actions: int | Sequence[str],
        batch_size: int | Sequence[int] | torch.Size = 1,
        label_ranges: Mapping[str, tuple[float, float]] | None = None,
        reserve: Sequence[str] = (),
        observations: Mapping[str, TensorSpec] | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        b = batch_of(batch_size)
        super().__init__(batch_size=torch.Size([b]), device=device)
        names = [f"A{i + 1}" for i in range(actions)] if isinstance(actions, int) else list(actions)
        if int(slots) < 1 or not names:
            raise ValueError(f"an env needs at least one label slot and one action slot (slots={slots}, "
                             f"actions={len(names)})")
        reserve = list(reserve)
        if len(set(reserve)) != len(reserve) or len(reserve) > int(slots):
            raise ValueError(f"reserved labels must be unique, at most slots={slots}: {reserve}")
        self.B = b
        self.C, self.M = int(slots), len(names)
        self.action_names: list[str] = names
        self.slot_labels: list[str | None] = [None] * self.C
        self._label_ranges: dict[str, tuple[float, float]] = dict(label_ranges or {})
        self.configuration_name = "none"
        self._t = [0]  # step_count, mutable without nn.Module.__setattr__ in the hot path
        self._slot_of: dict[str, int] = {}
        self._reserved = {label: i for i, label in enumerate(reserve)}
        self._dropped_labels: set[str] = set()
        self._config_ids: dict[str, int] = {}
        self._make_specs(dict(observations or {}))

    # ------------------------------------------------------------------ specs
    def _make_specs(self, extra: dict[str, TensorSpec]) -> None:
        B, C, M = self.B, self.C, self.M
        clash = [k for k in extra if k in CONTRACT_KEYS]
        if clash:
            raise ValueError(f"extra observation keys {clash} are the contract's own")
        self.observation_spec = Composite(
            sensation=Bounded(0.0, 1.0, shape=(B, C), dtype=torch.float32),
            present=Binary(n=C, shape=(B, C), dtype=torch.bool),
            raw=Unbounded(shape=(B, C), dtype=torch.float32),
            action_mask=Binary(n=M, shape=(B, M), dtype=torch.bool),
            configuration=Unbounded(shape=(B,), dtype=torch.int64),
            **extra,
            shape=(B,),
        )
        self.action_spec = LiveMaskCategorical(
            n=M, shape=(B,), dtype=torch.int64, mask=torch.zeros(B, M, dtype=torch.bool)
        )
        self._spec_mask = self.action_spec.mask  # updated in place: clones of the spec follow
        self.reward_spec = Unbounded(shape=(B, 1), dtype=torch.float32)
        self.done_spec = Composite(
            done=Categorical(2, shape=(B, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(B, 1), dtype=torch.bool),
            shape=(B,),
        )
        self._mask = torch.zeros(B, M, dtype=torch.bool)

    @property
    def label_ranges(self) -> dict[str, tuple[float, float]]:
        """Declared ranges of the labels (raw units)."""
        return self._label_ranges

    # ------------------------------------------------------------------ step count
    @property
    def step_count(self) -> int:
        """Agent steps taken since reset (schedules are keyed on it)."""
        return self._t[0]

    @step_count.setter
    def step_count(self, value: int) -> None:
        self._t[0] = int(value)

    # ------------------------------------------------------------------ slots, masks, configurations
    def _slot(self, label: str) -> int | None:
        """The slot of ``label``, assigned at first sight (reserved slot, else the first free one); None,
        logged once, when every slot is taken."""
        i = self._slot_of.get(label)
        if i is None:
            i = self._reserved.get(label)
            if i is None:
                taken = set(self._slot_of.values()) | set(self._reserved.values())
                free = [j for j in range(self.C) if j not in taken]
                if not free:
                    if label not in self._dropped_labels:
                        self._dropped_labels.add(label)
                        log.error("label %r has no free slot (slots=%d full): ignored; raise `slots`",
                                  label, self.C)
                    return None
                i = free[0]
            self._slot_of[label] = i
            self.slot_labels[i] = label
        return i

    def _set_mask(self, mask: torch.Tensor) -> None:
        """Make ``mask`` (bool ``[B, M]`` or ``[M]``) the actions available now (the spec's mask too)."""
        self._mask = mask.to(torch.bool).expand(self.B, self.M).clone()
        self._spec_mask.copy_(self._mask)

    def _configuration_index(self, name: str) -> int:
        """The index of the configuration called ``name`` (a name seen before gets its old index)."""
        return self._config_ids.setdefault(name, len(self._config_ids))

    @property
    def configuration_names(self) -> list[str]:
        """The name of every configuration index seen so far."""
        return list(self._config_ids)

    def _check_action(self, action: torch.Tensor) -> torch.Tensor:
        """``action`` as int64 ``[B]`` if every robot's is available (or −1 where none is); else
        ``ValueError`` naming the first bad one."""
        a = torch.as_tensor(action).reshape(self.B).to(torch.int64)
        mask = self._mask
        none = ~mask.any(1)
        inside = (a >= 0) & (a < self.M)
        ok = torch.where(none, a == NO_ACTION, inside & mask.gather(1, a.clamp(0, self.M - 1)[:, None])[:, 0])
        if not bool(ok.all()):
            b = int((~ok).nonzero()[0, 0])
            avail = [n for n, m in zip(self.action_names, mask[b].tolist(), strict=True) if m]
            ai = int(a[b])
            name = self.action_names[ai] if 0 <= ai < self.M else str(ai)
            raise ValueError(f"robot {b}: action {name} is not available in configuration "
                             f"{self.configuration_name!r}; available: {' '.join(avail) or 'none'} "
                             f"(a robot with no action available takes {NO_ACTION})")
        return a

    # ------------------------------------------------------------------ what a robot of one's own implements
    def _read(self) -> Mapping[str, float | torch.Tensor]:
        """The labels present now and their values in device units (NaN: absent on that robot)."""
        raise NotImplementedError(f"{type(self).__name__} implements _read() (or its own _reset/_step)")

    def _available(self) -> torch.Tensor | Sequence[bool]:
        """The actions available now: bool ``[M]`` or ``[B, M]``."""
        raise NotImplementedError(f"{type(self).__name__} implements _available() (or its own _reset/_step)")

    def _act(self, action: torch.Tensor) -> None:
        """Carry out ``action`` (int64 ``[B]``, checked; −1 where a robot has no action)."""
        raise NotImplementedError(f"{type(self).__name__} implements _act() (or its own _step)")

    def _restart(self) -> None:
        """Put the robots back at the start of the run (called by ``reset``)."""

    def _attach(self, module: str) -> None:
        raise NotImplementedError(f"{type(self).__name__} cannot attach modules by a call")

    def _detach(self, module: str) -> None:
        raise NotImplementedError(f"{type(self).__name__} cannot detach modules by a call")

    def _robot_state(self) -> dict[str, Any]:
        """What an exact resume needs beyond the slots, masks and step count (plain tensors/lists)."""
        return {}

    def _load_robot_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`_robot_state`."""

    def _configuration(self, labels: Sequence[str], actions: Sequence[str]) -> str:
        """The name of the configuration with ``labels`` present and ``actions`` available (any robot)."""
        if not labels and not actions:
            return "none"
        return "+".join(labels) + (" | " + " ".join(actions) if actions else "")

    # ------------------------------------------------------------------ the generic reset and step
    def _generic_observation(self, step: bool = True) -> TensorDictBase:
        """The observation from ``_read`` and ``_available`` (with reward 0 when ``step``)."""
        B, C = self.B, self.C
        raw = torch.zeros(B, C)
        sensation = torch.zeros(B, C)
        present = torch.zeros(B, C, dtype=torch.bool)
        for label, value in self._read().items():
            i = self._slot(label)
            if i is None:
                continue
            rng = self.label_ranges.get(label)
            if rng is None:
                raise ValueError(f"{type(self).__name__}: label {label!r} has no declared range; declare it "
                                 f"in label_ranges (declared: {sorted(self.label_ranges)})")
            v = torch.as_tensor(value, dtype=torch.float32).expand(B)
            here = ~torch.isnan(v)
            lo, hi = rng
            raw[:, i] = torch.where(here, v, 0.0)
            sensation[:, i] = torch.where(here, ((v - lo) / (hi - lo)).clamp(0.0, 1.0), 0.0)
            present[:, i] = here
        self._set_mask(torch.as_tensor(self._available(), dtype=torch.bool))
        labels = [lab for lab, p in zip(self.slot_labels, present.any(0).tolist(), strict=True) if p and lab]
        acts = [a for a, m in zip(self.action_names, self._mask.any(0).tolist(), strict=True) if m]
        self.configuration_name = self._configuration(labels, acts)
        idx = self._configuration_index(self.configuration_name)
        out = {
            "sensation": sensation,
            "present": present,
            "raw": raw,
            "action_mask": self._mask.clone(),
            "configuration": torch.full((B,), idx, dtype=torch.int64),
            "done": torch.zeros(B, 1, dtype=torch.bool),
            "terminated": torch.zeros(B, 1, dtype=torch.bool),
        }
        if step:
            out["reward"] = torch.zeros(B, 1)
        return TensorDict(out, batch_size=self.batch_size)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        self.step_count = 0
        self._restart()
        return self._generic_observation(step=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action", None)
        if action is None:
            raise KeyError(f"{type(self).__name__}: the input TensorDict has no 'action' (int64 [B])")
        self._act(self._check_action(action))
        self.step_count += 1
        return self._generic_observation(step=True)

    def _set_seed(self, seed: int | None) -> None:
        """Nothing to seed by default (a robot with noise seeds robot b with ``seed + b``)."""

    # ------------------------------------------------------------------ reconfiguration by a call
    def attach(self, module: str) -> TensorDictBase | None:
        """Attach ``module`` now (all robots, no reset); returns the observation in the new configuration."""
        self._attach(module)
        return self._generic_observation(step=False)

    def detach(self, module: str) -> TensorDictBase | None:
        """Detach ``module`` now (fault injection); returns the observation in the new configuration."""
        self._detach(module)
        return self._generic_observation(step=False)

    # ------------------------------------------------------------------ strings
    @staticmethod
    def _obs(td: TensorDictBase, key: str) -> torch.Tensor:
        """``td[key]``, or ``td["next", key]`` for a TensorDict that holds the observation under ``next``."""
        if key in td.keys():  # noqa: SIM118 (a TensorDict's keys, not its nested ones)
            return td.get(key)
        return td.get(("next", key))

    def sensation_strings(self, td: TensorDictBase) -> list[str]:
        """The paper's ``S((label:value)...)`` per robot (raw units, present labels, slot order); ``td``
        is an observation, or a step's output whose ``"next"`` holds one."""
        raw = self._obs(td, "raw").reshape(-1, self.C).tolist()
        pres = self._obs(td, "present").reshape(-1, self.C).tolist()
        names = self.slot_labels
        return [
            format_sensation({n: v for n, v, p in zip(names, r, ps, strict=True) if p and n is not None})
            for r, ps in zip(raw, pres, strict=True)
        ]

    def action_strings(self, td: TensorDictBase) -> list[str]:
        """The available action set per robot, e.g. ``A1 A2 A3`` (``td`` as for sensation_strings)."""
        mask = self._obs(td, "action_mask").reshape(-1, self.M).tolist()
        return [format_actions([n for n, ok in zip(self.action_names, ms, strict=True) if ok]) for ms in mask]

    # ------------------------------------------------------------------ exact resume
    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]:  # type: ignore[override]
        """All needed to resume exactly (plain tensors/lists/dicts: ``torch.load(weights_only=True)``)."""
        return {
            "step_count": self.step_count,
            "slot_labels": list(self.slot_labels),
            "configurations": list(self._config_ids),
            "configuration_name": self.configuration_name,
            "mask": self._mask.clone(),
            "robot": self._robot_state(),
            "batch_size": self.B,
        }

    def load_state_dict(self, state: Mapping[str, Any], *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        """Restore a :meth:`state_dict`; the next ``step`` continues as the saved env's would have."""
        if int(state["batch_size"]) != self.B:
            raise ValueError(f"state_dict is for batch size {state['batch_size']}, this env has {self.B}")
        labels = list(state["slot_labels"])
        if len(labels) != self.C:
            raise ValueError(f"state_dict has {len(labels)} label slots, this env has {self.C}")
        self.slot_labels = labels
        self._slot_of = {lab: i for i, lab in enumerate(labels) if lab is not None}
        self._config_ids = {name: i for i, name in enumerate(state["configurations"])}
        self.configuration_name = str(state["configuration_name"])
        self._set_mask(state["mask"])
        self._load_robot_state(state["robot"])
        self.step_count = int(state["step_count"])
