"""The collector (docs/interfaces.md) over a small contract-obeying env (tests/toy_env.py) and agent."""

import pytest
import torch
from toy_agent import ToyAgent
from toy_env import ToyEnv

from curiotorch.collector import CuriousCollector, time_major


def rows(*batches):
    """Batches (TorchRL's [B, T] layout) as one [T, B] TensorDict with flat keys (collector.time_major)."""
    return torch.cat([time_major(b) for b in batches])


def _collect(fast_path=True, b=2, steps=120, per_batch=40):
    env, agent = ToyEnv(b, seed=1, reconfigure_at=50), ToyAgent(b, seed=1)
    col = CuriousCollector(env, agent, per_batch * b, total_frames=steps * b, fast_path=fast_path)
    return col, list(col)


def test_batches_follow_torchrl_conventions():
    col, batches = _collect()
    assert len(batches) == 3
    for i, batch in enumerate(batches):
        assert batch.batch_size == torch.Size([2, 40])  # [B, T], as TorchRL's Collector for a batched env
        assert batch["collector", "step"][0].tolist() == list(range(40 * i, 40 * (i + 1)))
        assert batch["collector", "traj_ids"].tolist() == [[0] * 40, [1] * 40]
        assert batch["sensation"].shape == (2, 40, 3) and batch["agent", "q"].shape == (2, 40, 4)
        assert batch["action"].dtype == torch.int64
        # ("next", ...) is S(t + 1): the root of the next step, and of the next batch's first step
        assert torch.equal(batch["next", "sensation"][:, :-1], batch["sensation"][:, 1:])
        if i + 1 < len(batches):
            assert torch.equal(batch["next", "sensation"][:, -1], batches[i + 1]["sensation"][:, 0])
        assert batch["next", "reward"].shape == (2, 40, 1) and not batch["next", "reward"].any()
        assert not batch["next", "done"].any() and not batch["terminated"].any()
        flat = time_major(batch)
        assert flat.batch_size == torch.Size([40, 2])
        assert torch.equal(flat["q"][3, 1].nan_to_num(-7), batch["agent", "q"][1, 3].nan_to_num(-7))
    assert col.step == 120 and len(col) == 0


def test_actions_are_available_and_reconfiguration_is_recorded():
    col, batches = _collect()
    allb = rows(*batches)
    chosen_ok = allb["action_mask"].gather(-1, allb["action"][..., None]).all()
    assert bool(chosen_ok)
    conf = allb["configuration"][:, 0]
    assert conf[:50].eq(0).all() and conf[50:].eq(1).all()  # S(50) is the first sensation after attach
    assert [r["step"] for r in col.reconfigurations] == [0, 50]
    assert col.reconfigurations[1]["name"] == "base+extra" and "extra" in col.reconfigurations[1]["labels"]
    # each record lists what is there at that step, not every slot the env has
    first, second = col.reconfigurations
    assert (first["labels"], first["actions"]) == (["pos", "vel"], ["A1", "A2", "A3"])
    assert (second["labels"], second["actions"]) == (["pos", "vel", "extra"], ["A1", "A2", "A3", "A4"])
    assert col.configuration_names == {0: "base", 1: "base+extra"}
    assert allb["td_error"][0].isnan().all() and not allb["td_error"][1:].isnan().any()
    assert allb["q"][:50, :, 3].isnan().all()  # A4 unavailable before the reconfiguration


def test_fast_path_equals_env_step():
    _, fast = _collect(fast_path=True)
    _, slow = _collect(fast_path=False)
    for a, b in zip(fast, slow, strict=True):
        for key in ("action", "sensation", ("agent", "reward"), "configuration", ("next", "sensation")):
            assert torch.equal(a[key], b[key]), key


def test_state_dict_resume_is_exact():
    _, whole = _collect(steps=120)
    env, agent = ToyEnv(2, seed=1, reconfigure_at=50), ToyAgent(2, seed=1)
    col = CuriousCollector(env, agent, frames_per_batch=80, total_frames=240)
    first = col.rollout(40)
    state = {"col": col.state_dict(), "env": env.state_dict(), "agent": agent.state_dict()}
    env2, agent2 = ToyEnv(2, seed=99), ToyAgent(2, seed=99)
    env2.load_state_dict(state["env"])
    agent2.load_state_dict(state["agent"])
    col2 = CuriousCollector(env2, agent2, frames_per_batch=80, total_frames=240)
    col2.load_state_dict(state["col"])
    rest = list(col2)
    got = rows(first, *rest)
    ref = rows(*whole)
    for key in ("action", "sensation", "reward", "td_error", "step"):
        assert torch.equal(got[key].nan_to_num(-7), ref[key].nan_to_num(-7)), key


def test_env_reusing_buffers_is_copied():
    class Reusing(ToyEnv):
        def _obs(self):
            td = super()._obs()
            if not hasattr(self, "_buf"):
                self._buf = td["sensation"].clone()
            self._buf.copy_(td["sensation"])
            td["sensation"] = self._buf
            return td

    env, agent = Reusing(1, seed=3), ToyAgent(1, seed=3)
    batch = CuriousCollector(env, agent, frames_per_batch=30, total_frames=30).rollout(30)
    ref = CuriousCollector(ToyEnv(1, seed=3), ToyAgent(1, seed=3), frames_per_batch=30).rollout(30)
    assert torch.equal(batch["sensation"][:, 1:], ref["sensation"][:, 1:])
    assert torch.equal(batch["next", "sensation"], ref["next", "sensation"])


def test_bad_batch_arguments():
    env, agent = ToyEnv(2), ToyAgent(2)
    with pytest.raises(ValueError, match="multiple of B=2"):
        CuriousCollector(env, agent, frames_per_batch=3)
    with pytest.raises(ValueError, match="total_frames"):
        CuriousCollector(env, agent, frames_per_batch=4, total_frames=5)
    with pytest.raises(TypeError):
        len(CuriousCollector(env, agent, frames_per_batch=4))


class ObsPolicy:
    """A policy that does not learn: its outputs are a fixed function of the observation, so TorchRL's
    Collector (which probes the policy at start) and ours see and give the same numbers."""

    def outputs(self, sensation, action_mask):
        m = action_mask.shape[-1]
        score = (sensation.sum(-1, keepdim=True) * 7 + torch.arange(m)) % m
        q = score.masked_fill(~action_mask, float("nan"))
        a = score.masked_fill(~action_mask, -1.0).argmax(-1)
        return a, sensation.mean(-1), sensation.amax(-1), sensation[..., 0] - 0.5, q

    def step(self, values, present, labels, available, actions):  # the agent contract
        from types import SimpleNamespace

        a, nov, rew, td, q = self.outputs(values, available)
        return SimpleNamespace(action=a, novelty=nov, reward=rew, td_error=td, q=q)

    def module(self):  # the same as a TorchRL policy, the agent's output keys
        from tensordict.nn import TensorDictModule

        keys = ["action", *[("agent", k) for k in ("novelty", "reward", "td_error", "q")]]
        return TensorDictModule(self.outputs, in_keys=["sensation", "action_mask"], out_keys=keys)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, sd: dict) -> None:
        pass


@pytest.mark.parametrize("b", [1, 3])
def test_batches_are_torchrl_collector_batches(b):
    """Key by key, our batches are what TorchRL's Collector yields for the same env and policy: the same
    keys (ours adds ("collector", "step")), shapes, dtypes and values; a TorchRL replay buffer takes them."""
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    pol = ObsPolicy()
    trl = Collector(ToyEnv(b, seed=5, reconfigure_at=20), pol.module(), frames_per_batch=15 * b,
                    total_frames=45 * b, auto_register_policy_transforms=False)
    ref = list(trl)
    trl.shutdown()
    ours = list(CuriousCollector(ToyEnv(b, seed=5, reconfigure_at=20), pol, 15 * b, 45 * b))
    assert len(ours) == len(ref) == 3
    for mine, theirs in zip(ours, ref, strict=True):
        keys = set(theirs.keys(include_nested=True, leaves_only=True))
        assert set(mine.keys(include_nested=True, leaves_only=True)) == keys | {("collector", "step")}
        assert mine.batch_size == theirs.batch_size == torch.Size([b, 15])
        for key in keys:
            x, y = mine[key], theirs[key]
            assert (x.shape, x.dtype) == (y.shape, y.dtype), key
            assert torch.equal(x.nan_to_num(-7), y.nan_to_num(-7)), key
    buffer = ReplayBuffer(storage=LazyTensorStorage(200, ndim=2))
    for batch in ours:
        buffer.extend(batch)
    assert len(buffer) == 45 * b
    sample = buffer.sample(8)
    assert sample["next", "sensation"].shape == (8, 3) and sample["agent", "q"].shape == (8, 4)


# ---------------------------------------------------------------------------------------------- env keys
def test_every_observation_key_reaches_the_batch():
    """The toy env's ``raw`` (not one of the agent's inputs) is in the batch, row t = the raw of S(t)."""
    env, agent = ToyEnv(2, seed=1, reconfigure_at=5), ToyAgent(2, seed=1)
    col = CuriousCollector(env, agent, frames_per_batch=20, total_frames=40)
    first = env.reset()
    col._obs = first
    batch = rows(*col)
    assert set(env.observation_spec.keys()) <= set(batch.keys())
    assert batch["raw"].shape == (20, 2, 3) and torch.equal(batch["raw"][0], first["raw"])


def test_the_arm_raw_values_reach_the_batch():
    from curiotorch.agent import CuriousAgent
    from curiotorch.envs.arm import ArmEnv

    env = ArmEnv(1, seed=0)
    twin = ArmEnv(1, seed=0)  # the same robot, stepped by hand with the collector's actions
    col = CuriousCollector(env, CuriousAgent(batch_size=1, seed=0), frames_per_batch=12, total_frames=12)
    batch = time_major(next(iter(col)))
    assert batch["raw"].dtype == torch.float32 and batch["raw"].shape == (12, 1, env.C)
    td = twin.reset()
    for t in range(12):
        assert torch.equal(batch["raw"][t], td["raw"]) and torch.equal(batch["sensation"][t], td["sensation"])
        td["action"] = batch["action"][t]
        td = twin.step(td)["next"]


def test_link_up_reaches_the_batch_through_a_dead_link():
    """The NXT env marks steps lost to a dead link ``link_up`` False: the batch keeps them apart."""
    from test_nxt_env import FAST

    from curiotorch import make_env
    from curiotorch.envs.nxt.emulator import BrickServer, Faults

    faults = Faults(script={60: "disconnect"}, disconnect_s=0.6)  # a silent pty outlasts a step's reconnect
    with BrickServer(transport="pty", latency_s=0.001, faults=faults) as srv, \
            make_env("nxt", port=srv.url, **FAST) as env:
        col = CuriousCollector(env, ToyAgentForNXT(env), frames_per_batch=40, total_frames=40)
        batch = time_major(next(iter(col)))
        assert srv.injected["disconnect"] == 1
    assert batch["link_up"].dtype == torch.bool and batch["link_up"].shape == (40, 1)
    assert batch["link_up"].any() and not batch["link_up"].all()  # some steps were lost, and say so
    lost = ~batch["link_up"][:, 0]
    assert not batch["present"][lost].any()  # and they are not faked


class ToyAgentForNXT:
    """A random available action (the agent contract) for an env of any width."""

    def __init__(self, env) -> None:
        self.g = torch.Generator().manual_seed(0)

    def step(self, values, present, labels, available, actions):
        from types import SimpleNamespace

        scores = torch.rand(available.shape, generator=self.g).masked_fill(~available, -1.0)
        none = torch.full_like(scores[:, 0], -1, dtype=torch.long)
        a = torch.where(available.any(1), scores.argmax(1), none)
        z = torch.zeros(available.shape[0])
        return SimpleNamespace(action=a, novelty=z, reward=z, td_error=z, q=scores)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, sd: dict) -> None:
        pass
