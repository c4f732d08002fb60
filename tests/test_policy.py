"""The agent as a TorchRL policy (curiotorch/agent.py, docs/interfaces.md "The agent as a TorchRL policy"):
TorchRL's own ``Collector`` drives ``CuriousAgent`` with no wrapper and gives, step for step, the actions,
rewards and Q-values of ``python -m curiotorch.train``; neither its spec query nor a probe makes it learn."""

from __future__ import annotations

import csv
import gzip
import io
import os
from pathlib import Path

import pytest
import torch
from toy_env import ToyEnv

from curiotorch.agent import IN_KEYS, CuriousAgent
from curiotorch.agent_outputs import KEYS
from curiotorch.collector import CuriousCollector
from curiotorch.envs.arm import ArmEnv

pytest.importorskip("torchrl")
from torchrl.collectors import Collector


def torchrl_rows(env, agent, steps: int, per_batch: int, **kw) -> dict[str, torch.Tensor]:
    """``steps`` steps of TorchRL's collector (batches ``[B, T]``) as ``[T, B]`` rows of the agent's keys."""
    col = Collector(env, agent, frames_per_batch=per_batch * env.batch_size[0],
                    total_frames=steps * env.batch_size[0], **kw)
    data = torch.cat(list(col), dim=-1)  # [B, T]
    col.shutdown()
    return {name: data[key].transpose(0, 1) for name, key in KEYS.items()}


def our_rows(env, agent, steps: int) -> dict[str, torch.Tensor]:
    """The same from ``CuriousCollector``, whose batches are TorchRL's layout too."""
    batch = torch.cat(list(CuriousCollector(env, agent, frames_per_batch=steps * env.batch_size[0],
                                            total_frames=steps * env.batch_size[0])), dim=-1)  # [B, T]
    return {name: batch[key].transpose(0, 1) for name, key in KEYS.items()}


def same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    for name in KEYS:
        x, y = a[name], b[name]
        assert x.shape == y.shape, name
        assert torch.equal(x.nan_to_num(-7.0), y.nan_to_num(-7.0)), f"{name} differs"  # NaN: as NaN


def state(agent: CuriousAgent) -> dict:
    return agent.state_dict()


def equal_states(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(equal_states(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(equal_states(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        return torch.equal(a.nan_to_num(-7.0), b.nan_to_num(-7.0))
    return a == b


# ---------------------------------------------------------------------------------------------- the module
def test_the_agent_is_a_tensordict_module_with_the_env_contract_keys():
    from tensordict.nn import TensorDictModuleBase

    agent = CuriousAgent(batch_size=2, seed=0)
    assert isinstance(agent, TensorDictModuleBase)
    assert agent.in_keys == list(IN_KEYS) == ["sensation", "present", "action_mask"]
    assert agent.out_keys == ["action", ("agent", "novelty"), ("agent", "reward"), ("agent", "td_error"),
                              ("agent", "q")]
    env = ToyEnv(2, seed=0)
    assert not set(agent.out_keys) & set(env.full_reward_spec.keys(True, True))  # the env's reward is its own
    with pytest.raises(RuntimeError, match="bind"):
        agent(env.reset())
    with pytest.raises(ValueError, match="batch size"):
        CuriousAgent(batch_size=3).bind(env)


def test_a_call_is_the_positional_step():
    """``agent(td)`` gives what ``agent.step(...)`` gives with the env's slot lists, every step."""
    env, twin = ToyEnv(2, seed=3, reconfigure_at=4), ToyEnv(2, seed=3, reconfigure_at=4)
    module = CuriousAgent(batch_size=2, seed=1, backend="torch").bind(env)
    plain = CuriousAgent(batch_size=2, seed=1, backend="torch")
    td, td2 = env.reset(), twin.reset()
    for _ in range(12):
        td = module(td)
        out = plain.step(td2["sensation"], td2["present"], twin.slot_labels, td2["action_mask"],
                         twin.action_names)
        for name, key in KEYS.items():
            assert torch.equal(td[key].nan_to_num(-7.0), getattr(out, name).nan_to_num(-7.0)), name
        td = env.step(td)["next"]
        td2["action"] = out.action
        td2 = twin.step(td2)["next"]
    assert module.labels.names == plain.labels.names and "extra" in module.labels.names  # a slot named late


# ------------------------------------------------------------------------------------------- TorchRL's loop
def test_torchrl_collector_gives_the_train_trace(tmp_path):
    """``Collector(env, agent, ...)`` over the paper schedule's first steps: the actions, rewards,
    novelties and Q-values of ``python -m curiotorch.train`` (its trace.csv.gz, the same cells)."""
    from curiotorch.agent import build_agent
    from curiotorch.config import compose
    from curiotorch.runlog import _floats
    from curiotorch.train import make_env, run

    steps = 300
    over = [f"steps={steps}", f"runs_dir={tmp_path}", "name=t", "logging.progress=false",
            "logging.tensorboard=false", "logging.checkpoint_every=0"]
    cfg = compose(over)
    with open(os.devnull, "w") as out:
        run(cfg, over, out=out)
    text = gzip.decompress((Path(tmp_path) / "t" / "trace.csv.gz").read_bytes()).decode()
    trace = list(csv.DictReader(io.StringIO(text)))
    assert len(trace) == steps

    env = make_env(cfg)
    agent = build_agent(cfg).bind(env)
    rows = torchrl_rows(env, agent, steps, per_batch=100)
    names = env.action_names
    got_action = [names[a] if a >= 0 else "" for a in rows["action"][:, 0].tolist()]
    assert got_action == [r["action"] for r in trace]
    for name in ("reward", "novelty", "td_error"):
        assert _floats(rows[name][:, 0].numpy()) == [r[name] for r in trace], name
    for j, a in enumerate(names):
        assert _floats(rows["q"][:, 0, j].numpy()) == [r[f"q/{a}"] for r in trace], a
    assert agent.t == steps and env.step_count == steps


@pytest.mark.parametrize("backend", ["native", "torch"])
def test_torchrl_collector_matches_ours_bit_for_bit_through_reconfigurations(tmp_path, backend):
    """Modules attached mid-run (their slots gain names, new actions appear): TorchRL's collector and
    CuriousCollector give the same bits, B = 2."""
    lines = ["name: short", "steps: 150", "schedule:", "  - {step: 0, attach: compass}",
             "  - {step: 0, attach: motor1}", "  - {step: 40, attach: accelerometer}",
             "  - {step: 80, attach: motor2}", "  - {step: 120, detach: compass}"]
    sched = tmp_path / "short.yaml"
    sched.write_text("\n".join(lines) + "\n")
    env, twin = ArmEnv(2, schedule=sched, seed=4), ArmEnv(2, schedule=sched, seed=4)
    agent = CuriousAgent(batch_size=2, seed=4, backend=backend).bind(env)
    ref = our_rows(twin, CuriousAgent(batch_size=2, seed=4, backend=backend), 150)
    same(torchrl_rows(env, agent, 150, per_batch=50), ref)
    assert set(ref["action"][100:].flatten().tolist()) > {0, 1, 2}  # motor2's actions were taken


def test_torchrl_collector_on_a_toy_env_and_with_its_next_default():
    """The toy env (a slot gains its name at step 5) and TorchRL 0.15's default, which appends an
    InitTracker to the env: the same rows as CuriousCollector."""
    ref = our_rows(ToyEnv(2, seed=5, reconfigure_at=5), CuriousAgent(2, seed=5), 40)
    for kw in ({}, {"auto_register_policy_transforms": True}):
        env = ToyEnv(2, seed=5, reconfigure_at=5)
        same(torchrl_rows(env, CuriousAgent(2, seed=5).bind(env), 40, per_batch=10, **kw), ref)


# ---------------------------------------------------------------------------------------------- probes
def test_building_the_collector_does_not_make_the_agent_learn():
    """TorchRL reads the agent's ``spec`` (set by ``bind``) instead of calling it on the reset observation."""
    env = ArmEnv(1, seed=0)
    agent = CuriousAgent(seed=0).bind(env)
    before = state(agent)
    col = Collector(env, agent, frames_per_batch=10, total_frames=10)
    assert agent.t == 0 and equal_states(state(agent), before)
    assert env.step_count == 0
    col.shutdown()


def test_a_probe_of_the_observation_acted_on_changes_nothing():
    """A second call on the env step the agent already acted on gives the same outputs and leaves the agent's
    state as it was; the next env step is learnt from as usual."""
    env = ToyEnv(1, seed=2, reconfigure_at=3)
    agent = CuriousAgent(seed=2).bind(env)
    td = env.reset()
    for _ in range(4):
        first = agent(td.clone())
        after = state(agent)
        again = agent(td.clone())  # a probe, e.g. TorchRL's on the reset observation
        assert equal_states(state(agent), after)
        for key in KEYS.values():
            assert torch.equal(first[key].nan_to_num(-7.0), again[key].nan_to_num(-7.0))
        td["action"] = first["action"]
        td = env.step(td)["next"]
    assert agent.t == 4


def test_without_a_spec_torchrls_probe_is_not_a_second_step():
    """With no spec TorchRL calls the policy once on the reset observation while it is built; that call and
    the first step of the rollout are one step to the agent, so the rows are still CuriousCollector's."""
    env = ToyEnv(1, seed=6, reconfigure_at=7)
    agent = CuriousAgent(seed=6).bind(env)
    agent.spec = None
    col = Collector(env, agent, frames_per_batch=10, total_frames=30)
    assert agent.t == 1  # TorchRL's probe: the agent's step 0
    data = torch.cat(list(col), dim=-1)
    rows = {name: data[key].transpose(0, 1) for name, key in KEYS.items()}
    same(rows, our_rows(ToyEnv(1, seed=6, reconfigure_at=7), CuriousAgent(seed=6), 30))
    assert agent.t == 30


def test_the_novelty_part_has_its_name_and_an_alias():
    agent = CuriousAgent()
    assert agent.som is agent.novelty
    with pytest.raises(AttributeError):
        agent.som = None


def test_the_parts_follow_their_protocols():
    from curiotorch.curiosity import NoveltyDetector
    from curiotorch.learning import QNetwork
    from curiotorch.motivation import Motivation
    from curiotorch.policy import Policy

    for motivation in ("wundt", "novelty", "none", "progress"):
        agent = CuriousAgent(motivation=motivation)
        assert isinstance(agent.motivation, Motivation)
    assert isinstance(agent.novelty, NoveltyDetector) and isinstance(agent.policy, Policy)
    assert isinstance(agent.network, QNetwork)
