"""Bodies that can hurt themselves and break (paper §4.1, §5.1, §5.2): the limitless arm and its strain
label, the pain and sum motivations, faults that are not detaches, and the strain and fault metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

import curiotorch
from curiotorch import native
from curiotorch.agent import CuriousAgent
from curiotorch.analysis import metrics
from curiotorch.envs.arm import ArmEnv
from curiotorch.envs.mjcf import RobotDescriptionError
from curiotorch.motivation import PainMotivation, SumMotivation, WundtMotivation

ROOT = Path(curiotorch.__file__).parents[1]
LIMITLESS = ROOT / "envs/arm/variants/limitless.yaml"
ALL = ["compass", "motor1", "accelerometer", "motor2", "touch"]


def bits(x: torch.Tensor) -> torch.Tensor:
    return x.view(torch.int32)


def schedule(tmp_path: Path, lines: list[str], steps: int = 400, all_at_0: bool = True) -> Path:
    head = [f"  - {{step: 0, attach: {m}}}" for m in (ALL[:4] if all_at_0 else ALL[:2])]
    path = tmp_path / "s.yaml"
    path.write_text(f"name: s\nsteps: {steps}\nschedule:\n" + "\n".join(head + lines) + "\n")
    return path


def drive(env: ArmEnv, actions: list[int], td=None):
    td = env.reset() if td is None else td
    out = []
    for a in actions:
        td["action"] = torch.full((env.B,), a, dtype=torch.long)
        td = env.step(td)["next"]
        out.append(td)
    return out


# ------------------------------------------------------------------------------------------- strain
def strain_of(td, env: ArmEnv) -> torch.Tensor:
    return td["raw"][:, env.slot_labels.index("strain5")]


@pytest.mark.parametrize("b", [1, 2])
def test_limitless_arm_strains_at_its_stops_and_both_readouts_agree(tmp_path, b):
    """Free motion reads 0; a motor held forward into the stop reads up to 100 % of its stall torque; driven
    back it leaves the stop; the C and numpy read-outs give the same bits."""
    sched = schedule(tmp_path, [])
    envs = [ArmEnv(b, catalogue=LIMITLESS, schedule=sched, seed=1, native_readout=n) for n in (True, False)]
    if native.library() is not None:
        assert envs[0]._readout.native is not None
    assert envs[1]._readout.native is None
    plan = [3] * 8 + [4] * 2 + [5] * 2 + [4] * 8  # A4 forward, A5 backward, A6 stop
    runs = [drive(e, plan) for e in envs]
    for ta, tb in zip(*runs, strict=True):
        for k in ("sensation", "raw"):
            assert torch.equal(bits(ta[k]), bits(tb[k]))
    s = torch.stack([strain_of(td, envs[1])[0] for td in runs[1]])
    assert s[0] == 0  # on its way, not at a stop
    assert s[4:8].min() >= 90 and s.max() <= 100  # pushing into the stop with (nearly) its stall torque
    assert s[10] == 0  # driven back: off the stop
    assert s[-1] >= 90  # and into the other stop
    assert envs[1].label_ranges["strain5"] == (0.0, 100.0)
    angle = np.degrees(envs[1].joint_angle("shoulder"))
    assert (np.abs(angle) < 33).all()  # the hard stop holds (31.4 degrees, a soft constraint)


def test_the_crank_arm_has_no_strain_label_and_abs_is_for_linear_labels(tmp_path):
    assert "strain5" not in ArmEnv(1).label_ranges
    text = LIMITLESS.read_text().replace("../modules/", str(ROOT / "envs/arm/modules") + "/")
    text = text.replace("robot-limitless.xml", str(ROOT / "envs/arm/variants/robot-limitless.xml"))
    text = text.replace("motor2-limitless.xml", str(ROOT / "envs/arm/variants/motor2-limitless.xml"))
    bad = text.replace("strain5: {kind: linear,", "strain5: {kind: moving, threshold: 1,")
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(RobotDescriptionError, match="abs must be true or false, on a 'linear' label"):
        ArmEnv(1, catalogue=tmp_path / "bad.yaml")


def test_nxt_strain_through_the_device_manager_the_emulated_brick_and_the_twin():
    """The twin of the limitless arm: the device manager reads strain5 = 100 while motor 2 is powered and its
    encoder does not move (pushed into a stop), 0 while it turns, and keeps the stalled motor present."""
    from curiotorch.envs.registry import make_env

    env = make_env("nxt_twin", port_map="limitless_robot", arm={"catalogue": str(LIMITLESS)})
    try:
        td = env.reset()
        env.attach("motor2")
        seen = []
        for _t in range(40):
            a = 3 if td["action_mask"][0, 3] else 0
            td["action"] = torch.tensor([a])
            td = env.step(td)["next"]
            if "strain5" in env.slot_labels and td["present"][0, env.slot_labels.index("strain5")]:
                seen.append(float(td["raw"][0, env.slot_labels.index("strain5")]))
        assert env.devices.label_ranges["strain5"] == (0.0, 100.0)
        assert seen and set(seen) <= {0.0, 100.0}
        assert seen[-10:] == [100.0] * 10  # stalled in the stop, still present (not taken as unplugged)
        assert 0.0 in seen  # it turned freely before reaching the stop
    finally:
        env.close()


def test_a_strain_field_is_opt_in_on_the_brick():
    from curiotorch.envs.nxt.devices import DeviceManager, PortMapError, load_yaml

    class _Link:
        def __init__(self) -> None:
            self.on_reconnect: list = []

    pm = load_yaml("paper_robot")
    assert "strain5" not in DeviceManager(_Link(), pm).label_ranges  # the paper's robot: no strain label
    pm["motors"]["B"]["strain"] = "yes"
    with pytest.raises(PortMapError, match="strain must be true or false"):
        DeviceManager(_Link(), pm)


# ------------------------------------------------------------------------------------------- motivations
def test_pain_is_minus_weight_times_f_of_the_largest_present_strain():
    labels = ["degs", "strain4", "strain5"]
    s = torch.tensor([[0.9, 0.2, 0.6], [0.9, 0.5, 0.1], [0.9, 0.8, 0.3]])
    p = torch.tensor([[True, True, True], [True, True, True], [True, False, True]])
    nov = torch.zeros(3)
    lin = PainMotivation(weight=2.0)(nov, None, s, p, labels)
    torch.testing.assert_close(lin, torch.tensor([-1.2, -1.0, -0.6]))  # degs is not a strain
    sq = PainMotivation(shape="square")(nov, None, s, p, labels)
    torch.testing.assert_close(sq, -torch.tensor([0.36, 0.25, 0.09]))
    hinge = PainMotivation(shape="hinge", threshold=0.5)(nov, None, s, p, labels)
    torch.testing.assert_close(hinge, -torch.tensor([0.2, 0.0, 0.0]))
    none = PainMotivation()(nov, None, s[:, :1], p[:, :1], labels[:1])
    assert torch.equal(none, torch.zeros(3))
    with pytest.raises(ValueError, match="shape='cube': valid choices"):
        PainMotivation(shape="cube")
    with pytest.raises(ValueError, match="needs the sensation"):
        PainMotivation()(nov)


def test_sum_of_wundt_and_pain_is_their_sum_and_checks_its_terms():
    labels = ["strain5"]
    s, p = torch.tensor([[0.5], [1.0]]), torch.ones(2, 1, dtype=torch.bool)
    nov = torch.tensor([0.2, 0.6])
    terms = {"curiosity": {"name": "wundt"}, "pain": {"name": "pain", "weight": 0.5}}
    both = SumMotivation(terms, batch_size=2)
    assert both.senses
    want = WundtMotivation()(nov) - 0.5 * s[:, 0]
    torch.testing.assert_close(both(nov, None, s, p, labels), want)
    with pytest.raises(ValueError, match=r"terms.pain: unknown motivation parameter\(s\) \['wieght'\]"):
        SumMotivation({"pain": {"name": "pain", "wieght": 1}})
    with pytest.raises(ValueError, match=r"terms=\[\]: expected a mapping"):
        SumMotivation([])


def test_curiosity_minus_pain_is_a_config_and_runs_on_the_torch_backend_saying_why():
    """configs/motivation/curiosity_pain.yaml composes; the native kernel does not compute it, so an auto
    backend falls back to torch and says why; robot b's reward is its own pain."""
    from curiotorch.config import compose

    cfg = compose(["motivation=curiosity_pain", "motivation.terms.pain.weight=0.25"])
    spec = dict(cfg.motivation)
    agent = CuriousAgent(2, seed=0, motivation=spec)
    assert agent.backend == "torch"
    assert "SumMotivation is not one the kernel computes" in agent.backend_reason
    assert "torch backend" in agent.describe()
    assert agent.motivation.terms["pain"].weight == 0.25
    labels = ["degs", "strain5"]
    vals = torch.tensor([[0.3, 0.0], [0.3, 1.0]])
    present = torch.ones(2, 2, dtype=torch.bool)
    avail = torch.ones(2, 3, dtype=torch.bool)
    out = [agent.step(vals, present, labels, avail, ["A1", "A2", "A3"]) for _ in range(3)]
    ref = CuriousAgent(2, seed=0, backend="torch")
    ref_out = [ref.step(vals, present, labels, avail, ["A1", "A2", "A3"]) for _ in range(3)]
    for o, r in zip(out, ref_out, strict=True):  # the same curiosity, robot 1 a quarter in pain
        torch.testing.assert_close(o.reward, r.reward - torch.tensor([0.0, 0.25]))


# ------------------------------------------------------------------------------------------- faults
def pair(tmp_path, fault: str, b: int = 1, catalogue=None, plan=None, **kw):
    """The same robots with and without a fault at step 5 of a schedule with every module but touch."""
    healthy = ArmEnv(b, schedule=schedule(tmp_path, []), seed=2, catalogue=catalogue, **kw)
    (tmp_path / "f").mkdir(exist_ok=True)
    broken = ArmEnv(b, schedule=schedule(tmp_path / "f", [f"  - {{step: 5, {fault}}}"]), seed=2,
                    catalogue=catalogue, **kw)
    plan = plan or [0] * 20
    return healthy, broken, drive(healthy, plan), drive(broken, plan)


@pytest.mark.parametrize("b", [1, 2])
def test_motor_faults_change_the_physics_only(tmp_path, b):
    """Motor 2 on the limitless arm (it carries the arm against gravity): weakened, stalled, dead, reversed;
    the labels and actions stay present, the configuration index and name change."""
    plan = [3] * 3 + [4] * 17  # forward then backward
    moved = {}
    for kind in ("weakened, fraction: 0.02", "stalled", "dead", "reversed", "weakened, fraction: 1.0"):
        h, f, th, tf = pair(tmp_path, f"fault: motor2, kind: {kind}", b, LIMITLESS, plan)
        assert torch.equal(th[3]["present"], tf[3]["present"]) and torch.equal(th[3]["action_mask"],
                                                                               tf[3]["action_mask"])
        ah, af = h.joint_angle("shoulder"), f.joint_angle("shoulder")
        moved[kind.split(",")[0] + ("-1" if "1.0" in kind else "")] = (ah, af)
        for t in range(4):  # before the fault: the same robots
            assert torch.equal(th[t]["raw"], tf[t]["raw"])
        assert (tf[5]["configuration"] != th[5]["configuration"]).all() or "1.0" in kind
        assert f.configuration_name.startswith("compass+motor1+accelerometer+motor2 [motor2 ")
    ah, af = moved["weakened-1"]
    assert np.array_equal(ah, af)  # full torque: the same physics
    ah, af = moved["reversed"]
    assert (ah < -0.5).all() and (af > 0.5).all()  # backward turned it up to the other stop
    ah, af = moved["stalled"]
    assert (np.abs(af - af[0]) < 1e-9).all() and (np.abs(af - ah) > 0.5).all()  # held where it jammed
    ah, af = moved["dead"]
    assert (np.abs(af - ah) > 0.5).all()  # no torque: the gear train's friction holds the arm up
    ah, af = moved["weakened"]
    assert (np.abs(af - ah) > 0.1).all()  # 2 % of its torque cannot carry the arm as far


def test_a_fault_for_chosen_robots_and_a_repair(tmp_path):
    sched = schedule(tmp_path, ["  - {step: 3, fault: motor1, kind: stalled, robots: [1]}",
                                "  - {step: 8, repair: motor1}"])
    env = ArmEnv(3, schedule=sched, seed=0)
    tds = drive(env, [0] * 12)  # tds[t - 1]: the observation of step t
    conf = torch.stack([td["configuration"] for td in tds])
    assert conf[2, 1] != conf[2, 0] and conf[2, 0] == conf[2, 2] == conf[1, 0]
    assert (conf[7] == conf[1]).all()  # mended at step 8: back to the plain configuration
    names = env.configuration_names
    assert names[int(conf[2, 1])] == "compass+motor1+accelerometer+motor2 [motor1 stalled]"
    degs = torch.stack([td["raw"][:, 0] for td in tds])
    assert degs[3:7, 1].unique().numel() <= 2 and degs[3:7, 0].unique().numel() == 4  # robot 1 jammed
    assert env.faults == []


def sensor_runs(tmp_path, kind: str, b: int = 1):
    h, f, th, tf = pair(tmp_path, f"fault: accelerometer, kind: {kind}", b, plan=[3] * 6 + [5] * 14)
    i = h.slot_labels.index("xa")
    return tf, f, torch.stack([td["raw"][:, i] for td in th]), torch.stack([td["raw"][:, i] for td in tf])


def test_sensor_faults_stuck_drifting_noisy_dead(tmp_path):
    _, _, h, f = sensor_runs(tmp_path, "stuck")
    assert torch.equal(h[:4], f[:4]) and (f[4:] == f[4]).all() and h[4:].unique().numel() > 1
    _, _, h, f = sensor_runs(tmp_path, "drifting, rate: 0.001")  # 1.023 counts per step
    d = (f - h)[4:, 0].numpy()
    want = np.floor(h[4:, 0].numpy() + 1.023 * np.arange(0, 16) + 0.5) - h[4:, 0].numpy()
    assert np.array_equal(d, np.clip(want, -512 - h[4:, 0].numpy(), 511 - h[4:, 0].numpy()))
    _, env, h, f = sensor_runs(tmp_path, "noisy, std: 0.02")
    d = (f - h)[4:, 0]
    assert (d != 0).sum() > 10 and d.abs().max() < 0.02 * 1023 * 5 and (f == f.round()).all()
    tds, env, h, f = sensor_runs(tmp_path, "dead, level: 0.25")
    assert (f[4:] == round(-512 + 0.25 * 1023)).all()
    s = tds[-1]["sensation"][0, env.slot_labels.index("xa")]  # normalised as the read-out normalises
    assert float(s) == pytest.approx((round(-512 + 0.25 * 1023) + 512) / 1023, abs=1e-6)


def test_a_broken_heading_wraps_and_faults_are_checked(tmp_path):
    _h, _f, th, tf = pair(tmp_path, "fault: compass, kind: drifting, rate: 0.01", plan=[2] * 20)
    degs = torch.stack([td["raw"][0, 0] for td in tf])
    assert ((degs >= 0) & (degs <= 359)).all() and degs[-1] != torch.stack([td["raw"][0, 0] for td in th])[-1]
    for bad, why in [("fault: compass, kind: reversed", "a sensor module's faults are stuck"),
                     ("fault: motor1, kind: stuck", "a motor module's faults are weakened"),
                     ("fault: motor1, kind: weakened, fraction: 2", r"fraction=2: expected a number in"),
                     ("fault: motor1, kind: stalled, std: 0.1", "std is not a parameter of a 'stalled'"),
                     ("fault: arm, kind: dead", "unknown module 'arm'"),
                     ("fault: motor1, kind: dead, robots: []", r"robots=\[\]: expected a list")]:
        with pytest.raises(RobotDescriptionError, match=why):
            ArmEnv(1, schedule=schedule(tmp_path, [f"  - {{step: 5, {bad}}}"]))
    with pytest.raises(ValueError, match="fault: kind='bent'"):
        ArmEnv(1).fault("motor1", "bent")


@pytest.mark.parametrize("b", [1, 3])
def test_resume_across_faults_is_exact(tmp_path, b):
    """A state_dict taken between the faults (a stuck sensor holding its value, a noisy one drawing its own
    normals, a weakened and a reversed motor) resumes bit for bit, through a repair."""
    sched = schedule(tmp_path, ["  - {step: 10, fault: compass, kind: stuck}",
                                "  - {step: 12, fault: accelerometer, kind: noisy, robots: [0]}",
                                "  - {step: 14, fault: motor2, kind: weakened, fraction: 0.3}",
                                "  - {step: 16, fault: motor1, kind: reversed, robots: [0]}",
                                "  - {step: 40, repair: compass}"], steps=100)
    g = torch.Generator().manual_seed(0)
    plan = torch.randint(0, 6, (60,), generator=g).tolist()
    a = ArmEnv(b, schedule=sched, seed=3)
    td = drive(a, plan[:20])[-1]
    sd = torch.load(_save(tmp_path, a.state_dict()), weights_only=True)
    ref = drive(a, plan[20:], td.clone())
    c = ArmEnv(b, schedule=sched, seed=3)
    c.reset()
    c.load_state_dict(sd)
    got = drive(c, plan[20:], td.clone())
    for x, y in zip(ref, got, strict=True):
        for k in ("raw", "sensation", "configuration"):
            assert torch.equal(x[k], y[k])
    assert c.configuration_names == a.configuration_names and c.faults == a.faults
    assert len(a.faults) == 3  # compass mended at 40


def _save(tmp_path: Path, sd) -> Path:
    torch.save(sd, tmp_path / "env.pt")
    return tmp_path / "env.pt"


def test_the_twin_sees_the_arms_faults_through_the_bytes(tmp_path):
    from curiotorch.envs.registry import make_env

    sched = schedule(tmp_path, ["  - {step: 3, fault: compass, kind: dead, level: 0.5}"], all_at_0=False)
    env = make_env("nxt_twin", schedule=str(sched))
    try:
        td = env.reset()
        degs = []
        for _ in range(10):
            td["action"] = torch.tensor([0])
            td = env.step(td)["next"]
            degs.append(float(td["raw"][0, env.slot_labels.index("degs")]))
        assert degs[4:] == [180.0] * 6 and len(set(degs[:3])) == 3  # 0.5 of [0, 359], rounded: 180
    finally:
        env.close()


def test_faults_show_as_reconfigurations_in_a_run(tmp_path, monkeypatch):
    """A training run: the fault's step is a reconfiguration in metrics.json (so in TensorBoard's texts and
    the bifurcation diagram's lines), its configuration is named, and the fault metrics find it."""
    from curiotorch.train import main

    monkeypatch.chdir(tmp_path)
    sched = schedule(tmp_path, ["  - {step: 300, fault: motor2, kind: dead}"], steps=600)
    main([f"schedule.name={sched}", "logging=minimal", "batch_size=2"])
    run = next((tmp_path / "runs").iterdir())
    import json

    meta = json.loads((run / "metrics.json").read_text())
    assert [r["step"] for r in meta["reconfigurations"]] == [0, 300]
    assert any(v.endswith("[motor2 dead]") for v in meta["configurations"].values())
    assert meta["reconfiguration_steps"] == [[300], [300]]
    df = metrics.metrics_for_run(run)
    assert (df["fault_step"] == 300).all() and df["fault_share_before"].notna().all()


# ------------------------------------------------------------------------------------------- metrics
def test_strain_metrics_on_a_hand_made_trace():
    strain = np.array([[0.0, 1.0, np.nan], [0.04, 1.0, np.nan], [0.06, 0.0, np.nan], [0.5, np.nan, np.nan]])
    share = metrics.limit_share(strain)  # robot 1 has a strain label at 3 steps, robot 2 never
    assert share[0] == 0.5 and share[1] == pytest.approx(2 / 3) and math.isnan(share[2])
    assert np.allclose(metrics.strain_integral(strain), [0.6, 2.0, 0.0])


def test_fault_response_on_a_hand_made_trace():
    """Robot: A1 for 1000 steps, the motor-2 fault at 1000, then A4 for 400 steps, A5 for 200, A1 for 1000."""
    a = np.array([0] * 1000 + [3] * 400 + [4] * 200 + [0] * 1000)
    r = metrics.fault_response(a, 1000, [3, 4, 5], window=200, span=600)
    assert r["fault_share_before"] == 0.0 and r["fault_share_after"] == 1.0
    assert r["fault_latency"] == 0.0  # the first window after the fault already has another focus
    assert r["fault_refocus"] == 600.0  # A1 leads 3 windows in a row from 1600 on (A4's two windows do not)
    assert math.isnan(metrics.fault_response(a, 1000, None)["fault_share_after"])  # a sensor fault
    assert math.isnan(metrics.refocus_time(np.array([0, 1] * 300), 0, window=2, hold=400))
    assert metrics.action_share(np.array([-1, 3, 0, 0]), [3], 0, 4) == pytest.approx(1 / 3)
    meta = {"configurations": {"0": "a+b", "1": "a+b [motor2 dead]"}}
    conf = np.array([[0, 0], [0, 0], [1, 0]])
    assert metrics.faults_of(meta, conf) == [(2, "motor2"), None]
    assert metrics.motor_slots(meta, "motor2") == [3, 4, 5] and metrics.motor_slots(meta, "compass") is None


def test_the_emulated_brick_breaks_motors_and_sensors_in_place():
    """The standalone emulated brick (no twin): a broken motor's encoder, a stuck or dead sensor's reply."""
    from curiotorch.envs.nxt import lcp
    from curiotorch.envs.nxt.emulator import EmulatedBrick

    now = [100.0]
    brick = EmulatedBrick(clock=lambda: now[0])

    def tacho(port: int, power: int) -> int:
        brick.handle(lcp.set_output_state(port, power))
        start = lcp.decode_reply(brick.handle(lcp.get_output_state(port)), lcp.GETOUTPUTSTATE).tacho_count
        now[0] += 0.1
        end = lcp.decode_reply(brick.handle(lcp.get_output_state(port)), lcp.GETOUTPUTSTATE).tacho_count
        return end - start

    assert tacho(0, 50) == 50
    for kind, want in [("weakened", 10), ("reversed", -50), ("stalled", 0), ("dead", 0)]:
        brick.break_motor(0, kind, fraction=0.2)
        assert tacho(0, 50) == want, kind
    brick.repair(0, motor=True)
    assert tacho(0, 50) == 50
    compass = brick.inputs[1].device
    brick.break_sensor(1, "stuck")
    brick.advance(now[0])
    held = compass.heading
    tacho(0, 100)  # the turntable turns: the heading would change
    assert compass.heading == held
    brick.break_sensor(2, "dead", level=0.5)
    brick.advance(now[0])
    assert brick.inputs[2].device.counts == (-0.5, -0.5, -0.5)
    with pytest.raises(ValueError, match="unknown motor fault 'bent'"):
        brick.break_motor(0, "bent")


def test_the_experiments_table_of_a_hand_made_result():
    import pandas as pd

    from curiotorch.analysis.experiments import table

    df = pd.DataFrame({"variant": ["a", "a", "b"], "limit_share": [0.1, 0.3, float("nan")],
                       "fig6_phase1_shared": [True, False, True]})
    lines = table(df, ("limit_share", "missing"), ("fig6_phase1_shared",)).splitlines()
    assert lines[0] == "| variant | n | limit_share | phase1_shared |"
    assert lines[2].startswith("| a | 2 | 0.2 ± 1.3 | 50 % [")
    assert lines[3].startswith("| b | 1 | – | 100 % [")


def test_a_fault_at_step_0_or_with_an_attach_names_the_new_configuration(tmp_path):
    sched = schedule(tmp_path, ["  - {step: 0, fault: compass, kind: stuck}",
                                "  - {step: 4, attach: accelerometer}",
                                "  - {step: 4, fault: motor1, kind: dead}"], all_at_0=False)
    env = ArmEnv(1, schedule=sched)
    td = env.reset()
    assert env.configuration_names[int(td["configuration"][0])] == "compass+motor1 [compass stuck]"
    tds = drive(env, [0] * 4, td)
    want = "compass+motor1+accelerometer [compass stuck; motor1 dead]"
    assert env.configuration_names[int(tds[-1]["configuration"][0])] == want
    assert sorted(env.configuration_names) == sorted(set(env.configuration_names))
