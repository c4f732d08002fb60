"""The env contract (docs/interfaces.md) over every shipped env (the arm, the twin, the NXT env against an
emulated brick) and over a robot defined only here (:class:`LampRobot`, a ``ReconfigurableEnv`` built on
the generic hooks): specs keep their shapes across reconfigurations, TorchRL's ``check_env_specs`` passes,
robot b of a batch is the single robot, a state dict resumes exactly, TorchRL's collector runs it, and
``env._target_=`` runs a class from outside curiotorch."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs

from curiotorch import make_env
from curiotorch.envs import ReconfigurableEnv

ROOT = Path(__file__).resolve().parents[1]
FAST = dict(timeout_s=0.2, backoff_s=0.02, backoff_max_s=0.2, down_step_s=0.01)


class LampRobot(ReconfigurableEnv):
    """A robot of its own: a joint driven by A1 (+1) / A2 (−1); at ``plug_at`` steps a light sensor
    appears and with it A3 (hold). Robot b's light has an offset of ``seed + b`` (robots differ)."""

    def __init__(self, batch_size: int = 1, seed: int = 0, plug_at: int = 5, total_steps: int | None = None):
        super().__init__(slots=3, actions=3, batch_size=batch_size,
                         label_ranges={"pos": (-20.0, 20.0), "light": (0.0, 10.0)})
        self.plug_at, self.total_steps = int(plug_at), total_steps
        self.offset = torch.arange(self.B, dtype=torch.float32) + seed
        self._restart()

    def _plugged(self) -> bool:
        return self.step_count >= self.plug_at

    def _read(self):
        values = {"pos": self.pos}
        if self._plugged():
            values["light"] = (self.pos + self.offset) % 10
        return values

    def _available(self):
        return torch.tensor([True, True, self._plugged()])

    def _act(self, action):
        move = torch.where(action == 0, 1.0, torch.where(action == 1, -1.0, 0.0))
        self.pos = (self.pos + move).clamp(-20, 20)

    def _restart(self):
        self.pos = torch.zeros(self.B)

    def _robot_state(self):
        return {"pos": self.pos.clone()}

    def _load_robot_state(self, state):
        self.pos = state["pos"].clone()


@pytest.fixture
def short_schedule(tmp_path):
    """The paper's modules at steps 0, 3, 6, 9 of 40."""
    p = tmp_path / "short.yaml"
    p.write_text("name: short\nsteps: 40\nschedule:\n  - {step: 0, attach: compass}\n"
                 "  - {step: 0, attach: motor1}\n  - {step: 3, attach: accelerometer}\n"
                 "  - {step: 6, attach: motor2}\n  - {step: 9, attach: touch}\n")
    return p


def _quick_port_map():
    import copy

    from curiotorch.envs.nxt.devices import load_yaml

    pm = copy.deepcopy(load_yaml("paper_robot"))
    pm["identify_every"], pm["probe_every"] = 2, 2
    return pm


class Robot:
    """How to build one env of the suite, and what it supports."""

    def __init__(self, name: str, batched: bool, reconfigure) -> None:
        self.name, self.batched, self.reconfigure = name, batched, reconfigure

    def make(self, short, batch_size: int = 1, seed: int = 0):
        if self.name == "toy":
            return LampRobot(batch_size=batch_size, seed=seed, plug_at=4)
        if self.name == "arm":
            return make_env("arm", batch_size=batch_size, seed=seed, schedule=short)
        if self.name == "nxt_twin":
            return make_env("nxt_twin", schedule=short, port_map=_quick_port_map(), **FAST)
        from curiotorch.envs.nxt.emulator import BrickServer

        server = BrickServer(transport="pty").start()
        env = make_env("nxt", port=server.url, control_period=0, **FAST)
        env._test_server = server  # closed with the env (below)
        return env


def _close(env) -> None:
    env.close(raise_if_closed=False)
    server = getattr(env, "_test_server", None)
    if server is not None:
        server.close()


def _unplug_accelerometer(env) -> None:
    env._test_server.brick.inputs[2].device = None  # S3: the emulated brick's accelerometer


ROBOTS = [Robot("toy", True, None), Robot("arm", True, None), Robot("nxt_twin", False, None),
          Robot("nxt", False, _unplug_accelerometer)]


@pytest.fixture(params=ROBOTS, ids=[r.name for r in ROBOTS])
def robot(request):
    return request.param


def _policy(td, g: torch.Generator) -> torch.Tensor:
    """A random available action per robot (−1 where none is)."""
    mask = td["action_mask"]
    scores = torch.rand(mask.shape, generator=g).masked_fill(~mask, -1.0)
    return torch.where(mask.any(1), scores.argmax(1), torch.full_like(scores.argmax(1), -1))


def test_is_a_reconfigurable_env_whose_specs_survive_reconfiguration(robot, short_schedule):
    env = robot.make(short_schedule)
    try:
        assert isinstance(env, ReconfigurableEnv)
        for attr in ("slot_labels", "action_names", "label_ranges", "configuration_name", "step_count"):
            assert hasattr(env, attr), attr
        obs_spec, act_spec = env.observation_spec.clone(), env.full_action_spec.clone()
        td = env.reset()
        names = {env.configuration_name}
        g = torch.Generator().manual_seed(0)
        for t in range(24):
            if t == 6 and robot.reconfigure is not None:
                robot.reconfigure(env)
            out = env.step(td.set("action", _policy(td, g)))
            td = out["next"]
            names.add(env.configuration_name)
            assert env.observation_spec == obs_spec and env.full_action_spec.shape == act_spec.shape
            assert env.observation_spec.is_in(td.select(*env.observation_spec.keys()))
            assert env.action_spec.is_in(out["action"])
            # the strings take an observation and a step's output (whose "next" holds the same one)
            assert env.sensation_strings(td) == env.sensation_strings(out.exclude(*td.keys()))
            assert env.action_strings(td) == env.action_strings(out.exclude(*td.keys()))
        assert len(names) > 1, names  # the run crossed a reconfiguration
        assert env.step_count == 24
        check_env_specs(env)
    finally:
        _close(env)


def test_torchrl_collector_runs_it(robot, short_schedule):
    env = robot.make(short_schedule)
    try:
        b = env.batch_size[0]
        collector = Collector(env, None, frames_per_batch=4 * b, total_frames=12 * b)
        batches = list(collector)
        collector.shutdown()
        assert len(batches) == 3
        for batch in batches:
            assert batch.batch_size == torch.Size([b, 4])
            assert batch["next", "sensation"].shape == (b, 4, env.C)
            mask = batch["action_mask"]
            a = batch["action"]
            ok = mask.gather(-1, a.clamp(min=0).unsqueeze(-1)).squeeze(-1) | (~mask.any(-1) & (a == -1))
            assert ok.all()  # TorchRL's random policy follows the live mask
    finally:
        _close(env)


def test_robot_b_of_a_batch_is_the_single_robot(robot, short_schedule):
    if not robot.batched:
        pytest.skip(f"{robot.name} drives one robot (batch_size 1)")
    batch = robot.make(short_schedule, batch_size=3, seed=5)
    singles = [robot.make(short_schedule, batch_size=1, seed=5 + b) for b in range(3)]
    try:
        td = batch.reset()
        tds = [s.reset() for s in singles]
        g = torch.Generator().manual_seed(1)
        for _ in range(12):
            action = _policy(td, g)
            td = batch.step(td.set("action", action))["next"]
            tds = [s.step(o.set("action", action[b : b + 1]))["next"]
                   for b, (s, o) in enumerate(zip(singles, tds, strict=True))]
            for b, o in enumerate(tds):
                for key in ("sensation", "present", "raw", "action_mask"):
                    assert torch.equal(td[key][b], o[key][0]), (key, b)
    finally:
        for e in (batch, *singles):
            _close(e)


def test_state_dict_resumes_exactly(robot, short_schedule):
    env = robot.make(short_schedule)
    other = None
    try:
        g = torch.Generator().manual_seed(2)
        td = env.reset()
        for _ in range(7):
            td = env.step(td.set("action", _policy(td, g)))["next"]
        buf = io.BytesIO()
        torch.save(env.state_dict(), buf)
        buf.seek(0)
        state = torch.load(buf, weights_only=True)
        other = robot.make(short_schedule)
        other.reset()
        other.load_state_dict(state)
        assert other.step_count == env.step_count == 7
        assert other.slot_labels == env.slot_labels
        assert other.configuration_names == env.configuration_names
        if robot.name in ("nxt", "nxt_twin"):
            # the brick is the world: its devices are detected again, not restored (docs/nxt.md); the
            # twin's arm behind the brick is restored exactly
            if robot.name == "nxt_twin":
                mine, theirs = env.arm.state_dict(), other.arm.state_dict()
                for key in ("state", "cmd", "qpos", "qvel", "time"):
                    assert torch.equal(mine[key], theirs[key]), key
                assert mine["noise"] == theirs["noise"] and mine["attached"] == theirs["attached"]
            td2 = other.observe()
            other.step(td2.set("action", _policy(td2, g)))
            assert other.step_count == 8
            return
        td2 = td.clone()
        for a in [_policy(td, g) for _ in range(6)]:
            td = env.step(td.set("action", a))["next"]
            td2 = other.step(td2.set("action", a))["next"]
            for key in ("sensation", "present", "raw", "action_mask", "configuration"):
                assert torch.equal(td[key], td2[key]), key
    finally:
        _close(env)
        if other is not None:
            _close(other)


def test_generic_step_refuses_an_unavailable_action_in_one_line():
    env = LampRobot(batch_size=2, plug_at=100)
    td = env.reset()
    with pytest.raises(ValueError, match=r"robot 1: action A3 is not available .* available: A1 A2"):
        env.step(td.set("action", torch.tensor([0, 2])))
    with pytest.raises(ValueError, match="no declared range"):
        class NoRange(LampRobot):
            def _read(self):
                return {"mystery": 1.0}

        NoRange().reset()


def test_an_env_class_outside_curiotorch_runs_from_the_command_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT)])}
    cmd = [sys.executable, "-m", "curiotorch.train", "env._target_=test_env_contract.LampRobot",
           "env.plug_at=20", "steps=50", "logging=minimal", f"runs_dir={tmp_path}", "name=lamp"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    from omegaconf import OmegaConf

    saved = OmegaConf.load(tmp_path / "lamp" / "config.yaml").env
    assert saved == {"_target_": "test_env_contract.LampRobot", "name": "LampRobot", "plug_at": 20}
    metrics = (tmp_path / "lamp" / "metrics.json").read_text()
    assert '"light"' in metrics  # the sensor that appeared at step 20 reached the agent
    bad = subprocess.run([*cmd[:4], "env.plug_ta=20", "steps=5"], env=env, capture_output=True, text=True,
                         timeout=300, check=False)
    assert bad.returncode == 2
    assert "unknown key 'env.plug_ta' for env test_env_contract.LampRobot; valid keys:" in bad.stderr
    assert "plug_at" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_every_env_config_names_a_reconfigurable_env_class():
    from curiotorch.config import compose, group_options
    from curiotorch.envs.registry import env_class

    for option in group_options("env"):
        cfg = compose([f"env={option}"])
        cls = env_class(cfg.env)
        assert isinstance(cls, type) and issubclass(cls, ReconfigurableEnv), option
        # the name names the same robot through the registry (the class, or its factory beside it)
        by_name = env_class({"name": cfg.env.name})
        assert by_name is cls or by_name.__module__ == cls.__module__, option
