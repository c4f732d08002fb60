"""The twin: the MuJoCo arm behind an emulated brick, driven through the LCP byte path."""

import copy

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from curiotorch import make_env
from curiotorch.envs.nxt.devices import load_yaml
from curiotorch.envs.nxt.emulator import BrickServer, Faults

FAST = dict(timeout_s=0.2, backoff_s=0.02, backoff_max_s=0.2, down_step_s=0.01)


def quick_port_map():
    pm = copy.deepcopy(load_yaml("paper_robot"))
    pm["identify_every"], pm["probe_every"] = 4, 4
    return pm


@pytest.fixture
def short_paper(tmp_path):
    """The paper's schedule compressed 100x (modules at 20, 40, 60 of 80 steps)."""
    p = tmp_path / "short_paper.yaml"
    p.write_text(
        "name: short_paper\nsteps: 80\nschedule:\n"
        "  - {step: 0, attach: compass}\n  - {step: 0, attach: motor1}\n"
        "  - {step: 20, attach: accelerometer}\n  - {step: 40, attach: motor2}\n"
        "  - {step: 60, attach: touch}\n"
    )
    return p


def test_twin_runs_the_schedule_through_the_byte_path(short_paper):
    with make_env("nxt_twin", schedule=short_paper, port_map=quick_port_map(), **FAST) as env:
        assert env.total_steps == 80
        td = env.reset()
        assert env.configuration_name == "motor1+compass" and env.action_strings(td) == ["A1 A2 A3"]
        names, first_seen = [], {}
        g = torch.Generator().manual_seed(0)
        rt0 = env.link.stats.round_trips
        for t in range(1, 81):
            avail = td["action_mask"][0].nonzero().flatten()
            td = env.step(td.set("action", avail[torch.randint(len(avail), (1,), generator=g)]))["next"]
            assert td["link_up"].all()
            s = env.sensation_strings(td)[0]
            for label in ("xa", "speed5", "ad1"):
                if f"({label}:" in s:
                    first_seen.setdefault(label, t)
            # the brick's readings are the arm's values after the same step, through register bytes
            arm = dict(zip(env.arm.slot_labels, env.brick.td["raw"][0].tolist(), strict=True))
            raw = dict(zip(env.slot_labels, td["raw"][0].tolist(), strict=False))
            for label in ("degs", "xa", "ya", "za", "ad1"):
                if label in raw and td["present"][0, env.slot_labels.index(label)]:
                    assert raw[label] == arm[label], (t, label)
            if env.configuration_name not in names:
                names.append(env.configuration_name)
        assert env.arm.step_count == env.step_count == 80
        assert 20 <= first_seen["xa"] <= 25  # identified within identify_every steps
        assert 41 <= first_seen["speed5"] <= 50  # found by a probe pulse
        assert 60 <= first_seen["ad1"] <= 61  # declared when the arm's schedule attaches it
        assert names == ["motor1+compass", "motor1+compass+accel", "motor1+compass+accel+motor2",
                         "motor1+compass+accel+motor2+touch"]
        assert env.action_strings(td) == ["A1 A2 A3 A4 A5 A6"]
        assert env.slot_labels[:12] == env.arm.slot_labels  # same slots as in simulation
        assert (env.link.stats.round_trips - rt0) / 80 < 7
    assert all(m.power == 0 for m in env.brick.motors)  # motors stopped on exit


def test_twin_attach_detach_and_state(short_paper):
    pm = quick_port_map()
    with make_env("nxt_twin", schedule=short_paper, port_map=pm, transport="tcp", **FAST) as env:
        check_env_specs(env)  # a 3-step rollout: the arm moves 3 steps
        td = env.reset()
        env.attach("accelerometer")
        env.attach("touch")
        td = env.step(env.rand_action(td))["next"]
        for _ in range(8):  # identified, then believed after confirm_reads (3) reads
            td = env.step(env.rand_action(td))["next"]
        assert "accel" in env.configuration_name and "touch" in env.configuration_name
        env.detach("accelerometer")
        td = env.step(env.rand_action(td))["next"]
        assert not td["present"][0, env.slot_labels.index("xa")]
        sd = env.state_dict()
        assert sd["arm"]["step_count"] == env.arm.step_count == env.step_count == 10
    with make_env("nxt_twin", schedule=short_paper, port_map=quick_port_map(), **FAST) as env2:
        env2.load_state_dict(sd)
        assert env2.arm.step_count == 10 and env2.step_count == 10
        assert env2.arm.attached == sd["arm"]["attached"]
        td = env2.observe()
        assert env2.action_strings(td) == ["A1 A2 A3"]
        td = env2.step(env2.rand_action(td))["next"]
        assert env2.arm.step_count == 11 and env2.step_count == 11
        env2.reset()
        assert env2.arm.step_count == 0 and env2.arm.attached == ["compass", "motor1"]


def test_twin_survives_a_disconnect(short_paper):
    faults = Faults(script={150: "disconnect", 400: "drop"})
    with make_env("nxt_twin", schedule=short_paper, transport="tcp", faults=faults, **FAST) as env:
        td = env.reset()
        down = 0
        for _ in range(60):
            td = env.step(env.rand_action(td))["next"]
            down += int(not td["link_up"].all())
        assert env.server.injected["disconnect"] == 1 and env.link.stats.reconnects == 1
        assert down == 0 and env.arm.step_count == 60  # the connection is reopened within the step
        assert td["link_up"].all()


def test_twin_rejects_batches():
    with pytest.raises(ValueError, match="batch_size must be 1"):
        make_env("nxt_twin", batch_size=2)


@pytest.mark.slow
def test_twin_full_paper_schedule():
    """The paper's 10 000-step experiment end to end through the byte path, with the real agent (~2 min)."""
    from curiotorch.agent import CuriousAgent

    agent = CuriousAgent(batch_size=1, seed=0)
    first = {}
    with make_env("nxt_twin", **FAST) as env:
        td = env.reset()
        for t in range(1, env.total_steps + 1):
            out = agent.step(td["sensation"], td["present"], env.slot_labels, td["action_mask"],
                             env.action_names)
            td = env.step(td.set("action", out.action))["next"]
            assert td["link_up"].all()
            for key in ("xa", "speed5", "ad1"):
                seen = key in env.slot_labels and td["present"][0, env.slot_labels.index(key)]
                if key not in first and seen:
                    first[key] = t
        assert env.configuration_name == "motor1+compass+accel+motor2+touch"
        assert env.arm.step_count == 10000 and agent.t == 10000
        assert 2000 <= first["xa"] <= 2010 and 4000 < first["speed5"] <= 4025 and 6000 <= first["ad1"] <= 6001
        assert len(agent.actions) == 6 and len(agent.labels) == 12


@pytest.mark.slow
def test_nxt_env_at_bluetooth_latency():
    """30 ms per reply as over Bluetooth: the paper's robot still steps at >= 4 Hz (unpaced: the link's
    capacity, not the control period)."""
    import time

    pm = copy.deepcopy(load_yaml("paper_robot"))
    pm["sensors"]["S1"]["detect"] = "declared"
    with BrickServer(transport="pty", latency_s=0.03) as srv, \
            make_env("nxt", port=srv.url, port_map=pm, control_period=0) as env:
        td = env.reset()
        t = time.perf_counter()
        for _ in range(30):
            td = env.step(env.rand_action(td))["next"]
        assert 30 / (time.perf_counter() - t) >= 4.0
        assert int(td["present"].sum()) == 12


def test_corrupted_replies_invent_no_motor(short_paper):
    """5 % corrupted reply bytes: the second motor appears only once the arm's schedule attaches it
    (it used to appear as a phantom thousands of steps early), and no other device flickers."""
    faults = {"rates": {"corrupt": 0.05}, "seed": 2}
    with make_env("nxt_twin", schedule=short_paper, port_map=quick_port_map(), faults=faults, **FAST) as env:
        td = env.reset()
        names = []
        for t in range(1, 81):
            td = env.step(env.rand_action(td))["next"]
            if t < 40:
                assert not td["action_mask"][0, 3:].any() and "motor2" not in env.configuration_name, t
            if env.configuration_name not in names:
                names.append(env.configuration_name)
        # How many replies 80 steps need depends on the time-outs the faults cause (and so on the machine's
        # load): 5 % of them gave 18 to 30+ corrupted replies; what matters is that corruption reached the
        # device layer (implausible readings) and invented nothing.
        assert env.server.injected["corrupt"] >= 10 and env.devices.implausible > 0
        assert names == ["motor1+compass", "motor1+compass+accel", "motor1+compass+accel+motor2",
                         "motor1+compass+accel+motor2+touch"]
