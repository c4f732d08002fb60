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


def test_a_novelty_memory_gives_the_som_back_as_it_was_left(tmp_path: Path):
    """With agent.structure_memory=novelty the return's first event meets the SOM as the robot left it: the
    measure reads the same efficacies and no movement (the replay sees the memory's writes)."""
    from curiotorch.config import compose
    from curiotorch.train import run

    sched = tmp_path / "back.yaml"
    sched.write_text("name: back\nsteps: 300\nschedule:\n  - {step: 0, attach: compass}\n"
                     "  - {step: 0, attach: motor1}\n  - {step: 100, attach: motor2}\n"
                     "  - {step: 200, detach: motor2}\n")
    ov = [f"schedule.name={sched}", "batch_size=2", "agent.structure_memory=novelty", "logging=minimal",
          "logging.trace=true", f"runs_dir={tmp_path}", "name=novelty", "env.nthread=0"]
    table = memory.return_table(run(compose(ov), ov, out=io.StringIO()), window=40, horizon=10)
    assert sorted(set(table["return"])) == [200] and len(table) == 2
    assert np.allclose(table["eff_return"], table["eff_left"], rtol=0, atol=1e-7)
    assert (table["moved"] == 0).all() and (table["same_winners"] > 0).all()


# ------------------------------------------------------------------ the structure memory itself
LABELS, ACTIONS = ["x", "y", "z"], ["A1", "A2", "A3"]
STRUCTURES = {  # labels present, actions available
    "X": ({"x"}, {"A1", "A2"}),
    "Y": ({"x", "y"}, {"A1", "A2", "A3"}),
    "Z": ({"x", "z"}, {"A1", "A2"}),
}


def memory_agent(b: int = 1, backend: str = "torch", **kw):
    from curiotorch.agent import CuriousAgent

    if backend == "native":
        from curiotorch import native

        if native.library() is None:
            pytest.skip("native kernels unavailable")
    return CuriousAgent(b, seed=3, backend=backend, **kw)


def drive(agent, plans: list[str], start: int = 0, stop: int | None = None):
    """Step ``agent`` through steps ``start:stop`` of ``plans`` (one string per robot, a letter of
    STRUCTURES per step; values from generators seeded anew each call); returns each
    step's (novelty, reward, td_error, action) ``[T, 4, B]`` and the parts' state when each step's SOM was
    presented its event (after the structure memory's writes; torch backend only)."""
    import torch

    entries: list[dict] = []
    if agent.backend == "torch":
        forward = agent.som.forward

        def recorded(event):
            som = agent.som
            entries.append({"som.weights": som.weights.clone(), "som.efficacy": som.efficacy.clone(),
                            "net.weight": agent.network.weight.clone()})
            return forward(event)

        agent.som.forward = recorded
    gens = [torch.Generator().manual_seed(10 + r) for r in range(len(plans))]
    outs = []
    for t in range(start, len(plans[0]) if stop is None else stop):
        shape = [STRUCTURES[p[t]] for p in plans]
        present = torch.tensor([[n in labs for n in LABELS] for labs, _ in shape])
        avail = torch.tensor([[n in acts for n in ACTIONS] for _, acts in shape])
        values = torch.stack([torch.rand(3, generator=g) for g in gens]) * present
        o = agent.step(values, present, LABELS, avail, ACTIONS)
        outs.append(torch.stack([o.novelty, o.reward, o.td_error, o.action.to(o.novelty.dtype)]))
    if agent.backend == "torch":
        del agent.som.forward
    return torch.stack(outs).nan_to_num(-9.0), entries


@pytest.mark.parametrize("mode", ["network", "novelty", "both"])
def test_a_returning_structure_gets_its_kept_tensors_back_and_other_robots_are_untouched(mode):
    import torch

    keeps = {"network": ["net.weight"], "novelty": ["som.weights", "som.efficacy"]}
    kept = keeps["network"] + keeps["novelty"] if mode == "both" else keeps[mode]
    plans = ["X" * 20 + "Y" * 20 + "X" * 5, "X" * 45]  # robot 0 leaves X at 20 and is back at 40
    agent = memory_agent(2, structure_memory=mode)
    outs, at = drive(agent, plans)
    assert agent._structures.restored == 1
    for name in ("net.weight", "som.weights", "som.efficacy"):
        left, back = at[20][name][0], at[40][name][0]  # robot 0 as it left X, and as it came back
        assert torch.equal(back, left) == (name in kept), name
    off_outs, off = drive(memory_agent(2), plans)  # without the memory: nothing comes back
    assert not torch.equal(off[40]["net.weight"][0], off[20]["net.weight"][0])
    assert not torch.equal(off[40]["som.efficacy"][0], off[20]["som.efficacy"][0])
    assert torch.equal(outs[:40], off_outs[:40])  # the same robots until the first return
    assert torch.equal(outs[:, :, 1], off_outs[:, :, 1])  # robot 1 never changed: the memory left it alone
    assert not torch.equal(outs[40:, :, 0], off_outs[40:, :, 0])


def test_true_is_network():
    import torch

    plans = ["X" * 15 + "Y" * 15 + "X" * 15 + "Y" * 10, "Y" * 10 + "X" * 30 + "Y" * 15]
    a, b = memory_agent(2, structure_memory=True), memory_agent(2, structure_memory="network")
    assert torch.equal(drive(a, plans)[0], drive(b, plans)[0]) and a._structures.restored == 3


def test_a_new_structure_starts_from_the_nearest_known_one():
    import torch

    # Z = {x, z | A1, A2} shares 3 with X = {x | A1, A2} and with Y = {x, y | A1, A2, A3}, but differs from X
    # in 1 (z) and from Y in 3 (y, z, A3): X is the nearest, though Y is the structure just left.
    plans = ["X" * 15 + "Y" * 15 + "Z" * 10]
    near = memory_agent(1, structure_memory="both", structure_memory_init="nearest")
    current = memory_agent(1, structure_memory="both")  # structure_memory_init=current
    _, at = drive(near, plans)
    _, cur = drive(current, plans)
    assert (near._structures.initialised, current._structures.initialised) == (1, 0)
    x_left, y_left = at[15], cur[30]  # X's state when it left at 15; Y's at 30 (Z starts from it: current)
    for name in ("net.weight", "som.weights", "som.efficacy"):
        assert torch.equal(at[15][name], cur[15][name])  # the same robot until Z
        block = (slice(None), slice(0, 2)) if name == "net.weight" else (Ellipsis, slice(0, 2))
        block = block if name != "som.efficacy" else (Ellipsis,)  # labels x, y, as X kept them
        assert torch.equal(at[30][name][block], x_left[name]), name
        assert not torch.equal(y_left[name][block], x_left[name]), name  # Y's differ: the test can fail
    assert (at[30]["net.weight"][:, 2] == 0).all() and (at[30]["som.weights"][..., 2] == 0).all()  # z: new


def test_nearest_by_hand():
    import torch

    from curiotorch.structure_memory import StructureMemory

    mem = StructureMemory(1, ("network",), "nearest")
    mem.labels = torch.tensor([[1, 0, 0], [1, 1, 0], [0, 1, 1]], dtype=torch.bool)  # x; x y; y z
    mem.actions = torch.ones(3, 1, dtype=torch.bool)
    mem.left = torch.tensor([[5, 9, 7]])
    a = torch.ones(1, 1, dtype=torch.bool)
    every = torch.ones(1, 3, dtype=torch.bool)
    q = torch.tensor([[1, 1, 1]], dtype=torch.bool)  # x y z: shares 2 (+A1) with s1 and s2, 1 with s0
    assert mem.nearest(q, a, every).tolist() == [1]  # s1, s2 differ in one label each: s1 was left last
    mem.left = torch.tensor([[5, 3, 7]])
    assert mem.nearest(q, a, every).tolist() == [2]
    q = torch.tensor([[1, 0, 1]], dtype=torch.bool)  # x z: shares 1 with each; differs 1 from s0, 2 else
    assert mem.nearest(q, a, every).tolist() == [0]
    assert mem.nearest(q, a, torch.tensor([[False, True, True]])).tolist() == [2]  # tie in both: left last
    assert mem.nearest(q, a, torch.zeros(1, 3, dtype=torch.bool)).tolist() == [-1]


@pytest.mark.parametrize("backend", ["torch", "native"])
def test_structure_memory_resumes_exactly(backend):
    import torch

    plans = ["X" * 12 + "Y" * 12 + "Z" * 12 + "X" * 12 + "Z" * 12, "Y" * 20 + "Z" * 20 + "X" * 20]
    kw = {"structure_memory": "both", "structure_memory_init": "nearest"}
    whole = memory_agent(2, backend, **kw)
    first = drive(whole, plans, stop=30)[0]
    buf = io.BytesIO()
    torch.save(whole.state_dict(), buf)
    rest = drive(whole, plans, start=30)[0]
    resumed = memory_agent(2, backend, **kw)
    resumed.load_state_dict(torch.load(io.BytesIO(buf.getvalue()), weights_only=True))
    again = drive(resumed, plans, start=30)[0]
    assert torch.equal(rest, again) and whole._structures.restored == resumed._structures.restored > 0
    if backend == "native":  # the kernel sees the memory's writes: the torch modules' numbers
        torch_agent = memory_agent(2, "torch", **kw)
        assert torch.equal(first, drive(torch_agent, plans, stop=30)[0])
        assert torch.equal(rest, drive(torch_agent, plans, start=30)[0])


def test_a_state_of_the_first_version_loads():
    import torch

    from curiotorch.structure_memory import StructureMemory

    w = torch.tensor([[1.0, 2.0]])  # robot 0's weight [L=1, M=2] when it left "x|A1,A2"
    old = {"current": ["x,y|A1,A2", None], "kept": [{"x|A1,A2": {"weight": w}}, {}], "restored": 3}
    mem = StructureMemory(2, ("network",), vocabularies=(["x", "y"], ["A1", "A2"]))
    mem.load_state_dict(old)
    assert mem.labels.tolist() == [[True, True], [True, False]] and mem.actions.all()  # keys' sorted order
    assert mem.current.tolist() == [0, -1] and mem.saved.tolist() == [[False, True], [False, False]]
    assert torch.equal(mem.kept["network"]["weight"][0, 1], w)
    assert mem.sizes["network"]["weight"][0, 1].tolist() == [1, 2]
    assert mem.restored == 3
    with pytest.raises(ValueError, match="networks only"):
        StructureMemory(2, ("novelty",), vocabularies=(["x"], ["A1"])).load_state_dict(old)


@pytest.mark.parametrize(("kw", "match"), [
    ({"structure_memory": "yes"}, "expected false, true"),
    ({"structure_memory": 1}, "expected false, true"),
    ({"structure_memory_init": "nearest"}, "needs agent.structure_memory"),
    ({"structure_memory": "both", "structure_memory_init": "far"}, "expected one of"),
])
def test_bad_structure_memory_settings(kw, match):
    with pytest.raises(ValueError, match=match):
        memory_agent(1, **kw)


@pytest.mark.slow
def test_structure_memory_true_keeps_the_numbers_of_before(tmp_path: Path):
    """The trace of a 700-step, 3-robot run with ``agent.structure_memory=true`` and five structure changes
    (two returns) is the one the first version of the memory (in agent.py) gave."""
    import csv
    import gzip
    import hashlib

    from curiotorch.config import compose
    from curiotorch.train import run

    sched = tmp_path / "back.yaml"
    sched.write_text("name: back\nsteps: 700\nschedule:\n  - {step: 0, attach: compass}\n"
                     "  - {step: 0, attach: motor1}\n  - {step: 100, attach: motor2}\n"
                     "  - {step: 200, detach: motor2}\n  - {step: 300, attach: motor2}\n"
                     "  - {step: 400, attach: accelerometer}\n  - {step: 500, detach: motor2}\n"
                     "  - {step: 600, detach: accelerometer}\n")
    ov = [f"schedule.name={sched}", "batch_size=3", "agent.structure_memory=true", "logging=minimal",
          "logging.trace=true", f"runs_dir={tmp_path}", "name=back", "env.nthread=0"]
    folder = run(compose(ov), ov, out=io.StringIO())
    rows = list(csv.reader(io.StringIO(gzip.decompress((folder / "trace.csv.gz").read_bytes()).decode())))
    cols = ["step", "robot", "configuration", "action", "reward", "novelty", "td_error"]
    idx = [rows[0].index(c) for c in cols] + [i for i, c in enumerate(rows[0]) if c.startswith("q/")]
    text = "".join(",".join(r[i] for i in idx) + "\n" for r in rows[1:])  # as test_native's trace_md5
    assert hashlib.md5(text.encode()).hexdigest() == "ca6a2353b489c060615c713f098babfb"


@pytest.mark.slow
def test_rotate_has_three_first_arrivals_whose_nearest_is_not_the_structure_just_left(tmp_path: Path):
    """schedule=rotate (docs/agent.md "Structure memory"): C, D and E start from A's, B's and B's state."""
    from curiotorch.config import compose
    from curiotorch.train import make_agent, run

    ov = ["schedule=rotate", "steps=5200", "batch_size=1", "agent.structure_memory=both",
          "agent.structure_memory_init=nearest", "logging=minimal", f"runs_dir={tmp_path}", "name=rotate",
          "env.nthread=0"]
    cfg = compose(ov)
    agent = make_agent(cfg)
    run(cfg, ov, agent=agent, out=io.StringIO())
    mem = agent._structures
    assert (mem.n_structures, mem.initialised, mem.restored) == (5, 3, 1)  # A back at 5000
    assert mem.left.tolist() == [[1000, 2000, 3000, 4000, 5000]]
    import torch

    for s, nearest in ((2, 0), (3, 1), (4, 1)):  # C from A, D from B, E from B (not the one just left)
        known = (torch.arange(5) < s).unsqueeze(0)  # the structures had before s arrived (in that order)
        assert mem.nearest(mem.labels[s : s + 1], mem.actions[s : s + 1], known).tolist() == [nearest]


def test_welch_difference_by_hand():
    from curiotorch.analysis.stats import welch_diff

    # a = 1..4, b = 2·a: means 2.5 and 5, variances 5/3 and 20/3, se² = 5/12 + 20/12 = 25/12;
    # Welch–Satterthwaite df = (25/12)² / ((5/12)²/3 + (20/12)²/3) = 4.41 -> t(4) = 2.776
    d, half, df = welch_diff([1, 2, 3, 4, float("nan")], [2, 4, 6, 8])
    assert d == -2.5 and abs(df - 75 / 17) < 1e-12
    assert abs(half - 2.776 * (25 / 12) ** 0.5) < 1e-12
    assert np.isnan(welch_diff([1.0], [2.0, 3.0])[1]) and np.isnan(welch_diff([], [1.0])[0])


def test_the_table_gives_each_variants_relearning_against_the_baseline():
    base = {"returns": 1, "robots": 4, "relearn": (2.5, 1.0, 4), "relearn_values": np.array([1, 2, 3, 4.0])}
    other = {"returns": 1, "robots": 4, "relearn": (5.0, 1.0, 4), "relearn_values": np.array([2, 4, 6, 8.0])}
    text = memory.markdown({"revisit": base, "revisit-memory": other}, "revisit")
    assert "| relearning − revisit (Welch) | – | +2 ± 4 |" in text
    assert "Welch" not in memory.markdown({"revisit": base, "revisit-memory": other})
