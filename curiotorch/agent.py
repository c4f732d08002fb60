"""The curious agent (paper §2.2, Figure 2): perception → curiosity → learning → activation, batched.

One :meth:`CuriousAgent.step` per time step, for B independent robots at once::

    sensation S(t) ──perception──▶ event E(t) = S(t) − S(t−1)
                   ──curiosity───▶ novelty N(t) (HSOM), reward R(t) = Wundt(N(t))
                   ──learning────▶ Q-update of a(t−1) taken in S(t−1), with R(t) and S(t)
                   ──activation──▶ ε-greedy a(t) among the actions available now

The agent knows nothing of the robot beforehand: a label gets an input neuron (and a SOM dimension) the
first time it is present, an action gets an output neuron the first time it is available. Environments
hand over fixed-width label slots and masks (docs/interfaces.md); the agent maps slots to its own growing
vocabulary by name.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from curiotorch.activation import CounterRNG, epsilon_greedy
from curiotorch.curiosity import HabituatedSOM, WundtCurve
from curiotorch.guard import SensationGuard, check_growth
from curiotorch.learning import GrowingPerceptronQ, QNetwork
from curiotorch.perception import Perception
from curiotorch.sensation import LabelVocabulary, Normaliser, parse_actions, parse_sensation

NETWORKS: dict[str, type[QNetwork]] = {"perceptron": GrowingPerceptronQ}
_DTYPES = {"float32": torch.float32, "float64": torch.float64}
BACKENDS = ("auto", "torch", "native")


@dataclass
class AgentConfig:
    """Every parameter of the agent, with the paper's values as defaults (DESIGN §2)."""

    epsilon: float = 0.1
    alpha: float = 0.5
    gamma: float = 0.9
    activation: str = "linear"
    derivative: str = "stepwise"
    tolerance: float = 1e-6
    som_shape: Sequence[int] = (6, 6)
    som_lr: float = 0.25
    som_sigma: float = 1.0
    tau: float = 14.3
    beta: float = 1.05
    n0: float = 1.0
    habituate_neighbours: bool = False
    f_plus_max: float = 1.0
    f_minus_max: float = 1.0
    rho_plus: float = 10.0
    rho_minus: float = 10.0
    f_plus_min: float = 0.5
    f_minus_min: float = 1.5
    novelty_scale: float = 2.0
    dtype: str = "float32"
    backend: str = "auto"  # auto | torch | native (curiotorch/native.py): who computes a step
    max_labels: int = 4096  # growth bound: a step that would exceed it raises GrowthLimitError (guard.py)
    max_actions: int = 1024
    event: str = "difference"  # difference (paper §2.2) | absolute: |S(t) − S(t−1)| (perception.py)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> AgentConfig:
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in params if k not in valid]
        if unknown:
            raise ValueError(f"unknown agent parameter(s) {unknown}; valid parameters: {valid}")
        cfg = cls(**params)
        if not 0 <= cfg.epsilon <= 1:
            raise ValueError(f"epsilon must lie in [0, 1], got {cfg.epsilon}")
        if cfg.dtype not in _DTYPES:
            raise ValueError(f"unknown dtype {cfg.dtype!r}; valid choices: {list(_DTYPES)}")
        if cfg.backend not in BACKENDS:
            raise ValueError(f"unknown backend {cfg.backend!r}; valid choices: {list(BACKENDS)}")
        cfg.som_shape = tuple(int(s) for s in cfg.som_shape)
        return cfg

    def wundt_params(self) -> dict[str, float]:
        keys = (
            "f_plus_max",
            "f_minus_max",
            "rho_plus",
            "rho_minus",
            "f_plus_min",
            "f_minus_min",
            "novelty_scale",
        )
        return {k: getattr(self, k) for k in keys}


@dataclass
class StepOutput:
    """What one agent step produced, per robot (env slot order for ``action`` and ``q``)."""

    action: Tensor  # int64 [B]: index into the env's action slots; −1 when nothing is available
    novelty: Tensor  # [B] winner's efficacy before habituation
    reward: Tensor  # [B] Wundt(novelty)
    td_error: Tensor  # [B] X of the update of a(t−1); NaN on a robot's first step
    q: Tensor  # [B, M_env] Q(S(t), a) after the update; NaN where unavailable
    winner: Tensor = field(repr=False)  # int64 [B] best-matching SOM unit


class OutputRows:
    """Outputs of ``n`` steps of B robots, preallocated, filled row by row by :meth:`CuriousAgent.step_into`.

    A collector that keeps every step's outputs anyway hands these to the agent instead of gathering n
    :class:`StepOutput` objects (at B = 1 the per-step tensors cost more than the native step itself).
    """

    def __init__(self, n: int, b: int, m: int, dtype: torch.dtype) -> None:
        self.f = torch.empty(n, 3, b, dtype=dtype)  # novelty, reward, td_error
        self.q = torch.empty(n, b, m, dtype=dtype)
        self.i = torch.empty(n, 2, b, dtype=torch.long)  # action, winner
        self.actions = self.i[:, 0].unbind(0)  # row j's action, made once: the env needs it every step
        self.filled = 0
        # row j's addresses for the native kernel: base + j * row bytes
        self.ptrs = (self.f.data_ptr(), self.q.data_ptr(), self.i.data_ptr())
        self.row_bytes = tuple(t.stride(0) * t.element_size() for t in (self.f, self.q, self.i))

    def tensors(self) -> dict[str, Tensor]:
        """The filled rows as ``[n, B]`` (``q``: ``[n, B, M]``) tensors, keyed as the StepOutput fields."""
        n, f, i = self.filled, self.f, self.i
        return {
            "action": i[:n, 0].contiguous(),
            "novelty": f[:n, 0].contiguous(),
            "reward": f[:n, 1].contiguous(),
            "td_error": f[:n, 2].contiguous(),
            "q": self.q[:n],
            "winner": i[:n, 1].contiguous(),
        }


class _SlotMap:
    """Maps an env's fixed slots (names) onto a growing vocabulary's order."""

    def __init__(self) -> None:
        self.names: tuple | None = None  # None: not built yet (an env may have no slots at all)
        self.unknown: list[int] = []  # slot indices whose name is not in the vocabulary yet
        self.gather: Tensor | None = None  # vocab order -> slot index (C = a zero pad column)
        self.identity = False  # vocab index i lives in slot i for all i < len(vocab)
        self.padded = False

    def rebuild(self, names: Sequence[str | None], vocab: LabelVocabulary) -> None:
        self.names = tuple(names)
        pos = {n: i for i, n in enumerate(self.names) if n is not None}
        self.unknown = [i for i, n in enumerate(self.names) if n is not None and n not in vocab]
        order = [pos.get(n, len(self.names)) for n in vocab]
        self.padded = any(i == len(self.names) for i in order)
        self.identity = not self.padded and order == list(range(len(order)))
        self.gather = torch.tensor(order, dtype=torch.long)

    def to_vocab(self, x: Tensor, fill: float | bool = 0) -> Tensor:
        """``[B, C] -> [B, len(vocab)]``."""
        if self.identity:
            n = self.gather.numel()
            return x if n == x.shape[1] else x[:, :n]
        if self.padded:
            x = torch.cat([x, x.new_full((x.shape[0], 1), fill)], 1)
        return x.index_select(1, self.gather)


class CuriousAgent:
    """The paper's curious agent for B robots (paper §2.2; DESIGN §2–§3).

    ``seed`` is an int (robot b gets ``seed + b``) or one seed per robot; robot b of a batch behaves
    exactly like a single agent with robot b's seed (bit for bit with the native backend at any B; the torch
    modules' vectorised kernels can round differently from their scalar ones past a few robots, see
    docs/native.md). ``network`` names a :data:`NETWORKS` entry; the other
    keywords are :class:`AgentConfig` fields.
    """

    def __init__(
        self,
        batch_size: int = 1,
        seed: int | Sequence[int] = 0,
        network: str = "perceptron",
        **params: Any,
    ) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if network not in NETWORKS:
            raise ValueError(f"unknown network {network!r}; valid choices: {sorted(NETWORKS)}")
        self.config = AgentConfig.from_params(params)
        self.batch_size = int(batch_size)
        seeds = (
            [int(seed) + b for b in range(batch_size)] if isinstance(seed, int) else [int(s) for s in seed]
        )
        if len(seeds) != batch_size:
            raise ValueError(f"got {len(seeds)} seeds for batch_size {batch_size}")
        self.network_name = network
        self.rng = CounterRNG(seeds)
        self._normaliser = Normaliser()
        self.guard = SensationGuard()  # the one policy for values entering a step (curiotorch/guard.py)
        self._build()

    def _build(self) -> None:
        """(Re)create empty modules from ``self.config``: no labels, no actions, t = 0."""
        cfg, b = self.config, self.batch_size
        self.dtype = _DTYPES[cfg.dtype]
        self.labels = LabelVocabulary()
        self.actions = LabelVocabulary()
        self.perception = Perception(b, self.dtype, cfg.event)
        self.som = HabituatedSOM(
            b,
            cfg.som_shape,
            cfg.som_lr,
            cfg.som_sigma,
            cfg.tau,
            cfg.beta,
            cfg.n0,
            cfg.habituate_neighbours,
            self.dtype,
        )
        self.network = NETWORKS[self.network_name](
            b,
            alpha=cfg.alpha,
            gamma=cfg.gamma,
            activation=cfg.activation,
            derivative=cfg.derivative,
            tolerance=cfg.tolerance,
            dtype=self.dtype,
        )
        self.t = 0
        self.previous_action = torch.full((b,), -1, dtype=torch.long)
        self.wundt = WundtCurve(**cfg.wundt_params(), dtype=self.dtype)
        self._zero = torch.tensor(0.0, dtype=self.dtype)
        self._minus_inf = torch.tensor(float("-inf"), dtype=self.dtype)
        self._nan = torch.tensor(float("nan"), dtype=self.dtype)
        self._epsilon = torch.tensor(cfg.epsilon, dtype=torch.float64)  # 0-dim: no per-step conversion
        self._zero_index = torch.tensor(0)
        self._label_map = _SlotMap()
        self._action_map = _SlotMap()
        self._kernel = self._native_kernel()
        self.backend = "native" if self._kernel is not None else "torch"
        self.guard.lib = self._kernel.lib if self._kernel is not None else None

    def __getstate__(self) -> dict[str, Any]:
        """Pickle / deepcopy: the native kernel holds raw pointers, so it is rebuilt rather than copied."""
        state = self.__dict__.copy()
        state["_kernel"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernel = self._native_kernel()
        self.backend = "native" if self._kernel is not None else "torch"
        self.guard.lib = self._kernel.lib if self._kernel is not None else None

    def _native_kernel(self) -> Any:
        """The C kernel for this agent (``backend`` auto or native) or None: the torch modules compute."""
        if self.config.backend == "torch":
            return None
        from curiotorch import native

        why = native.supports(self)
        lib = native.library() if why is None else None
        if lib is None:
            why = why or native.unavailable_reason()
            if self.config.backend == "native":
                raise ValueError(f"backend 'native' is unavailable: {why}; valid choices: {list(BACKENDS)}")
            return None
        return native.AgentKernel(self, lib)

    # ------------------------------------------------------------------ growth
    def _sync(
        self, smap: _SlotMap, vocab: LabelVocabulary, names: Sequence[str | None], mask: Tensor
    ) -> bool:
        """Add the names of slots present for the first time; returns True when the vocabulary grew."""
        if tuple(names) != smap.names:
            smap.rebuild(names, vocab)
        if not smap.unknown:
            return False
        # bookkeeping on the host: a numpy view costs a fraction of a tensor op at small B
        seen = (mask if mask.device.type == "cpu" else mask.cpu()).numpy()[:, smap.unknown]
        if not seen.any():
            return False
        kind = "label" if vocab is self.labels else "action"
        limit = self.config.max_labels if kind == "label" else self.config.max_actions
        check_growth(kind, len(vocab), int(seen.any(0).sum()), limit)
        for i, hit in zip(smap.unknown, seen.any(0).tolist(), strict=True):
            if hit:
                vocab.add(smap.names[i])
        smap.rebuild(names, vocab)
        self._grow()  # now: a growth error of the other vocabulary must not leave this one ungrown
        return True

    def _grow(self) -> None:
        n_in, n_act = len(self.labels), len(self.actions)
        self.perception.grow(n_in)
        self.som.grow(n_in)
        self.network.grow(n_in, n_act)

    # ------------------------------------------------------------------ step
    def step(
        self,
        values: Tensor,
        present: Tensor,
        labels: Sequence[str | None],
        available: Tensor,
        actions: Sequence[str],
    ) -> StepOutput:
        """One time step of Figure 2 for every robot.

        ``values`` ``[B, C]`` normalised sensation per label slot, ``present`` ``[B, C]`` bool, ``labels`` the
        C slot names; ``available`` ``[B, M]`` bool over the env's M action slots named ``actions``.
        Values outside [0, 1] are clamped, non-finite ones make their label absent (curiotorch/guard.py).
        """
        values, present = self.guard(values, present, labels)
        if torch.is_inference_mode_enabled():  # e.g. inside the collector's loop: no context switch
            return self._step(values, present, labels, available, actions)
        with torch.inference_mode():
            return self._step(values, present, labels, available, actions)

    def _check_shapes(self, values, present, labels, available, actions) -> None:
        b = self.batch_size
        if values.shape[0] != b or present.shape != values.shape or available.shape[0] != b:
            raise ValueError(
                f"expected batch {b}: values {tuple(values.shape)}, present "
                f"{tuple(present.shape)}, available {tuple(available.shape)}"
            )
        if len(labels) != values.shape[1] or len(actions) != available.shape[1]:
            raise ValueError(
                f"{len(labels)} slot labels for {values.shape[1]} values / {len(actions)} "
                f"action names for {available.shape[1]} action slots"
            )

    def _step(self, values, present, labels, available, actions) -> StepOutput:
        if self._kernel is not None:
            return self._native_step(values, present, labels, available, actions)
        self._check_shapes(values, present, labels, available, actions)
        b = self.batch_size
        if not math.isfinite(values.sum().item()):
            bad = (~torch.isfinite(values)).nonzero()[0].tolist()
            raise ValueError(
                f"non-finite sensor value for robot {bad[0]}, label {labels[bad[1]]!r}; "
                "the agent's state is unchanged"
            )
        if present.dtype != torch.bool or available.dtype != torch.bool:
            present, available = present.to(torch.bool), available.to(torch.bool)
        grew = self._sync(self._label_map, self.labels, labels, present)
        grew = self._sync(self._action_map, self.actions, actions, available) or grew
        if grew:
            self._grow()
        m = self._label_map.to_vocab(present, False).clone()  # kept as S(t−1)'s mask: own it
        s = self._label_map.to_vocab(values, 0.0)
        s = (s if s.dtype == self.dtype else s.to(self.dtype)) * m
        avail = self._action_map.to_vocab(available, False)
        amask = torch.where(avail, self._zero, self._minus_inf)  # additive mask: 0 available, −inf not

        # Perception (§2.2): E(t) = S(t) − S(t−1) over labels present in both.
        previous = self.perception.previous
        e = self.perception(s, m)
        # Curiosity (§2.2): novelty from the HSOM, reward R(t) = Wundt(N(t)).
        novelty, winner = self.som(e)
        reward = self.wundt(novelty)
        # Learning (§2.2): Q-update of a(t−1) taken in S(t−1), with R(t) and S(t).
        if self.t > 0:
            q, td = self.network.learn(
                previous, self.previous_action, reward, s, amask, self.previous_action >= self._zero_index
            )
        else:
            q = self.network.observe(s)
            td = torch.full((b,), float("nan"), dtype=self.dtype)
        # Activation (§2.2): ε-greedy among the actions available now.
        action = epsilon_greedy(q, amask, self.rng.uniform(self.t, 1 + q.shape[1]), self._epsilon, avail)
        self.previous_action = action
        self.t += 1
        return StepOutput(
            self._action_to_env(action), novelty, reward, td, self._q_to_env(q, available), winner
        )

    def _native_step(self, values, present, labels, available, actions) -> StepOutput:
        """:meth:`_step` by the C kernel (curiotorch/native.py): same equations, same state tensors."""
        values, present, available = self._native_inputs(values, present, labels, available, actions)
        action, novelty, reward, td, q, winner = self._kernel.step(values, present, available)
        self.t += 1
        return StepOutput(action, novelty, reward, td, q, winner)

    def _native_inputs(self, values, present, labels, available, actions) -> tuple[Tensor, Tensor, Tensor]:
        """The native step's checks and growth: contiguous CPU inputs, finite values, new neurons."""
        self._check_shapes(values, present, labels, available, actions)
        kernel, f32, flag = self._kernel, torch.float32, torch.bool
        if values.dtype is not f32 or not values.is_cpu or not values.is_contiguous():
            values = values.to("cpu", f32).contiguous()
        if present.dtype is not flag or not present.is_cpu or not present.is_contiguous():
            present = present.to("cpu", flag).contiguous()
        if available.dtype is not flag or not available.is_cpu or not available.is_contiguous():
            available = available.to("cpu", flag).contiguous()
        bad = kernel.lib.first_nonfinite(values.data_ptr(), values.numel())
        if bad:
            robot, slot = divmod(bad - 1, values.shape[1])
            raise ValueError(
                f"non-finite sensor value for robot {robot}, label {labels[slot]!r}; "
                "the agent's state is unchanged"
            )
        grew = self._sync(self._label_map, self.labels, labels, present)
        grew = self._sync(self._action_map, self.actions, actions, available) or grew
        if grew:
            self._grow()
        return values, present, available

    # ------------------------------------------------------------------ steps into preallocated rows
    def output_rows(self, n: int, m: int) -> OutputRows:
        """Room for the outputs of ``n`` steps with ``m`` env action slots (see :meth:`step_into`)."""
        return OutputRows(n, self.batch_size, m, self.dtype)

    def step_into(
        self,
        values: Tensor,
        present: Tensor,
        labels: Sequence[str | None],
        available: Tensor,
        actions: Sequence[str],
        rows: OutputRows,
        j: int,
    ) -> Tensor:
        """:meth:`step`, with its outputs written to row ``j`` of ``rows``; returns the actions ``[B]``.

        Rows must be filled in order (j = ``rows.filled``). Same numbers as :meth:`step`.
        """
        values, present = self.guard(values, present, labels)
        if j != rows.filled:
            raise ValueError(f"rows are filled in order: expected row {rows.filled}, got {j}")
        if rows.q.shape[1:] != (self.batch_size, available.shape[1]) or rows.f.dtype != self.dtype:
            raise ValueError(
                f"rows for {tuple(rows.q.shape[1:])} robots x action slots of {rows.f.dtype}, this step has "
                f"{(self.batch_size, available.shape[1])} of {self.dtype}: make them with output_rows(n, M)"
            )
        kernel = self._kernel
        if kernel is None:
            with torch.inference_mode():
                out = self._step(values, present, labels, available, actions)
                rows.f[j, 0], rows.f[j, 1], rows.f[j, 2] = out.novelty, out.reward, out.td_error
                rows.q[j], rows.i[j, 0], rows.i[j, 1] = out.q, out.action, out.winner
        else:
            values, present, available = self._native_inputs(values, present, labels, available, actions)
            kernel.step_into(values, present, available, rows, j)
            self.t += 1
        rows.filled = j + 1
        return rows.actions[j]

    def _action_to_env(self, action: Tensor) -> Tensor:
        amap = self._action_map
        if amap.identity:
            return action
        slot = amap.gather.index_select(0, action.clamp(min=0))
        return torch.where(action >= 0, slot, action)

    def _q_to_env(self, q: Tensor, available: Tensor) -> Tensor:
        amap = self._action_map
        b, m_env = available.shape
        if amap.identity and q.shape[1] == m_env:
            out = q
        else:
            out = q.new_full((b, m_env + 1), float("nan"))
            out.index_copy_(1, amap.gather, q)
            out = out[:, :m_env]
        return torch.where(available, out, self._nan)

    # ------------------------------------------------------------------ strings
    def step_strings(
        self,
        sensations: str | Sequence[str],
        actions: str | Sequence[str],
        normaliser: Normaliser | None = None,
    ) -> tuple[list[str], StepOutput]:
        """Step from the paper's strings (one per robot): ``S((label:value)...)`` and ``A1 A2 A3``.

        Values are normalised by ``normaliser`` (running min–max for every label when None). Returns the
        chosen action names ('' where none was available) and the full :class:`StepOutput`.
        """
        if isinstance(sensations, str):
            sensations = [sensations]
        if isinstance(actions, str):
            actions = [actions]
        if len(sensations) != self.batch_size or len(actions) != self.batch_size:
            raise ValueError(f"need {self.batch_size} sensation and action strings")
        parsed = [parse_sensation(s) for s in sensations]
        acts = [parse_actions(a) for a in actions]
        if normaliser is not None:
            self._normaliser = normaliser
        names = list(self.labels)
        for p in parsed:
            names += [k for k in p if k not in names]
        act_names = list(self.actions)
        for a in acts:
            act_names += [k for k in a if k not in act_names]
        values = torch.zeros(self.batch_size, len(names))
        present = torch.zeros(self.batch_size, len(names), dtype=torch.bool)
        col = {n: i for i, n in enumerate(names)}
        for r, p in enumerate(parsed):
            for k, v in p.items():
                values[r, col[k]] = self._normaliser.normalise(k, v)
                present[r, col[k]] = True
        avail = torch.tensor([[n in a for n in act_names] for a in acts], dtype=torch.bool)
        out = self.step(values, present, names, avail, act_names)
        chosen = [act_names[i] if i >= 0 else "" for i in out.action.tolist()]
        return chosen, out

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue identically (loadable with ``torch.load(weights_only=True)``)."""
        cfg = dataclasses.asdict(self.config)
        cfg["som_shape"] = list(cfg["som_shape"])
        return {
            "version": 1,
            "normaliser": self._normaliser.state_dict(),
            "batch_size": self.batch_size,
            "seeds": list(self.rng.seeds),
            "t": self.t,
            "network_name": self.network_name,
            "config": cfg,
            "labels": self.labels.names,
            "actions": self.actions.names,
            "previous": self.perception.previous.clone(),
            "previous_present": self.perception.previous_present.clone(),
            "previous_action": self.previous_action.clone(),
            "som_weights": self.som.weights.clone(),
            "som_efficacy": self.som.efficacy.clone(),
            "network": {k: v.clone() for k, v in self.network.state_dict().items()},
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict` (config included); batch size and network type must match."""
        if state.get("version") != 1:
            raise ValueError(f"unsupported agent state version {state.get('version')!r}")
        if state["batch_size"] != self.batch_size or state["network_name"] != self.network_name:
            raise ValueError(
                f"state is for batch {state['batch_size']} / network {state['network_name']!r}, "
                f"agent has {self.batch_size} / {self.network_name!r}"
            )
        backend = self.config.backend  # how to compute is this agent's choice, not the saved state's
        self.config = AgentConfig.from_params({**state["config"], "backend": backend})
        self._build()
        self.labels.load_state_dict({"names": state["labels"]})
        self.actions.load_state_dict({"names": state["actions"]})
        self.rng = CounterRNG(state["seeds"])
        self._normaliser.load_state_dict(state["normaliser"])
        self.t = int(state["t"])
        self.perception.previous = state["previous"].clone()
        self.perception.previous_present = state["previous_present"].clone()
        self.previous_action = state["previous_action"].clone()
        self.som.weights = state["som_weights"].clone()
        self.som.efficacy = state["som_efficacy"].clone()
        for k, v in state["network"].items():
            setattr(self.network, k, v.clone())
