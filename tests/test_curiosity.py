"""Curiosity (paper §2.2): habituation, the HSOM and the Wundt curve against hand-computed values."""

import math

import pytest
import torch

from curiotorch.curiosity import HabituatedSOM, WundtCurve, habituation_step, wundt


def hand_wundt(n, fp=1.0, fm=1.0, rp=10.0, rm=10.0, fpmin=0.5, fmmin=1.5, scale=2.0):
    return fp / (1 + math.exp(-rp * (scale * n - fpmin))) - fm / (1 + math.exp(-rm * (scale * n - fmmin)))


@pytest.mark.parametrize(
    ("n", "expected"), [(0.0, 0.0067), (0.25, 0.5), (0.5, 0.9866), (0.75, 0.5), (1.0, 0.0067)]
)
def test_wundt_paper_values(n, expected):
    r = wundt(torch.tensor([n], dtype=torch.float64)).item()
    assert r == pytest.approx(expected, abs=5e-4)
    assert r == pytest.approx(hand_wundt(n), abs=1e-12)


def test_wundt_curve_matches_reference_formula():
    n = torch.linspace(0, 1, 101, dtype=torch.float64)
    fast = WundtCurve(dtype=torch.float64)(n)
    torch.testing.assert_close(fast, wundt(n), rtol=0, atol=1e-12)
    other = dict(
        f_plus_max=0.8,
        f_minus_max=0.6,
        rho_plus=7.0,
        rho_minus=12.0,
        f_plus_min=0.3,
        f_minus_min=1.2,
        novelty_scale=1.5,
    )
    torch.testing.assert_close(
        WundtCurve(**other, dtype=torch.float64)(n), wundt(n, **other), rtol=0, atol=1e-12
    )
    assert hand_wundt(0.4, 0.8, 0.6, 7, 12, 0.3, 1.2, 1.5) == pytest.approx(
        wundt(torch.tensor(0.4), **other).item()
    )


def test_habituation_step_hand_value():
    # N = 1, S = 1: 1 + (1.05·0 − 1)/14.3
    n = habituation_step(torch.tensor(1.0, dtype=torch.float64), torch.tensor(1.0), 14.3, 1.05, 1.0)
    assert n.item() == pytest.approx(1 - 1 / 14.3, abs=1e-15)


def test_som_habituation_and_recovery_match_exact_solution():
    # Two neurons, winner-only: neuron 0 (at the event) is stimulated every step (S = 1), neuron 1 (far
    # away) starts fully habituated and recovers (S = 0). Both follow N∞ + (N_start − N∞)(1 − β/τ)^t.
    som = HabituatedSOM(1, (1, 2), sigma=0.0, dtype=torch.float64)
    som.grow(1)
    som.weights[0, 1, 0] = 10.0
    lo = 1 - 1 / 1.05
    som.efficacy[0, 1] = lo
    decay = 1 - 1.05 / 14.3
    for t in range(80):
        n0, n1 = som.efficacy[0].tolist()
        assert n0 == pytest.approx(HabituatedSOM.exact_efficacy(t, 1.0, 14.3, 1.05), abs=1e-12)
        assert n1 == pytest.approx(1.0 + (lo - 1.0) * decay**t, abs=1e-12)
        novelty, winner = som(torch.zeros(1, 1, dtype=torch.float64))
        assert winner.item() == 0
        assert novelty.item() == n0  # novelty is the winner's efficacy *before* the update


def test_efficacy_stays_within_bounds():
    torch.manual_seed(0)
    som = HabituatedSOM(3, (4, 4), habituate_neighbours=True, dtype=torch.float64)
    som.grow(5)
    lo, hi = som.bounds()
    assert lo == pytest.approx(1 - 1 / 1.05)
    for _ in range(500):
        som(torch.rand(3, 5, dtype=torch.float64) * (torch.rand(3, 1) < 0.3))
        assert som.efficacy.min().item() >= lo - 1e-12
        assert som.efficacy.max().item() <= hi + 1e-12
    # under constant stimulation the winner converges to the lower bound
    som1 = HabituatedSOM(1, (1, 1), dtype=torch.float64)
    for _ in range(2000):
        som1(torch.zeros(1, 0, dtype=torch.float64))
    assert som1.efficacy.item() == pytest.approx(lo, abs=1e-9)


def test_som_winner_and_weight_update_by_hand():
    som = HabituatedSOM(1, (1, 3), lr=0.5, sigma=1.0, dtype=torch.float64)
    som.grow(2)
    som.weights[0] = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.4, 0.5]], dtype=torch.float64)
    e = torch.tensor([[0.5, 0.5]], dtype=torch.float64)
    novelty, winner = som(e)
    assert winner.item() == 2 and novelty.item() == 1.0
    h = [math.exp(-4 / 2), math.exp(-1 / 2), 1.0]  # grid distances 2, 1, 0 from neuron 2
    expected = [[0 + 0.5 * h[0] * 0.5] * 2, [1 + 0.5 * h[1] * -0.5] * 2, [0.4 + 0.5 * 0.1, 0.5]]
    torch.testing.assert_close(som.weights[0], torch.tensor(expected, dtype=torch.float64))
    # only the winner was stimulated
    eff = som.efficacy[0].tolist()
    assert eff[2] == pytest.approx(1 - 1 / 14.3) and eff[0] == eff[1] == pytest.approx(1.0)


def test_growth_keeps_winners_and_appends_zeros():
    torch.manual_seed(1)
    som = HabituatedSOM(2, (3, 3))
    som.grow(3)
    for _ in range(20):
        som(torch.rand(2, 3))
    before = som.weights.clone()
    e = torch.rand(2, 3)
    som.grow(5)
    assert torch.equal(som.weights[..., :3], before) and not som.weights[..., 3:].any()
    ref = HabituatedSOM(2, (3, 3))
    ref.grow(3)
    ref.weights.copy_(before)
    ref.efficacy.copy_(som.efficacy)
    n1, w1 = som(torch.cat([e, torch.zeros(2, 2)], 1))
    n2, w2 = ref(e)
    assert torch.equal(w1, w2) and torch.equal(n1, n2)


def test_bad_parameters():
    with pytest.raises(ValueError, match="shape"):
        HabituatedSOM(1, (0, 3))
    with pytest.raises(ValueError, match=r"lr=0.0: expected a number in \(0, 1\]"):
        HabituatedSOM(1, lr=0.0)
    for key, bad in (("tau", 0.0), ("beta", float("nan")), ("sigma", -1.0), ("n0", float("inf"))):
        with pytest.raises(ValueError, match=f"{key}="):
            HabituatedSOM(1, **{key: bad})
    with pytest.raises(ValueError, match="shrink"):
        HabituatedSOM(1).grow(-1)
