"""``agent.backend=compile`` (curiotorch/compiled.py): the torch modules compiled by ``torch.compile`` give
the same bits as ``backend=torch``, through growth and resume; where it cannot run it falls back, saying
why."""

from __future__ import annotations

import pytest
import torch
from test_agent import ACTIONS, LABELS, stream
from test_native import assert_same_state, bits

from curiotorch import compiled
from curiotorch.agent import CuriousAgent
from curiotorch.agent_config import BACKENDS, AgentConfig

torch.set_num_threads(1)
OUTPUTS = ("action", "winner", "novelty", "reward", "td_error", "q")
needs_compile = pytest.mark.skipif(compiled.unavailable_reason() is not None,
                                   reason=f"torch.compile unavailable: {compiled.unavailable_reason()}")


def test_compile_is_a_backend_and_falls_back_with_a_reason(monkeypatch):
    assert "compile" in BACKENDS and AgentConfig.from_params({"backend": "compile"}).backend == "compile"
    monkeypatch.setattr(compiled, "unavailable_reason", lambda: "no C++ compiler (test)")
    agent = CuriousAgent(2, backend="compile")
    assert agent.backend == "torch" and agent.core._compiled is None
    assert "backend=compile falls back to the torch modules: no C++ compiler (test)" in agent.describe()
    out = agent.step(torch.rand(2, 6), torch.ones(2, 6, dtype=torch.bool), LABELS,
                     torch.ones(2, 6, dtype=torch.bool), ACTIONS)
    assert out.action.shape == (2,)


def test_inductor_settings_that_change_bits_are_refused():
    class Cpp:
        enable_floating_point_contract_flag = "off"
        enable_unsafe_math_opt_flag = False

    class Config:
        cpp = Cpp()

    assert compiled.check_config(Config) is None
    Config.cpp.enable_floating_point_contract_flag = "fast"
    assert "fuses multiply-adds" in compiled.check_config(Config)
    Config.cpp.enable_floating_point_contract_flag = "off"
    Config.cpp.enable_unsafe_math_opt_flag = True
    assert "reorders" in compiled.check_config(Config)


def run_pair(b: int, steps: int, kw: dict, resume_at: int | None = None) -> tuple[CuriousAgent, CuriousAgent]:
    """The same growing stream through a compiled and an eager agent; every output compared bit for bit.
    ``resume_at``: the compiled agent is replaced there by a fresh one loaded from its state dict."""
    comp = CuriousAgent(b, seed=5, backend="compile", **kw)
    ref = CuriousAgent(b, seed=5, backend="torch", **kw)
    assert comp.backend == "compile", comp.backend_reason
    for t, (v, p, a) in enumerate(stream(b, steps, seed=b)):
        if t == resume_at:
            state = comp.state_dict()
            comp = CuriousAgent(b, seed=0, backend="compile", **kw)
            comp.load_state_dict(state)
        o, r = comp.step(v, p, LABELS, a, ACTIONS), ref.step(v, p, LABELS, a, ACTIONS)
        for k in OUTPUTS:
            assert torch.equal(bits(getattr(o, k)), bits(getattr(r, k))), (t, k)
    assert_same_state(comp, ref)
    return comp, ref


@needs_compile
@pytest.mark.slow
def test_compiled_paper_agent_gives_the_torch_bits_through_growth_and_resume():
    """Labels appear at 30, actions at 60 (three layouts after the first step), a resume at 80: the same bits
    as the eager agent; one compile per layout (plus t = 0), none per step."""
    comp, _ = run_pair(3, 110, {}, resume_at=80)
    stats = comp.core._compiled.stats()
    assert 1 <= stats["compiles"] <= 2, stats  # the resumed agent: one layout, at most its t = 0 graph too
