"""The curious agent (paper §2.2, Figure 2): perception → curiosity → learning → activation, batched.

One :meth:`CuriousAgent.step` per time step, for B independent robots at once::

    sensation S(t) ──perception──▶ event E(t) = S(t) − S(t−1)
                   ──novelty─────▶ novelty N(t) (the habituated SOM)
                   ──motivation──▶ reward R(t) (the Wundt curve of N(t))
                   ──network─────▶ Q-update of a(t−1) taken in S(t−1), with R(t) and S(t)
                   ──policy──────▶ a(t) among the actions available now (ε-greedy)

Novelty detector, motivation, network and policy are parts chosen by config (:mod:`curiotorch.parts`,
docs/agent.md). The agent knows nothing of the robot beforehand: a label gets an input neuron (and a SOM
dimension) the first time it is present, an action gets an output neuron the first time it is available.
Environments hand over fixed-width label slots and masks (docs/interfaces.md); the agent maps slots to its
own growing vocabulary by name (curiotorch/slot_map.py).

:class:`CuriousAgent` is the TorchRL policy (``agent.bind(env)``, then ``agent(td)``); :class:`AgentCore`
beneath it holds the equations and the state. What an agent is built from is in curiotorch/agent_config.py
(:func:`build_agent` builds one from a config), what a step gives back in curiotorch/agent_outputs.py.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from curiotorch import parts
from curiotorch.agent_config import (  # noqa: F401 (AgentConfig, LEGACY_KEYS: re-exported, the agent's config)
    BACKENDS,
    DTYPES,
    LEGACY_KEYS,
    AgentConfig,
    Part,
    agent_kwargs,
    compose_parts,
    event_part,
)
from curiotorch.agent_outputs import KEYS, OutputRows, StepOutput
from curiotorch.curiosity import NoveltyDetector
from curiotorch.guard import SensationGuard, check_growth
from curiotorch.learning import QNetwork
from curiotorch.motivation import Motivation
from curiotorch.perception import Perception
from curiotorch.policy import Policy
from curiotorch.rng import CounterRNG
from curiotorch.sensation import LabelVocabulary, Normaliser, parse_actions, parse_sensation
from curiotorch.slot_map import SlotMap
from curiotorch.structure_memory import StructureMemory

log = logging.getLogger(__name__)
_logged: set[str] = set()
#: What the agent module reads from a TensorDict (the env's observation keys, docs/interfaces.md).
IN_KEYS = ("sensation", "present", "action_mask")


def build_agent(cfg: Any) -> CuriousAgent:
    """The agent a composed config describes (curiotorch/config.py): the one place a config becomes an
    agent (``train``, ``view`` and the analyses build theirs here, through ``train.make_agent``)."""
    return CuriousAgent(**agent_kwargs(cfg))


class CuriousAgent(TensorDictModuleBase):
    """The paper's curious agent for B robots (paper §2.2), built from parts (docs/agent.md).

    ``network``, ``novelty``, ``motivation``, ``policy`` and ``perception`` each name a part: a registered
    name (:data:`curiotorch.parts.REGISTRY`, e.g. ``"mlp"``), a spec mapping with ``_target_`` and the part's
    parameters, or a class / ``functools.partial``. Other keywords are :class:`AgentConfig` fields
    (``max_labels``, ``event``, ...) or flat keywords of earlier versions (``epsilon=0.2``, ``som_lr=0.5``,
    ...: :data:`LEGACY_KEYS`), which set the parameter of the part that owns them.

    ``seed`` is an int (robot b gets ``seed + b``) or one seed per robot; robot b of a batch behaves
    exactly like a single agent with robot b's seed (bit for bit with the native backend at any B; the torch
    modules' vectorised kernels can round differently from their scalar ones past a few robots, see
    docs/native.md).

    A TorchRL policy: bound once to an env (:meth:`bind`), ``agent(td)`` reads :data:`IN_KEYS` and writes
    ``action`` and its outputs under ``"agent"`` (:data:`curiotorch.agent_outputs.KEYS`), so that
    ``torchrl.collectors.Collector(env, agent.bind(env), ...)`` drives it (docs/interfaces.md). Beneath the
    module, the positional :meth:`step` and :meth:`step_into` are the fast path (the same numbers) of
    :attr:`core`, an :class:`AgentCore` that holds the equations and the state; its attributes read through
    the module (``agent.network``, ``agent.t``, ``agent.labels``, ...). The parts are not registered
    submodules: the whole state is :meth:`state_dict` (what ``Collector.state_dict()`` saves as the policy's),
    and the agent learns inside its step, with no optimiser outside it.
    """

    def __init__(
        self,
        batch_size: int = 1,
        seed: int | Sequence[int] = 0,
        network: Part | None = None,
        novelty: Part | None = None,
        motivation: Part | None = None,
        policy: Part | None = None,
        dtype: str = "float32",
        backend: str = "auto",
        structure_memory: bool | str = False,
        perception: Part | None = None,
        **params: Any,
    ) -> None:
        super().__init__()
        self.in_keys, self.out_keys = list(IN_KEYS), list(KEYS.values())
        parts_given = {"network": network, "novelty": novelty, "motivation": motivation, "policy": policy,
                       "perception": perception}
        self.core = AgentCore(batch_size, seed, dtype=dtype, backend=backend,
                              structure_memory=structure_memory, **parts_given, **params)
        self.spec: Any = None  # the outputs' TorchRL spec, made by bind()
        self._env: Any = None  # the env bind() tied this module to
        self._last: tuple | None = None  # the last module call: (env step, inputs, core t after, outputs)

    # ------------------------------------------------------------------ the core's attributes
    def __getattr__(self, name: str) -> Any:
        """The core's attributes (``network``, ``t``, ``labels``, ``backend``, ``describe``, ...)."""
        core = self.__dict__.get("core")
        if core is None:  # being built or unpickled: nn.Module's own lookup
            return super().__getattr__(name)
        return getattr(core, name)

    def __setattr__(self, name: str, value: Any) -> None:
        """An attribute the core has is the core's; the module's own (``spec``, ...) are plain."""
        core = self.__dict__.get("core")
        if core is not None and name in core.__dict__:
            setattr(core, name, value)
        else:
            object.__setattr__(self, name, value)  # nothing is registered (see the class docstring)

    def __getstate__(self) -> dict[str, Any]:
        """Pickle / deepcopy: the core rebuilds its native kernel; an env does not travel with its agent
        (bind the copy to one)."""
        return {**self.__dict__, "_env": None, "_last": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    @property
    def som(self) -> NoveltyDetector:
        """The novelty part (read-only; ``agent.novelty`` is its name): kept for curiotorch/native.py and
        curiotorch/analysis/memory.py, which read the habituated SOM's tensors through it."""
        return self.core.novelty

    # ------------------------------------------------------------------ the fast path, positional
    def step(
        self,
        values: Tensor,
        present: Tensor,
        labels: Sequence[str | None],
        available: Tensor,
        actions: Sequence[str],
    ) -> StepOutput:
        """One time step of Figure 2 for every robot (:meth:`AgentCore.step`)."""
        return self.core.step(values, present, labels, available, actions)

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
        """:meth:`step` with its outputs written to row ``j`` of ``rows`` (:meth:`AgentCore.step_into`)."""
        return self.core.step_into(values, present, labels, available, actions, rows, j)

    def output_rows(self, n: int, m: int) -> OutputRows:
        """Room for the outputs of ``n`` steps with ``m`` env action slots (see :meth:`step_into`)."""
        return self.core.output_rows(n, m)

    def native_handle(self, values, present, labels, available, actions, rows, j):
        """:meth:`AgentCore.native_handle` (None when :meth:`step_into` is not this class's own: a subclass's
        or a patched one runs as it is)."""
        if type(self).step_into is not _OWN_STEP_INTO or "step_into" in vars(self):
            return None
        return self.core.native_handle(values, present, labels, available, actions, rows, j)

    def native_steps_done(self, rows: OutputRows, k: int) -> None:
        """:meth:`AgentCore.native_steps_done`."""
        self.core.native_steps_done(rows, k)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue identically (:meth:`AgentCore.state_dict`)."""
        return self.core.state_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict` (:meth:`AgentCore.load_state_dict`)."""
        self.core.load_state_dict(state)
        self._last = None

    # ------------------------------------------------------------------ the TorchRL policy
    def bind(self, env: Any) -> CuriousAgent:
        """Tie this module to ``env`` (docs/interfaces.md's contract) and return it: ``agent(td)`` then needs
        only the TensorDict.

        The env's ``slot_labels`` and ``action_names`` are read at every call, not copied, so slots that
        gain names later (a module attached, an NXT sensor found) are followed. Also sets :attr:`spec`, the
        outputs' TorchRL spec (fixed width: the env's action slots), from which TorchRL's ``Collector``
        preallocates its buffers instead of calling the policy once to find its outputs.
        """
        from torchrl.data import Categorical, Composite, Unbounded

        missing = [k for k in ("slot_labels", "action_names", "batch_size") if not hasattr(env, k)]
        if missing:
            raise TypeError(f"bind({type(env).__name__}): the env lacks {missing} (docs/interfaces.md)")
        shape = tuple(env.batch_size)
        if shape != (self.core.batch_size,):
            raise ValueError(f"bind: env batch size {list(shape)}, agent batch size [{self.core.batch_size}]")
        b, m = self.core.batch_size, len(env.action_names)
        f = {"dtype": self.core.dtype}
        out = Composite(
            novelty=Unbounded(shape=(b,), **f), reward=Unbounded(shape=(b,), **f),
            td_error=Unbounded(shape=(b,), **f), q=Unbounded(shape=(b, m), **f), shape=(b,),
        )
        self.spec = Composite(
            action=Categorical(m, shape=(b,), dtype=torch.int64), agent=out, shape=(b,)
        )
        self._env = env
        self._last = None
        return self

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One step of Figure 2 from ``tensordict`` (batch ``[B]``: :data:`IN_KEYS`); writes ``action`` and
        ``("agent", novelty | reward | td_error | q)`` into it and returns it.

        The agent learns once per env step: a call on the step it already acted on (the env's
        ``step_count`` and the agent's own t unchanged since, the same inputs) gives that step's outputs
        again and changes nothing. So a probe on the reset observation (TorchRL's, or a re-evaluation of
        the last observation) does not make the agent learn; an env without ``step_count`` learns on every
        call.
        """
        env = self._env
        if env is None:
            raise RuntimeError("CuriousAgent: call agent.bind(env) before agent(td) (docs/interfaces.md)")
        values, present = tensordict.get("sensation"), tensordict.get("present")
        available = tensordict.get("action_mask")
        count = getattr(env, "step_count", None)
        last = self._last
        inputs = (values, present, available)
        if (last is not None and count is not None and last[0] == count and last[2] == self.core.t
                and all(torch.equal(x, y) for x, y in zip(last[1], inputs, strict=True))):
            out = last[3]  # the step it already acted on: its outputs, nothing learnt
        else:
            out = self.core.step(values, present, env.slot_labels, available, env.action_names)
            kept = (values.clone(), present.clone(), available.clone())
            self._last = (count, kept, self.core.t, out)
        for name, key in KEYS.items():
            tensordict.set(key, getattr(out, name))
        return tensordict


_OWN_STEP_INTO = CuriousAgent.step_into


class AgentCore:
    """The curious agent's equations and state beneath :class:`CuriousAgent` (the same arguments).

    A plain class, so that a step's attribute reads and writes stay cheap: on an ``nn.Module`` each costs
    ~10x a plain one (measured: ~8 µs more per native step at B = 1).
    """

    def __init__(
        self,
        batch_size: int = 1,
        seed: int | Sequence[int] = 0,
        network: Part | None = None,
        novelty: Part | None = None,
        motivation: Part | None = None,
        policy: Part | None = None,
        dtype: str = "float32",
        backend: str = "auto",
        structure_memory: bool | str = False,
        perception: Part | None = None,
        **params: Any,
    ) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        given = {"network": network, "novelty": novelty, "motivation": motivation, "policy": policy,
                 "perception": perception}
        common = {f.name for f in dataclasses.fields(AgentConfig)}
        config = {"dtype": dtype, "backend": backend, "structure_memory": structure_memory}
        config.update({k: v for k, v in params.items() if k in common})
        self.parts = compose_parts(given, {k: v for k, v in params.items() if k not in common})
        self.config = AgentConfig.from_params(config)
        self.parts = event_part(self.parts, self.config.event)
        self.batch_size = int(batch_size)
        seeds = (
            [int(seed) + b for b in range(batch_size)] if isinstance(seed, int) else [int(s) for s in seed]
        )
        if len(seeds) != batch_size:
            raise ValueError(f"got {len(seeds)} seeds for batch_size {batch_size}")
        self.rng = CounterRNG(seeds)
        self._normaliser = Normaliser()
        self.guard = SensationGuard()  # the one policy for values entering a step (curiotorch/guard.py)
        self._build()

    @property
    def network_name(self) -> str:
        """The network's short name (its config file's, else its class name)."""
        return self.parts["network"]["name"]

    def describe(self) -> str:
        """One line: the composition, the dtype, and which backend computes it and why."""
        names = " + ".join(spec["name"] for g, spec in self.parts.items()  # the paper's perception: unnamed
                           if g != "perception" or spec["_target_"] != parts.REGISTRY[g]["difference"])
        return f"{names}, {self.config.dtype}, {self.backend} backend ({self.backend_reason})"

    def hparams(self) -> dict[str, Any]:
        """Every resolved parameter, flat: ``agent.dtype``, ``network._target_``, ``network.alpha``, ..."""
        flat = {f"agent.{k}": v for k, v in dataclasses.asdict(self.config).items()}
        for group, spec in self.parts.items():
            flat.update({f"{group}.{k}": v for k, v in spec.items()})
        return flat

    @property
    def som(self) -> NoveltyDetector:
        """The novelty part (read-only; ``agent.novelty`` is its name): kept for curiotorch/native.py and
        curiotorch/analysis/memory.py, which read the habituated SOM's tensors through it."""
        return self.novelty

    def _build(self) -> None:
        """(Re)create empty parts from ``self.parts`` and ``self.config``: no labels, no actions, t = 0."""
        b = self.batch_size
        self.dtype = DTYPES[self.config.dtype]
        self.labels = LabelVocabulary()
        self.actions = LabelVocabulary()
        sizes = {"batch_size": b, "dtype": self.dtype, "seeds": list(self.rng.seeds)}
        self.perception: Perception = parts.build("perception", self.parts["perception"], **sizes)
        self.network: QNetwork = parts.build("network", self.parts["network"], **sizes)
        self.novelty: NoveltyDetector = parts.build("novelty", self.parts["novelty"], **sizes)
        self.motivation: Motivation = parts.build("motivation", self.parts["motivation"], **sizes)
        self.policy: Policy = parts.build("policy", self.parts["policy"], **sizes)
        # a structure-aware network (networks/structure.py) is told each step's labels and actions
        self._structure_aware = callable(getattr(self.network, "structure", None))
        self._senses = bool(getattr(self.motivation, "senses", False))
        self.t = 0
        self.previous_action = torch.full((b,), -1, dtype=torch.long)
        self._zero = torch.tensor(0.0, dtype=self.dtype)
        self._minus_inf = torch.tensor(float("-inf"), dtype=self.dtype)
        self._nan = torch.tensor(float("nan"), dtype=self.dtype)
        self._zero_index = torch.tensor(0)
        self._label_map = SlotMap()
        self._action_map = SlotMap()
        self.layout = 0  # bumped whenever a state tensor is replaced (growth, loading): the kernel rebuilds
        self._structures = StructureMemory.for_agent(self)
        self._kernel, self.backend_reason = self._native_kernel()
        self._compiled = self._compiled_step()
        self.backend = "native" if self._kernel is not None else "compile" if self._compiled else "torch"
        message = f"agent backend: {self.backend} ({self.backend_reason})"
        if self.config.backend == "auto" and message not in _logged:
            _logged.add(message)
            log.info(message)
        self.guard.lib = self._kernel.lib if self._kernel is not None else None

    def __getstate__(self) -> dict[str, Any]:
        """Pickle / deepcopy: the native kernel holds raw pointers, so it is rebuilt rather than copied."""
        state = self.__dict__.copy()
        state["_kernel"] = None
        state["_compiled"] = None  # compiled code is not copied: the copy compiles its own
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernel, self.backend_reason = self._native_kernel()
        self._compiled = self._compiled_step()
        self.backend = "native" if self._kernel is not None else "compile" if self._compiled else "torch"
        self.guard.lib = self._kernel.lib if self._kernel is not None else None

    def _native_kernel(self) -> tuple[Any, str]:
        """The C kernel for this agent (``backend`` auto or native) or None, and why."""
        if self.config.backend in ("torch", "compile"):
            return None, f"backend={self.config.backend}"
        from curiotorch import native

        why = native.supports(self)
        lib = native.library() if why is None else None
        if lib is None:
            why = why or native.unavailable_reason() or "native kernels unavailable"
            if self.config.backend == "native":
                raise ValueError(f"backend 'native' is unavailable: {why}; valid choices: {list(BACKENDS)}")
            return None, why
        mot = type(self.motivation).__name__
        what = "the paper's composition" + ("" if native.motivation_kind(self.motivation) == "wundt"
                                            else f" with {mot}")
        return native.AgentKernel(self, lib), f"{what} in float32: the C kernel computes it"

    def _compiled_step(self) -> Any:
        """``backend=compile``: :meth:`_equations` compiled by ``torch.compile`` (curiotorch/compiled.py),
        or None with :attr:`backend_reason` saying why the torch modules run it eagerly instead."""
        if self.config.backend != "compile":
            return None
        from curiotorch import compiled

        why = compiled.unavailable_reason() or compiled.unsupported_reason(self)
        if why is not None:
            self.backend_reason = f"backend=compile falls back to the torch modules: {why}"
            key = f"agent backend: torch ({self.backend_reason})"
            if key not in _logged:
                _logged.add(key)
                log.warning(key)
            return None
        self.backend_reason = "the torch modules compiled by torch.compile (Inductor, one compile per layout)"
        previous = getattr(self, "_compiled", None)  # a rebuild (loading): the same code, the counts so far
        return previous if previous is not None else compiled.CompiledStep(self)

    def _context(self) -> contextlib.AbstractContextManager:
        """inference_mode, unless the network trains by autograd (then no_grad: it enables grad itself)."""
        return torch.no_grad() if self.network.needs_grad else torch.inference_mode()

    # ------------------------------------------------------------------ growth
    def _sync(
        self, smap: SlotMap, vocab: LabelVocabulary, names: Sequence[str | None], mask: Tensor
    ) -> bool:
        """Add the names of slots present for the first time; returns True when the vocabulary grew."""
        if tuple(names) != smap.names:
            smap.rebuild(names, vocab)
            self.layout += 1
        if not smap.unknown:
            return False
        # bookkeeping on the host: a numpy view costs a fraction of a tensor op at small B, and the mask of
        # the last step without a new name, compared as bytes, a fraction of indexing it again
        host = (mask if mask.device.type == "cpu" else mask.cpu()).numpy()
        key = host.tobytes()
        if key == smap.quiet:
            return False
        seen = host[:, smap.unknown]
        if not seen.any():
            smap.quiet = key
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
        self.novelty.grow(n_in)
        with self._context():
            self.network.grow(n_in, n_act)
        self.layout += 1

    def _prepare(self, values, present, labels, available, actions) -> None:
        """Growth and structure memory of a step whose inputs passed their checks."""
        self._sync(self._label_map, self.labels, labels, present)  # each grows the parts when it adds
        self._sync(self._action_map, self.actions, actions, available)
        if self._structures is not None:
            self._structures.update(self, present, labels, available, actions)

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
        if torch.is_inference_mode_enabled() and not self.network.needs_grad:  # no context switch
            return self._step(values, present, labels, available, actions)
        with self._context():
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
        if present.dtype != torch.bool or available.dtype != torch.bool:
            present, available = present.to(torch.bool), available.to(torch.bool)
        self._prepare(values, present, labels, available, actions)
        uniforms = self.rng.uniform(self.t, self.policy.draws(len(self.actions)))  # the policy's, [B, n]
        equations = self._equations if self._compiled is None else self._compiled.step
        action, env_action, novelty, reward, td, q, winner = equations(
            values, present, available, uniforms, self.t == 0
        )
        self.previous_action = action
        self.t += 1
        return StepOutput(env_action, novelty, reward, td, q, winner)

    def _equations(self, values, present, available, uniforms, first: bool) -> tuple[Tensor, ...]:
        """Figure 2's tensor work of one step after growth (what ``backend=compile`` compiles,
        curiotorch/compiled.py): (action in the vocabulary, action, novelty, reward, TD error, Q, winner)."""
        b = self.batch_size  # values are finite and in [0, 1]: step()/step_into() ran the guard
        # kept as S(t−1)'s mask: own it (contiguous: a compiled step's strides stay those of its layout)
        m = self._label_map.to_vocab(present, False).clone(memory_format=torch.contiguous_format)
        s = self._label_map.to_vocab(values, 0.0)
        s = (s if s.dtype == self.dtype else s.to(self.dtype)) * m
        avail = self._action_map.to_vocab(available, False)
        additive = torch.where(avail, self._zero, self._minus_inf)  # additive mask: 0 available, −inf not

        # Perception (§2.2): E(t) = S(t) − S(t−1) over labels present in both (or the perception part's).
        previous = self.perception.previous
        e = self.perception(s, m)
        # Curiosity (§2.2): novelty N(t) from the novelty detector, reward R(t) from the motivation.
        # A motivation that senses (pain, §5.1) also reads S(t), in the vocabulary's order.
        sensed = {"sensation": s, "present": m, "labels": self.labels.names} if self._senses else {}
        novelty, winner, reward = self.perception.curiosity(self.novelty, self.motivation, e, **sensed)
        # Learning (§2.2): Q-update of a(t−1) taken in S(t−1), with R(t) and S(t).
        if self._structure_aware:
            self.network.structure(m, avail)
        if not first:
            q, td = self.network.learn(
                previous, self.previous_action, reward, s, additive, self.previous_action >= self._zero_index
            )
        else:
            q = self.network.observe(s)
            td = torch.full((b,), float("nan"), dtype=self.dtype)
        # Activation (§2.2): the policy (ε-greedy) among the actions available now.
        action = self.policy(q, additive, uniforms, avail)
        return action, self._action_to_env(action), novelty, reward, td, self._q_to_env(q, available), winner

    def _native_step(self, values, present, labels, available, actions) -> StepOutput:
        """:meth:`_step` by the C kernel (curiotorch/native.py): same equations, same state tensors."""
        values, present, available = self._native_inputs(values, present, labels, available, actions)
        action, novelty, reward, td, q, winner = self._kernel.step(values, present, available)
        self.t += 1
        return StepOutput(action, novelty, reward, td, q, winner)

    def _native_inputs(self, values, present, labels, available, actions) -> tuple[Tensor, Tensor, Tensor]:
        """The native step's checks and growth: contiguous CPU inputs, new neurons (the guard ran first)."""
        self._check_shapes(values, present, labels, available, actions)
        f32, flag = torch.float32, torch.bool
        if values.dtype is not f32 or not values.is_cpu or not values.is_contiguous():
            values = values.to("cpu", f32).contiguous()
        if present.dtype is not flag or not present.is_cpu or not present.is_contiguous():
            present = present.to("cpu", flag).contiguous()
        if available.dtype is not flag or not available.is_cpu or not available.is_contiguous():
            available = available.to("cpu", flag).contiguous()
        self._prepare(values, present, labels, available, actions)
        return values, present, available

    def slot_gathers(self) -> tuple[Tensor, Tensor]:
        """Vocabulary order -> env slot index, for labels and actions (an index past the slots: none)."""
        return self._label_map.gather, self._action_map.gather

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
        problem = self._rows_problem(rows, j, available)
        if problem is not None:
            raise ValueError(problem)
        kernel = self._kernel
        if kernel is None:
            with self._context():
                out = self._step(values, present, labels, available, actions)
                rows.f[j, 0], rows.f[j, 1], rows.f[j, 2] = out.novelty, out.reward, out.td_error
                rows.q[j], rows.i[j, 0], rows.i[j, 1] = out.q, out.action, out.winner
        else:
            values, present, available = self._native_inputs(values, present, labels, available, actions)
            kernel.step_into(values, present, available, rows, j)
            self.t += 1
        rows.filled = j + 1
        return rows.actions[j]

    def _rows_problem(self, rows: OutputRows, j: int, available: Tensor) -> str | None:
        """Why row ``j`` of ``rows`` cannot take this step's outputs (None: it can)."""
        if j != rows.filled:
            return f"rows are filled in order: expected row {rows.filled}, got {j}"
        if rows.q.shape[1:] != (self.batch_size, available.shape[1]) or rows.f.dtype != self.dtype:
            return (
                f"rows for {tuple(rows.q.shape[1:])} robots x action slots of {rows.f.dtype}, this step has "
                f"{(self.batch_size, available.shape[1])} of {self.dtype}: make them with output_rows(n, M)"
            )
        return None

    def native_handle(
        self,
        values: Tensor,
        present: Tensor,
        labels: Sequence[str | None],
        available: Tensor,
        actions: Sequence[str],
        rows: OutputRows,
        j: int,
    ) -> tuple[int, int, int, Tensor, Tensor] | None:
        """For C that runs this agent's native steps itself (the arm's fused loop): :meth:`step_into`'s work
        for row ``j`` up to its kernel call, or None when that step must go through :meth:`step_into`.

        Returns ``(agent_step address, ctx address, t, present, available)`` (the inputs as the kernel takes
        them). Valid for every further step on the same ``present``, ``available``, labels and actions whose
        values lie in [0, 1] (the guard has nothing to do then, and no slot is new): the caller checks the
        values, calls the kernel with t, t + 1, ... and reports the steps it took (:meth:`native_steps_done`).
        """
        kernel = self._kernel
        if kernel is None or self._structures is not None or not self.guard.in_unit(values):
            return None
        if self._rows_problem(rows, j, available) is not None:  # step_into says what is wrong
            return None
        values, present, available = self._native_inputs(values, present, labels, available, actions)
        return kernel.address, kernel.ctx(values.shape[1], available.shape[1]), self.t, present, available

    def native_steps_done(self, rows: OutputRows, k: int) -> None:
        """``k`` native steps were taken into ``rows`` from outside (:meth:`native_handle`)."""
        self.t += k
        rows.filled += k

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

        def own(sd: Mapping[str, Any]) -> dict[str, Any]:
            return {k: v.clone() if isinstance(v, Tensor) else v for k, v in sd.items()}

        return {
            "version": 2,
            "normaliser": self._normaliser.state_dict(),
            "batch_size": self.batch_size,
            "seeds": list(self.rng.seeds),
            "t": self.t,
            "config": dataclasses.asdict(self.config),
            "parts": {g: dict(spec) for g, spec in self.parts.items()},
            "labels": self.labels.names,
            "actions": self.actions.names,
            "perception": own(self.perception.state_dict()),
            "previous_action": self.previous_action.clone(),
            "network": own(self.network.state_dict()),
            "novelty": own(self.novelty.state_dict()),
            "motivation": own(self.motivation.state_dict()),
            "structures": self._structures.state_dict() if self._structures is not None else None,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict`: the parts and config it names, then each part's own state.

        The batch size must match; the backend stays this agent's choice. The parts are rebuilt empty,
        grown to the saved vocabulary and given their state by their own ``load_state_dict``.
        """
        if state.get("version") != 2:
            raise ValueError(f"unsupported agent state version {state.get('version')!r} (expected 2)")
        if state["batch_size"] != self.batch_size:
            raise ValueError(f"state is for batch {state['batch_size']}, agent has {self.batch_size}")
        backend = self.config.backend  # how to compute is this agent's choice, not the saved state's
        self.config = AgentConfig.from_params({**state["config"], "backend": backend})
        saved = state["parts"]
        self.parts = event_part({g: parts.resolve(g, spec) for g, spec in saved.items()}, self.config.event)
        self.rng = CounterRNG(state["seeds"])
        self._build()
        for name in state["labels"]:
            self.labels.add(name)
        for name in state["actions"]:
            self.actions.add(name)
        self._grow()
        self._normaliser.load_state_dict(state["normaliser"])
        self.t = int(state["t"])
        self.perception.load_state_dict(state["perception"])
        self.previous_action = state["previous_action"].clone()
        with self._context():
            self.network.load_state_dict(state["network"])
        self.novelty.load_state_dict(state["novelty"])
        self.motivation.load_state_dict(state["motivation"])
        if self._structures is not None and state.get("structures") is not None:
            self._structures.load_state_dict(state["structures"])
        self.layout += 1

