"""The private TensorDict/TorchRL names of curiotorch/tdcompat.py: still there, same signatures, same results.

A failure here means a tensordict or torchrl release changed a name the fast paths lean on: fix
curiotorch/tdcompat.py (or fall back to the public call it documents), nothing else.
"""

from __future__ import annotations

import inspect

import pytest
import torch
from tensordict import LazyStackedTensorDict, TensorDict
from torchrl.envs import EnvBase

from curiotorch import tdcompat
from curiotorch.envs.arm import ArmEnv


def params(fn) -> list[str]:
    return list(inspect.signature(fn).parameters)


def test_the_private_names_exist_with_the_signatures_used():
    td = TensorDict({"a": torch.zeros(2)}, batch_size=[2])
    assert type(td._tensordict) is dict and td._tensordict["a"] is td.get("a")
    set_str = params(TensorDict._set_str)
    assert set_str[:3] == ["self", "key", "value"] and {"inplace", "validated"} <= set(set_str)
    new_unsafe = params(TensorDict._new_unsafe)
    assert new_unsafe[:2] == ["source", "batch_size"]
    assert params(EnvBase._step) == ["self", "tensordict"]
    assert params(EnvBase._step_proc_data) == ["self", "next_tensordict_out"]
    # EnvBase.step still ends in _step then _step_proc_data, the part step_trusted skips
    src = inspect.getsource(EnvBase.step)
    assert "self._step(tensordict)" in src and "self._step_proc_data(" in src


def test_entries_is_the_mapping_of_the_tensordict():
    td = TensorDict({"a": torch.zeros(2), "b": torch.ones(2, 3)}, batch_size=[2])
    got = tdcompat.entries(td)
    assert set(got) == set(td.keys()) and all(got[k] is td.get(k) for k in td.keys())  # noqa: SIM118
    lazy = LazyStackedTensorDict(td[0], td[1])
    assert tdcompat.entries(lazy) is lazy  # other TensorDictBase types: the public API
    assert tdcompat.entries({"x": 1}) == {"x": 1}


@pytest.mark.parametrize("lazy", [False, True])
def test_set_trusted_equals_set(lazy):
    def make():
        td = TensorDict({"a": torch.zeros(2)}, batch_size=[2])
        return LazyStackedTensorDict(td[0], td[1], stack_dim=0) if lazy else td

    fast, public = make(), make()
    value = torch.tensor([3, 4])
    tdcompat.set_trusted(fast, "action", value)
    public.set("action", value)
    assert set(fast.keys()) == set(public.keys())
    assert torch.equal(fast.get("action"), public.get("action"))
    if not lazy:
        assert fast.get("action") is value  # stored as given, as set does


def test_tensordict_trusted_equals_the_constructor():
    src = {"x": torch.arange(6.0).reshape(3, 2), "y": torch.zeros(3, dtype=torch.bool)}
    fast, public = tdcompat.tensordict_trusted(dict(src), [3]), TensorDict(dict(src), batch_size=[3])
    assert type(fast) is TensorDict and fast.batch_size == public.batch_size == torch.Size([3])
    assert set(fast.keys()) == set(public.keys())
    assert all(fast.get(k) is src[k] for k in src) and (fast == public).all()
    assert fast.device == public.device and not fast.is_locked


def test_env_outputs_and_step_trusted_equal_envbase_step():
    envs = [ArmEnv(1, schedule="paper", seed=3) for _ in range(3)]
    tds = [e.reset() for e in envs]
    for t in range(12):
        action = torch.tensor([t % 3])
        for td in tds:
            td.set("action", action)
        public = EnvBase.step(envs[0], tds[0])["next"]
        trusted = envs[1].step(tds[1])  # ArmEnv.step: tdcompat.step_trusted
        assert trusted is tds[1]
        trusted = trusted["next"]
        raw = tdcompat.env_outputs(envs[2], tds[2])
        assert set(public.keys()) == set(trusted.keys()) == set(raw.keys())
        for k in public.keys():  # noqa: SIM118
            assert torch.equal(public[k], trusted[k]) and torch.equal(public[k], raw[k]), (t, k)
            assert public[k].dtype == raw[k].dtype and public[k].shape == raw[k].shape, (t, k)
        tds = [public.clone(), trusted.clone(), raw]


def test_step_trusted_hands_partial_steps_to_the_public_step():
    env = ArmEnv(1, seed=0)
    td = env.reset()
    td.set("action", torch.tensor([0]))
    td.set("next", TensorDict({"extra": torch.ones(1)}, batch_size=[1]))
    out = env.step(td)  # a preset "next": EnvBase.step merges it
    assert "extra" in out["next"] and "sensation" in out["next"]
