"""The sensation guard (curiotorch/guard.py): one policy for bad values on both backends, growth bounds, and
an adversarial soak that must leave every parameter and buffer finite."""

from __future__ import annotations

import warnings

import pytest
import torch

from curiotorch import native
from curiotorch.agent import CuriousAgent
from curiotorch.guard import GrowthLimitError, SensationGuard, SensationWarning, finite_state

torch.set_num_threads(1)
BACKENDS = ["torch", "native"]
LABELS = ["degs", "speed4", "mov4", "xa"]
ACTIONS = ["A1", "A2", "A3"]


def make(backend: str, b: int = 1, **kw) -> CuriousAgent:
    if backend == "native" and native.library() is None:
        pytest.skip(f"native kernels unavailable: {native.unavailable_reason()}")
    return CuriousAgent(b, backend=backend, **kw)


def bits(x: torch.Tensor) -> torch.Tensor:
    return x.view(torch.int32) if x.dtype == torch.float32 else x


def test_policy_clamps_finite_and_drops_non_finite_values():
    g = SensationGuard()
    v = torch.tensor([[0.5, 1e6, -3e38, float("nan")], [float("inf"), 0.25, 1.0, 2.0]])
    p = torch.tensor([[True, True, True, True], [True, True, True, False]])
    with pytest.warns(SensationWarning, match="'speed4' = 1000000.0 is outside"):
        fv, fp = g(v, p, LABELS)
    assert fv.tolist() == [[0.5, 1.0, 0.0, 0.0], [0.0, 0.25, 1.0, 1.0]]
    assert fp.tolist() == [[True, True, True, False], [False, True, True, False]]
    # the absent slot's 2.0 is replaced silently (not counted)
    assert g.totals() == {"health/clamped/mov4": 1, "health/clamped/speed4": 1,
                          "health/dropped/degs": 1, "health/dropped/xa": 1}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once per label and kind: the second time is only counted
        g(v, p, LABELS)
    assert g.counts["clamped"]["speed4"] == 2


def test_values_in_range_pass_through_unchanged():
    g = SensationGuard(native.library())
    v, p = torch.rand(3, 4), torch.ones(3, 4, dtype=torch.bool)
    fv, fp = g(v, p, LABELS)
    assert fv is v and fp is p and not g.totals()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_both_backends_apply_the_same_policy(dtype):
    """Same inputs, bad values included (float64 1e308 too): bit-identical outputs on both backends."""
    agents = {be: make(be, 4) for be in BACKENDS}
    gen = torch.Generator().manual_seed(3)
    bad = torch.tensor([1e3, -1e6, 3e38, 1e-30, float("nan"), float("-inf")], dtype=torch.float64)
    if dtype == torch.float64:
        bad = torch.cat([bad, torch.tensor([1e308, -1e308], dtype=torch.float64)])
    for _ in range(60):
        v = torch.rand(4, 4, generator=gen, dtype=torch.float64)
        hit = torch.rand(4, 4, generator=gen) < 0.3
        v = torch.where(hit, bad[torch.randint(len(bad), (4, 4), generator=gen)], v).to(dtype)
        p = torch.rand(4, 4, generator=gen) < 0.8
        a = torch.rand(4, 3, generator=gen) < 0.7
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SensationWarning)
            o = {be: ag.step(v, p, LABELS, a, ACTIONS) for be, ag in agents.items()}
        assert torch.equal(o["torch"].action, o["native"].action)
        assert torch.equal(bits(o["torch"].q.nan_to_num(-9)), bits(o["native"].q.nan_to_num(-9)))
    assert agents["torch"].guard.totals() == agents["native"].guard.totals()
    assert all(not finite_state(ag) for ag in agents.values())


@pytest.mark.parametrize("backend", BACKENDS)
def test_growth_stops_at_the_bound_with_a_clear_error(backend):
    agent = make(backend, 1, max_labels=3, max_actions=2)
    v, a = torch.rand(1, 4), torch.ones(1, 3, dtype=torch.bool)
    p = torch.tensor([[True, True, True, False]])
    a2 = torch.tensor([[True, True, False]])
    agent.step(v, p, LABELS, a2, ACTIONS)
    with pytest.raises(GrowthLimitError, match=r"labels: this step would make 4 .*max_labels=3"):
        agent.step(v, torch.ones(1, 4, dtype=torch.bool), LABELS, a2, ACTIONS)
    with pytest.raises(GrowthLimitError, match=r"actions: .* max_actions=2"):
        agent.step(v, p, LABELS, a, ACTIONS)
    assert agent.labels.names == LABELS[:3] and agent.actions.names == ACTIONS[:2]
    out = agent.step(v, p, LABELS, a2, ACTIONS)  # still works within the bound
    assert int(out.action) in (0, 1) and not finite_state(agent)


def adversarial_values(gen: torch.Generator, b: int, c: int) -> torch.Tensor:
    """Mostly in-range values, ~30 % out of range / huge / tiny / non-finite."""
    v = torch.rand(b, c, generator=gen)
    bad = torch.tensor([1e3, -1e3, 1e6, -1e6, 3e38, -3e38, 1e-30, -1e-45, 1.0000001, float("nan"),
                        float("inf"), float("-inf")])
    hit = torch.rand(b, c, generator=gen) < 0.3
    return torch.where(hit, bad[torch.randint(len(bad), (b, c), generator=gen)], v)


@pytest.mark.parametrize("backend", BACKENDS)
def test_adversarial_soak_keeps_every_weight_finite(backend):
    """B = 256 robots x 400 steps = 10^5 robot-steps of hostile values with flickering labels and actions:
    every parameter and buffer stays finite and an action is chosen whenever one is available."""
    b, c, m, steps = 256, 12, 5, 400
    agent = make(backend, b)
    labels = [f"l{i}" for i in range(c)]
    actions = [f"A{i}" for i in range(m)]
    gen = torch.Generator().manual_seed(1)
    warnings.simplefilter("ignore", SensationWarning)
    for t in range(steps):
        v = adversarial_values(gen, b, c)
        p = torch.rand(b, c, generator=gen) < 0.6  # flickering presence
        a = torch.rand(b, m, generator=gen) < 0.5  # flickering availability (some robots: none)
        out = agent.step(v, p, labels, a, actions)
        any_avail = a.any(1)
        assert bool((out.action[any_avail] >= 0).all()), t
        assert bool((out.action[~any_avail] == -1).all()), t
        chosen = out.action[any_avail]
        assert bool(a[any_avail].gather(1, chosen[:, None]).all()), t
        if t % 100 == 99:
            assert not finite_state(agent), (t, finite_state(agent))
    assert not finite_state(agent)
    totals = agent.guard.totals()
    assert sum(totals.values()) > 10_000 and any(k.startswith("health/dropped/") for k in totals)


@pytest.mark.parametrize("backend", BACKENDS)
def test_thousands_of_labels(backend):
    """Slots that change names every step: 3 200 labels grow in, under the same hostile values."""
    b, c, steps = 4, 8, 400
    agent = make(backend, b)
    gen = torch.Generator().manual_seed(2)
    warnings.simplefilter("ignore", SensationWarning)
    actions = ["A1", "A2"]
    for t in range(steps):
        labels = [f"x{t}_{i}" for i in range(c)]
        v = adversarial_values(gen, b, c)
        p = torch.ones(b, c, dtype=torch.bool)
        out = agent.step(v, p, labels, torch.ones(b, 2, dtype=torch.bool), actions)
        assert bool((out.action >= 0).all())
    assert len(agent.labels) == steps * c
    assert not finite_state(agent)
