"""The NXT env against the emulated brick over a pty and socket:// (docs/interfaces.md contract)."""

import copy
import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from curiotorch import make_env
from curiotorch.agent import CuriousAgent
from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.devices import PortMapError, load_yaml
from curiotorch.envs.nxt.emulator import BrickServer, EmulatedBrick, Faults
from curiotorch.sensation import parse_actions, parse_sensation

PAPER = load_yaml("paper_robot")
FAST = dict(timeout_s=0.1, backoff_s=0.02, backoff_max_s=0.2, down_step_s=0.01, control_period=0)


def port_map(**changes):
    pm = copy.deepcopy(PAPER)
    pm.update(changes)
    return pm


@pytest.fixture(params=["pty", "tcp"])
def server(request):
    with BrickServer(transport=request.param, latency_s=0.001) as srv:
        yield srv


def run(env, td, steps, policy=None):
    """Step with random available actions; returns the list of step outputs."""
    out = []
    for _ in range(steps):
        td = env.rand_action(td) if policy is None else policy(td)
        td = env.step(td)["next"]
        out.append(td)
    return td, out


def run_until(env, td, found, max_steps=400, policy=None):
    """Step (random available actions by default) until ``found()``. A probe pulse lasts ~50 ms and a stall
    counts once the encoder should have turned 2 degrees, both in wall-clock time, so how many unpaced steps
    a detection spans depends on the machine's step rate, not on a count the test could fix."""
    for _ in range(max_steps):
        td = env.step(env.rand_action(td) if policy is None else policy(td))["next"]
        if found():
            return td
    raise AssertionError(f"not found within {max_steps} steps: {env.configuration_name}")


def test_contract_over_pty_and_socket(server):
    with make_env("nxt", port=server.url, **FAST) as env:
        assert env.batch_size == torch.Size([1])
        C, M = env.n_slots, env.n_actions
        assert (C, M) == (16, 9) and env.action_names == [f"A{i}" for i in range(1, 10)]
        td = env.reset()
        assert env.configuration_name == "motor1+motor2+compass+accel"
        # the paper's labels have reserved slots in the simulated arm's order; ad1 not seen yet
        assert env.slot_labels[:12] == ["degs", "speed4", "mov4", "xa", "ya", "za", "xt", "yt", "zt",
                                        "speed5", "mov5", None]
        assert env.action_strings(td) == ["A1 A2 A3 A4 A5 A6"]
        assert env.label_ranges["degs"] == (0.0, 359.0) and env.label_ranges["ad1"] == (0.0, 1023.0)
        assert env.action_meanings()[:4] == ["motor1 forward", "motor1 backward", "motor1 stop",
                                             "motor2 forward"]
        check_env_specs(env)
        td = env.reset()
        td, outs = run(env, td, 25)
        assert env.step_count == 25
        for o in outs:
            assert o["link_up"].all() and o["reward"].shape == (1, 1) and not o["done"].any()
            s = parse_sensation(env.sensation_strings(o)[0])
            assert set(s) >= {"degs", "speed4", "mov4", "xa", "ya", "za", "xt", "yt", "zt", "speed5", "mov5"}
            assert 0 <= s["degs"] <= 359 and s["speed4"] == 180 and s["mov4"] in (0, 1)
            assert s["xt"] == math.floor(s["xa"] / 4)
            assert ((o["sensation"] >= 0) & (o["sensation"] <= 1)).all()
            assert (o["sensation"][~o["present"]] == 0).all() and (o["raw"][~o["present"]] == 0).all()
            assert parse_actions(env.action_strings(o)[0]) == ["A1", "A2", "A3", "A4", "A5", "A6"]
        # the turntable really turns the compass: forward for a while changes the heading
        forward = run(env, td, 8, lambda t: t.set("action", torch.tensor([0])))[1]
        heading = [float(o["raw"][0, 0]) for o in forward]
        assert len(set(heading)) > 1
        rollout = env.rollout(5)
        assert rollout["next", "sensation"].shape == (1, 5, 16)


def test_unavailable_action_raises_naming_it(server):
    with make_env("nxt", port=server.url, **FAST) as env:
        td = env.reset()
        with pytest.raises(ValueError, match=r"action A7 is not available now; available: \['A1'"):
            env.step(td.set("action", torch.tensor([6])))
        for _ in range(50):
            assert env.rand_action(td)["action"].item() < 6


def test_plug_unplug_is_a_reconfiguration():
    pm = port_map(identify_every=2, probe_every=3)
    with BrickServer(transport="pty", latency_s=0.001) as srv, \
            make_env("nxt", port=srv.url, port_map=pm, slots=24, **FAST) as env:
        brick = srv.brick
        brick.touch_angle_deg = 1e9  # the touch sensor stays released (so configurations compare)
        td = env.reset()
        spec_clone = env.action_spec.clone()  # as RandomPolicy holds it inside a Collector
        c0 = int(td["configuration"])
        xa = env.slot_labels.index("xa")
        brick.unplug(2)  # accelerometer off S3
        td, _ = run(env, td, 3)
        assert not td["present"][0, xa] and "accel" not in env.configuration_name
        c1 = int(td["configuration"])
        assert c1 != c0
        brick.plug(2, "accelerometer")  # believed after confirm_reads (3) identity reads
        td, _ = run(env, td, 4)
        assert td["present"][0, xa] and int(td["configuration"]) == c0  # same labels, same slots
        brick.plug(3, "ultrasonic")  # a new device on the free port gets its own labels
        td, _ = run(env, td, 5)
        assert "us4" in env.slot_labels and td["present"][0, env.slot_labels.index("us4")]
        assert env.configuration_name.endswith("ultrasonic@S4")
        brick.unplug(1)
        brick.plug(1, "accelerometer")  # another kind on the compass's port
        td, _ = run(env, td, 5)
        assert not td["present"][0, env.slot_labels.index("degs")]
        assert "xa2" in env.slot_labels and "accelerometer@S2" in env.configuration_name
        # a motor plugged into C is found by a probe pulse; its actions A7-A9 appear
        brick.plug_motor(2)  # confirm_reads (3) probes in a row must move it
        td = run_until(env, td, lambda: "motor3" in env.configuration_name)
        assert td["action_mask"][0].all()  # its actions and its labels appear at the same step
        assert "speed3" in env.slot_labels and td["present"][0, env.slot_labels.index("speed3")]
        # a motor pulled out is noticed when powered and the encoder stays still
        brick.unplug_motor(1)
        td = run_until(env, td, lambda: "motor2" not in env.configuration_name,
                       policy=lambda t: t.set("action", torch.tensor([3 if t["action_mask"][0, 3] else 0])))
        assert not td["action_mask"][0, 3:6].any() and td["action_mask"][0, :3].all()
        assert all(spec_clone.rand().item() not in (3, 4, 5) for _ in range(30))
        assert not td["present"][0, env.slot_labels.index("speed5")]
        assert env.slot_labels.count(None) == 24 - len([x for x in env.slot_labels if x])


def test_touch_first_press_and_operator_declared():
    with BrickServer(transport="pty", latency_s=0.001) as srv, make_env("nxt", port=srv.url, **FAST) as env:
        td = env.reset()
        assert "ad1" not in env.slot_labels  # released touch reads like an empty port
        srv.brick.advance = lambda now: None
        srv.brick.inputs[0].device.pressed = True
        td, _ = run(env, td, 4)  # believed after confirm_reads (3) pressed reads
        i = env.slot_labels.index("ad1")
        assert td["present"][0, i] and td["raw"][0, i] < 600 and "touch" in env.configuration_name
        with pytest.raises(ValueError, match="detect: first_press"):
            env.detach("touch")
    pm = port_map()
    pm["sensors"]["S1"]["detect"] = "operator"
    with BrickServer(transport="pty", latency_s=0.001) as srv, \
            make_env("nxt", port=srv.url, port_map=pm, **FAST) as env:
        srv.brick.touch_angle_deg = 1e9  # released whatever the arm does (a loaded machine steps slowly)
        td = env.reset()
        env.attach("touch")
        td, _ = run(env, td, 1)
        i = env.slot_labels.index("ad1")
        assert td["present"][0, i] and td["raw"][0, i] == 1023
        env.detach("touch")
        td, _ = run(env, td, 1)
        assert not td["present"][0, env.slot_labels.index("ad1")]
        with pytest.raises(ValueError, match="detected"):
            env.attach("compass")


def test_motors_stopped_on_close_and_on_error(server):
    env = make_env("nxt", port=server.url, **FAST)
    td = env.reset()
    env.step(td.set("action", torch.tensor([0])))
    env.step(td.set("action", torch.tensor([4])))
    assert server.brick.motors[0].power > 0 and server.brick.motors[1].power < 0
    env.close()
    assert all(m.power == 0 and not m.running() for m in server.brick.motors)
    assert not env.link.up
    with pytest.raises(RuntimeError, match="closed"):
        env.step(td)
    env = make_env("nxt", port=server.url, **FAST)
    td = env.reset()
    env.step(td.set("action", torch.tensor([0])))

    def interrupted():
        raise KeyboardInterrupt

    env.devices.poll = interrupted
    with pytest.raises(KeyboardInterrupt):
        env.step(td.set("action", torch.tensor([0])))
    import time

    time.sleep(0.05)
    assert server.brick.motors[0].power == 0
    env.close()


@pytest.mark.parametrize("kind,transport", [("drop", "pty"), ("corrupt", "tcp"), ("stall", "pty"),
                                            ("disconnect", "tcp"), ("disconnect", "pty")])
def test_faults_during_a_run(kind, transport):
    """Each fault kind during a run with the real agent: the run completes and reconnects, link-down steps
    are marked and not faked, no weight is non-finite and the agent's learned state is kept."""
    rate = 0.002 if kind in ("stall", "disconnect") else 0.01
    faults = Faults(script={n: kind for n in (60, 200)}, rates={kind: rate}, seed=1, stall_s=0.25,
                    disconnect_s=0.6)
    agent = CuriousAgent(batch_size=1, seed=0)
    with BrickServer(transport=transport, latency_s=0.001, faults=faults) as srv, \
            make_env("nxt", port=srv.url, **FAST) as env:
        td = env.reset()
        steps, down = 0, 0
        labels_before = None

        def step(td):
            nonlocal steps, down
            out = agent.step(td["sensation"], td["present"], env.slot_labels, td["action_mask"],
                             env.action_names)
            nxt = env.step(td.set("action", out.action))["next"]
            if not nxt["link_up"].all():
                down += 1
                assert not nxt["present"].any() and (nxt["sensation"] == 0).all() and (nxt["raw"] == 0).all()
                assert nxt["action_mask"].any()  # the agent can still choose
                assert env.sensation_strings(nxt) == ["S()"]
            steps += 1
            assert steps < 400
            return nxt

        while steps < 60 or srv.injected[kind] < 2:
            td = step(td)
            if steps == 20:
                labels_before = list(agent.labels.names)
        srv.faults.rates = {}
        while not td["link_up"].all():
            td = step(td)
        for _ in range(3):
            td = step(td)
            assert td["link_up"].all()
        assert env.step_count == steps and agent.t == steps and srv.injected[kind] >= 2
        assert td["present"].sum() >= 11  # everything re-identified after the faults
        sd = agent.state_dict()
        tensors = [*sd["novelty"].values(), *sd["network"].values()]
        assert all(torch.isfinite(t).all() for t in tensors if t.is_floating_point())
        assert agent.labels.names[: len(labels_before)] == labels_before  # learned state kept
        assert any(t.abs().sum() > 0 for t in sd["network"].values() if t.is_floating_point())
        if kind == "disconnect":  # a dropped TCP connection is reopened within the step: no step lost;
            # a silent pty (out of range for 0.6 s) outlasts a step's reconnect time: steps marked down
            assert env.link.stats.reconnects >= 1 and (down == 0 if transport == "tcp" else down >= 1)


def test_errors_are_clear():
    with pytest.raises(ValueError, match="rfcomm"):
        make_env("nxt")
    with pytest.raises(ConnectionError, match="/dev/nonexistent"):
        make_env("nxt", port="/dev/nonexistent", timeout_s=0.05)
    with BrickServer(transport="pty", latency_s=0.0) as srv:
        with pytest.raises(ValueError, match="batch_size must be 1"):
            make_env("nxt", port=srv.url, batch_size=4)
        with pytest.raises(PortMapError, match="unknown keys"):
            make_env("nxt", port=srv.url, port_map=port_map(identfy_every=3))
        bad = port_map()
        bad["sensors"]["S5"] = {"kind": "touch"}
        with pytest.raises(PortMapError, match="S5"):
            make_env("nxt", port=srv.url, port_map=bad)


def test_slot_capacity_overflow_is_logged_not_fatal(caplog):
    with BrickServer(transport="pty", latency_s=0.0) as srv, \
            make_env("nxt", port=srv.url, slots=6, port_map=port_map(reserve_slots=[]), **FAST) as env:
        td = env.reset()
        assert None not in env.slot_labels and len(env.slot_labels) == 6
        td, _ = run(env, td, 2)
        assert td["present"].all() and "no free slot" in caplog.text


def test_state_dict_round_trip():
    with BrickServer(transport="pty", latency_s=0.0) as srv:
        with make_env("nxt", port=srv.url, **FAST) as env:
            td = env.reset()
            run(env, td, 3)
            sd = env.state_dict()
        srv.brick.plug(3, "ultrasonic")
        with make_env("nxt", port=srv.url, **FAST) as env2:
            env2.load_state_dict(sd)
            td = env2.reset()
            assert env2.slot_labels[:11] == sd["slot_labels"][:11]
            assert env2.slot_labels[12] == "us4"


def test_brick_emulator_direct_stop_all_opcode():
    b = EmulatedBrick()
    b.handle(lcp.set_output_state(0, 40))
    b.handle(lcp.set_output_state(lcp.OUT_ALL, 0, lcp.MOTORON | lcp.BRAKE, lcp.REG_IDLE, 0, lcp.RUN_RUNNING))
    assert all(m.power == 0 for m in b.motors)


def test_action_slots_follow_port_order():
    brick = EmulatedBrick(motors=(False, True, False))  # only the arm motor (B) at start
    with BrickServer(brick, transport="pty", latency_s=0.0) as srv, \
            make_env("nxt", port=srv.url, **FAST) as env:
        td = env.reset()
        assert env.action_strings(td) == ["A4 A5 A6"] and env.configuration_name.startswith("motor2")
        with pytest.raises(ValueError, match="reserve_slots"):
            make_env("nxt", port=srv.url, slots=4, **FAST)
    brick = EmulatedBrick(motors=(False, True, False))
    pm = port_map(action_slots="appearance")
    with BrickServer(brick, transport="pty", latency_s=0.0) as srv, \
            make_env("nxt", port=srv.url, port_map=pm, **FAST) as env:
        assert env.action_strings(env.reset()) == ["A1 A2 A3"]


def test_no_motor_plugged_means_no_action():
    """No motor plugged in: the agent's −1 (and rand_action's) polls without commanding; a motor action is
    an error; once a motor is plugged its actions come back."""
    brick = EmulatedBrick(motors=(False, False, False))
    with (
        BrickServer(brick, transport="pty", latency_s=0.0) as srv,
        make_env("nxt", port=srv.url, **FAST) as env,
    ):
        td = env.reset()
        assert not td["action_mask"].any() and env.rand_action(td)["action"].tolist() == [-1]
        agent = CuriousAgent(batch_size=1, seed=0)
        for _ in range(3):
            out = agent.step(
                td["sensation"], td["present"], env.slot_labels, td["action_mask"], env.action_names
            )
            assert out.action.tolist() == [-1]
            td = env.step(td.set("action", out.action))["next"]
        assert td["present"].any() and env.step_count == 3
        with pytest.raises(ValueError, match="not available"):
            env.step(td.set("action", torch.tensor([0])))
        brick.plug_motor(0)
        td = run_until(env, td, lambda: "motor1" in env.configuration_name)
        assert td["action_mask"][0, :3].all() and not td["action_mask"][0, 3:].any()
