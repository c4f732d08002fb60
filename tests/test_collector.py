"""The collector (docs/interfaces.md) over a small contract-obeying env (tests/toy_env.py) and agent."""

import pytest
import torch
from toy_agent import ToyAgent
from toy_env import ToyEnv

from curiotorch.collector import CuriousCollector


def _collect(fast_path=True, b=2, steps=120, per_batch=40):
    env, agent = ToyEnv(b, seed=1, reconfigure_at=50), ToyAgent(b, seed=1)
    col = CuriousCollector(env, agent, per_batch * b, total_frames=steps * b, fast_path=fast_path)
    return col, list(col)


def test_batches_follow_torchrl_conventions():
    col, batches = _collect()
    assert len(batches) == 3
    for i, batch in enumerate(batches):
        assert batch.batch_size == torch.Size([40, 2])
        assert batch["step"][:, 0].tolist() == list(range(40 * i, 40 * (i + 1)))
        assert batch["sensation"].shape == (40, 2, 3) and batch["q"].shape == (40, 2, 4)
        assert batch["action"].dtype == torch.int64
    assert col.step == 120 and len(col) == 0


def test_actions_are_available_and_reconfiguration_is_recorded():
    col, batches = _collect()
    allb = torch.cat(batches)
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
        for key in ("action", "sensation", "reward", "configuration"):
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
    got = torch.cat([first, *rest])
    ref = torch.cat(whole)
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
    assert torch.equal(batch["sensation"][1:], ref["sensation"][1:])


def test_bad_batch_arguments():
    env, agent = ToyEnv(2), ToyAgent(2)
    with pytest.raises(ValueError, match="multiple of B=2"):
        CuriousCollector(env, agent, frames_per_batch=3)
    with pytest.raises(ValueError, match="total_frames"):
        CuriousCollector(env, agent, frames_per_batch=4, total_frames=5)
    with pytest.raises(TypeError):
        len(CuriousCollector(env, agent, frames_per_batch=4))


def test_same_data_as_torchrl_collector():
    """Our loop gives the rows TorchRL's Collector gives for the same env and policy."""
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector

    env, agent = ToyEnv(1, seed=5), ToyAgent(1, seed=5)

    def act(sensation, present, action_mask):
        return agent.step(sensation, present, env.slot_labels, action_mask, env.action_names).action

    policy = TensorDictModule(act, in_keys=["sensation", "present", "action_mask"], out_keys=["action"])
    collector = Collector(env, policy, frames_per_batch=30, total_frames=60,
                          auto_register_policy_transforms=False)
    ref = torch.cat(list(collector))
    # TorchRL's Collector calls the policy once on the reset observation to learn its output keys;
    # replay that call so that both agents have seen the same inputs.
    env2, agent2 = ToyEnv(1, seed=5), ToyAgent(1, seed=5)
    obs = env2.reset()
    agent2.step(obs["sensation"], obs["present"], env2.slot_labels, obs["action_mask"], env2.action_names)
    ours = torch.cat(list(CuriousCollector(env2, agent2, 30, 60)))
    assert torch.equal(ref["action"], ours["action"][:, 0].reshape(ref["action"].shape))
    assert torch.equal(ref["sensation"], ours["sensation"][:, 0].reshape(ref["sensation"].shape))


# ---------------------------------------------------------------------------------------------- env keys
def test_every_observation_key_reaches_the_batch():
    """The toy env's ``raw`` (not one of the agent's inputs) is in the batch, row t = the raw of S(t)."""
    env, agent = ToyEnv(2, seed=1, reconfigure_at=5), ToyAgent(2, seed=1)
    col = CuriousCollector(env, agent, frames_per_batch=20, total_frames=40)
    first = env.reset()
    col._obs = first
    batch = torch.cat(list(col))
    assert set(env.observation_spec.keys()) <= set(batch.keys())
    assert batch["raw"].shape == (20, 2, 3) and torch.equal(batch["raw"][0], first["raw"])


def test_the_arm_raw_values_reach_the_batch():
    from curiotorch.agent import CuriousAgent
    from curiotorch.envs.arm import ArmEnv

    env = ArmEnv(1, seed=0)
    twin = ArmEnv(1, seed=0)  # the same robot, stepped by hand with the collector's actions
    col = CuriousCollector(env, CuriousAgent(batch_size=1, seed=0), frames_per_batch=12, total_frames=12)
    batch = next(iter(col))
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
        batch = next(iter(col))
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
