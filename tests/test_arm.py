"""Tests of the reconfigurable MuJoCo arm (issue 3; paper §4.1; docs/interfaces.md)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import torch

import curiotorch
from curiotorch.envs.arm import ArmEnv
from curiotorch.envs.mjcf import RobotDescriptionError

torch.set_num_threads(1)

ALL = ["compass", "motor1", "accelerometer", "motor2", "touch"]
LABELS = ["degs", "speed4", "mov4", "xa", "ya", "za", "xt", "yt", "zt", "speed5", "mov5", "ad1"]


def write_schedule(tmp_path: Path, entries: list[tuple[int, str, str]], steps: int = 10000, name="s") -> Path:
    lines = [f"name: {name}", f"steps: {steps}", "schedule:"]
    lines += [f"  - {{step: {s}, {op}: {m}}}" for s, op, m in entries]
    p = tmp_path / f"{name}.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def env_with(tmp_path: Path, modules=ALL, **kw) -> ArmEnv:
    sched = write_schedule(tmp_path, [(0, "attach", m) for m in modules], name="start")
    return ArmEnv(schedule=sched, **kw)


def run(env: ArmEnv, actions, td=None):
    """Step with a fixed action per step (int, or list of B ints); returns raw [T, B, C] and the last td."""
    if td is None:
        td = env.reset()
    raws = []
    for a in actions:
        td["action"] = torch.as_tensor(a, dtype=torch.int64).reshape(env.B)
        td = env.step(td)["next"]
        raws.append(td["raw"].numpy().copy())
    return np.array(raws), td


# ---------------------------------------------------------------------------------------------- contract
def test_make_env_contract_and_strings():
    env = curiotorch.make_env("arm", batch_size=1, schedule="paper", seed=0)
    assert isinstance(env, ArmEnv)
    assert env.total_steps == 10000
    assert env.C == 12 and env.M == 6
    assert env.action_names == ["A1", "A2", "A3", "A4", "A5", "A6"]
    td = env.reset()
    for key, dtype, shape in [
        ("sensation", torch.float32, (1, 12)),
        ("present", torch.bool, (1, 12)),
        ("raw", torch.float32, (1, 12)),
        ("action_mask", torch.bool, (1, 6)),
        ("configuration", torch.int64, (1,)),
    ]:
        assert td[key].dtype == dtype and tuple(td[key].shape) == shape, key
    assert env.slot_labels[:3] == ["degs", "speed4", "mov4"] and env.slot_labels[3:] == [None] * 9
    assert env.sensation_strings(td) == ["S((degs:90)(speed4:180)(mov4:0))"]
    assert env.action_strings(td) == ["A1 A2 A3"]
    assert env.configuration_name == "compass+motor1"
    assert env.label_ranges["degs"] == (0.0, 359.0) and env.label_ranges["ad1"] == (0.0, 1023.0)
    assert set(env.label_ranges) == set(LABELS)
    s = td["sensation"][0]
    assert s[0] == pytest.approx(90 / 359) and s[1] == pytest.approx(180 / 900) and (s[3:] == 0).all()
    out = env.step(td.set("action", torch.tensor([1])))["next"]
    assert out["reward"].shape == (1, 1) and not out["done"].any() and not out["terminated"].any()
    assert env.step_count == 1


def test_rand_action_only_available_and_unavailable_action_is_an_error():
    env = curiotorch.make_env("arm", batch_size=4)
    td = env.reset()
    picks = torch.stack([env.rand_action(td)["action"] for _ in range(200)])
    assert picks.min() >= 0 and picks.max() <= 2 and len(picks.unique()) == 3
    with pytest.raises(ValueError, match="A5"):
        env.step(td.set("action", torch.tensor([0, 4, 0, 0])))
    with pytest.raises(ValueError, match="out of range"):
        env.step(td.set("action", torch.tensor([0, 9, 0, 0])))
    env.attach("motor2")
    picks = torch.stack([env.rand_action(td)["action"] for _ in range(300)])
    assert set(picks.unique().tolist()) == set(range(6))


# ---------------------------------------------------------------------------------------------- physics
def test_arm_bounded_and_keeps_oscillating_under_forward(tmp_path):
    env = env_with(tmp_path, ["compass", "motor1", "motor2"], noise_scale=0.0)
    td = env.reset()
    angles = []
    for _ in range(2000):
        td["action"] = torch.tensor([3])  # A4: motor 2 forward, endlessly
        td = env.step(td)["next"]
        angles.append(np.degrees(env._state[0, 1 + env._lay.model.joint("shoulder").qposadr[0]]))
    angles = np.array(angles)
    assert np.isfinite(angles).all()
    assert angles.min() > -36 and angles.max() < 33  # bounded: the four-bar's +-31 degrees (+ contact)
    for window in np.split(angles, 10):  # keeps oscillating over the whole run
        assert window.max() - window.min() > 40
    assert td["raw"][0, LABELS.index("mov5")] == 1


def test_compass_changes_when_turning_and_not_when_stopped(tmp_path):
    env = env_with(tmp_path, ["compass", "motor1"])
    raw, td = run(env, [0] * 10)
    degs = raw[:, 0, 0]
    step = np.abs((np.diff(degs) + 180) % 360 - 180)
    assert (step[2:] > 10).all()  # 180 deg/s / 7 (turntable gear) * 0.7 s = 18 degrees per step
    assert (raw[2:, 0, LABELS.index("mov4")] == 1).all()
    raw, td = run(env, [2] * 10, td)  # A3: stop
    degs = raw[3:, 0, 0]
    assert np.abs((np.diff(degs) + 180) % 360 - 180).max() <= 1  # settled (noise only)
    assert (raw[3:, 0, LABELS.index("mov4")] == 0).all()
    raw, td = run(env, [1] * 5, td)  # A2: backward turns the other way
    assert ((raw[2:, 0, 0] - raw[1:-1, 0, 0]) % 360 < 180).all()


def test_accelerometer_responds_to_arm_motion_and_settles(tmp_path):
    env = env_with(tmp_path, ["compass", "motor1", "accelerometer", "motor2"])
    raw, td = run(env, [3] * 30)
    acc = raw[5:, 0, 3:9]
    assert acc[:, 0].std() > 20 and acc[:, 2].std() > 5  # xa and za follow the arm's swing
    assert (np.abs(np.diff(acc[:, 0])) > 10).mean() > 0.5  # changes from step to step
    raw, td = run(env, [5, 2] * 8, td)  # stop motor 2, stop motor 1
    acc = raw[6:, 0, 3:6]
    assert (acc.max(0) - acc.min(0) <= 4).all()  # settled: noise only (std ~0.6 counts)
    assert abs(np.linalg.norm(acc[-1]) - 200) < 8  # gravity alone: 200 counts per g
    assert (raw[6:, 0, 6:9] == np.floor(raw[6:, 0, 3:6] / 4)).mean() > 0.6  # tilt = the 8 high bits


def test_touch_reads_pressed_when_the_arm_hits_the_block(tmp_path):
    env = env_with(tmp_path, ALL, noise_scale=0.0)
    td = env.reset()
    ad1, shoulder = [], []
    qadr = 1 + env._lay.model.joint("shoulder").qposadr[0]
    for _ in range(200):
        td["action"] = torch.tensor([3])
        td = env.step(td)["next"]
        ad1.append(float(td["raw"][0, LABELS.index("ad1")]))
        shoulder.append(np.degrees(env._state[0, qadr]))
    ad1, shoulder = np.array(ad1), np.array(shoulder)
    pressed = ad1 < 1023
    assert 0.03 < pressed.mean() < 0.5 and ad1.min() <= 100 and ad1.max() == 1023
    assert shoulder[pressed].max() < shoulder.min() + 3  # pressed only at the bottom of the swing
    # the arm held down on the block by a stopped motor 2 keeps the button pressed
    i = int(np.argmin(ad1))
    env2 = env_with(tmp_path, ALL, noise_scale=0.0)
    raw, _ = run(env2, [3] * (i + 1) + [5] * 5)
    assert (raw[-3:, 0, LABELS.index("ad1")] < 1023).all()


# ---------------------------------------------------------------------------------------------- schedule
def test_labels_and_actions_follow_the_paper_schedule_exactly():
    env = ArmEnv(schedule="paper", control_period=0.05)
    td = env.reset()
    changes = {2000: ("xa", None), 4000: ("speed5", "A4"), 6000: ("ad1", None)}
    seen = {}
    for t in range(1, 6002):
        td["action"] = env.rand_action(td)["action"]
        td = env.step(td)["next"]
        for t0, (lab, act) in changes.items():
            if t in (t0 - 1, t0):
                seen[(t, lab)] = bool(td["present"][0, LABELS.index(lab)])
                if act:
                    seen[(t, act)] = bool(td["action_mask"][0, 3])
    for t0, (lab, act) in changes.items():
        assert seen[(t0 - 1, lab)] is False and seen[(t0, lab)] is True, (t0, lab)
        if act:
            assert seen[(t0 - 1, act)] is False and seen[(t0, act)] is True
    assert env.configuration_name == "compass+motor1+accelerometer+motor2+touch"
    assert env.slot_labels == LABELS
    assert int(td["configuration"][0]) == 3


def test_subtractive_and_revisit_schedules(tmp_path):
    env = ArmEnv(schedule="subtractive", control_period=0.05)
    td = env.reset()
    for _ in range(5000):
        td = env.step(env.rand_action(td))["next"]
    assert not td["present"][0, 3:9].any() and td["present"][0, 9:11].all()
    assert env.slot_labels[3] == "xa"  # a slot keeps its label after the module goes
    env = ArmEnv(schedule="revisit", control_period=0.05)
    td = env.reset()
    cfg = {}
    for t in range(1, 8001):
        td = env.step(env.rand_action(td))["next"]
        cfg[t] = (int(td["configuration"][0]), td["action_mask"][0].tolist())
    assert cfg[6000][1] == [True] * 3 + [False] * 3 and cfg[8000][1] == [True] * 6
    assert cfg[8000][0] == cfg[4000][0] != cfg[6000][0] == cfg[2000][0]  # same structure, same index


def test_bad_descriptions_name_file_entry_and_why(tmp_path):
    def bad(entries, match, steps=10000, **kw):
        p = write_schedule(tmp_path, entries, steps=steps, name="bad")
        with pytest.raises(RobotDescriptionError, match=match) as e:
            ArmEnv(schedule=p, **kw)
        assert str(p) in str(e.value)

    bad([(0, "attach", "compass"), (10, "attach", "tuch")], r"schedule\[1\]: unknown module 'tuch'")
    bad([(0, "attach", "compass"), (10, "attach", "motor1"), (5, "attach", "touch")], r"\[2\].*out of order")
    bad([(0, "attach", "motor1"), (12000, "attach", "touch")], r"\[1\].*beyond the run of 10000")
    bad(
        [(0, "attach", "motor1"), (10, "detach", "touch")], r"\[1\]: detach of 'touch', which is not attached"
    )
    bad([(0, "attach", "motor1"), (10, "attach", "motor1")], r"already attached")
    # total_steps extends the run; an entry beyond the extended run is still an error
    p = write_schedule(tmp_path, [(0, "attach", "motor1"), (12000, "attach", "touch")], name="long")
    assert ArmEnv(schedule=p, total_steps=15000).total_steps == 15000
    bad([(0, "attach", "motor1"), (12000, "attach", "touch")], "beyond the run of 11000", total_steps=11000)
    with pytest.raises(ValueError, match="unknown schedule 'papr'"):
        ArmEnv(schedule="papr")
    # a label without a range in the catalogue
    cat = (Path(curiotorch.__file__).parents[1] / "envs/arm/catalogue.yaml").read_text()
    cat = cat.replace("degs: {kind: heading, sensor: compass_x, range: [0, 359],", "degs: {kind: heading,")
    for f in ["robot.xml", "modules"]:
        (tmp_path / f).symlink_to(Path(curiotorch.__file__).parents[1] / "envs/arm" / f)
    (tmp_path / "catalogue.yaml").write_text(cat)
    with pytest.raises(
        RobotDescriptionError, match=r"catalogue.yaml: modules.compass.labels.degs: .*no range"
    ):
        ArmEnv(catalogue=tmp_path / "catalogue.yaml")
    # a heading's range is [0, n - 1]: n counts per turn
    cat = (Path(curiotorch.__file__).parents[1] / "envs/arm/catalogue.yaml").read_text()
    cat = cat.replace("compass_x, range: [0, 359]", "compass_x, range: [1, 359]")
    (tmp_path / "catalogue.yaml").write_text(cat)
    with pytest.raises(RobotDescriptionError, match=r"degs: a 'heading' label's range is \[0, n - 1\]"):
        ArmEnv(catalogue=tmp_path / "catalogue.yaml")
    # runtime API
    env = ArmEnv()
    with pytest.raises(ValueError, match="detach: module 'touch' is not attached"):
        env.detach("touch")
    with pytest.raises(ValueError, match="unknown module 'gyro'"):
        env.attach("gyro")


# ---------------------------------------------------------------------------------------------- state
def test_state_carries_over_a_reconfiguration(tmp_path):
    plain = write_schedule(tmp_path, [(0, "attach", "compass"), (0, "attach", "motor1")], name="plain")
    recfg = write_schedule(
        tmp_path,
        [
            (0, "attach", "compass"),
            (0, "attach", "motor1"),
            (6, "attach", "accelerometer"),
            (9, "attach", "motor2"),
        ],
        name="recfg",
    )
    a, b = ArmEnv(schedule=plain, noise_scale=0.0), ArmEnv(schedule=recfg, noise_scale=0.0)
    ra, _ = run(a, [0] * 12)
    rb, _ = run(b, [0] * 12)
    assert (ra[:7, 0, 0] == rb[:7, 0, 0]).all()  # identical up to the change (obs of step 6, index 5)
    jump = np.abs((ra[:, 0, 0] - rb[:, 0, 0] + 180) % 360 - 180)
    assert jump.max() <= 2  # no jump in the turntable angle (the accelerometer adds 15 g to the arm)
    assert rb[5, 0, 3:9].any() and not rb[4, 0, 3:9].any()
    # a direct attach keeps every joint where it was, velocities included
    before = b.physics_state()
    b.attach("touch")
    after = b.physics_state()
    for k in ("qpos", "qvel", "time"):
        np.testing.assert_array_equal(before[k], after[k])


def test_same_seed_same_sensations_and_seed_matters():
    def trace(seed):
        env = ArmEnv(batch_size=2, seed=seed)
        env.attach("accelerometer")
        torch.manual_seed(0)
        raw, _ = run(env, [[0, 1]] * 20)
        return raw

    np.testing.assert_array_equal(trace(3), trace(3))
    assert not np.array_equal(trace(3), trace(4))


def test_batched_robots_step_independently(tmp_path):
    """Robot b of a batch (seed s) senses exactly what a single robot with seed s + b senses, across a
    scheduled reconfiguration too (B = 1 steps its MjData directly, B > 1 goes through mujoco.batch)."""
    sched = write_schedule(
        tmp_path,
        [(0, "attach", "compass"), (0, "attach", "motor1"), (0, "attach", "accelerometer"),
         (12, "attach", "motor2"), (18, "detach", "accelerometer")],
        name="batch",
    )
    acts = np.random.default_rng(0).integers(0, 3, size=(25, 3))
    acts[12:] += 3 * (np.arange(13)[:, None] % 2)  # the second motor's actions once it is attached
    env = ArmEnv(batch_size=3, seed=10, schedule=sched)
    raw3, _ = run(env, acts.tolist())
    assert not np.array_equal(raw3[:, 0], raw3[:, 1])
    for b in range(3):
        one = ArmEnv(batch_size=1, seed=10 + b, schedule=sched)
        raw1, _ = run(one, acts[:, b].tolist())
        np.testing.assert_array_equal(raw1[:, 0], raw3[:, b])


def test_state_dict_resumes_bit_identically(tmp_path):
    sched = write_schedule(
        tmp_path,
        [
            (0, "attach", "compass"),
            (0, "attach", "motor1"),
            (10, "attach", "accelerometer"),
            (30, "attach", "motor2"),
        ],
        name="ckpt",
    )
    acts = np.random.default_rng(1).integers(0, 3, size=(50, 2)).tolist()
    env = ArmEnv(batch_size=2, schedule=sched, seed=5)
    _, td = run(env, acts[:20])
    buf = io.BytesIO()
    torch.save(env.state_dict(), buf)
    rest, _ = run(env, acts[20:], td)
    buf.seek(0)
    sd = torch.load(buf, weights_only=True)
    fresh = ArmEnv(batch_size=2, schedule=sched, seed=99)
    fresh.load_state_dict(sd)
    assert fresh.step_count == 20 and fresh.configuration_name == "compass+motor1+accelerometer"
    assert fresh.slot_labels == env.slot_labels[:9] + [None] * 3
    td = fresh.reset()  # not part of the resume: reset restarts the run
    fresh.load_state_dict(sd)
    rest2, _ = run(fresh, acts[20:], td)
    np.testing.assert_array_equal(rest, rest2)
    assert fresh.configuration_name == env.configuration_name
    for k in ("qpos", "qvel", "act", "ctrl", "time"):
        assert k in sd and isinstance(sd[k], torch.Tensor)
    assert sd["noise"]["seeds"] == [5, 6] and sd["noise"]["counter"] > 0  # the noise stream: (seeds, counter)
    assert fresh.state_dict()["noise"] == env.state_dict()["noise"]


def test_noise_stream_state_and_fresh_seeds():
    """The noise counter advances by the noise dims used per observation; ``seed=None`` draws fresh seeds."""
    env = ArmEnv(batch_size=2, seed=3)
    td = env.reset()
    c0, k0 = env.state_dict()["noise"]["counter"], env._lay.readout.noise_std.size
    env.attach("accelerometer")
    k = env._lay.readout.noise_std.size
    assert k > k0
    td.set("action", torch.zeros(2, dtype=torch.int64))
    env.step(td)
    assert env.state_dict()["noise"]["counter"] == c0 + 2 * k  # the attach's observation + one step
    a, b = ArmEnv(batch_size=2, seed=None), ArmEnv(batch_size=2, seed=None)
    sa, sb = a.state_dict()["noise"]["seeds"], b.state_dict()["noise"]["seeds"]
    assert sa != sb and sa[1] == sa[0] + 1
    bad = env.state_dict()
    bad["noise"] = {"seeds": [1], "counter": 0}
    before = env.state_dict()
    with pytest.raises(ValueError, match="noise"):
        env.load_state_dict(bad)
    assert env.state_dict()["noise"] == before["noise"] and env.attached == before["attached"]


# ---------------------------------------------------------------------------------------------- TorchRL
def test_check_env_specs_in_every_configuration_and_across_changes(tmp_path):
    from torchrl.envs.utils import check_env_specs

    steps = [(0, "attach", "compass"), (0, "attach", "motor1")]
    for extra in ([], ["accelerometer"], ["accelerometer", "motor2"], ["accelerometer", "motor2", "touch"]):
        env = env_with(tmp_path, ["compass", "motor1", *extra], batch_size=2)
        check_env_specs(env, seed=0)
    # changes inside check_env_specs's own rollout: attach at steps 1, 2, 3 and a detach at 2
    across = [*steps, (1, "attach", "accelerometer"), (2, "attach", "motor2"), (2, "detach", "compass")]
    across += [(3, "attach", "touch")]
    env = ArmEnv(schedule=write_schedule(tmp_path, across, name="across"), batch_size=2)
    check_env_specs(env, seed=0)
    r = env.rollout(3, break_when_any_done=False)
    assert r["next", "present"][:, :, 0].tolist() == [[True, False, False]] * 2  # compass gone at 2
    assert r["next", "present"][:, -1, -1].all()


def test_torchrl_collector_runs_the_whole_paper_schedule():
    from torchrl.collectors import Collector

    env = curiotorch.make_env("arm", schedule="paper", control_period=0.05)
    collector = Collector(env, policy=None, frames_per_batch=1000, total_frames=10000)
    present, actions = [], []
    for batch in collector:
        present.append(batch["present"][0])
        actions.append(batch["action"][0])
    collector.shutdown()
    present, actions = torch.cat(present), torch.cat(actions)
    assert len(actions) == 10000 and env.step_count == 10000
    first = [int(present[:, LABELS.index(lab)].float().argmax()) for lab in ("xa", "speed5", "ad1")]
    assert first == [2000, 4000, 6000]
    assert actions[:4000].max() <= 2 and set(actions[4000:].unique().tolist()) == set(range(6))


def test_a_new_module_is_data_only(tmp_path):
    """docs/arm.md's example: a second touch sensor on the block, by a fragment and a catalogue entry."""
    src = Path(curiotorch.__file__).parents[1] / "envs/arm"
    (tmp_path / "robot.xml").symlink_to(src / "robot.xml")
    (tmp_path / "schedules").mkdir()
    mods = tmp_path / "modules"
    mods.mkdir()
    for f in (src / "modules").glob("*.xml"):
        (mods / f.name).symlink_to(f)
    (mods / "touch2.xml").write_text(
        '<mujoco><worldbody><body name="block"><site name="touch2" type="box" size="0.031 0.026 0.012"/>'
        '</body></worldbody><sensor><touch name="touch2" site="touch2"/></sensor></mujoco>'
    )
    cat = (src / "catalogue.yaml").read_text() + (
        "  touch2:\n    mjcf: modules/touch2.xml\n    labels:\n"
        "      ad2: {kind: linear, sensor: touch2, scale: -3350, offset: 1023, clip: [18, 1023],\n"
        "            range: [0, 1023]}\n"
    )
    (tmp_path / "catalogue.yaml").write_text(cat)
    sched = write_schedule(tmp_path / "schedules", [(0, "attach", m) for m in [*ALL, "touch2"]], name="t2")
    env = ArmEnv(catalogue=tmp_path / "catalogue.yaml", schedule=sched, noise_scale=0.0)
    assert env.C == 13 and env.slot_labels[-1] == "ad2"
    raw, _ = run(env, [3] * 100)
    ad1, ad2 = raw[:, 0, 11], raw[:, 0, 12]
    assert (ad2 < 1023).any() and ((ad1 < 1023) == (ad2 < 1023)).mean() > 0.9  # both see the same hits


def test_manual_attach_before_its_scheduled_step_is_kept(tmp_path, caplog):
    sched = write_schedule(
        tmp_path, [(0, "attach", "compass"), (0, "attach", "motor1"), (3, "attach", "touch")], name="m"
    )
    env = ArmEnv(schedule=sched)
    td = env.reset()
    td = env.attach("touch")  # fault injection ahead of the schedule
    assert env.action_strings(td) == ["A1 A2 A3"] and td["present"][0, 11]
    _, td = run(env, [0] * 4, td)
    assert env.attached == ["compass", "motor1", "touch"]
    assert "already attached: skipped" in caplog.text
    td = env.detach("motor1")
    assert env.action_strings(td) == [""] and not td["action_mask"].any()
    with pytest.raises(ValueError, match="A1"):
        run(env, [0], td)


def test_rollout_threads_do_not_change_results():
    acts = np.random.default_rng(2).integers(0, 6, size=(8, 16)).tolist()
    out = []
    for nthread in (0, 2):
        env = ArmEnv(batch_size=16, schedule="full", nthread=nthread, seed=1)
        raw, _ = run(env, acts)
        env.close()
        out.append(raw)
    np.testing.assert_array_equal(out[0], out[1])


def test_batch_rollout_and_direct_paths_give_the_same_physics(tmp_path, monkeypatch):
    """B > 1 robots through mujoco.batch (sensors only in a period's last substep), through mujoco.rollout
    (sensors in every substep) and one by one through MjData give bit-identical states and sensordata,
    across a reconfiguration."""
    from curiotorch.envs.arm import stepper

    if stepper.mj_batch is None:
        pytest.skip("MuJoCo < 4.1 has no mujoco.batch")
    entries = [(0, "attach", "compass"), (0, "attach", "motor1"), (0, "attach", "touch"),
               (10, "attach", "motor2"), (10, "attach", "accelerometer")]
    sched = write_schedule(tmp_path, entries, name="paths")
    acts = np.random.default_rng(3).integers(0, 3, size=(24, 3))
    acts[10:] += 3 * (np.arange(14)[:, None] % 2)

    def states(env, actions):
        td, out = env.reset(), []
        for a in actions:
            td["action"] = torch.as_tensor(a, dtype=torch.int64).reshape(env.B)
            td = env.step(td)["next"]
            out.append((env._stepper.state.copy(), td["raw"].numpy().copy()))
        return out

    batched = states(ArmEnv(batch_size=3, seed=4, schedule=sched), acts.tolist())
    monkeypatch.setattr(stepper, "mj_batch", None)
    rolling = ArmEnv(batch_size=3, seed=4, schedule=sched)
    assert not rolling._stepper.batched  # the rollout path runs
    rolled = states(rolling, acts.tolist())
    for (sb, rb), (sr, rr) in zip(batched, rolled, strict=True):
        np.testing.assert_array_equal(sb, sr)
        np.testing.assert_array_equal(rb, rr)
    for b in range(3):
        one = states(ArmEnv(batch_size=1, seed=4 + b, schedule=sched), acts[:, b].tolist())
        for (sb, rb), (s1, r1) in zip(batched, one, strict=True):
            np.testing.assert_array_equal(sb[b], s1[0])
            np.testing.assert_array_equal(rb[b], r1[0])


@pytest.mark.parametrize("b, batched", [(1, True), (3, True), (3, False)])
def test_diverged_physics_stops_with_an_error_not_a_silent_reset(b, batched, monkeypatch, tmp_path):
    """MuJoCo's auto-reset is off: a robot whose state turned non-finite is not put back at its initial pose
    (direct, batch and rollout paths); the read-out names the labels and the step raises."""
    from curiotorch.envs.arm import stepper

    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working folder

    if not batched:
        monkeypatch.setattr(stepper, "mj_batch", None)
    env = ArmEnv(batch_size=b, schedule="full", seed=0)
    td = env.reset()
    env._stepper.state[b - 1, 6:8] = np.nan  # the last robot's velocities
    td["action"] = torch.zeros(b, dtype=torch.int64)
    with pytest.raises(FloatingPointError, match=r"non-finite sensor values .*physics diverged"):
        env.step(td)


def test_no_motor_attached_means_no_action(tmp_path):
    """With every motor detached a robot has no action: the agent chooses −1 (its convention), rand_action
    gives −1, the env steps with it (nothing to command), and −1 is an error while actions are available."""
    from torchrl.envs.utils import check_env_specs

    from curiotorch.agent import CuriousAgent
    from curiotorch.collector import CuriousCollector, time_major

    sched = write_schedule(
        tmp_path,
        [
            (0, "attach", "compass"),
            (0, "attach", "motor1"),
            (10, "detach", "motor1"),
            (20, "attach", "motor1"),
        ],
        steps=30,
        name="nomotor",
    )
    env = ArmEnv(batch_size=2, schedule=sched, seed=0)
    agent = CuriousAgent(batch_size=2, seed=0)
    batch = time_major(next(iter(CuriousCollector(env, agent, frames_per_batch=60, total_frames=60))))
    acts = batch["action"]  # [T, B]
    assert (acts[10:20] == -1).all() and (acts[:10] >= 0).all() and (acts[20:] >= 0).all()
    assert not batch["action_mask"][10:20].any()
    from torchrl.collectors import Collector  # TorchRL's own loop, random policy, through the same period

    collector = Collector(ArmEnv(batch_size=2, schedule=sched), None, frames_per_batch=60, total_frames=60)
    acts = next(iter(collector))["action"]  # [B, T]
    collector.shutdown()
    assert (acts[:, 10:20] == -1).all() and (acts[:, :10] >= 0).all() and (acts[:, 20:] >= 0).all()

    env = env_with(tmp_path, ["compass"], batch_size=2)
    td = env.reset()
    assert env.action_spec.rand().tolist() == [-1, -1] and env.action_spec.is_in(torch.tensor([-1, -1]))
    assert not env.action_spec.is_in(torch.tensor([0, -1]))
    td = env.step(env.rand_action(td))["next"]
    assert td["present"][:, 0].all()
    check_env_specs(env, seed=0)
    with pytest.raises(ValueError, match="not available"):
        env.step(td.set("action", torch.tensor([0, 0])))
    one = env_with(tmp_path, ["compass", "motor1"])
    td = one.reset()
    with pytest.raises(ValueError, match=r"no action \(-1\) chosen, but .* has A1 A2 A3"):
        one.step(td.set("action", torch.tensor([-1])))


def test_b1_live_state_and_shared_outputs_change_no_number():
    """One robot keeps its state in the stepper's MjData between periods (read out only when asked for) and
    ``_step_shared`` hands out the env's own constant tensors: neither changes a value. A run that reads the
    state every step, and one through ``_step_shared``, sense exactly what the plain run senses."""
    def run(read_state: bool, shared: bool) -> list[np.ndarray]:
        env = ArmEnv(batch_size=1, seed=3)
        td = env.reset()
        g = torch.Generator().manual_seed(0)
        out = []
        for i in range(40):
            if i == 20:
                td = env.attach("motor2")  # a reconfiguration by call: the live state is carried over
            a = torch.multinomial(td["action_mask"].float(), 1, generator=g).squeeze(1)
            td.set("action", a)
            td = env._step_shared(td) if shared else env._step(td)
            if read_state:
                env.robot_state(0)  # reads the live state out: the next period sets it again
            out += [td[k].numpy().copy() for k in ("sensation", "raw", "action_mask")]
        live = env._stepper._buf.scratch[0].qpos.copy()  # the state the last period left in the MjData
        assert np.array_equal(env.physics_state()["qpos"][0], live)  # read out, not a stale copy
        out.append(env.robot_state(0)[0])
        return out

    plain = run(False, False)
    for got in (run(True, False), run(False, True)):
        assert all(np.array_equal(x, y) for x, y in zip(got, plain, strict=True))
    shared = ArmEnv(batch_size=1, seed=3)
    td = shared.reset()
    td.set("action", torch.tensor([0]))
    first = shared._step_shared(td)
    first.set("action", torch.tensor([0]))
    second = shared._step_shared(first)
    assert first["present"] is second["present"] and first["sensation"] is not second["sensation"]
    second.set("action", torch.tensor([0]))
    assert shared._step(second)["present"] is not second["present"]  # _step: copies
