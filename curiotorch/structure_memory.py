"""Structure memory (paper §5.1: "robots that ... return often to old structures may benefit from a form of
hierarchical learning"; docs/agent.md "Structure memory", docs/experiments.md "Memory").

A robot's *structure* is the set of labels present and actions available. :class:`StructureMemory` keeps,
per robot and per structure it has had, the state of some of the agent's parts as they were when the robot
left that structure, and writes it back when the robot returns:

* ``agent.structure_memory`` says which parts: ``network`` (the Q-network; ``true`` is the same), ``novelty``
  (the novelty detector: the HSOM's weights and efficacies, so its habituation too), ``both``, or ``false``
  (off, the default).
* ``agent.structure_memory_init`` says where a structure the robot has never had starts: ``current`` (the
  default: from the parts as they are, i.e. the state of the structure just left) or ``nearest`` (from the
  kept state of the *nearest known structure*: among the structures this robot has had, the one sharing the
  most labels and actions with the new one; among equals the one with the fewest labels and actions that
  only one of the two has; among those the one the robot left last. The structure just left is known too,
  so ``nearest`` differs from ``current`` only when an older structure is nearer than the one just left).

A part's state is every tensor of its ``state_dict()`` whose first dimension is the batch. What a part
grew since the state was kept (labels, actions learned later) keeps its current values: the kept block is
written into the leading block. After a network write the network re-observes S(t−1), so that the update
of a(t−1) is made on the written weights. Everything is batched: structures are numbered as they first
appear in any robot of the batch (masks ``labels`` ``[S, L]``, ``actions`` ``[S, M]`` in vocabulary order),
each kept tensor is ``[B, S, ...]`` with the shape it had when kept in ``sizes`` ``[B, S, ndim]``, and the
saves and writes of a step are one masked operation over the batch. The memory is part of the agent's
state dict (exact resume).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor

#: ``agent.structure_memory`` values and the parts each one keeps per structure.
MEMORY_PARTS: dict[Any, tuple[str, ...]] = {
    False: (),
    True: ("network",),
    "network": ("network",),
    "novelty": ("novelty",),
    "both": ("network", "novelty"),
}
#: ``agent.structure_memory_init`` values: where a structure never had before starts.
INIT_CHOICES = ("current", "nearest")
_ATTRIBUTE = {"network": "network", "novelty": "som"}  # the agent attribute holding each part


def memory_parts(value: Any) -> tuple[str, ...]:
    """The parts ``agent.structure_memory=value`` keeps (a clear error for anything else)."""
    if isinstance(value, bool | str) and value in MEMORY_PARTS:
        return MEMORY_PARTS[value]
    raise ValueError(f"structure_memory={value!r}: expected false, true (= network), network, novelty "
                     "or both")


def check_init(init: Any, memory: Any) -> str:
    """``agent.structure_memory_init`` checked against the memory it needs."""
    if init not in INIT_CHOICES or not isinstance(init, str):
        raise ValueError(f"structure_memory_init={init!r}: expected one of {list(INIT_CHOICES)}")
    if init != "current" and not memory_parts(memory):
        raise ValueError(f"structure_memory_init={init}: needs agent.structure_memory (network, novelty or "
                         "both): it starts a new structure from a kept state")
    return init


def _pad(x: Tensor, rows: int, shape: Sequence[int], what: str) -> Tensor:
    """``x`` ``[B, S, *old]`` grown with zeros to ``[B, rows, *shape]`` (old values: the leading block)."""
    if tuple(x.shape[1:]) == (rows, *shape):
        return x
    if x.dim() != len(shape) + 2 or any(o > n for o, n in zip(x.shape[2:], shape, strict=True)):
        raise ValueError(f"structure memory: {what} changed from {tuple(x.shape[2:])} to {tuple(shape)}; "
                         "a kept state can only grow")
    out = x.new_zeros(x.shape[0], rows, *shape)
    out[(slice(None), slice(0, x.shape[1]), *(slice(0, n) for n in x.shape[2:]))] = x
    return out


class StructureMemory:
    """Per robot and structure, the kept state of the agent's ``parts``; see the module docstring."""

    def __init__(self, batch_size: int, parts: Sequence[str] = ("network",), init: str = "current",
                 vocabularies: tuple[Any, Any] | None = None) -> None:
        unknown = [p for p in parts if p not in _ATTRIBUTE]
        if unknown or not parts:
            raise ValueError(f"structure memory parts {list(parts)}: expected some of {list(_ATTRIBUTE)}")
        self.batch_size = int(batch_size)
        self.parts = tuple(parts)
        if init not in INIT_CHOICES:
            raise ValueError(f"structure_memory_init={init!r}: expected one of {list(INIT_CHOICES)}")
        self.init = init
        self._vocabularies = vocabularies  # the agent's (labels, actions): names for states of old versions
        b = self.batch_size
        self.labels = torch.zeros(0, 0, dtype=torch.bool)  # [S, L] the structures' labels, vocabulary order
        self.actions = torch.zeros(0, 0, dtype=torch.bool)  # [S, M]
        self.current = torch.full((b,), -1, dtype=torch.long)  # each robot's structure now (−1: none yet)
        self.saved = torch.zeros(b, 0, dtype=torch.bool)  # [B, S] a state of robot b is kept for s
        self.left = torch.zeros(b, 0, dtype=torch.long)  # [B, S] the step at which robot b last left s
        self.kept: dict[str, dict[str, Tensor]] = {p: {} for p in self.parts}  # part -> key -> [B, S, ...]
        self.sizes: dict[str, dict[str, Tensor]] = {p: {} for p in self.parts}  # part -> key -> [B, S, ndim]
        self.restored = 0  # how many times a robot's kept state was written back on a return
        self.initialised = 0  # how many times a new structure started from the nearest known one's state
        self._last: tuple[Tensor, Tensor] | None = None

    @classmethod
    def for_agent(cls, agent: Any) -> StructureMemory | None:
        """The memory ``agent.config`` asks for, or None when ``structure_memory`` is off."""
        parts = memory_parts(agent.config.structure_memory)
        if not parts:
            return None
        init = getattr(agent.config, "structure_memory_init", "current")
        return cls(agent.batch_size, parts, init, (agent.labels, agent.actions))

    @property
    def n_structures(self) -> int:
        return self.labels.shape[0]

    # ------------------------------------------------------------------ structures
    def _index(self, present: Tensor, available: Tensor) -> Tensor:
        """Each robot's structure number ``[B]``; a structure not seen in the batch before is added."""
        li, mi = present.shape[1], available.shape[1]
        if self.labels.shape[1] < li or self.actions.shape[1] < mi:  # the vocabularies grew
            self.labels = _pad(self.labels[None], self.n_structures, (li,), "labels")[0]
            self.actions = _pad(self.actions[None], self.n_structures, (mi,), "actions")[0]
        match = (present.unsqueeze(1) == self.labels).all(2) & (available.unsqueeze(1) == self.actions).all(2)
        found = match.any(1)
        if not bool(found.all()):
            new = torch.unique(torch.cat([present, available], 1)[~found], dim=0)
            self.labels = torch.cat([self.labels, new[:, :li]])
            self.actions = torch.cat([self.actions, new[:, li:]])
            s = self.n_structures
            self.saved = _pad(self.saved, s, (), "saved")
            self.left = _pad(self.left, s, (), "left")
            return self._index(present, available)
        return match.to(torch.int8).argmax(1)

    def nearest(self, present: Tensor, available: Tensor, known: Tensor) -> Tensor:
        """Per robot, the nearest of its ``known`` ``[B, S]`` structures to ``present``/``available``
        (module docstring: most shared labels and actions, then fewest differing ones, then left last);
        −1 where it knows none."""
        p, a = present.unsqueeze(1), available.unsqueeze(1)
        shared = (p & self.labels).sum(2) + (a & self.actions).sum(2)  # [B, S]
        differ = (p ^ self.labels).sum(2) + (a ^ self.actions).sum(2)
        best = known & (shared == torch.where(known, shared, -1).amax(1, keepdim=True))
        best &= differ == torch.where(best, differ, differ.new_tensor(1 << 30)).amin(1, keepdim=True)
        pick = torch.where(best, self.left, -1).argmax(1)
        return torch.where(known.any(1), pick, -1)

    # ------------------------------------------------------------------ a step
    def _state(self, agent: Any, part: str) -> dict[str, Tensor]:
        sd = getattr(agent, _ATTRIBUTE[part]).state_dict()
        b = self.batch_size
        return {k: v for k, v in sd.items() if isinstance(v, Tensor) and v.dim() and v.shape[0] == b}

    def update(self, agent: Any, present: Tensor, labels: Sequence[str | None], available: Tensor,
               actions: Sequence[str]) -> None:
        """Before a step's perception: keep the state of robots whose structure changed under the structure
        they left, write back the kept state of the structure they came to (or its nearest's, when new)."""
        last = self._last
        if last is not None and torch.equal(last[0], present) and torch.equal(last[1], available):
            return
        self._last = (present.clone(), available.clone())
        p = agent._label_map.to_vocab(present, False).to(torch.bool)
        a = agent._action_map.to_vocab(available, False).to(torch.bool)
        index = self._index(p, a)
        changed = index != self.current
        if not bool(changed.any()):
            return
        rows = torch.arange(self.batch_size)
        old = self.current
        leaving = changed & (old >= 0)
        states = {part: self._state(agent, part) for part in self.parts}
        s = self.n_structures
        with torch.inference_mode():  # the states may hold inference tensors (grown in a step)
            for part, state in states.items():  # keep the state of robots that leave a structure
                kept, sizes = self.kept[part], self.sizes[part]
                for k, v in state.items():  # room for every structure known, at the state's shape now
                    b, n = self.batch_size, v.dim() - 1
                    kept[k] = _pad(kept.get(k, v.new_zeros(b, s, *v.shape[1:])), s, v.shape[1:], k)
                    sizes[k] = _pad(sizes.get(k, torch.zeros(b, s, n, dtype=torch.long)), s, (n,), k)
                if bool(leaving.any()):
                    who, where = rows[leaving], old[leaving]
                    for k, v in state.items():
                        kept[k][who, where] = v[who]
                        sizes[k][who, where] = torch.tensor(v.shape[1:], dtype=torch.long)
            if bool(leaving.any()):
                self.saved[rows[leaving], old[leaving]] = True
                self.left[rows[leaving], old[leaving]] = agent.t
            back = changed & self.saved[rows, index]  # a return: its own kept state
            source = torch.where(back, index, -1)
            fresh = changed & ~back
            if self.init == "nearest" and bool(fresh.any()):
                near = self.nearest(p, a, self.saved)
                start = fresh & (near >= 0) & (near != old)  # the structure just left: nothing to write
                source = torch.where(start, near, source)
                self.initialised += int(start.sum())
            write = source >= 0
            self.restored += int(back.sum())
            if bool(write.any()):
                for part, state in states.items():
                    self._write(state, part, source, write)
        self.current = torch.where(changed, index, self.current)
        if "network" in self.parts and bool(write.any()) and agent.t > 0:
            with agent._context():
                agent.network.observe(agent.perception.previous)

    def _write(self, state: dict[str, Tensor], part: str, source: Tensor, write: Tensor) -> None:
        """``state[k][b] = kept[k][b, source[b]]`` in the kept leading block, for the robots in ``write``."""
        rows, src = torch.arange(self.batch_size), source.clamp(min=0)
        for k, v in state.items():
            if k not in self.kept[part]:
                continue
            kept, size = self.kept[part][k][rows, src], self.sizes[part][k][rows, src]  # [B, ...], [B, ndim]
            mask = write.view(-1, *[1] * (v.dim() - 1))
            for d, n in enumerate(v.shape[1:]):
                inside = torch.arange(n) < size[:, d : d + 1]  # [B, n]
                mask = mask & inside.view(-1, *[1] * d, n, *[1] * (v.dim() - 2 - d))
            v.copy_(torch.where(mask, kept, v))

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue identically (tensors cloned; loadable with weights_only=True)."""
        return {
            "version": 2,
            "parts": list(self.parts),
            "init": self.init,
            "labels": self.labels.clone(),
            "actions": self.actions.clone(),
            "current": self.current.clone(),
            "saved": self.saved.clone(),
            "left": self.left.clone(),
            "kept": {p: {k: v.clone() for k, v in d.items()} for p, d in self.kept.items()},
            "sizes": {p: {k: v.clone() for k, v in d.items()} for p, d in self.sizes.items()},
            "restored": self.restored,
            "initialised": self.initialised,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict` (or the per-robot dictionaries of earlier versions)."""
        if state.get("version") != 2:
            return self._load_v1(state)
        if tuple(state["parts"]) != self.parts:
            raise ValueError(f"the state's structure memory keeps {state['parts']}, this agent's "
                             f"{list(self.parts)}")
        self.labels, self.actions = state["labels"].clone(), state["actions"].clone()
        self.current, self.saved = state["current"].clone(), state["saved"].clone()
        self.left = state["left"].clone()
        self.kept = {p: {k: v.clone() for k, v in d.items()} for p, d in state["kept"].items()}
        self.sizes = {p: {k: v.clone() for k, v in d.items()} for p, d in state["sizes"].items()}
        self.restored, self.initialised = int(state["restored"]), int(state["initialised"])
        self._last = None
        return None

    def _load_v1(self, state: Mapping[str, Any]) -> None:
        """The first version's state: per robot, the text key of its structure (``"labels,...|actions,..."``,
        sorted names) and per key the network state it kept, as ``structure_memory=true`` kept them."""
        if self.parts != ("network",) or self._vocabularies is None:
            raise ValueError("a structure memory state of the first version holds networks only: load it "
                             "with structure_memory=true")
        names = [list(v) for v in self._vocabularies]
        keys = sorted({k for k in state["current"] if k is not None} | {k for d in state["kept"] for k in d})
        number = {k: i for i, k in enumerate(keys)}
        masks: list[list[Tensor]] = [[], []]
        for key in keys:
            for side, part in enumerate(key.split("|", 1)):
                have = {n for n in part.split(",") if n}
                if not have <= set(names[side]):
                    raise ValueError(f"structure memory state names {sorted(have - set(names[side]))}, "
                                     "unknown to the agent")
                masks[side].append(torch.tensor([n in have for n in names[side]], dtype=torch.bool))
        b, s = self.batch_size, len(keys)
        self.labels, self.actions = (torch.stack(m) if m else torch.zeros(0, len(n), dtype=torch.bool)
                                     for m, n in zip(masks, names, strict=True))
        self.current = torch.tensor([number.get(k, -1) for k in state["current"]], dtype=torch.long)
        self.saved = torch.zeros(b, s, dtype=torch.bool)
        self.left = torch.zeros(b, s, dtype=torch.long)  # not kept then (only ``nearest`` reads it)
        entries = [(r, number[key], k, v) for r, per_robot in enumerate(state["kept"])
                   for key, tensors in per_robot.items() for k, v in tensors.items()]
        shapes: dict[str, list[int]] = {}
        for _, _, k, v in entries:  # each key's largest shape
            shapes[k] = [max(x) for x in zip(shapes.get(k, v.shape), v.shape, strict=True)]
        kept = {k: next(v for _, _, kk, v in entries if kk == k).new_zeros(b, s, *shape)
                for k, shape in shapes.items()}
        sizes = {k: torch.zeros(b, s, len(shape), dtype=torch.long) for k, shape in shapes.items()}
        for r, i, k, v in entries:  # a one-off conversion: a loop is fine here
            self.saved[r, i] = True
            kept[k][(r, i, *(slice(0, n) for n in v.shape))] = v
            sizes[k][r, i] = torch.tensor(v.shape, dtype=torch.long)
        self.kept, self.sizes = {"network": kept}, {"network": sizes}
        self.restored, self.initialised = int(state["restored"]), 0
        self._last = None
