"""Behaviour metrics (curiotorch.analysis.metrics) against hand-made traces with known values."""

import math

import numpy as np
import pytest

from curiotorch.analysis import metrics as mt

NAMES = ["A1", "A2", "A3", "A4", "A5", "A6"]


def test_lz76_textbook_example():
    # Kaspar & Schuster's example: 0·001·10·100·1000·101
    assert mt.lz76([int(c) for c in "0001101001000101"]) == 6
    assert mt.lz76([0] * 10) == 2  # 0·000000000
    assert mt.lz76([0, 1] * 6) == 3  # 0·1·0101010101
    assert mt.lz76([]) == 0
    assert mt.lz76([3, -1, 3]) == 2  # -1 (no action) is dropped


def test_lz_normalised_random_near_one_and_regular_low():
    rng = np.random.default_rng(0)
    assert 0.85 < mt.lz_normalised(rng.integers(0, 3, 5000)) < 1.15
    assert mt.lz_normalised([0, 1, 2] * 500) < 0.05
    # c=3, n=12, k=2: 3 * log2(12) / 12
    assert mt.lz_normalised([0, 1] * 6) == pytest.approx(3 * math.log2(12) / 12)


def test_repeated_cycles():
    c = mt.repeated_cycles([0, 1, 0, 1, 0, 1, 2, 2, 2, 2])
    assert c == {"share": 0.6, "count": 1, "period": 2}  # steps 0..5; the constant 2222 is no cycle
    c = mt.repeated_cycles([0, 1, 2] * 3 + [0, 1])  # 0120120120 1 ... period 3, whole span
    assert c["period"] == 3 and c["count"] == 1 and c["share"] == 1.0
    assert mt.repeated_cycles([0, 1, 0, 1, 2, 0, 1])["count"] == 0  # only 2 repeats
    assert mt.repeated_cycles([0, 0, 0, 0, 0, 0])["share"] == 0.0


def test_window_focus_dwell_and_switches():
    counts = np.array([[3, 1], [3, 1], [0, 0], [1, 2], [2, 2], [4, 0]])
    f = mt.window_focus(counts)
    assert f.tolist() == [0, 0, -1, 1, 0, 0]  # ties go to the lower slot; empty window -1
    assert mt.dwell_steps(f, 200).tolist() == [400, 200, 400]
    assert mt.focus_switches(np.array([0, 0, 1, 1, 0, 2, 1])) == (4, 2)  # 0→1→0→2→1: back to 0, back to 1


def test_jsd():
    assert mt.jsd_bits([5, 0], [0, 7]) == pytest.approx(1.0)  # disjoint supports
    assert mt.jsd_bits([2, 2], [1, 1]) == pytest.approx(0.0)
    # p = (1, 0), q = (1/2, 1/2): m = (3/4, 1/4); JSD = 1/2 log2(4/3) + 1/4 log2(2/3) + 1/4 log2(2)
    expect = 0.5 * math.log2(4 / 3) + 0.25 * math.log2(2 / 3) + 0.25
    assert mt.jsd_bits([4, 0], [3, 3]) == pytest.approx(expect)
    assert math.isnan(mt.jsd_bits([0, 0], [1, 0]))


def test_shift_and_focus_change_latency():
    w = 10
    a = np.array([0] * 40 + [1] * 10 + [0] * 10 + [3] * 6 + [1] * 4 + [3] * 10)  # change at 40
    # windows after 40: [40,50) focus 1, [50,60) 0, [60,70) 3 (new), [70,80) 3
    assert mt.shift_latency(a, 40, [3], w) == 20
    assert mt.shift_latency(a, 40, [1], w) == 0
    assert math.isnan(mt.shift_latency(a, 40, [5], w))
    assert math.isnan(mt.shift_latency(a, 40, [3], w, end=60))  # the next reconfiguration comes first
    assert mt.focus_change_latency(a, 40, w) == 0  # before: [30,40) focus 0
    assert mt.focus_change_latency(np.array([0] * 40 + [0] * 10 + [2] * 10), 40, w) == 10


def test_relearning():
    w = 10
    td = np.concatenate([np.full(30, 1.0), np.full(10, 0.2), np.full(20, 5.0),  # first visit 0..40
                         np.full(20, 0.5), np.full(10, 0.1)])  # revisit 60..90
    learn, relearn = mt.relearning(td, (0, 40), (60, 90), w)
    assert learn == 30 and relearn == 20  # level 0.2: reached at 30 (first), at window 80 (revisit: 60+20)
    assert mt.relearning(td, (0, 40), (60, 80), w)[1] != mt.relearning(td, (0, 40), (60, 80), w)[1]  # NaN


def _paper_like(b: int = 2) -> np.ndarray:
    """A [10000, b] trace: robot 0 follows the paper's Figure 6 reading, robot 1 does not."""
    a = np.zeros((10000, b), np.int64)
    a[:2000, 0] = np.tile([0, 1, 2, 2], 500)  # shares 1/4, 1/4, 1/2: shared (not above 0.5), A3 leads
    a[2000:4000, 0] = 0  # A1
    a[4000:4500, 0] = 1  # A2
    a[4500:6000, 0] = np.repeat([4, 1, 3], 500)  # A5, A2, A4
    a[6000:, 0] = np.tile([0, 4], 2000)
    a[:, 1] = 0  # A1 throughout: not shared, no shift, never the new motor
    return a


def test_figure6_statements_on_a_hand_made_trace():
    a = _paper_like()
    out = mt.figure6_statements(a, NAMES, [2000, 4000, 6000])
    assert set(out) == {"phase1_shared", "phase2_prefers_A1", "shift_at_2000", "shift_at_4000",
                        "shift_at_6000", "new_motor_after_4500"}
    for v in out.values():
        assert v.dtype == bool and v.shape == (2,)
    assert out["phase1_shared"].tolist() == [True, False]
    assert out["phase2_prefers_A1"].tolist() == [True, True]
    assert out["shift_at_2000"].tolist() == [True, False]  # A3 -> A1
    assert out["shift_at_4000"].tolist() == [True, False]  # A1 -> A2 (4000-6000: A2 1000, A5 500, A4 500)
    assert out["shift_at_6000"].tolist() == [True, False]  # A2 -> A1 (A1 and A5 tie: lower slot)
    assert out["new_motor_after_4500"].tolist() == [True, False]
    # 51 % of phase 1 on one action is no longer "shared"
    a2 = a.copy()
    a2[:1020, 0] = 2
    assert not mt.figure6_statements(a2, NAMES, [2000, 4000, 6000])["phase1_shared"][0]
    # without A4/A5 among the actions the statement is False
    other = mt.figure6_statements(a, ["A1", "A2", "A3", "B4", "B5", "B6"], [2000])
    assert not other["new_motor_after_4500"].any()


def test_robot_metrics_phases_boundaries_and_relearning():
    w = 10
    t = 80
    conf = np.array([0] * 20 + [1] * 20 + [0] * 20 + [1] * 20)[:, None]
    a = np.array([0, 1] * 10 + [2] * 20 + [0, 1] * 10 + [2] * 20)[:, None]
    td = np.concatenate([np.full(10, 1.0), np.full(10, 0.5), np.full(10, 2.0), np.full(10, 0.3),
                         np.full(10, 0.4), np.full(10, 0.5), np.full(10, 0.3), np.full(10, 0.3)])[:, None]
    q = np.full((t, 1, 3), np.nan)
    q[:, 0, :2] = [1.0, 3.0]  # range 2 while only A1 A2 are available
    q[20:40, 0, 2] = 4.0  # A3 available in configuration 1: range 3
    q[60:80, 0, 2] = 4.0
    row = mt.robot_metrics(a, conf, ["A1", "A2", "A3"], w, td, q)[0]
    assert row["p1_start"] == 0 and row["p1_end"] == 20 and row["p4_start"] == 60
    assert row["p1_share_A1"] == 0.5 and row["p2_share_A3"] == 1.0 and row["p2_focus"] == "A3"
    assert row["p1_entropy"] == pytest.approx(1.0) and row["p2_entropy"] == 0.0
    assert row["p1_q_range"] == 2.0 and row["p2_q_range"] == 3.0
    assert row["q_range"] == pytest.approx(2.5)
    assert row["p1_td_abs"] == pytest.approx(0.75)
    # within-phase adjacent windows are identical: baseline 0; across 20: (1/2,1/2,0) vs (0,0,1) -> 1 bit
    assert row["jsd_within"] == 0.0 and row["jsd_20"] == pytest.approx(1.0)
    # A3 becomes available at 20 and leads the first window after it
    assert row["shift_latency_20"] == 0 and math.isnan(row["shift_latency_40"])  # nothing new at 40
    assert row["focus_change_latency_40"] == 0
    # configuration 0 comes back at 40: level = 0.5 (last window of 0..20), first visit reached it at 10;
    # the revisit starts at 0.4 <= 0.5 -> 0. Configuration 1 comes back at 60: level 0.3, learn 10, relearn 0.
    assert (row["learn_40"], row["relearn_40"]) == (10, 0)
    assert (row["learn_60"], row["relearn_60"]) == (10, 0)
    assert row["dwell_mean"] == pytest.approx(20.0) and row["dwell_max"] == 20  # windows: A1 A1 A3 A3 ...
    assert row["focus_switches"] == 3 and row["focus_returns"] == 2


def test_new_actions_without_q_are_read_from_the_population():
    w = 10
    conf = np.array([0] * 30 + [1] * 30)[:, None].repeat(2, 1)
    a = np.zeros((60, 2), np.int64)
    a[:30] = [[0, 1]] * 30
    a[30:40, 0], a[40:, 0] = 0, 2  # robot 0: A3 (new) leads from 40
    a[30:, 1] = 2
    rows = mt.robot_metrics(a, conf, ["A1", "A2", "A3"], w)
    assert rows[0]["shift_latency_30"] == 10 and rows[1]["shift_latency_30"] == 0
    assert math.isnan(rows[0]["td_abs"]) and math.isnan(rows[0]["q_range"])


def test_metrics_for_run_and_cli(tmp_path, monkeypatch, capsys):
    """A real (tiny) run folder: the table has one row per robot; the CLI writes both CSVs."""
    from curiotorch.train import main as train

    monkeypatch.chdir(tmp_path)
    assert train(["steps=400", "batch_size=2", "logging=minimal", "name=r", "runs_dir=runs"]) == 0
    df = mt.metrics_for_run(tmp_path / "runs" / "r")
    assert len(df) == 2 and df["robot"].tolist() == [0, 1] and (df["steps"] == 400).all()
    assert "fig6_phase1_shared" in df.columns and df["lz"].between(0, 2).all()
    capsys.readouterr()
    assert mt.main([str(tmp_path / "runs" / "r")]) == 0
    out = capsys.readouterr().out
    assert "entropy" in out and "robot_metrics.csv" in out
    assert (tmp_path / "runs" / "r" / "window_shares.csv").is_file()
    assert mt.main([str(tmp_path / "nope")]) == 2


def test_availability_from_reconfiguration_records():
    meta = {"actions": ["A1", "A2", "A3"],
            "reconfigurations": [{"step": 0, "actions": ["A1"]}, {"step": 3, "actions": ["A1", "A3"]}]}
    av = mt.available_from_records(meta, 5, 2)
    assert av.shape == (5, 2, 3)
    assert av[:3, :, 0].all() and not av[:3, :, 2].any() and av[3:, :, 2].all() and not av[..., 1].any()
    assert mt.available_from_records({"actions": ["A1"], "reconfigurations": []}, 5, 1) is None
    # with availability: a reconfiguration that adds no action has no shift latency
    conf = np.array([0] * 30 + [1] * 30)[:, None]
    a = np.array([0] * 30 + [2] * 30)[:, None]
    same = np.ones((60, 1, 3), bool)
    row = mt.robot_metrics(a, conf, ["A1", "A2", "A3"], 10, available=same)[0]
    assert math.isnan(row["shift_latency_30"])


# ---------------------------------------------------------------------------------------------- control
def _control_trace(t: int = 2000, seed: int = 0):
    """Two robots, labels x, y, z: x goes up after A1 and down after A2 (robot 0 picks A1/A2 at random, robot
    1 always A1); y moves at random whatever the action; z is absent on the first half."""
    rng = np.random.default_rng(seed)
    actions = np.stack([rng.integers(0, 2, t), np.zeros(t, np.int64)], 1)
    sens = np.zeros((t, 2, 3))
    for k in range(1, t):
        step = np.where(actions[k - 1] == 0, 0.01, -0.01)
        sens[k, :, 0] = sens[k - 1, :, 0] + step
        sens[k, :, 1] = rng.random(2)
        sens[k, :, 2] = sens[k - 1, :, 2] + step
    present = np.ones((t, 2, 3), bool)
    present[: t // 2, :, 2] = False
    return actions, sens, present


def test_control_information_by_hand():
    from curiotorch.analysis.metrics import change_signs, control_by_action, control_windows

    actions, sens, present = _control_trace()
    signs = change_signs(sens, present)
    assert (signs[-1] == -1).all() and (signs[: 999, :, 2] == -1).all()  # no next step; z absent
    assert (signs[1000:-1, :, 2] >= 0).all()
    bits, n = control_windows(actions, signs, 200)
    assert bits.shape == (2, 10, 3) and int(n[0, 0, 0]) == 200
    assert np.allclose(bits[0, :, 0], 1.0, atol=0.03)  # the sign of x is the action: 1 bit
    assert (bits[0, :, 1] < 0.03).all()  # y: independent of the action, ~0 after the bias correction
    assert (np.nan_to_num(bits[1]) == 0).all()  # one action only: nothing to predict from it
    assert np.isnan(bits[0, :5, 2]).all() and np.allclose(bits[0, 5:, 2], 1.0, atol=0.03)
    share = control_by_action(actions, signs)  # P(a)·KL(P(σ|a) ‖ P(σ)): half a bit from each action
    assert np.allclose(share[0, 0], [0.5, 0.5], atol=0.02)


def test_control_table_names_the_controlled_labels():
    from curiotorch.analysis.metrics import control_table, controlled_labels

    actions, sens, present = _control_trace()
    table = control_table(actions, sens, present, ["x", "y", "z"], [(0, 1000), (1000, 2000)])
    ctl = controlled_labels(table)
    assert ctl[(0, 0)] == ["x"] and ctl[(0, 1000)] == ["x", "z"] and ctl[(1, 0)] == [] == ctl[(1, 1000)]
    row = table[(table.robot == 0) & (table.start == 0) & (table.label == "x")].iloc[0]
    assert row.top_action in (0, 1) and row.bits == pytest.approx(1.0, abs=0.03)
