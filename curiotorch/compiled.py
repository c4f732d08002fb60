"""``agent.backend=compile``: the torch modules' step compiled by ``torch.compile`` (docs/native.md).

The agent's tensor work after growth (:meth:`curiotorch.agent.AgentCore._equations`: perception, novelty,
motivation, network, policy and the slot maps) is traced by TorchDynamo and compiled by Inductor into C++
(the CPU) for each layout: ``dynamic=False``, so every growth of the vocabulary (new shapes) compiles once
more and a step on a layout seen before reuses its code. Bookkeeping stays in Python (the guard, the slot
maps' growth, the random streams), as on the torch path.

Same bits as ``backend=torch``: Inductor's C++ is built without floating-point contraction
(``cpp.enable_floating_point_contract_flag = "off"``, no fused multiply-add) and without unsafe math
(``cpp.enable_unsafe_math_opt_flag = False``: no reassociation), which :func:`check_config` requires;
the agent's arithmetic is :mod:`curiotorch.portable`'s basic IEEE operations, whose order a fusion keeps.
``tests/test_compile.py`` checks every output and the final state bit for bit against ``backend=torch``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import torch

#: Graphs Dynamo keeps for ``_equations`` (one per layout and agent; the count is shared by every agent of
#: the process). Past it Dynamo runs the step eagerly: the same bits, the eager speed.
RECOMPILE_LIMIT = 256


def unavailable_reason() -> str | None:
    """Why ``torch.compile`` cannot run here (None: it can): Inductor on the CPU needs a C++ compiler."""
    try:
        import torch._dynamo
        import torch._inductor.config as ic
        from torch._inductor.cpp_builder import get_cpp_compiler
    except Exception as err:  # an install without dynamo or inductor
        return f"torch.compile unavailable ({type(err).__name__}: {err})"
    if not torch._dynamo.is_dynamo_supported():
        return "torch.compile (TorchDynamo) does not support this Python"
    try:
        get_cpp_compiler()
    except Exception as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        return f"Inductor found no C++ compiler ({first})"
    return check_config(ic)


def check_config(ic: Any) -> str | None:
    """Why Inductor's settings would change the bits (None: they keep them)."""
    if ic.cpp.enable_floating_point_contract_flag not in ("off", False):
        return (f"torch._inductor.config.cpp.enable_floating_point_contract_flag="
                f"{ic.cpp.enable_floating_point_contract_flag!r} fuses multiply-adds (needs 'off')")
    if ic.cpp.enable_unsafe_math_opt_flag:
        return "torch._inductor.config.cpp.enable_unsafe_math_opt_flag=True reorders floating-point sums"
    return None


def unsupported_reason(core: Any) -> str | None:
    """Why this agent's composition is not compiled (None: it is): networks whose eager kernels fuse
    multiply-adds that Inductor decomposes into separately rounded operations (the MLPs' ``baddbmm`` and
    Adam, ``structure``'s ``add(alpha=)``): the same to float rounding, not the same bits (benches/compile.py
    still times them)."""
    from curiotorch.networks.mlp import GrowingMLPQ
    from curiotorch.networks.structure import StructureQ

    fused = {GrowingMLPQ: "baddbmm, the optimiser's addcmul and lerp", StructureQ: "add(alpha=γ)"}
    for cls, ops in fused.items():
        if isinstance(core.network, cls):
            return (f"{type(core.network).__name__}'s fused multiply-adds ({ops}) round differently once "
                    "Inductor decomposes them (not the same bits)")
    return None


class CompiledStep:
    """``core._equations`` compiled for one agent; counts its compiles (one per layout) and their cost.

    :attr:`compiles` is the number of graphs Inductor built (a layout whose step breaks into several graphs
    counts each), :attr:`compile_seconds` the wall time of the steps during which any was built.
    """

    def __init__(self, core: Any) -> None:
        """Compile ``core._equations`` (nothing is built before the first step)."""
        import torch._dynamo

        cfg = torch._dynamo.config
        cfg.recompile_limit = max(cfg.recompile_limit, RECOMPILE_LIMIT)
        cfg.accumulated_recompile_limit = max(cfg.accumulated_recompile_limit, 4 * RECOMPILE_LIMIT)
        self.compiles = 0
        self.compile_seconds = 0.0
        self._fn: Callable = torch.compile(core._equations, backend=self._backend, dynamic=False)

    def _backend(self, gm: torch.fx.GraphModule, example_inputs: list) -> Callable:
        from torch._inductor.compile_fx import compile_fx

        self.compiles += 1
        # no size asserts in the generated wrapper (~25 per call): Dynamo's guards already pin every shape
        return compile_fx(gm, example_inputs, config_patches={"size_asserts": False})

    def step(self, *args: Any) -> tuple:
        before = self.compiles
        t0 = time.perf_counter()
        out = self._fn(*args)
        if self.compiles != before:
            self.compile_seconds += time.perf_counter() - t0
        return out

    def stats(self) -> dict[str, float]:
        """``{"compiles": n, "compile_seconds": s}`` so far."""
        return {"compiles": self.compiles, "compile_seconds": self.compile_seconds}
