"""The parts' contract (docs/agent.md), for every registered network and motivation and for a network
class defined only here (:class:`BanditQ`): growth keeps old outputs, learning networks learn a two-action
task, state dicts survive ``torch.save``/``torch.load(weights_only=True)``, a killed run resumes the
uninterrupted run's trace, robot b of a batch is the single robot, and ``network._target_=`` selects a
class from outside curiotorch."""

from __future__ import annotations

import gzip
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torch import Tensor

from curiotorch.learning import QNetwork
from curiotorch.parts import REGISTRY

ROOT = Path(__file__).resolve().parents[1]
NETWORKS = sorted(REGISTRY["network"])
MOTIVATIONS = sorted(REGISTRY["motivation"])
LEARNERS = [n for n in NETWORKS if n != "random"]
SMALL = {"dqn": {"capacity": 64, "minibatch": 4, "target_every": 10}}  # keep the runs short


class BanditQ(QNetwork):
    """A network written outside curiotorch: Q(·, a) is a running average of the rewards after a."""

    def __init__(self, batch_size: int, rate: float = 0.2, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        if not 0 < rate <= 1:
            raise ValueError(f"rate={rate!r}: expected a number in (0, 1]")
        self.rate = rate
        self.register_buffer("value", torch.zeros(batch_size, 0, dtype=dtype))
        self.register_buffer("inputs", torch.zeros((), dtype=torch.long))

    @property
    def n_inputs(self) -> int:  # type: ignore[override]
        return int(self.inputs)

    @property
    def n_actions(self) -> int:  # type: ignore[override]
        return self.value.shape[1]

    def grow(self, n_inputs: int, n_actions: int) -> None:
        self.inputs.fill_(n_inputs)
        grown = self.value.new_zeros(self.value.shape[0], n_actions)
        grown[:, : self.value.shape[1]] = self.value
        self.value = grown

    def q_values(self, sensation: Tensor) -> Tensor:
        return self.value.clone()

    def learn(self, previous, action, reward, sensation, available, active):
        rows = torch.arange(reward.numel())
        a = action.clamp(min=0)
        taken = active & (action >= 0)
        old = self.value[rows, a]
        td = reward - old
        self.value[rows, a] = torch.where(taken, old + self.rate * td, old)
        return self.value.clone(), torch.where(active, td, float("nan"))


def spec(name: str) -> dict:
    return {"_target_": REGISTRY["network"][name], **SMALL.get(name, {})}


def make(network: str | dict, b: int = 1, seed: int = 0, **kw):
    from curiotorch.agent import CuriousAgent

    net = spec(network) if isinstance(network, str) else network
    return CuriousAgent(b, seed=seed, network=net, backend="torch", **kw)


def stream(b: int, steps: int, seed: int = 0):
    """Labels x, y (z from step 20); actions A1, A2 (A3 from step 40); values seeded per robot row."""
    labels, actions = ["x", "y", "z"], ["A1", "A2", "A3"]
    gens = [torch.Generator().manual_seed(seed * 100 + r) for r in range(b)]
    for t in range(steps):
        present = torch.tensor([True, True, t >= 20]).expand(b, 3)
        values = torch.stack([torch.rand(3, generator=g) for g in gens]) * present
        avail = torch.tensor([True, True, t >= 40]).expand(b, 3)
        yield values, present.clone(), labels, avail.clone(), actions


def build_network(name: str, b: int = 2):
    from curiotorch import parts

    return parts.build("network", spec(name), batch_size=b, dtype=torch.float32, seeds=list(range(b)))


def toy_learning(net, steps: int, b: int = 2) -> tuple[Tensor, Tensor]:
    """Constant S, actions 0, 1 in turn, reward 1 after action 0 only: returns Q(S, ·) and the last X."""
    s = torch.ones(b, 1)
    avail = torch.zeros(b, 2)
    active = torch.ones(b, dtype=torch.bool)
    with torch.no_grad():
        net.grow(1, 2)
        net.observe(s)
        for t in range(steps):
            a = torch.full((b,), t % 2)
            q, td = net.learn(s, a, (a == 0).float(), s, avail, active)
    return q, td


# --------------------------------------------------------------------------------------------- networks
@pytest.mark.parametrize("name", NETWORKS)
def test_growth_keeps_old_outputs(name):
    net = build_network(name)
    toy_learning(net, 30)
    s = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with torch.no_grad():
        before = net.q_values(s[:, :1])
        net.grow(3, 4)
        after = net.q_values(s)
    assert after.shape == (2, 4)
    torch.testing.assert_close(after[:, :2], before, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", NETWORKS)
def test_two_action_task(name):
    q, _ = toy_learning(build_network(name), 300)
    if name == "random":
        assert torch.equal(q, torch.zeros_like(q))  # learns nothing
    else:
        assert bool((q[:, 0] > q[:, 1] + 0.05).all()), q


@pytest.mark.parametrize("name", NETWORKS)
def test_network_state_dict_round_trip(name):
    net = build_network(name)
    toy_learning(net, 40)
    buf = io.BytesIO()
    torch.save(net.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    twin = build_network(name)
    with torch.no_grad():
        twin.grow(net.n_inputs, net.n_actions)
        twin.load_state_dict(state)
    s = torch.rand(2, 1, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(twin.q_values(s), net.q_values(s), rtol=0, atol=0)
    q1, _ = toy_learning(net, 10)
    q2, _ = toy_learning(twin, 10)
    torch.testing.assert_close(q1, q2, rtol=0, atol=0)


# --------------------------------------------------------------------------------------------- agents
CASES = [*[(n, "wundt") for n in NETWORKS], *[("perceptron", m) for m in MOTIVATIONS if m != "wundt"]]


@pytest.mark.parametrize(("network", "motivation"), CASES)
def test_agent_save_load_continues_identically(network, motivation):
    data = list(stream(2, 80, seed=1))
    ref, first = make(network, 2, motivation=motivation), make(network, 2, motivation=motivation)
    ref_out = [ref.step(*d) for d in data]
    for d in data[:45]:
        first.step(*d)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    resumed = make("perceptron", 2, seed=99)  # parts, seeds and config come from the state
    resumed.load_state_dict(torch.load(buf, weights_only=True))
    for d, o in zip(data[45:], ref_out[45:], strict=True):
        r = resumed.step(*d)
        assert torch.equal(r.action, o.action)
        assert torch.equal(r.q.nan_to_num(-9), o.q.nan_to_num(-9))
        assert torch.equal(r.reward, o.reward)


@pytest.mark.parametrize(("network", "motivation"), CASES)
def test_robot_b_of_a_batch_is_the_single_robot(network, motivation):
    b = 3
    batch = make(network, b, seed=5, motivation=motivation)
    singles = [make(network, 1, seed=5 + r, motivation=motivation) for r in range(b)]
    data = list(stream(b, 70, seed=2))
    for values, present, labels, avail, actions in data:
        out = batch.step(values, present, labels, avail, actions)
        for r, single in enumerate(singles):
            o = single.step(values[r : r + 1], present[r : r + 1], labels, avail[r : r + 1], actions)
            assert torch.equal(o.action, out.action[r : r + 1]), (network, r)
            torch.testing.assert_close(o.q, out.q[r : r + 1], equal_nan=True, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("motivation", MOTIVATIONS)
def test_motivation_rewards(motivation):
    agent = make("perceptron", 2, motivation=motivation)
    rewards = torch.stack([agent.step(*d).reward for d in stream(2, 30)])
    assert rewards.shape == (30, 2) and bool(torch.isfinite(rewards).all())
    if motivation == "none":
        assert torch.equal(rewards, torch.zeros_like(rewards))
    if motivation == "novelty":  # raw novelty: the winner's efficacy, within the SOM's bounds
        lo, hi = agent.som.bounds()
        assert bool(((rewards >= lo - 1e-6) & (rewards <= hi + 1e-6)).all())
    if motivation == "progress":
        assert torch.equal(rewards[0], torch.zeros(2))  # both averages start at the first error


def test_progress_formula_by_hand():
    from curiotorch.motivation import ProgressMotivation

    m = ProgressMotivation(fast=0.5, slow=0.25, scale=2.0, batch_size=1)
    errors = [4.0, 2.0, 2.0]
    got = [float(m(torch.zeros(1), torch.tensor([e]))) for e in errors]
    # fast: 4, 3, 2.5; slow: 4, 3.5, 3.125; R = 2 (slow − fast)
    assert got == pytest.approx([0.0, 1.0, 1.25])


def test_a_part_checks_its_own_parameters():
    from curiotorch.agent import CuriousAgent

    with pytest.raises(ValueError, match=r"unknown network parameter\(s\) \['hiden'\].*'hidden'"):
        CuriousAgent(1, network={"name": "mlp", "hiden": [8]})
    with pytest.raises(ValueError, match=r"lr=0.0: expected a number in \(0, inf\)"):
        CuriousAgent(1, network={"name": "mlp", "lr": 0.0})
    with pytest.raises(ValueError, match=r"max_states=1"):
        CuriousAgent(1, network={"name": "tabular", "max_states": 1})
    with pytest.raises(ValueError, match=r"slow=0.5: expected a rate below fast"):
        CuriousAgent(1, motivation={"name": "progress", "slow": 0.5, "fast": 0.2})


def test_tabular_memory_bound_reuses_the_least_recently_visited_row():
    from curiotorch.networks.tabular import TabularQ

    net = TabularQ(1, bins=10, max_states=4)
    net.grow(1, 1)
    rows = [int(net.observe(torch.tensor([[v]]))[0].numel()) for v in (0.05, 0.15, 0.25, 0.35)]
    assert rows == [1, 1, 1, 1] and int(net.n_states) == 4
    net.observe(torch.tensor([[0.15]]))  # 0.05 is now the least recently visited state
    net.observe(torch.tensor([[0.45]]))  # a fifth state: takes 0.05's row
    assert int(net.n_states) == 4 and int(net.codes.shape[1]) == 4
    assert int(net.code(torch.tensor([[0.05]]))) not in net.codes[0].tolist()


def test_mlp_trains_inside_inference_mode():
    agent = make("mlp", 1)
    with torch.inference_mode():
        for d in stream(1, 30):
            agent.step(*d)
    assert agent.network.weights[-1].abs().sum() > 0


@pytest.mark.parametrize("backend", ["torch", "native"])
def test_structure_memory_restores_a_returning_structure(backend):
    from curiotorch import native
    from curiotorch.agent import CuriousAgent

    if backend == "native" and native.library() is None:
        pytest.skip("native kernels unavailable")
    agent = CuriousAgent(1, structure_memory=True, backend=backend)
    labels, actions = ["x", "y"], ["A1", "A2"]
    g = torch.Generator().manual_seed(0)
    rows = agent.output_rows(100, 2)

    def step(present_y: bool):  # through step_into, as the collector does (outside inference_mode)
        present = torch.tensor([[True, present_y]])
        return agent.step_into(torch.rand(1, 2, generator=g) * present, present, labels,
                               torch.ones(1, 2, dtype=torch.bool), actions, rows, rows.filled)

    for _ in range(30):
        step(False)
    kept = agent.network.weight.clone()
    for _ in range(30):
        step(True)
    assert not torch.equal(agent.network.weight, kept)
    step(False)  # the first structure returns: its weights come back before a(t−1)'s update
    assert agent._structures.restored == 1
    with_memory = agent.network.weight[:, :1].clone()
    assert torch.allclose(with_memory, kept[:, :1], atol=0.2)


# --------------------------------------------------------------------------------------------- runs
def _toy_cfg(tmp_path, name: str, network: str, motivation: str, steps: int = 240):
    from curiotorch.config import compose

    small = [f"network.{k}={v}" for k, v in SMALL.get(network, {}).items()]
    ov = [f"network={network}", f"motivation={motivation}", *small, f"steps={steps}", "logging=minimal",
          "logging.trace=true", "logging.log_every=40", "logging.checkpoint_every=80", f"runs_dir={tmp_path}",
          f"name={name}"]
    return compose(ov), ov


RESUME_CASES = [*[(n, "wundt") for n in NETWORKS], ("mlp", "progress")]


@pytest.mark.parametrize(("network", "motivation"), RESUME_CASES)
def test_resume_of_a_killed_run_continues_the_same_trace(tmp_path, network, motivation):
    from toy_env import ToyEnv

    from curiotorch.config import compose
    from curiotorch.train import run

    class Faulty(ToyEnv):
        def _step(self, td):
            if self.step_count == 130:
                raise RuntimeError("link lost")
            return super()._step(td)

    cfg, ov = _toy_cfg(tmp_path, "whole", network, motivation)
    run(cfg, ov, env=ToyEnv(1, seed=2, reconfigure_at=60), out=io.StringIO())
    cfg, ov = _toy_cfg(tmp_path, "killed", network, motivation)
    with pytest.raises(RuntimeError, match="link lost"):
        run(cfg, ov, env=Faulty(1, seed=2, reconfigure_at=60), out=io.StringIO())
    ov = [f"resume={tmp_path / 'killed'}"]
    run(compose(ov), ov, env=ToyEnv(1, seed=2, reconfigure_at=60), out=io.StringIO())
    whole, resumed = (gzip.decompress((tmp_path / n / "trace.csv.gz").read_bytes()) for n in ("whole",
                                                                                                "killed"))
    assert whole == resumed


def test_a_network_class_outside_curiotorch_runs_from_the_command_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT)])}
    cmd = [sys.executable, "-m", "curiotorch.train", "network._target_=test_contract.BanditQ",
           "network.rate=0.3", "steps=60", "logging=minimal", f"runs_dir={tmp_path}", "name=bandit"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    assert "BanditQ" in res.stdout and "torch backend" in res.stdout  # the one line naming the backend
    from omegaconf import OmegaConf

    saved = OmegaConf.load(tmp_path / "bandit" / "config.yaml").network
    assert saved == {"_target_": "test_contract.BanditQ", "_partial_": True, "name": "BanditQ", "rate": 0.3}


# --------------------------------------------------------------------------------------------- perception
PERCEPTIONS = sorted(REGISTRY["perception"])


def held_stream(b: int, steps: int, seed: int = 0):
    """Like :func:`stream`, but each robot holds each label's value on about half the steps, so that the
    robots of a batch differ in which labels change (what the per-label perception presents)."""
    labels, actions = ["x", "y", "z"], ["A1", "A2", "A3"]
    gens = [torch.Generator().manual_seed(seed * 100 + r) for r in range(b)]
    values = torch.zeros(b, 3)
    for t in range(steps):
        present = torch.tensor([True, True, t >= 20]).expand(b, 3)
        new = torch.stack([torch.rand(3, generator=g) for g in gens])
        hold = torch.stack([torch.rand(3, generator=g) < 0.5 for g in gens])
        values = torch.where(hold, values, new) * present
        avail = torch.tensor([True, True, t >= 40]).expand(b, 3)
        yield values.clone(), present.clone(), labels, avail.clone(), actions


@pytest.mark.parametrize("perception", PERCEPTIONS)
@pytest.mark.parametrize("motivation", ["wundt", "progress"])
def test_perception_robot_b_of_a_batch_is_the_single_robot(perception, motivation):
    b = 3
    batch = make("perceptron", b, seed=5, perception=perception, motivation=motivation)
    singles = [make("perceptron", 1, seed=5 + r, perception=perception, motivation=motivation)
               for r in range(b)]
    for values, present, labels, avail, actions in held_stream(b, 80, seed=2):
        out = batch.step(values, present, labels, avail, actions)
        for r, single in enumerate(singles):
            o = single.step(values[r : r + 1], present[r : r + 1], labels, avail[r : r + 1], actions)
            assert torch.equal(o.action, out.action[r : r + 1]), (perception, r)
            torch.testing.assert_close(o.reward, out.reward[r : r + 1], rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(o.q, out.q[r : r + 1], equal_nan=True, rtol=1e-5, atol=1e-6)
    assert batch.som.n_inputs == 3 and batch.network.n_inputs == 3  # grown with the vocabulary


@pytest.mark.parametrize("perception", PERCEPTIONS)
def test_perception_save_load_continues_identically(perception):
    data = list(held_stream(2, 80, seed=1))
    ref, first = make("perceptron", 2, perception=perception), make("perceptron", 2, perception=perception)
    ref_out = [ref.step(*d) for d in data]
    for d in data[:45]:
        first.step(*d)
    buf = io.BytesIO()
    torch.save(first.state_dict(), buf)
    buf.seek(0)
    resumed = make("perceptron", 2, seed=99)  # the perception part comes from the state
    resumed.load_state_dict(torch.load(buf, weights_only=True))
    assert type(resumed.perception) is type(ref.perception)
    for d, o in zip(data[45:], ref_out[45:], strict=True):
        r = resumed.step(*d)
        assert torch.equal(r.action, o.action) and torch.equal(r.reward, o.reward)


def test_perception_events_by_hand():
    from curiotorch.perception import LargestEvent, TopKEvent

    prev, now = torch.tensor([[0.5, 0.5, 0.5, 0.5]]), torch.tensor([[0.6, 0.2, 0.5, 0.9]])  # +.1 −.3 0 +.4
    yes = torch.ones(1, 4, dtype=torch.bool)
    for part, want in ((LargestEvent(1), [0.0, 0.0, 0.0, 0.4]), (TopKEvent(1, k=2), [0.0, -0.3, 0.0, 0.4]),
                       (TopKEvent(1, k=9), [0.1, -0.3, 0.0, 0.4])):
        part.grow(4)
        part(prev, yes)
        assert part(now, yes)[0].tolist() == pytest.approx(want)
    tie = LargestEvent(1)
    tie.grow(2)
    tie(torch.tensor([[0.5, 0.5]]), yes[:, :2])
    assert tie(torch.tensor([[0.7, 0.3]]), yes[:, :2])[0].tolist() == pytest.approx([0.2, 0.0])  # lower index


def test_per_label_presents_each_changed_label_and_combines_rewards():
    """Two labels change: the SOM sees E_x = (+.4, 0) then E_y = (0, −.4) (two steps of habituation); the
    reward is the mean (max, sum) of the two events' Wundt rewards."""
    from curiotorch.curiosity import HabituatedSOM
    from curiotorch.motivation import WundtMotivation
    from curiotorch.perception import PerLabelEvent

    rewards = {}
    for combine in ("mean", "max", "sum"):
        som, mot, ref = HabituatedSOM(1, shape=(2, 2)), WundtMotivation(), HabituatedSOM(1, shape=(2, 2))
        per = PerLabelEvent(1, combine=combine)
        for part in (som, ref, per):
            part.grow(2)
        yes = torch.ones(1, 2, dtype=torch.bool)
        per(torch.tensor([[0.3, 0.7]]), yes)
        e = per(torch.tensor([[0.7, 0.3]]), yes)
        n, _, r = per.curiosity(som, mot, e)
        n1, _ = ref(torch.tensor([[0.4, 0.0]]))
        n2, _ = ref(torch.tensor([[0.0, -0.4]]))
        torch.testing.assert_close(som.weights, ref.weights)  # two events, in label order
        torch.testing.assert_close(som.efficacy, ref.efficacy)
        torch.testing.assert_close(n, (n1 + n2) / 2)
        rewards[combine] = (float(r), float(mot(n1, None)), float(mot(n2, None)))
    r, r1, r2 = rewards["mean"]
    assert r == pytest.approx((r1 + r2) / 2)
    assert rewards["max"][0] == pytest.approx(max(r1, r2))
    assert rewards["sum"][0] == pytest.approx(r1 + r2)


def test_perception_is_a_config_part_and_the_backend_line_says_when_the_kernel_does_not_apply():
    from curiotorch import native
    from curiotorch.agent import CuriousAgent
    from curiotorch.config import ConfigError, compose
    from curiotorch.train import agent_kwargs

    cfg = compose(["perception=topk", "perception.k=3"])
    want = {"_target_": "curiotorch.perception.TopKEvent", "_partial_": True, "name": "topk", "k": 3}
    assert cfg.perception == want
    agent = CuriousAgent(**agent_kwargs(cfg))
    assert agent.perception.k == 3 and "topk" in agent.describe()
    assert "perception 'topk'" in agent.backend_reason and agent.backend == "torch"
    with pytest.raises(ConfigError, match=r"perception\.k=0: expected an integer"):
        compose(["perception=topk", "perception.k=0"])
    with pytest.raises(ConfigError, match=r"perception\.combine='median': valid choices: mean, max, sum"):
        compose(["perception=per_label", "perception.combine=median"])
    with pytest.raises(ConfigError, match="perception='diff': no such perception config"):
        compose(["perception=diff"])
    with pytest.raises(ValueError, match="disagree"):
        CuriousAgent(event="absolute", perception="largest")
    if native.library() is not None:
        assert CuriousAgent(perception="difference").backend == "native"  # the paper's: the C kernel's


@pytest.mark.parametrize("perception", ["per_label", "topk"])
def test_resume_of_a_killed_run_continues_the_same_trace_with_a_perception(tmp_path, perception):
    from toy_env import ToyEnv

    from curiotorch.config import compose
    from curiotorch.train import run

    class Faulty(ToyEnv):
        def _step(self, td):
            if self.step_count == 130:
                raise RuntimeError("link lost")
            return super()._step(td)

    traces = []
    for name, env in (("whole", ToyEnv), ("killed", Faulty)):
        ov = [*_toy_cfg(tmp_path, name, "perceptron", "wundt")[1], f"perception={perception}"]
        if name == "killed":
            with pytest.raises(RuntimeError, match="link lost"):
                run(compose(ov), ov, env=env(1, seed=2, reconfigure_at=60), out=io.StringIO())
            ov = [f"resume={tmp_path / 'killed'}"]
            run(compose(ov), ov, env=ToyEnv(1, seed=2, reconfigure_at=60), out=io.StringIO())
        else:
            run(compose(ov), ov, env=env(1, seed=2, reconfigure_at=60), out=io.StringIO())
        traces.append(gzip.decompress((tmp_path / name / "trace.csv.gz").read_bytes()))
    assert traces[0] == traces[1]


# --------------------------------------------------------------------------------------------- structure
def test_structure_network_with_share_1_is_the_perceptron_bit_for_bit():
    ref = make("perceptron", 2, seed=3)
    net = make({"_target_": REGISTRY["network"]["structure"], "share": 1.0}, 2, seed=3)
    for d in held_stream(2, 90, seed=4):
        o, r = net.step(*d), ref.step(*d)
        assert torch.equal(o.action, r.action) and torch.equal(o.q.nan_to_num(-9), r.q.nan_to_num(-9))
    assert net.network.n_structures == 3  # x, y | A1, A2; + z at 20; + A3 at 40


def test_structure_network_brings_back_a_returning_structures_residual():
    from curiotorch.networks.structure import StructureQ

    net = StructureQ(1, share=0.0)
    net.grow(2, 2)
    s, avail, yes = torch.tensor([[1.0, 0.5]]), torch.zeros(1, 2), torch.ones(1, dtype=torch.bool)
    both, one = torch.tensor([[True, True]]), torch.tensor([[True, False]])
    net.structure(both, torch.tensor([[True, True]]))
    net.observe(s)
    for _ in range(20):
        net.learn(s, torch.tensor([0]), torch.ones(1), s, avail, yes)
    first = net.weight.clone()
    net.structure(one, torch.tensor([[True, True]]))  # a new structure: shared (0 with share=0) + nothing
    assert torch.equal(net.weight, torch.zeros_like(first))
    for _ in range(5):
        net.learn(s, torch.tensor([1]), torch.zeros(1), s, avail, yes)
    net.structure(both, torch.tensor([[True, True]]))  # the first returns with what it had learned
    assert torch.equal(net.weight, first) and net.n_structures == 2
    net.grow(3, 2)  # growth: a new label is absent in both structures known
    assert net.known_labels.tolist() == [[True, True, False], [True, False, False]]
