"""The arm's fused B = 1 loop (curiotorch/envs/arm/fused.py, csrc/arm_loop.c) against the Python loop.

The collector with ``fused=True`` (its default) must give the Python path's numbers bit for bit: every
entry of every batch, and the agent's, env's and collector's state dicts; through reconfigurations, motor
and sensor faults, sensations the guard repairs and a non-finite read-out.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from curiotorch.agent import CuriousAgent
from curiotorch.collector import CuriousCollector
from curiotorch.envs.arm import ArmEnv
from curiotorch.envs.arm import fused as fused_mod

torch.set_num_threads(1)

pytestmark = pytest.mark.skipif(fused_mod.library() is None, reason=f"{fused_mod.unavailable_reason()}")


def schedule(tmp_path: Path, entries: list[str], steps: int) -> Path:
    p = tmp_path / "fused.yaml"
    p.write_text("\n".join(["name: fused", f"steps: {steps}", "schedule:", *[f"  - {e}" for e in entries]]))
    return p


def same(x, y) -> bool:
    """Equal values and types, NaN equal to NaN (unavailable actions' Q)."""
    if isinstance(x, torch.Tensor):
        return x.dtype == y.dtype and x.shape == y.shape and bool(
            torch.equal(x, y) or (x.is_floating_point() and torch.equal(x.isnan(), y.isnan())
                                  and torch.equal(x.nan_to_num(0.0), y.nan_to_num(0.0)))
        )
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)):
        return len(x) == len(y) and all(same(a, b) for a, b in zip(x, y, strict=True))
    return x == y


def collect(sched: Path | str, fused: bool, steps: int, frames: int = 50, prepare=None, **agent_kw):
    env = ArmEnv(schedule=sched, seed=3)
    agent = CuriousAgent(batch_size=1, seed=5, backend="native", **agent_kw)
    if prepare is not None:
        prepare(env)
    col = CuriousCollector(env, agent, frames_per_batch=frames, total_frames=steps, fused=fused)
    batches = [b.clone() for b in col]
    return batches, agent, env, col


def assert_same_runs(a, b) -> None:
    (ba, agent_a, env_a, col_a), (bb, agent_b, env_b, col_b) = a, b
    assert len(ba) == len(bb)
    for x, y in zip(ba, bb, strict=True):
        bad = [k for k in x.keys(True, True) if not same(x.get(k), y.get(k))]
        assert not bad, f"entries differ: {bad}"
    assert same(agent_a.state_dict(), agent_b.state_dict())
    assert same(env_a.state_dict(), env_b.state_dict())
    assert same(col_a.state_dict(), col_b.state_dict())


def test_the_loop_is_used_and_gives_the_python_loops_bits(tmp_path, monkeypatch):
    sched = schedule(tmp_path, ["{step: 0, attach: compass}", "{step: 0, attach: motor1}",
                                "{step: 70, attach: accelerometer}", "{step: 140, attach: motor2}",
                                "{step: 141, attach: touch}", "{step: 230, detach: compass}"], 300)
    calls = []
    run = fused_mod.FusedLoop.run

    def counted(self, *args):
        out = run(self, *args)
        calls.append(out[0])
        return out

    monkeypatch.setattr(fused_mod.FusedLoop, "run", counted)
    ref = collect(sched, fused=False, steps=300)
    assert not calls
    got = collect(sched, fused=True, steps=300)
    assert sum(calls) > 250  # all but the change steps, and the steps after them (a chunk's first is Python)
    assert_same_runs(ref, got)
    # the changes were noted at the same steps
    assert [r["step"] for r in got[3].reconfigurations] == [0, 70, 140, 141, 230]


@pytest.mark.parametrize("fault", ["motor1-weakened", "compass-noisy"])
def test_faults_go_through_python_with_the_same_numbers(tmp_path, fault):
    text = (Path(__file__).parents[1] / "envs/arm/schedules/faults" / f"{fault}.yaml").read_text()
    text = text.replace("steps: 10000", "steps: 400").replace("2000", "50").replace("4000", "100")
    text = text.replace("6000", "200")
    p = tmp_path / "fault.yaml"
    p.write_text(text)
    assert_same_runs(collect(p, False, 400), collect(p, True, 400))


def test_a_sensation_the_guard_repairs_stops_the_loop(tmp_path):
    """Readings pushed past [0, 1] (the read-out's clip off, the heading's scale x 1.7): the guard clamps
    them on the Python path, the loop stops before each such step and hands it over."""

    def unclipped(env: ArmEnv) -> None:
        r = env._readout
        r.plan.norm_scale[env.slot_labels.index("degs")] *= 1.7
        r.native.norm_clip = 0
        object.__setattr__(r.plan, "norm_clip", False)

    sched = schedule(tmp_path, ["{step: 0, attach: compass}", "{step: 0, attach: motor1}"], 200)
    with pytest.warns(RuntimeWarning, match="outside"):
        ref = collect(sched, False, 200, prepare=unclipped)
    with pytest.warns(RuntimeWarning, match="outside"):
        got = collect(sched, True, 200, prepare=unclipped)
    assert got[1].core.guard.counts["clamped"]
    assert_same_runs(ref, got)
    assert got[1].core.guard.counts == ref[1].core.guard.counts


def test_a_non_finite_reading_raises_as_on_the_python_path(tmp_path):
    sched = schedule(tmp_path, ["{step: 0, attach: compass}", "{step: 0, attach: motor1}"], 100)

    def poisoned(env: ArmEnv) -> None:
        env._readout.plan.lh_scale[0] = float("nan")  # the compass's heading: NaN from the first reading

    outcomes = []
    for fused in (False, True):
        env = ArmEnv(schedule=sched, seed=3)
        agent = CuriousAgent(batch_size=1, seed=5, backend="native")
        col = CuriousCollector(env, agent, frames_per_batch=50, total_frames=100, fused=fused)
        col.start()
        poisoned(env)
        with pytest.raises(FloatingPointError, match="non-finite sensor values"):
            col.rollout(50)
        outcomes.append((agent.state_dict(), env.step_count, env._noise.counter))
    assert same(outcomes[0], outcomes[1])


def test_resume_inside_a_stretch(tmp_path):
    """A collector state taken between two batches continues into the loop with the same numbers."""
    sched = schedule(tmp_path, ["{step: 0, attach: compass}", "{step: 0, attach: motor1}",
                                "{step: 90, attach: motor2}"], 200)
    ref = collect(sched, True, 200, frames=40)
    env = ArmEnv(schedule=sched, seed=3)
    agent = CuriousAgent(batch_size=1, seed=5, backend="native")
    col = CuriousCollector(env, agent, frames_per_batch=40, total_frames=200)
    it = iter(col)
    first = [next(it).clone() for _ in range(2)]
    states = (agent.state_dict(), env.state_dict(), col.state_dict())
    env2 = ArmEnv(schedule=sched, seed=3)
    agent2 = CuriousAgent(batch_size=1, seed=5, backend="native")
    col2 = CuriousCollector(env2, agent2, frames_per_batch=40, total_frames=200)
    agent2.load_state_dict(states[0])
    env2.load_state_dict(states[1])
    col2.load_state_dict(states[2])
    rest = [b.clone() for b in col2]
    assert_same_runs(ref, (first + rest, agent2, env2, col2))


def test_not_offered_where_it_does_not_apply():
    agent = CuriousAgent(batch_size=2, seed=0, backend="native")
    assert ArmEnv(batch_size=2).fused_loop(agent) is None  # two robots: the batched physics
    assert ArmEnv().fused_loop(object()) is None  # an agent without native_handle
    # a torch-path agent: the loop is offered, and hands every step to the Python path
    env, torch_agent = ArmEnv(), CuriousAgent(batch_size=1, seed=0, backend="torch")
    loop = env.fused_loop(torch_agent)
    obs = env.reset()
    rows = torch_agent.output_rows(10, obs["action_mask"].shape[1])
    c = obs["sensation"].shape[1]
    args = (obs["sensation"], obs["present"], obs["action_mask"], rows, 0, 10)
    assert loop.run(*args, torch.empty(11, 1, c), torch.empty(11, 1, c)) == (0, None)
    assert env.step_count == 0 and torch_agent.core.t == 0
