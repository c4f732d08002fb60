"""The agent's native kernel: ``csrc/agent_step.c`` built with the system C compiler, called via ctypes.

This is the agent's side only: the simulated arm's read-out has its own library and binding
(:mod:`curiotorch.envs.arm.native_readout`, ``csrc/arm_readout.c``); both are built by
:mod:`curiotorch.cbuild`.

At B = 1 an eager PyTorch agent step is ~74 dispatched tensor ops on a few dozen numbers, ~130 µs of pure
dispatch overhead against ~255 µs of MuJoCo physics per step; the C kernel does the same arithmetic in a few
µs (docs/train.md, "Speed"). It runs the equations of the torch modules in the same order on the agent's own
torch buffers (state dicts, checkpoints and growth are shared with the torch path); the torch modules remain
the reference, and tests/test_native.py checks the two agree step by step.

The shared library is compiled on first use (well under a second) into a cache folder
(``$CURIOTORCH_NATIVE_DIR``, else ``$XDG_CACHE_HOME/curiotorch`` or ``~/.cache/curiotorch``), named by a hash
of the sources and the flags, written to a temporary file and renamed (safe for parallel sweeps). Without a
compiler, or with ``CURIOTORCH_NATIVE=0``, :func:`library` returns None and says why in
:func:`unavailable_reason`; the agent's ``backend="auto"`` then uses the torch path.
"""

from __future__ import annotations

import ctypes
from typing import Any

import torch
from torch import Tensor

from curiotorch import cbuild

SOURCES = (cbuild.CSRC / "agent_step.c",)
# included: part of the cache key
HEADERS = (cbuild.CSRC / "splitmix.h", cbuild.CSRC / "portable.h", cbuild.CSRC / "unit_range.h")
CFLAGS = cbuild.CFLAGS
_compiler = cbuild.compiler

#: Version of the ``agent_ctx`` layout; csrc/agent_step.c's ``AGENT_CTX_VERSION`` must be the same.
AGENT_CTX_VERSION = 3


class AgentCtx(ctypes.Structure):
    """Mirror of ``agent_ctx`` in csrc/agent_step.c (same field order and types; checked against the
    library's ``agent_ctx_size()`` and ``agent_ctx_version()`` before first use)."""

    _fields_ = [
        *[(n, ctypes.c_int64) for n in ("B", "C", "MA", "L", "M", "K")],
        *[
            (n, ctypes.c_void_p)
            for n in (
                "lgather",
                "agather",
                "prev",
                "prev_present",
                "prev_action",
                "som_w",
                "som_n",
                "rate",
                "recovery",
                "keys",
                "qw",
                "last",
                "scratch",
                "err_fast",
                "err_slow",
                "err_started",
            )
        ],
        ("epsilon", ctypes.c_double),
        *[(n, ctypes.c_float) for n in ("decay", "alpha", "gamma", "tolerance")],
        *[(n, ctypes.c_float * 2) for n in ("wundt_slope", "wundt_offset", "wundt_height")],
        *[(n, ctypes.c_float) for n in ("scale", "rate_fast", "rate_slow")],
        *[(n, ctypes.c_int32) for n in ("activation", "stepwise", "motivation")],
    ]


def _bind(lib: ctypes.CDLL) -> None:
    """Declare the kernel's functions and check that ``agent_ctx`` matches :class:`AgentCtx`."""
    p = ctypes.c_void_p
    lib.agent_step.argtypes = [p, p, p, p, ctypes.c_int64, p, p, p]
    lib.agent_step.restype = ctypes.c_int64
    lib.first_outside_unit.argtypes = [p, ctypes.c_int64]
    lib.first_outside_unit.restype = ctypes.c_int64
    lib.portable_f32.argtypes, lib.portable_f32.restype = [ctypes.c_int32, p, p, p, p, ctypes.c_int64], None
    lib.portable_f64.argtypes, lib.portable_f64.restype = [p, p, ctypes.c_int64], None
    cbuild.check_layout(lib, "agent_ctx", AgentCtx, AGENT_CTX_VERSION, "csrc/agent_step.c")


_KERNEL = cbuild.Kernel("curiotorch_native", SOURCES, HEADERS, _bind)


def _build() -> ctypes.CDLL:
    """Build (or load the cached build of) the agent's kernel; raises RuntimeError when it cannot."""
    return _KERNEL.build(_compiler())


def library() -> ctypes.CDLL | None:
    """The compiled kernel (built on first call), or None when unavailable (:func:`unavailable_reason`)."""
    return _KERNEL.library(_build)


def unavailable_reason() -> str | None:
    """Why :func:`library` is None (None when it is available or was not asked for yet)."""
    return _KERNEL.unavailable_reason()


_ACTIVATIONS = {"linear": 0, "sigmoid": 1, "tanh": 2}

#: The motivations the kernel computes, in csrc/agent_step.c's order: name -> class name in
#: curiotorch.motivation (the class itself: a subclass may change the equations).
MOTIVATIONS = {
    "wundt": "WundtMotivation",
    "novelty": "NoveltyMotivation",
    "none": "NoMotivation",
    "progress": "ProgressMotivation",
}


def motivation_kind(module: Any) -> str | None:
    """The kernel's name for ``module``'s motivation, or None when the kernel does not compute it."""
    from curiotorch import motivation

    for kind, cls in MOTIVATIONS.items():
        if type(module) is getattr(motivation, cls):
            return kind
    return None


class AgentKernel:
    """The native step of one :class:`~curiotorch.agent.CuriousAgent`: a ctx over the parts' state tensors.

    The kernel reads the parts through their documented accessors: the perception's ``previous`` and
    ``previous_present``; the novelty detector's ``weights``, ``efficacy``, ``rate_table``,
    ``recovery_table`` and ``decay``; the network's ``weight``, ``last_input``, ``alpha``, ``gamma``,
    ``tolerance``, ``activation`` and ``derivative``; the motivation's (:data:`MOTIVATIONS`): Wundt
    ``curve`` (``slope``, ``offset``, ``height``), novelty ``scale``, or progress ``fast``, ``slow``,
    ``scale`` and its buffers ``error_fast``, ``error_slow``, ``started``; the policy's ``epsilon``; and the
    agent's ``previous_action``, ``rng.keys`` and :meth:`~curiotorch.agent.CuriousAgent.slot_gathers`.
    The ctx holds raw pointers into those tensors; it is rebuilt whenever the agent's ``layout`` counter
    moved (growth, loading, new env slots) or the env's slot widths changed. Everything it needs is checked
    by :func:`supports` when the agent is built.
    """

    def __init__(self, agent: Any, lib: ctypes.CDLL) -> None:
        self.agent = agent
        self.lib = lib
        self._call = lib.agent_step
        #: ``agent_step``'s address, for C that calls it itself (the arm's fused loop)
        self.address: int = ctypes.cast(lib.agent_step, ctypes.c_void_p).value
        self._key: tuple = (None, None, None)
        self._ctx = AgentCtx()
        self._ptr = ctypes.addressof(self._ctx)
        self._scratch = torch.zeros(0)
        self._refs: tuple = ()  # the tensors the ctx points into (kept alive)

    def ctx(self, c: int, ma: int) -> int:
        """Address of a ctx valid for env widths ``c`` (label slots) and ``ma`` (action slots)."""
        key = (c, ma, self.agent.layout)
        if key != self._key:
            self._fill(c, ma)
            self._key = key
        return self._ptr

    def _fill(self, c: int, ma: int) -> None:
        a, x = self.agent, self._ctx
        why = supports(a)
        if why is not None:
            raise RuntimeError(f"the native agent step no longer applies ({why}): use backend='torch'")
        som, net, per, mot = a.som, a.network, a.perception, a.motivation
        kind = motivation_kind(mot)
        lg, ag = a.slot_gathers()
        refs = (
            lg, ag, per.previous, per.previous_present, a.previous_action, som.weights, som.efficacy,
            som.rate_table, som.recovery_table, net.weight, net.last_input, a.rng.keys,
        )
        if kind == "progress":
            refs += (mot.error_fast, mot.error_slow, mot.started)
        if not all(t.is_contiguous() and t.is_cpu for t in refs):
            raise RuntimeError("the native agent step needs contiguous CPU state tensors")
        x.B, x.C, x.MA = a.batch_size, c, ma
        x.L, x.M, x.K = per.previous.shape[1], net.weight.shape[2], som.weights.shape[1]
        self._scratch = torch.zeros(5 * max(x.L, x.M, 1))
        x.lgather, x.agather = lg.data_ptr(), ag.data_ptr()
        x.prev, x.prev_present = per.previous.data_ptr(), per.previous_present.data_ptr()
        x.prev_action = a.previous_action.data_ptr()
        x.som_w, x.som_n = som.weights.data_ptr(), som.efficacy.data_ptr()
        x.rate, x.recovery = som.rate_table.data_ptr(), som.recovery_table.data_ptr()
        x.keys, x.qw, x.last = a.rng.keys.data_ptr(), net.weight.data_ptr(), net.last_input.data_ptr()
        x.scratch = self._scratch.data_ptr()
        x.epsilon = float(a.policy.epsilon)
        x.decay = float(som.decay)
        x.alpha, x.gamma, x.tolerance = net.alpha, net.gamma, net.tolerance
        x.motivation = list(MOTIVATIONS).index(kind)
        x.wundt_slope[:] = x.wundt_offset[:] = x.wundt_height[:] = (0.0, 0.0)
        x.scale = x.rate_fast = x.rate_slow = 0.0
        x.err_fast = x.err_slow = x.err_started = None
        if kind == "wundt":
            x.wundt_slope[:] = mot.curve.slope.tolist()
            x.wundt_offset[:] = mot.curve.offset.tolist()
            x.wundt_height[:] = mot.curve.height.tolist()
        elif kind in ("novelty", "progress"):
            x.scale = mot.scale  # a Python float: torch multiplies by it in float32, as the kernel does
        if kind == "progress":
            x.rate_fast, x.rate_slow = mot.fast, mot.slow
            x.err_fast, x.err_slow = mot.error_fast.data_ptr(), mot.error_slow.data_ptr()
            x.err_started = mot.started.data_ptr()
        x.activation = _ACTIVATIONS[net.activation]
        x.stepwise = int(net.derivative == "stepwise")
        self._refs = refs

    def step(self, values: Tensor, present: Tensor, available: Tensor) -> tuple[Tensor, ...]:
        """One agent step; returns (action, novelty, reward, td_error, q, winner) like ``StepOutput``.

        The inputs must be contiguous CPU tensors (float32, bool, bool) of the agent's batch size.
        """
        b, ma = self.agent.batch_size, available.shape[1]
        f = torch.empty(3, b)  # novelty, reward, td_error
        q = torch.empty(b, ma)
        i = torch.empty(2, b, dtype=torch.long)  # action, winner
        self._run(values, present, available, f.data_ptr(), q.data_ptr(), i.data_ptr())
        novelty, reward, td = f.unbind(0)
        action, winner = i.unbind(0)
        return action, novelty, reward, td, q, winner

    def step_into(self, values: Tensor, present: Tensor, available: Tensor, rows: Any, j: int) -> None:
        """:meth:`step` with the outputs written to row ``j`` of ``rows`` (an ``agent.OutputRows``)."""
        (f, q, i), (fb, qb, ib) = rows.ptrs, rows.row_bytes
        self._run(values, present, available, f + j * fb, q + j * qb, i + j * ib)

    def _run(self, values: Tensor, present: Tensor, available: Tensor, f: int, q: int, i: int) -> None:
        """Call ``agent_step`` with outputs at addresses ``f`` ([3, B] float32), ``q`` ([B, M]), ``i``."""
        rc = self._call(
            self.ctx(values.shape[1], available.shape[1]),
            values.data_ptr(),
            present.data_ptr(),
            available.data_ptr(),
            self.agent.t,
            f,
            q,
            i,
        )
        if rc:
            raise RuntimeError(f"native agent step failed (code {rc}) after its input checks passed")


def supports(agent: Any) -> str | None:
    """None when the native kernel computes exactly what ``agent``'s parts do, else why not.

    The kernel is the paper's composition: curiotorch's perceptron network, habituated SOM, ε-greedy policy,
    the paper's perception and the Wundt motivation, or one of the other motivations of :data:`MOTIVATIONS`
    (the classes themselves: a subclass may change the equations), in float32, with any of its activations.
    """
    from curiotorch.curiosity import HabituatedSOM
    from curiotorch.learning import GrowingPerceptronQ
    from curiotorch.perception import Perception
    from curiotorch.policy import EpsilonGreedy

    if agent.dtype != torch.float32:
        return f"dtype {agent.config.dtype} (the kernel is float32)"
    parts = (
        (agent.network, GrowingPerceptronQ, "network"),
        (agent.som, HabituatedSOM, "novelty"),
        (agent.policy, EpsilonGreedy, "policy"),
    )
    for module, cls, group in parts:
        if type(module) is not cls:
            return f"{group} {type(module).__name__} is not the paper's {cls.__name__}"
    if motivation_kind(agent.motivation) is None:
        names = ", ".join(MOTIVATIONS.values())
        return f"motivation {type(agent.motivation).__name__} is not one the kernel computes ({names})"
    if type(agent.perception) is not Perception:
        kind = getattr(agent.perception, "kind", type(agent.perception).__name__)
        return f"perception {kind!r}: the kernel computes only the paper's event E = S(t) − S(t−1)"
    return None
