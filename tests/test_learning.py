"""Learning (paper §2.2): the growing perceptron Q-network against hand arithmetic."""

import math

import pytest
import torch

from curiotorch.learning import GrowingPerceptronQ, activate, stepwise_derivative

D = torch.float64


def t(x, dtype=D):
    return torch.tensor(x, dtype=dtype)


def make(weights, **kw):
    net = GrowingPerceptronQ(1, dtype=D, **kw)
    w = t(weights)
    net.grow(*w.shape)
    net.weight.copy_(w.unsqueeze(0))
    return net


def test_one_linear_update_by_hand():
    w = [[0.2, -0.1, 0.0], [0.4, 0.3, 0.1]]  # 2 labels x 3 actions
    net = make(w)
    s, s2 = [0.5, 1.0], [0.25, 0.75]
    q0 = net.observe(t([s]))
    # in_a = Σ s_n w_na; Q = (in + 1)/2
    in_s = [0.5 * 0.2 + 1.0 * 0.4, 0.5 * -0.1 + 1.0 * 0.3, 0.5 * 0.0 + 1.0 * 0.1]
    assert q0[0].tolist() == pytest.approx([(x + 1) / 2 for x in in_s])
    a, r = 1, 0.3
    avail = t([[0.0, 0.0, float("-inf")]])  # action 2 unavailable at S'
    q, td = net.learn(t([s]), torch.tensor([a]), t([r]), t([s2]), avail, torch.tensor([True]))
    in_s2 = [0.25 * 0.2 + 0.75 * 0.4, 0.25 * -0.1 + 0.75 * 0.3, 0.25 * 0.0 + 0.75 * 0.1]
    q_s2 = [(x + 1) / 2 for x in in_s2]
    target = r + 0.9 * max(q_s2[0], q_s2[1])  # max over available actions only
    x = target - (in_s[a] + 1) / 2
    g1 = (q_s2[a] - (in_s[a] + 1) / 2) / (in_s2[a] - in_s[a])  # stepwise derivative (= 0.5 for linear)
    assert g1 == pytest.approx(0.5)
    assert td.item() == pytest.approx(x, abs=1e-12)
    new_w = [row[:] for row in w]
    for n in range(2):
        new_w[n][a] += 0.5 * x * g1 * s[n]
    torch.testing.assert_close(net.weight[0], t(new_w), rtol=0, atol=1e-12)
    expected_q = [(0.25 * new_w[0][k] + 0.75 * new_w[1][k] + 1) / 2 for k in range(3)]
    assert q[0].tolist() == pytest.approx(expected_q, abs=1e-12)  # Q(S', ·) after the update


def test_sigmoid_update_uses_the_secant():
    net = make([[0.5, -0.5], [1.0, 0.2]], activation="sigmoid")
    s, s2 = [1.0, 0.0], [0.0, 1.0]
    net.observe(t([s]))
    _q, td = net.learn(t([s]), torch.tensor([0]), t([0.1]), t([s2]), t([[0.0, 0.0]]), torch.tensor([True]))
    sig = lambda v: 1 / (1 + math.exp(-v))  # noqa: E731
    in_s, in_s2 = 0.5, 1.0
    target = 0.1 + 0.9 * max(sig(1.0), sig(0.2))
    x = target - sig(in_s)
    slope = (sig(in_s2) - sig(in_s)) / (in_s2 - in_s)
    assert td.item() == pytest.approx(x)
    assert net.weight[0, 0, 0].item() == pytest.approx(0.5 + 0.5 * x * slope * 1.0)
    assert net.weight[0, 1, 0].item() == pytest.approx(1.0)  # s_1 = 0: untouched


@pytest.mark.parametrize("kind", ["linear", "sigmoid", "tanh"])
def test_stepwise_derivative_falls_back_to_analytic(kind):
    x = t([0.3])
    analytic = {
        "linear": 0.5,
        "sigmoid": torch.sigmoid(x).item() * (1 - torch.sigmoid(x).item()),
        "tanh": 1 - math.tanh(0.3) ** 2,
    }[kind]
    same = stepwise_derivative(x, x, kind)  # in_t == in_{t−1}: 0/0 → analytic
    assert same.expand(1).item() == pytest.approx(analytic)
    tiny = stepwise_derivative(x + 1e-9, x, kind, tolerance=1e-6)
    assert tiny.expand(1).item() == pytest.approx(analytic)
    wide = stepwise_derivative(t([1.3]), x, kind)
    secant = (activate(t([1.3]), kind) - activate(x, kind)) / 1.0
    assert wide.item() == pytest.approx(secant.item())
    if kind != "linear":
        assert wide.item() != pytest.approx(analytic)


def test_learn_with_unchanged_sensation_uses_fallback():
    net = make([[0.5], [0.5]], activation="tanh")
    s = t([[1.0, 0.0]])
    net.observe(s)
    _q, _td = net.learn(s, torch.tensor([0]), t([0.2]), s, t([[0.0]]), torch.tensor([True]))
    x = 0.2 + 0.9 * math.tanh(0.5) - math.tanh(0.5)
    assert net.weight[0, 0, 0].item() == pytest.approx(0.5 + 0.5 * x * (1 - math.tanh(0.5) ** 2))


def test_growth_leaves_old_q_values_bit_identical():
    torch.manual_seed(0)
    net = GrowingPerceptronQ(3)
    net.grow(4, 3)
    net.weight.copy_(torch.randn(3, 4, 3))
    s = torch.rand(3, 4)
    before = net.q_values(s)
    net.grow(6, 5)
    after = net.q_values(torch.cat([s, torch.zeros(3, 2)], 1))
    assert torch.equal(after[:, :3], before)
    assert torch.equal(after[:, 3:], torch.full((3, 2), 0.5))  # new actions: g(0)
    assert not net.weight[:, 4:].any() and not net.weight[:, :, 3:].any()


def test_inactive_robots_are_not_updated_and_report_nan():
    net = GrowingPerceptronQ(2, dtype=D)
    net.grow(1, 2)
    s = t([[1.0], [1.0]])
    net.observe(s)
    for action in ([0, -1], [0, 1]):  # robot 1 inactive, with no action or with one: never updated
        avail = t([[0.0, 0.0], [0.0, 0.0]])
        _q, td = net.learn(s, torch.tensor(action), t([1.0, 1.0]), s, avail, torch.tensor([True, False]))
        assert net.weight[0, 0, 0] != 0 and not net.weight[1].any()
        assert not math.isnan(td[0].item()) and math.isnan(td[1].item())


def test_bad_parameters():
    with pytest.raises(ValueError, match="activation"):
        GrowingPerceptronQ(1, activation="relu6")
    with pytest.raises(ValueError, match="derivative"):
        GrowingPerceptronQ(1, derivative="magic")
    with pytest.raises(ValueError, match="shrink"):
        make([[1.0]]).grow(0, 0)
