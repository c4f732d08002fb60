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


def _old_rule(dtype, value: float, lo: float, hi: float) -> float:
    """The ordinary rule, written out: ``(v − low) · (1 / (high − low))`` in the dtype, clipped."""
    t = np.dtype(dtype).type
    x = (t(value) - t(lo)) * t(1.0 / (hi - lo))
    return float(min(t(1.0), max(t(0.0), x)))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_running_range_cannot_overflow_at_the_float_limits(dtype, recwarn):
    """−max and +max seen (a range wider than max): every value is still in [0, 1], in order (issue 18)."""
    big = float(np.finfo(dtype).max)
    n = Normaliser(dtype=dtype)
    assert n.normalise("x", -big) == 0.5 and n.normalise("x", big) == 1.0
    got = [n.normalise("x", v) for v in (-big, -big / 2, 0.0, big / 4, big)]
    assert got[0] == 0.0 and got[-1] == 1.0 and got == sorted(got)
    assert abs(got[2] - 0.5) < 1e-6 and abs(got[1] - 0.25) < 1e-6 and abs(got[3] - 0.625) < 1e-6
    # a range as narrow as the smallest subnormals: finite, in order
    tiny = float(np.finfo(dtype).smallest_subnormal)
    n = Normaliser(dtype=dtype)
    got = [n.normalise("t", v) for v in (0.0, 2 * tiny, tiny, 0.0, 2 * tiny)]
    assert got == [0.5, 1.0, 0.5, 0.0, 1.0]
    assert not [w for w in recwarn.list if issubclass(w.category, RuntimeWarning)]  # no numpy overflow


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_declared_ranges_fit_the_dtype_and_any_finite_value_is_in_0_1(dtype, recwarn):
    big = float(np.finfo(dtype).max)
    with pytest.raises(ValueError, match=f"does not fit {np.dtype(dtype)} arithmetic"):
        Normaliser({"x": (-big, big)}, dtype=dtype)  # high − low overflows
    with pytest.raises(ValueError, match="does not fit"):
        Normaliser({"x": (0.0, 1e-320)}, dtype=dtype)  # 1 / (high − low) overflows
    n = Normaliser({"w": (-big / 4, big / 4)}, dtype=dtype)  # the widest symmetric range allowed
    for v in (-1.7976931348623157e308, -big, -1.0, 0.0, 3.0, big / 8, big, 1.7976931348623157e308):
        x = n.normalise("w", v)
        assert 0.0 <= x <= 1.0, (v, x)
    assert n.normalise("w", 1.7976931348623157e308) == 1.0 and n.normalise("w", -big) == 0.0
    low, scale = n.table(["w"])
    assert np.isfinite(low).all() and np.isfinite(scale).all() and scale[0] > 0
    assert not [w for w in recwarn.list if issubclass(w.category, RuntimeWarning)]


def test_a_float32_running_label_refuses_a_value_beyond_float32():
    n = Normaliser(dtype=np.float32)
    with pytest.raises(ValueError, match=r"'x'.*beyond the float32 range"):
        n.normalise("x", 1e308)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_ordinary_values_keep_their_bits(dtype):
    """The overflow guard changes nothing for ordinary ranges: the same bits as the ordinary rule."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        lo = float(rng.uniform(-1e4, 1e4))
        hi = lo + float(10.0 ** rng.uniform(-6, 6))
        declared = Normaliser({"d": (lo, hi)}, dtype=dtype)
        running = Normaliser(dtype=dtype)
        running.normalise("r", lo), running.normalise("r", hi)
        for v in rng.uniform(lo - 3 * (hi - lo), hi + 3 * (hi - lo), 20):
            assert declared.normalise("d", v) == _old_rule(dtype, v, lo, hi)
            if lo <= v <= hi:
                assert running.normalise("r", v) == _old_rule(dtype, v, lo, hi)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_agent_steps_on_the_float64_limits(dtype):
    """The agent's own normaliser (float64, whatever the agent's dtype) at ±1.8e308: finite Q-values."""
    from curiotorch.agent import CuriousAgent

    agent = CuriousAgent(batch_size=1, seed=0, dtype=dtype)
    big = float(np.finfo(np.float64).max)
    for v in (-big, big, 0.0, big / 2):
        agent.step_strings(f"S((x:{v!r}))", "A1 A2")
    assert agent._normaliser.running["x"] == [-big, big]
    _, out = agent.step_strings("S((x:0.0))", "A1 A2")
    assert torch.isfinite(out.q).all() and torch.isfinite(out.novelty).all()
    assert agent._normaliser.normalise("x", 0.0) == 0.5
