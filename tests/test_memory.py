"""What differs when a robot returns to a structure (curiotorch/analysis/memory.py), and the control
measure (curiotorch/analysis/metrics.py) on a real run folder."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from curiotorch.analysis import memory


def test_returns_by_hand():
    conf = np.array([0] * 10 + [1] * 5 + [0] * 5 + [1] * 5)
    got = memory.returns(conf)
    assert [(r["start"], r["end"], r["left_start"], r["left"], r["arrival"]) for r in got] == [
        (15, 20, 0, 10, 0), (20, 25, 10, 15, 10)]


def test_discounted_return_and_taken_q_by_hand():
    r = np.array([[0.0], [1.0], [2.0], [4.0], [8.0]])
    g = memory.discounted_return(r, 0.5, horizon=2)  # G(t) = R(t+1) + 0.5 R(t+2)
    assert g[:3, 0].tolist() == [2.0, 4.0, 8.0] and np.isnan(g[3:]).all()
    q = np.array([[[1.0, 2.0]], [[3.0, np.nan]]])
    assert memory.taken_q(q, np.array([[1], [0]]))[:, 0].tolist() == [2.0, 3.0]
    assert np.isnan(memory.taken_q(q, np.array([[-1], [0]]))[0, 0])


def test_return_table_and_control_of_a_run_folder(tmp_path: Path, capsys):
    from curiotorch.analysis.metrics import control_for_run
    from curiotorch.config import compose
    from curiotorch.train import run

    sched = tmp_path / "back.yaml"
    sched.write_text("name: back\nsteps: 360\nschedule:\n  - {step: 0, attach: compass}\n"
                     "  - {step: 0, attach: motor1}\n  - {step: 120, attach: motor2}\n"
                     "  - {step: 240, detach: motor2}\n  - {step: 300, attach: motor2}\n")
    ov = [f"schedule.name={sched}", "batch_size=2", "agent.structure_memory=true", "logging=minimal",
          "logging.trace=true", f"runs_dir={tmp_path}", "name=back", "env.nthread=0"]
    folder = run(compose(ov), ov, out=io.StringIO())
    table = memory.return_table(folder, window=40, horizon=10)
    assert sorted(set(table["return"])) == [240, 300] and len(table) == 4
    assert table[["novelty_return", "q_gap_return", "eff_left", "eff_return"]].notna().all().all()
    assert ((table["same_winners"] >= 0) & (table["same_winners"] <= 1)).all()
    assert ((table["eff_return"] <= 1.0 + 1e-6) & (table["eff_left"] >= 1.0 - 1 / 1.05 - 1e-6)).all()
    summary = memory.variant_summary(folder)
    assert summary["returns"] == 2 and summary["robots"] == 2
    assert "| novelty, return |" in memory.markdown({"back": summary})
    control = control_for_run(folder, window=40)  # labels present over a phase: bits in [0, log2 3]
    assert set(control["start"]) == {0, 120, 240, 300}
    assert control.dropna()["bits"].between(0, np.log2(3)).all() and control["bits"].notna().sum() >= 16
    from curiotorch.analysis import control

    assert control.main([str(folder)]) == 0 and memory.main([str(tmp_path)]) == 0  # the two CLIs
    printed = capsys.readouterr().out
    assert "| back | 2 |" in printed and "| relearning (steps) |" in printed
    ov = [f"schedule.name={sched}", "logging=minimal", f"runs_dir={tmp_path}", "name=light", "steps=20"]
    light = run(compose(ov), ov, out=io.StringIO())
    with pytest.raises(ValueError, match=r"logging\.trace=true"):
        memory.return_table(light)
