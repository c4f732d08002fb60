"""Pacing of the NXT env to a control period, and the twin's simulated period (paper §4.1)."""

import itertools
import math
import statistics
import time

import pytest
import torch

from curiotorch import make_env
from curiotorch.envs.nxt.emulator import BrickServer
from curiotorch.envs.nxt.env import arm_control_period

FAST = dict(timeout_s=0.2, backoff_s=0.02, backoff_max_s=0.2, down_step_s=0.01)


def paced_run(period, steps=12, action=0):
    """Motor A forward at every step; per-step wall times, ``step_time`` values and tacho advances."""
    with BrickServer(transport="pty", latency_s=0.0) as srv, \
            make_env("nxt", port=srv.url, control_period=period, **FAST) as env:
        td = env.reset()
        assert env.control_period == period and td["step_time"].item() == 0.0
        starts, step_times, advances = [], [], []
        last = None
        for _ in range(steps):
            starts.append(time.monotonic())
            td = env.step(td.set("action", torch.tensor([action])))["next"]
            assert td["link_up"].all()
            step_times.append(td["step_time"].item())
            tacho = srv.brick.motors[0].tacho
            if last is not None:
                advances.append(tacho - last)
            last = tacho
        return starts, step_times[2:], advances[1:]  # advances[i] is step i + 1's


def test_default_period_is_the_simulated_arms():
    assert arm_control_period() == 0.7
    with BrickServer(transport="pty", latency_s=0.0) as srv, \
            make_env("nxt", port=srv.url, **FAST) as env:
        assert env.control_period == 0.7
        assert env.observation_spec["step_time"].shape == (1,)


def test_steps_are_paced_to_the_control_period():
    period = 0.02
    starts, step_times, _ = paced_run(period, steps=15)
    gaps = [b - a for a, b in itertools.pairwise(starts[2:])]
    rate = (len(starts) - 3) / (starts[-1] - starts[2])
    assert 0.5 / period <= rate <= 1.05 / period  # never faster than the period; slow only if loaded
    assert min(step_times) >= period * 0.95 and statistics.median(step_times) < 2.5 * period
    assert statistics.median(gaps) >= period * 0.95


def test_tacho_advance_per_step_scales_with_the_period():
    """One step on the brick moves the motor ``speed_dps * control_period`` degrees (180 deg/s here)."""
    _, times_a, adv_a = paced_run(0.02)
    _, times_b, adv_b = paced_run(0.06)
    per_s_a = statistics.median(a / t for a, t in zip(adv_a, times_a, strict=True))
    per_s_b = statistics.median(a / t for a, t in zip(adv_b, times_b, strict=True))
    assert 120 <= per_s_a <= 240 and 120 <= per_s_b <= 240  # ~180 deg/s in both
    ratio = statistics.median(adv_b) / statistics.median(adv_a)
    assert 2.0 <= ratio <= 4.0  # 3x the period, 3x the travel


def test_unpaced_runs_as_fast_as_the_link_allows():
    starts, step_times, _ = paced_run(0.0, steps=10)
    assert (starts[-1] - starts[0]) / 9 < 0.02
    assert all(t > 0 for t in step_times)


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_bad_control_period_is_a_clear_error(bad):
    with BrickServer(transport="pty", latency_s=0.0) as srv, \
            pytest.raises(ValueError, match="control_period"):
        make_env("nxt", port=srv.url, control_period=bad, **FAST)


def test_twin_steps_the_arm_by_the_period_in_simulated_time():
    with make_env("nxt_twin", control_period=0.35, **FAST) as env:
        assert env.control_period == env.arm.control_period == 0.35 and not env.realtime
        td = env.reset()
        t0 = time.monotonic()
        for _ in range(5):
            td = env.step(env.rand_action(td))["next"]
            assert td["step_time"].item() == pytest.approx(0.35)
        assert time.monotonic() - t0 < 5 * 0.35  # the twin's brick keeps the arm's clock, not the wall's
    with make_env("nxt_twin", **FAST) as env:
        assert env.control_period == env.arm.control_period == 0.7
