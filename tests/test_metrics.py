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


def _win(*counts: int) -> np.ndarray:
    """One 200-step window with ``counts[j]`` choices of action j (in blocks)."""
    out = np.repeat(np.arange(len(counts)), counts)
    assert out.size == 200
    return out


A1, A2, A3, A4, A5, A6 = range(6)


def _paper_robot() -> np.ndarray:
    """10 000 steps that read as every sentence of §4.2 (200-step windows; reconfigured at 2000/4000/6000)."""
    w = []
    w += [_win(50, 50, 100)] * 5 + [_win(85, 70, 45)] * 5  # 0-2000: A1 .34 A2 .30 A3 .36; A3 leads 5 of 10
    w += [_win(120, 40, 40)] * 10  # 2000-4000: A1 the focus of every window, share .60 (up .26)
    w += [_win(30, 140, 30)] * 3  # 4000-4600: A2 ("a preference for A2 at t=4000-4500")
    # 4600-6000: A5, A2, A4, A1, A5, A6, A1 ("shifts from A5 and A4 back to A2, then back to A4, then again
    # to A1 ..."): with 4400-4600 (A2) the motor changes 6 times
    for f in (A5, A2, A4, A1, A5, A6, A1):
        c = [20] * 6
        c[f] = 100
        w.append(_win(*c))
    w += [_win(20, 20, 20, 20, 20, 100)] * 20  # 6000-10000: A6
    return np.concatenate(w)


def _paper_like() -> np.ndarray:
    """A [10000, 2] trace: robot 0 reads as §4.2, robot 1 (A1 throughout) as none of it."""
    return np.stack([_paper_robot(), np.zeros(10000, np.int64)], 1)


def _statements(a: np.ndarray, recon=(2000, 4000, 6000), names=NAMES) -> dict:
    a = a if a.ndim == 2 else a[:, None]
    return {k: v.tolist() for k, v in mt.figure6_statements(a, names, list(recon)).items()}


def test_figure6_statements_on_a_hand_made_trace():
    out = _statements(_paper_like())
    assert list(out) == list(mt.PAPER_STATEMENTS) == [
        "phase1_shared", "phase1_prefers_A3", "phase2_prefers_A1", "shift_to_A2_at_4000",
        "new_motor_around_4500", "motor_shifts_after_4500"]
    for v in mt.figure6_statements(_paper_like(), NAMES, [2000, 4000, 6000]).values():
        assert v.dtype == float and v.shape == (2,)
    assert all(v == [1.0, 0.0] for v in out.values()), out
    loose = {k: v.tolist() for k, v in mt.looser_readings(_paper_like(), NAMES, [2000, 4000, 6000]).items()}
    assert loose == {"phase1_no_majority": [1.0, 0.0], "phase2_A1_plurality": [1.0, 1.0],
                     "focus_change_at_2000": [1.0, 0.0], "focus_change_at_4000": [1.0, 0.0],
                     "focus_change_at_6000": [1.0, 0.0], "new_motor_focus_after_4500": [1.0, 0.0]}


def test_phase1_shared_needs_each_of_a1_a2_a3():
    a = _paper_robot()
    a[:2000] = np.tile(_win(12, 94, 94), 10)  # A1 at 6 %: no action above 50 %, but not shared
    assert _statements(a)["phase1_shared"] == [0.0]
    assert mt.looser_readings(a[:, None], NAMES, [2000])["phase1_no_majority"].tolist() == [1.0]
    a[:2000] = np.tile(_win(40, 80, 80), 10)  # A1 at 20 %: shared (the threshold is inclusive)
    assert _statements(a)["phase1_shared"] == [1.0]
    th = mt.Figure6Thresholds(shared_min=0.25)
    assert mt.figure6_statements(a[:, None], NAMES, [2000, 4000, 6000], thresholds=th)["phase1_shared"] == 0


def test_phase1_prefers_a3_only_slightly():
    a = _paper_robot()
    a[:2000] = np.tile(_win(50, 50, 100), 10)  # A3 the focus of every window: shared, but a clear preference
    out = _statements(a)
    assert out["phase1_shared"] == [1.0] and out["phase1_prefers_A3"] == [0.0]
    a[:2000] = np.tile(_win(70, 70, 60), 10)  # shared, A3 behind
    assert _statements(a)["phase1_prefers_A3"] == [0.0]


def test_phase2_prefers_a1_clearly_and_in_response():
    a = _paper_robot()
    # A1 the largest count of phase 2 (by a few choices) but the focus of only 3 of 10 windows: not clear
    a[2000:4000] = np.concatenate([_win(200, 0, 0)] * 3 + [_win(60, 70, 70)] * 3 + [_win(60, 75, 65)] * 4)
    out = _statements(a)
    assert out["phase2_prefers_A1"] == [0.0]
    assert mt.looser_readings(a[:, None], NAMES, [2000, 4000])["phase2_A1_plurality"].tolist() == [1.0]
    # A1 the focus of 7 of 10 windows without the largest count: a clear preference on the diagram
    a[2000:4000] = np.concatenate([_win(115, 85, 0)] * 7 + [_win(0, 200, 0)] * 3)  # A1 .40, A2 .60
    assert _statements(a)["phase2_prefers_A1"] == [1.0]
    assert mt.looser_readings(a[:, None], NAMES, [2000, 4000])["phase2_A1_plurality"].tolist() == [0.0]
    # the same phase 2 after a phase 1 with as much A1 (.38 → .40): no change at 2000, so not "in response"
    a[:2000] = np.tile(_win(76, 62, 62), 10)
    assert _statements(a)["phase2_prefers_A1"] == [0.0]


def test_shift_to_a2_reads_4000_to_4500():
    a = _paper_robot()
    a[4000:4500] = A3  # A2 the focus of phase 3 as a whole, not of 4000-4500
    a[4600:6000] = A2
    out = _statements(a)
    assert out["shift_to_A2_at_4000"] == [0.0]
    assert mt.looser_readings(a[:, None], NAMES, [2000, 4000, 6000])["focus_change_at_4000"].tolist() == [1.0]
    b = _paper_robot()
    b[2000:4000] = A2  # A2 already before: no shift
    assert _statements(b)["shift_to_A2_at_4000"] == [0.0]


def test_new_motor_around_4500():
    def first_at(start: int) -> float:
        a = _paper_robot()
        a[4000:6000] = A2
        a[start : start + 200] = A4
        a[5600:5800] = A5  # a later one changes nothing: the first one counts
        return _statements(a)["new_motor_around_4500"][0]

    assert [first_at(s) for s in (4000, 4200, 4400, 4600, 4800, 5000, 5400)] == [0, 1, 1, 1, 1, 0, 0]
    a = _paper_robot()
    a[4000:6000] = A2
    a[6200:6400] = A4  # after the phase: no
    assert _statements(a)["new_motor_around_4500"] == [0.0]
    assert mt.looser_readings(a[:, None], NAMES, [2000, 4000, 6000])["new_motor_focus_after_4500"] == 1
    # off the diagram's grid: A4 leads 4500-4700 but no window [k·200, (k+1)·200)
    a[6200:6400] = A6
    a[4500:4700] = A4
    assert _statements(a)["new_motor_around_4500"] == [0.0]
    # without A4/A5 among the actions the statement is False
    other = mt.figure6_statements(_paper_like(), ["A1", "A2", "A3", "B4", "B5", "B6"], [2000, 4000, 6000])
    assert other["new_motor_around_4500"].tolist() == [0.0, 0.0]


def test_motor_shifts_after_4500():
    a = _paper_robot()
    assert _statements(a)["motor_shifts_after_4500"] == [1.0]  # 6 changes of motor
    a[5000:6000] = A2  # A2 A5 A2, then A2 only: 2 changes
    assert _statements(a)["motor_shifts_after_4500"] == [0.0]
    th = mt.Figure6Thresholds(motor_shifts_min=2)
    assert mt.figure6_statements(a[:, None], NAMES, [2000, 4000, 6000], thresholds=th)[
        "motor_shifts_after_4500"] == 1
    # A6 windows are neither motor's experiment: A5, A6, A5 is no change
    f = np.array([[A5, A6, A5, A1, A6, A6, A4]])
    assert mt.motor_shifts(f, [A1, A2], [A4, A5]).tolist() == [2]
    assert mt.motor_shifts(np.array([[-1, A6, -1]]), [A1, A2], [A4, A5]).tolist() == [0]


def test_statements_of_spans_a_run_never_reached_are_nan():
    a = _paper_like()
    quick = _statements(a[:2000], recon=())  # preset=quick: 2000 steps, no reconfiguration reached
    assert quick["phase1_shared"] == [1.0, 0.0]
    for k in mt.PAPER_STATEMENTS[2:]:
        assert all(math.isnan(x) for x in quick[k]), k
    loose = mt.looser_readings(a[:2000], NAMES, [])
    assert math.isnan(loose["phase2_A1_plurality"][0]) and "focus_change_at_2000" not in loose
    short = _statements(a[:4300], recon=(2000, 4000))  # ends before 4500
    assert short["phase2_prefers_A1"] == [1.0, 0.0]
    for k in ("shift_to_A2_at_4000", "new_motor_around_4500", "motor_shifts_after_4500"):
        assert all(math.isnan(x) for x in short[k]), k
    # ends at 4900: the first A4/A5 window (4600) is in the run; robot 1 could still have one at 4800
    mid = _statements(a[:4900], recon=(2000, 4000))
    assert mid["shift_to_A2_at_4000"] == [1.0, 0.0] and mid["new_motor_around_4500"][0] == 1.0
    assert math.isnan(mid["new_motor_around_4500"][1])
    assert _statements(a[:5000], recon=(2000, 4000))["new_motor_around_4500"] == [1.0, 0.0]  # 4800-5000 in
    # a robot that chose no action in a phase has nothing to judge
    none = a.copy()
    none[:2000, 1] = -1
    assert math.isnan(_statements(none)["phase1_shared"][1])
    # robot_metrics writes NaN (an empty cell of the CSV) for them
    rows = mt.robot_metrics(a[:2000], np.zeros((2000, 2), np.int64), NAMES)
    assert rows[0]["fig6_phase1_shared"] is True and math.isnan(rows[0]["fig6_phase2_prefers_A1"])
    assert rows[1]["loose_phase1_no_majority"] is False


def test_empty_windows_are_no_focus_change_and_no_zero_entropy():
    assert mt.focus_switches(np.array([0, -1, 0])) == (0, 0)  # A1, empty, A1: no switch, no return
    assert mt.focus_switches(np.array([0, -1, 1, -1, 0])) == (2, 1)
    assert mt.dwell_steps(np.array([0, -1, 0, 1]), 200).tolist() == [400, 200]
    w = 10
    a = np.array([0] * 10 + [-1] * 10 + [0, 1] * 5)[:, None]  # windows: A1 (0 bits), empty, A1/A2 (1 bit)
    row = mt.robot_metrics(a, np.zeros((30, 1), np.int64), ["A1", "A2"], w)[0]
    assert row["window_entropy"] == pytest.approx(0.5)  # the empty window is left out, not counted as 0
    assert row["focus_switches"] == 0 and row["dwell_max"] == 30 - 10  # A1, (empty), A1
    assert math.isnan(mt.robot_metrics(np.full((20, 1), -1), np.zeros((20, 1), np.int64), ["A1"], w)[0][
        "window_entropy"])
    # focus-change latency: an empty window after the change is no change; an empty one before: NaN
    b = np.array([0] * 10 + [-1] * 10 + [0] * 10 + [1] * 10)
    assert mt.focus_change_latency(b, 10, w) == 20
    assert math.isnan(mt.focus_change_latency(np.array([-1] * 10 + [1] * 10), 10, w))


def test_boundary_windows_are_clamped_to_their_phases():
    w = 10
    conf = np.array([0] * 20 + [1] * 5 + [2] * 15)[:, None]  # phase 2 is shorter than a window
    a = np.array([0] * 20 + [1] * 5 + [2] * 15)[:, None]
    row = mt.robot_metrics(a, conf, ["A1", "A2", "A3"], w)[0]
    # at 20: [10, 20) (A1) against [20, 25) (A2, clamped at 25); at 25: [20, 25) against [25, 35)
    assert row["jsd_20"] == pytest.approx(1.0) and row["jsd_25"] == pytest.approx(1.0)
    assert row["jsd_within"] == 0.0 and math.isnan(row["jsd_ratio_20"])  # a zero baseline: no ratio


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
    assert df["fig6_phase2_prefers_A1"].isna().all()  # 400 steps: phase 2 never reached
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
