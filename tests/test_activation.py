"""Activation (paper §2.2): seeded counter-based streams and ε-greedy."""

import pytest
import torch

from curiotorch.policy import epsilon_greedy
from curiotorch.rng import CounterRNG, splitmix64_reference

NEG = float("-inf")


def test_counter_rng_matches_reference_and_is_block_independent():
    seeds = [0, 1, 12345, 2**40 + 7]
    rng = CounterRNG(seeds, block=3)
    for step in (0, 1, 2, 3, 7, 1000, 2**31 + 5):
        u = rng.uniform(step, 4)
        ref = [[splitmix64_reference(s, step, j) for j in range(4)] for s in seeds]
        assert u.tolist() == ref
    other = CounterRNG(seeds, block=256)
    assert torch.equal(other.uniform(7, 4), CounterRNG(seeds, block=1).uniform(7, 4))
    u = CounterRNG(range(2000)).uniform(0, 8)
    assert u.min() >= 0 and u.max() < 1
    assert u.mean().item() == pytest.approx(0.5, abs=0.01)
    assert abs(torch.corrcoef(u.T)[0, 1].item()) < 0.05  # draws of a step are not correlated


def test_epsilon_greedy_frequencies():
    b = 40000
    q = torch.tensor([[0.9, 0.5, 0.1]]).expand(b, 3)
    mask = torch.zeros(b, 3)
    u = CounterRNG(range(b)).uniform(0, 4)
    a = epsilon_greedy(q, mask, u, 0.1)
    freq = torch.bincount(a, minlength=3).double() / b
    expected = torch.tensor([0.9 + 0.1 / 3, 0.1 / 3, 0.1 / 3], dtype=torch.float64)
    torch.testing.assert_close(freq, expected, atol=0.006, rtol=0)


def test_ties_are_broken_at_random_and_unavailable_never_chosen():
    b = 40000
    q = torch.tensor([[0.5, 0.5, 0.9, 0.5]]).expand(b, 4)
    mask = torch.tensor([[0.0, 0.0, NEG, 0.0]]).expand(b, 4)  # the best action is unavailable
    a = epsilon_greedy(q, mask, CounterRNG(range(b)).uniform(3, 5), 0.0)
    freq = torch.bincount(a, minlength=4).double() / b
    assert freq[2] == 0
    torch.testing.assert_close(
        freq[[0, 1, 3]], torch.full((3,), 1 / 3, dtype=torch.float64), atol=0.01, rtol=0
    )
    explore = epsilon_greedy(q, mask, CounterRNG(range(b)).uniform(3, 5), 1.0)
    assert (explore != 2).all()


def test_no_available_action_gives_minus_one():
    q = torch.tensor([[0.5, 0.2], [0.1, 0.3]])
    mask = torch.tensor([[NEG, NEG], [0.0, NEG]])
    a = epsilon_greedy(q, mask, CounterRNG([0, 1]).uniform(0, 3), 0.1)
    assert a.tolist() == [-1, 0]
