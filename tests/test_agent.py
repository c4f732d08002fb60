"""The curious agent (paper §2.2, Figure 2): batching, growth, save/load, bad input."""

import io

import pytest
import torch

from curiotorch import native
from curiotorch.agent import CuriousAgent


@pytest.fixture(autouse=True, params=["native", "torch"])
def backend(request, monkeypatch):
    """Every test runs with both backends: the default (auto: native when built) and the torch modules."""
    if request.param == "torch":
        monkeypatch.setattr(native, "library", lambda: None)
    return request.param


LABELS = ["degs", "speed4", "mov4", "xa", "ya", "za"]
ACTIONS = ["A1", "A2", "A3", "A4", "A5", "A6"]


def stream(b: int, steps: int, seed: int = 0):
    """A reconfiguring sensor stream: accelerometer labels appear at 30, motor 2 actions at 60."""
    g = torch.Generator().manual_seed(seed)
    for t in range(steps):
        present = torch.zeros(b, 6, dtype=torch.bool)
        present[:, :3] = True
        present[:, 3:] = t >= 30
        values = torch.rand(b, 6, generator=g) * present
        avail = torch.zeros(b, 6, dtype=torch.bool)
        avail[:, :3] = True
        avail[:, 3:] = t >= 60
        yield values, present, avail


def same_state(a, b, equal=torch.equal, path="state") -> None:
    """Two state dicts hold the same values, recursively (tensors by ``equal``)."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and equal(a, b), path
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), path
        for k in a:
            same_state(a[k], b[k], equal, f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same_state(x, y, equal, f"{path}[{i}]")
    else:
        assert a == b, path


def run(agent, steps, b, seed=0, labels=LABELS):
    outs = []
    for v, p, a in stream(b, steps, seed):
        outs.append(agent.step(v, p, labels, a, ACTIONS))
    return outs


def test_batch_equals_single_robots():
    seeds = [3, 5, 8, 13]
    batch = CuriousAgent(4, seed=seeds)
    data = list(stream(4, 120))
    outs = [batch.step(v, p, LABELS, a, ACTIONS) for v, p, a in data]
    for r, s in enumerate(seeds):
        single = CuriousAgent(1, seed=s)
        for t, (v, p, a) in enumerate(data):
            o = single.step(v[r : r + 1], p[r : r + 1], LABELS, a[r : r + 1], ACTIONS)
            assert o.action.item() == outs[t].action[r].item(), (r, t)
            torch.testing.assert_close(o.q[0], outs[t].q[r], equal_nan=True)
            torch.testing.assert_close(o.reward[0], outs[t].reward[r])
            torch.testing.assert_close(o.td_error[0], outs[t].td_error[r], equal_nan=True)
    assert CuriousAgent(2, seed=7).rng.seeds == [7, 8]


def test_growth_follows_appearance():
    agent = CuriousAgent(2)
    outs = run(agent, 100, 2)
    assert agent.labels.names == LABELS and agent.actions.names == ACTIONS
    assert outs[29].q.isnan()[:, 3:].all()  # motor 2 unavailable: NaN Q, never chosen
    assert all((o.action < 3).all() for o in outs[:60])
    assert any((o.action >= 3).any() for o in outs[60:])
    assert outs[0].td_error.isnan().all() and not outs[1].td_error.isnan().any()
    assert agent.som.n_inputs == 6 and agent.network.n_actions == 6


def test_never_present_labels_get_no_neuron():
    agent = CuriousAgent(1)
    for v, p, a in stream(1, 10):
        agent.step(v, p, LABELS, a, ACTIONS)
    assert agent.labels.names == LABELS[:3] and agent.actions.names == ACTIONS[:3]
    assert agent.network.weight.shape[1:] == (3, 3)


def test_slot_order_does_not_matter():
    # Interleaved slots; labels appearing on the same step keep their relative order, so the vocabulary
    # (and hence the random tie-break keys) is the same as with the plain layout.
    perm = [3, 0, 4, 1, 5, 2]
    a1, a2 = CuriousAgent(2, seed=1), CuriousAgent(2, seed=1)
    for v, p, a in stream(2, 90):
        o1 = a1.step(v, p, LABELS, a, ACTIONS)
        o2 = a2.step(
            v[:, perm], p[:, perm], [LABELS[i] for i in perm], a[:, perm], [ACTIONS[i] for i in perm]
        )
        assert torch.equal(torch.tensor(perm)[o2.action], o1.action)
        torch.testing.assert_close(o2.q, o1.q[:, perm], equal_nan=True)


def test_save_load_continue_equals_running_on():
    data = list(stream(3, 150, seed=4))
    ref = CuriousAgent(3, seed=11, habituate_neighbours=True)
    ref_outs = [ref.step(v, p, LABELS, a, ACTIONS) for v, p, a in data]
    first = CuriousAgent(3, seed=11, habituate_neighbours=True)
    for v, p, a in data[:45]:
        first.step(v, p, LABELS, a, ACTIONS)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    resumed = CuriousAgent(3, seed=999)  # seed and config come from the state
    resumed.load_state_dict(state)
    for (v, p, a), o in zip(data[45:], ref_outs[45:], strict=True):
        r = resumed.step(v, p, LABELS, a, ACTIONS)
        assert torch.equal(r.action, o.action)
        assert torch.equal(r.q.nan_to_num(-9), o.q.nan_to_num(-9))
        assert torch.equal(r.novelty, o.novelty)


def test_non_finite_sensor_makes_its_label_absent_for_that_step():
    """curiotorch/guard.py: a NaN/inf value is treated as the label being absent (nothing else changes)."""
    import warnings

    from curiotorch.guard import SensationWarning

    agent = CuriousAgent(2)
    data = list(stream(2, 40))
    for v, p, a in data[:35]:
        agent.step(v, p, LABELS, a, ACTIONS)
    ref = CuriousAgent(2)
    ref.load_state_dict(agent.state_dict())
    v, p, a = data[35]
    for bad in (float("nan"), float("inf")):
        x = v.clone()
        x[1, 4] = bad
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SensationWarning)
            o = agent.step(x, p, LABELS, a, ACTIONS)
        p_ref, v_ref = p.clone(), v.clone()
        p_ref[1, 4], v_ref[1, 4] = False, 0.0
        r = ref.step(v_ref, p_ref, LABELS, a, ACTIONS)
        assert torch.equal(o.action, r.action)
        assert torch.equal(o.q.nan_to_num(-9), r.q.nan_to_num(-9))
    assert agent.guard.counts["dropped"]["ya"] == 2


def test_string_interface():
    agent = CuriousAgent(1, seed=2)
    chosen, out = agent.step_strings("S((degs:178)(speed4:180)(mov4:0))", "A1 A2 A3")
    assert chosen[0] in {"A1", "A2", "A3"}
    chosen, out = agent.step_strings("S((xa:90)(degs:181)(speed4:180)(mov4:1))", "A1 A2 A3 A4")
    assert agent.labels.names == ["degs", "speed4", "mov4", "xa"]
    assert out.q.shape == (1, 4) and not out.td_error.isnan().any()


def test_bad_configuration_names_the_key():
    with pytest.raises(ValueError, match="epsilonn"):
        CuriousAgent(1, epsilonn=0.2)
    with pytest.raises(ValueError, match="valid choices"):
        CuriousAgent(1, network="transformer")
    with pytest.raises(ValueError, match="epsilon"):
        CuriousAgent(1, epsilon=2.0)
    with pytest.raises(ValueError, match="seeds"):
        CuriousAgent(2, seed=[1])


def test_no_action_known_or_available_gives_minus_one():
    """A robot that has seen no motor yet has no output neuron: it takes −1 and learns nothing until one
    appears; then the first actions are chosen and learnt as usual."""
    agent = CuriousAgent(batch_size=2, seed=0)
    vals = torch.tensor([[0.2, 0.5], [0.3, 0.1]])
    pres = torch.ones(2, 2, dtype=torch.bool)
    for _ in range(3):
        out = agent.step(vals, pres, ["degs", "xa"], torch.zeros(2, 0, dtype=torch.bool), [])
        assert out.action.tolist() == [-1, -1] and out.q.shape == (2, 0) and out.td_error.isnan().all()
    avail = torch.ones(2, 3, dtype=torch.bool)
    out = agent.step(vals + 0.1, pres, ["degs", "xa"], avail, ["A1", "A2", "A3"])
    assert (out.action >= 0).all() and out.td_error.isnan().all()  # −1 before: nothing to update
    out = agent.step(vals, pres, ["degs", "xa"], avail, ["A1", "A2", "A3"])
    assert out.td_error.isfinite().all() and agent.network.weight.abs().sum() > 0
    out = agent.step(vals, pres, ["degs", "xa"], torch.zeros(2, 3, dtype=torch.bool), ["A1", "A2", "A3"])
    assert out.action.tolist() == [-1, -1] and out.q.isnan().all()
