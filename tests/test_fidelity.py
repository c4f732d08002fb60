"""The fidelity study (docs/fidelity.md): event kinds, the arm's variant catalogues, the analysis module."""

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from curiotorch.agent import CuriousAgent
from curiotorch.analysis import fidelity
from curiotorch.curiosity import HabituatedSOM, habituation_step
from curiotorch.perception import AbsoluteEvent, Perception

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ROOT / "envs" / "arm" / "variants"


# ---------------------------------------------------------------------------------------------- event kind
def test_absolute_event_by_hand():
    p = AbsoluteEvent(1)
    p.grow(3)
    present = torch.tensor([[True, True, False]])
    assert p(torch.tensor([[0.2, 0.5, 0.7]]), present).tolist() == [[0.0, 0.0, 0.0]]  # nothing remembered
    e = p(torch.tensor([[0.5, 0.1, 0.9]]), torch.tensor([[True, True, True]]))
    assert e[0].tolist() == pytest.approx([0.3, 0.4, 0.0])  # |0.5 − 0.2|, |0.1 − 0.5|; label 3 just appeared
    d = Perception(1)
    d.grow(2)
    d(torch.tensor([[0.2, 0.5]]), torch.tensor([[True, True]]))
    e = d(torch.tensor([[0.5, 0.1]]), torch.tensor([[True, True]]))
    assert e[0].tolist() == pytest.approx([0.3, -0.4])


def test_event_kind_checked_and_runs_on_torch():
    with pytest.raises(ValueError, match="event='abs': valid choices"):
        CuriousAgent(event="abs")
    agent = CuriousAgent(batch_size=2, event="absolute")  # agent.event: the perception part of that name
    assert agent.backend == "torch" and type(agent.perception) is AbsoluteEvent
    with pytest.raises(ValueError, match="perception 'absolute'"):
        CuriousAgent(event="absolute", backend="native")


def test_event_kind_config_key():
    from curiotorch.config import ConfigError, compose, validate

    assert compose([]).agent.event == "difference"
    validate(compose(["agent.event=absolute"]))
    with pytest.raises(ConfigError, match=r"agent\.event='abs': valid choices"):
        validate(compose(["agent.event=abs"]))


def test_absolute_event_agent_sees_no_sign():
    """Two sensation sequences that are mirror images give the same rewards with absolute events."""
    up = [0.1, 0.3, 0.5, 0.3, 0.1, 0.3]
    down = [0.9, 0.7, 0.5, 0.7, 0.9, 0.7]
    out = {}
    for kind in ("difference", "absolute"):
        for name, seq in (("up", up), ("down", down)):
            agent = CuriousAgent(batch_size=1, event=kind, backend="torch", epsilon=0.0)
            rewards = []
            yes = torch.tensor([[True]])
            for v in seq:
                rewards.append(float(agent.step(torch.tensor([[v]]), yes, ["x"], yes, ["A1"]).reward[0]))
            out[kind, name] = rewards
    assert out["absolute", "up"] == out["absolute", "down"]


# ---------------------------------------------------------------------------------------------- habituation
def test_periodic_novelty_matches_the_recurrence():
    tau, beta = 14.3, 1.05
    assert fidelity.periodic_novelty(1, tau, beta) == pytest.approx(1 - 1 / beta)
    assert fidelity.periodic_novelty(10**4, tau, beta) == pytest.approx(1.0)
    for k in (2, 3, 5):
        n = torch.tensor(1.0, dtype=torch.float64)
        for t in range(3000):  # the neuron wins every k-th step; novelty = efficacy before the step
            if t % k == 0:
                before = float(n)
            n = habituation_step(n, 1.0 if t % k == 0 else 0.0, tau, beta, 1.0)
        assert before == pytest.approx(float(fidelity.periodic_novelty(k, tau, beta)), abs=1e-9)


def test_novelty_is_one_minus_win_share_over_beta():
    """The winner's efficacy is N0 − ρ/β exactly, ρ its discounted recent win share."""
    rng = np.random.default_rng(0)
    som = HabituatedSOM(3, (2, 2), dtype=torch.float64)
    som.grow(2)
    winners, novelties = [], []
    for _ in range(300):
        nov, win = som(torch.from_numpy(rng.random((3, 2))))
        winners.append(win.numpy())
        novelties.append(nov.numpy())
    rho = fidelity.recent_win_share(np.array(winners), som.tau, som.beta)
    assert np.allclose(np.array(novelties), 1.0 - rho / som.beta, atol=1e-12)


# ---------------------------------------------------------------------------------------------- variants
def _swing(catalogue, steps=20):
    """Shoulder angle range (degrees) and turntable degrees per step with motor 2 running forward."""
    import curiotorch

    env = curiotorch.make_env("arm", batch_size=1, schedule="full", seed=0, catalogue=catalogue)
    env.reset()
    td = env.reset()
    shoulder, turn = [], []
    for t in range(steps):
        td["action"] = torch.tensor([0 if t == 0 else 3])  # A1 once (turntable forward), then A4
        td = env.step(td)["next"]
        shoulder.append(math.degrees(float(env.joint_angle("shoulder")[0])))
        turn.append(math.degrees(float(env.joint_angle("turn")[0])))
    return max(shoulder[5:]) - min(shoulder[5:]), (turn[9] - turn[1]) / 8


@pytest.mark.parametrize("name", sorted(p.stem for p in VARIANTS.glob("*.yaml")))
def test_variant_catalogues_load(name):
    from curiotorch.envs.catalogue import load_catalogue

    cat = load_catalogue(VARIANTS / f"{name}.yaml")
    assert list(cat.modules) == ["compass", "motor1", "accelerometer", "motor2", "touch"]  # same slots


def test_crank_variants_set_the_swing():
    small, _ = _swing(VARIANTS / "crank-small.yaml")
    default, per_step = _swing(VARIANTS / "gear-3.yaml")  # the crank variants' reference
    large, _ = _swing(VARIANTS / "crank-large.yaml")
    assert small < default < large
    assert default == pytest.approx(58, abs=6)  # ±31° (sampled every 0.7 s: a little less)
    assert small == pytest.approx(29, abs=5) and large == pytest.approx(94, abs=8)
    assert per_step == pytest.approx(18, abs=0.5)  # 180 / 7 deg/s × 0.7 s


def test_motor_speed_variants():
    _, fast = _swing(VARIANTS / "motor-fast.yaml", 12)
    _, slow = _swing(VARIANTS / "motor-slow.yaml", 12)
    assert fast == pytest.approx(36, abs=1) and slow == pytest.approx(9, abs=0.5)


def test_default_arm_is_geared_5_to_1():
    from curiotorch.envs.catalogue import load_catalogue

    m = load_catalogue(ROOT / "envs/arm/catalogue.yaml").modules["motor2"].motor
    assert (m.speed, m.gear) == (180, 5)  # the paper's speed setting (speed5:180), one swing per 10 s
    m = load_catalogue(VARIANTS / "gear-3.yaml").modules["motor2"].motor
    assert (m.speed, m.gear) == (180, 3)  # the default before docs/fidelity.md


def test_ranges_variant():
    from curiotorch.envs.catalogue import load_catalogue

    def ranges(path):
        return {lab.name: lab.range for m in load_catalogue(path).modules.values() for lab in m.labels}

    r = ranges(VARIANTS / "ranges-reach.yaml")
    assert r["xa"] == (-256, 256) and r["zt"] == (-64, 64) and r["speed4"] == (0, 360)
    assert ranges(ROOT / "envs/arm/catalogue.yaml")["xa"] == (-512, 511)


# ---------------------------------------------------------------------------------------------- analysis
SCHEDULE = """\
name: short
steps: 600
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 150, attach: accelerometer}
  - {step: 300, attach: motor2}
  - {step: 450, attach: touch}
"""


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    from curiotorch.train import main

    tmp = tmp_path_factory.mktemp("fidelity")
    (tmp / "short.yaml").write_text(SCHEDULE)
    args = ["steps=600", "batch_size=3", "name=f", f"schedule.name={tmp / 'short.yaml'}", f"runs_dir={tmp}",
            "logging.tensorboard=false", "logging.progress=false", "logging.robot_images=0"]
    assert main(args) == 0
    return tmp / "f"


def test_replay_repeats_the_run(short_run):
    run = fidelity.load_run(short_run)
    rep = fidelity.replay(run, every=100)  # raises if any action differs
    assert rep.winner.shape == (600, 3) and sorted(rep.weights) == [100, 150, 200, 300, 400, 450, 500, 600]
    assert rep.weights[600].shape == (3, 12, 6) and rep.weights[200].shape[2] == 3  # grown at 300
    assert run.spans_after("motor2") == [(300, 450), (450, 600)]
    a = run.cfg.novelty
    rho = fidelity.recent_win_share(rep.winner, a.tau, a.beta)
    assert np.allclose(run.rows["novelty"], 1 - rho / a.beta, atol=2e-6)  # float32 efficacies


def test_tables_and_figures(short_run, tmp_path):
    run = fidelity.load_run(short_run)
    rep = fidelity.replay(run)
    classes = fidelity.event_classes(run, rep, 300)
    assert sum(c["share"] for c in classes) == pytest.approx(1.0)  # the kinds partition the events
    eff = fidelity.action_effects(run, 300, 450)
    for state in ("arm at rest", "arm moving"):
        assert sum(r["share"] for r in eff if r["state"] == state) == pytest.approx(1.0)
    text = fidelity.markdown(run, rep)
    assert "## Event classes, steps 300–600" in text and "## Perceptron weights at step 450" in text
    paths = fidelity.figures(run, rep, tmp_path)
    assert [p.name for p in paths] == [f"fidelity-{n}.png" for n in ("attention", "wundt", "winshare", "q")]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)


def test_statements_table(short_run):
    table = fidelity.sensitivity_markdown([("short", short_run)])
    assert table.startswith("| variant | phase1_shared | phase1_prefers_A3 | phase2_prefers_A1 |")
    assert table.splitlines()[2].startswith("| short | ") and "/3 (" in table
    # 600 steps, the second motor at 300: 4000-4500's span (500 steps) never fits in it
    assert table.splitlines()[2].split(" | ")[4] == "–" and "statements met (of 6)" in table
    loose = fidelity.sensitivity_markdown([("short", short_run)], loose=True)
    assert loose.startswith("| variant | phase1_no_majority | phase2_A1_plurality | focus_change_at_150 |")


def test_cli_errors(tmp_path, capsys):
    assert fidelity.main([str(tmp_path)]) == 2
    assert "not a finished run folder" in capsys.readouterr().err


@pytest.mark.parametrize("sweep", ["fidelity-physics", "fidelity-choices"])
def test_sweep_files_compose(sweep, tmp_path):
    from curiotorch.ablate import plan

    p = plan([f"ablate={sweep}", "seed=1", f"runs_dir={tmp_path}", "name=s"])  # composes every variant
    assert "gear-3" in p["variants"] and p["seeds"] == 32 and p["seed"] == 1
    assert not (tmp_path / "s").exists()  # planning writes nothing


# Variants that are other robots, not the paper's arm within NXT tolerances: the limitless arm (no crank,
# hard stops; docs/arm.md "The limitless arm") is swept by configs/ablate/pain.yaml instead.
OTHER_ROBOTS = ("limitless.yaml",)


def test_every_variant_catalogue_is_swept():
    text = "".join((ROOT / "configs" / "ablate" / f"{s}.yaml").read_text() for s in ("fidelity-physics",
                                                                                    "fidelity-choices"))
    for cat in VARIANTS.glob("*.yaml"):
        if cat.name in OTHER_ROBOTS:
            continue
        assert f"envs/arm/variants/{cat.name}" in text, cat.name
