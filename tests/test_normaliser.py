"""curiotorch/normaliser.py: one normaliser for every env (declared ranges -> [0, 1], running min-max)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from curiotorch.envs.arm import ArmEnv
from curiotorch.normaliser import Normaliser, normalise_rows
from curiotorch.sensation import Normaliser as SensationNormaliser


def test_one_class_everywhere():
    assert SensationNormaliser is Normaliser


def test_hand_values_float64_and_float32():
    n = Normaliser({"degs": (0, 359), "t": (-128, 127)})
    assert n.normalise("degs", 0) == 0.0 and n.normalise("degs", 359) == 1.0
    assert n.normalise("degs", -3) == 0.0 and n.normalise("degs", 400) == 1.0  # clipped
    assert n.normalise("t", 0) == 128 * (1 / 255)  # (v - low) * (1 / span), in float64
    f = Normaliser({"t": (-128, 127)}, dtype=np.float32)
    assert f.normalise("t", 0) == float(np.float32(128) * np.float32(1 / 255))
    assert f.normalise("t", 0) != n.normalise("t", 0)  # float32 arithmetic
    with pytest.raises(ValueError, match="float64 or float32"):
        Normaliser(dtype=np.int32)


def test_running_min_max_without_a_declared_range():
    n = Normaliser(dtype=np.float32)
    assert n.normalise("x", 5.0) == 0.5  # min == max so far
    assert n.normalise("x", 15.0) == 1.0 and n.normalise("x", 10.0) == 0.5 and n.normalise("x", 0.0) == 0.0


def test_table_and_rows_equal_the_scalar_rule():
    n = Normaliser({"a": (0, 1023), "b": (-512, 511), "c": (0, 359)}, dtype=np.float32)
    low, scale = n.table(["a", None, "b", "c"])
    assert low.dtype == scale.dtype == np.float32 and low[1] == scale[1] == 0
    raw = np.array([[17.0, 0.0, -3.0, 358.0], [1023.0, 0.0, 600.0, -1.0]], dtype=np.float32)
    rows = normalise_rows(raw, low, scale)
    for b in range(2):
        for i, label in ((0, "a"), (2, "b"), (3, "c")):
            assert rows[b, i] == np.float32(n.normalise(label, raw[b, i]))
    assert rows[:, 1].tolist() == [0.0, 0.0]


def test_the_arm_normalises_with_it_bit_for_bit():
    env = ArmEnv(1, schedule="full", seed=2)
    assert env.normaliser.dtype == np.float32
    td = env.reset()
    for t in range(30):
        td["action"] = torch.tensor([t % 6])
        td = env.step(td)["next"]
        for slot, label in enumerate(env.slot_labels):
            want = env.normaliser.normalise(label, td["raw"][0, slot].item())
            assert td["sensation"][0, slot].item() == want, (t, label)
