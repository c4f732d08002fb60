"""Fast paths against their references (docs/agent.md): the MLP's and DQN's written-out backward pass and
optimiser update give autograd's and ``torch.optim``'s bits, and importing the CLI stays light."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from curiotorch.agent import CuriousAgent

ROOT = Path(__file__).resolve().parents[1]


def _bits(t: torch.Tensor) -> torch.Tensor:
    """The tensor's bit pattern (−0.0 and NaN payloads count), for float tensors."""
    return t.view(torch.int64 if t.dtype == torch.float64 else torch.int32) if t.is_floating_point() else t


def _stream(b: int, steps: int, n_labels: int):
    """Labels and actions appearing over time (the network grows), values seeded."""
    labels, actions = [f"l{i}" for i in range(n_labels)], ["A1", "A2", "A3", "A4"]
    g = torch.Generator().manual_seed(1)
    for t in range(steps):
        present = torch.zeros(b, n_labels, dtype=torch.bool)
        present[:, : min(n_labels, 2 + t // 15)] = True
        avail = torch.zeros(b, 4, dtype=torch.bool)
        avail[:, : min(4, 2 + t // 30)] = True
        yield torch.rand(b, n_labels, generator=g) * present, present, labels, avail, actions


CASES = [("mlp", "sgd", "tanh", [16], 6), ("mlp", "adam", "relu", [7, 5], 6),
         ("mlp", "sgd", "sigmoid", [32], 30), ("dqn", "sgd", "tanh", [16], 6),
         ("dqn", "adam", "sigmoid", [7, 5], 6), ("dqn", "adam", "relu", [32], 30)]


@pytest.mark.parametrize(("name", "optimizer", "activation", "hidden", "n_labels"), CASES)
def test_fast_learning_gives_the_reference_bits(name, optimizer, activation, hidden, n_labels):
    """Every step's actions and Q-values, and the final parameters and optimiser state, bit for bit; 30
    labels x 32 hidden units takes torch's BLAS path for the first layer. A save/load midway included."""
    net = {"name": name, "optimizer": optimizer, "activation": activation, "hidden": hidden}
    if name == "dqn":
        net.update(capacity=30, minibatch=4, target_every=7)
    fast, ref = (CuriousAgent(3, seed=3, network=dict(net), backend="torch") for _ in range(2))
    ref.network.fast = False
    assert fast.network.fast
    for t, d in enumerate(_stream(3, 120, n_labels)):
        a, r = fast.step(*d), ref.step(*d)
        assert torch.equal(a.action, r.action), t
        assert torch.equal(_bits(a.q), _bits(r.q)), t
        assert torch.equal(_bits(a.td_error), _bits(r.td_error)), t
        if t == 70:  # resume the fast agent from its saved state
            buf = io.BytesIO()
            torch.save(fast.state_dict(), buf)
            buf.seek(0)
            fast = CuriousAgent(3, seed=99, backend="torch")
            fast.load_state_dict(torch.load(buf, weights_only=True))
    saved, saved_ref = fast.network.state_dict(), ref.network.state_dict()
    for (k, v), (k2, v2) in zip(saved.items(), saved_ref.items(), strict=True):
        assert k == k2
        if isinstance(v, torch.Tensor):
            assert torch.equal(_bits(v), _bits(v2)), k
    opt, opt_ref = fast.network.optimizer.state_dict()["state"], ref.network.optimizer.state_dict()["state"]
    assert opt.keys() == opt_ref.keys()
    for i in opt:
        for k in opt[i]:
            assert torch.equal(_bits(opt[i][k]), _bits(opt_ref[i][k])), (i, k)


def test_dqn_replay_state_round_trips():
    """The replay rows saved field by field (S, a, R, S', avail2, active) come back in the same rows."""
    agent = CuriousAgent(2, seed=0, network={"name": "dqn", "capacity": 10, "minibatch": 3}, backend="torch")
    for d in _stream(2, 25, 6):
        agent.step(*d)
    state = agent.network.get_extra_state()["replay"]
    assert state["s"].shape == (20, 32) and state["a"].dtype == torch.long
    assert state["avail2"].dtype == torch.bool
    assert state["active"].dtype == torch.bool and state["r"].shape == (20,)
    twin = CuriousAgent(2, seed=0, network={"name": "dqn", "capacity": 10, "minibatch": 3}, backend="torch")
    twin.network.grow(agent.network.n_inputs, agent.network.n_actions)
    twin.network.set_extra_state(agent.network.get_extra_state())
    assert torch.equal(twin.network.table, agent.network.table)


def test_importing_the_cli_stays_light():
    """``import curiotorch.train`` loads no plotting, data-frame, TensorBoard or Hydra launcher modules."""
    code = ("import sys, curiotorch.train; heavy = ('matplotlib', 'pandas', 'tensorboard', 'hydra_plugins'); "
            "print([m for m in sys.modules if m.split('.')[0] in heavy or 'launcher' in m "
            "or m.startswith('torch.utils.tensorboard')])")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         timeout=300).stdout
    assert out.strip() == "[]", out
