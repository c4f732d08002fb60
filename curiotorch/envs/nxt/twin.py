"""The twin: an emulated NXT brick whose devices are the MuJoCo arm, driven through the real byte path.

``make_env("nxt_twin")`` builds the simulated arm (:class:`curiotorch.envs.arm.ArmEnv`, its reconfiguration
schedule included) behind a :class:`TwinBrick` served over a pty (or ``socket://``), and an
:class:`~curiotorch.envs.nxt.env.NXTEnv` that talks to it with the same codec, resource manager and device
manager as a real brick (paper §2.1, §4.1). So the paper's experiment runs end to end through LCP bytes:

- the compass (S2), accelerometer (S3) and touch sensor (S1) answer with the arm's ``degs``,
  ``xa ya za`` and ``ad1`` in their registers / A/D value, and exist on the brick only while the arm has
  the module attached (so the device manager *detects* them);
- the motors' encoders are the arm's ``turn`` and ``crank`` joints (degrees); the motor commands the brick
  decodes (sign of the power) drive the arm's ``motor1`` (port A) and ``motor2`` (port B), and a motor is
  plugged in only while the arm has it attached (found by the device manager's probe pulse);
- the arm advances one control period (``control_period``, default the arm's 0.7 s of simulated time;
  ``env.control_period`` and the ``step_time`` key report it) per agent step, when the first read (any
  telegram other than a motor command or keep-alive) of the step arrives: byte order guarantees the
  brick has already decoded the step's motor command, and every sensor value of the step comes from the
  advanced arm.

Differences from a real brick, by design: the turntable motor A is declared present (``detect: always``;
the arm cannot be stepped outside the agent's steps, so a probe at start could not move it); the touch
sensor is ``detect: operator`` and is declared when the arm's schedule attaches it (one step later than the
arm, as an analog sensor cannot be detected); a probe pulse or a tacho limit runs for the whole control
period. A step none of whose reads reaches the brick (link down under fault injection) does not step the
arm. The twin's brick has its own clock (the arm's), so steps are not paced in wall-clock time
(``realtime=False``; ``realtime=True`` paces them too), and the device manager judges encoder counts by
that clock. ``reset()`` restarts the arm's run (as ``ArmEnv.reset``), so ``env.step_count`` and the arm's
schedule stay aligned.
"""

from __future__ import annotations

import contextlib
import copy
import math
from pathlib import Path
from typing import Any

import torch

from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.devices import load_yaml
from curiotorch.envs.nxt.emulator import Accelerometer, BrickServer, Compass, EmulatedBrick, Faults, Touch
from curiotorch.envs.nxt.env import NXTEnv
from curiotorch.envs.nxt.link import LinkDown

# arm module -> (output port, joint of the paper's arm); the twin reads each motor's joint from the arm's
# model (motor_joints), so a variant of the arm with other joints needs no entry here
MOTOR_PORTS = {"motor1": (0, "turn"), "motor2": (1, "crank")}
SENSOR_PORTS = {"touch": 0, "compass": 1, "accelerometer": 2}  # arm module -> input port
_CMD = {"forward": 1.0, "backward": -1.0, "stop": 0.0}
_COMMANDS = (lcp.SETOUTPUTSTATE, lcp.KEEPALIVE)  # telegrams that may precede a step's first read


class _ArmTouch(Touch):
    def __init__(self) -> None:
        super().__init__()
        self.value = 1023

    def raw(self) -> int:
        return self.value


class TwinBrick(EmulatedBrick):
    """An :class:`EmulatedBrick` whose world is an ``ArmEnv`` with batch size 1 (see the module docstring)."""

    def __init__(self, arm: Any, **kwargs: Any) -> None:
        super().__init__(devices={}, motors=(False, False, False), **kwargs)
        if tuple(arm.batch_size) != (1,):
            raise ValueError("the twin drives one arm: ArmEnv batch_size must be 1")
        self.arm = arm
        cat = arm.catalogue.modules
        self.arm_motors = [m for m in cat if cat[m].motor is not None]
        unknown = set(self.arm_motors) - set(MOTOR_PORTS)
        if unknown:
            raise ValueError(f"the twin maps arm motors {sorted(MOTOR_PORTS)} to ports A, B; not {unknown}")
        self.motor_joints = motor_joints(arm)
        self.arm_cmd = dict.fromkeys(self.arm_motors, "stop")
        self.step_pending = False
        self.arm_steps = 0
        self.td = arm.reset()
        self.sync()

    def begin_step(self) -> None:
        """Mark an agent step: the arm advances at the next reply-wanted request."""
        with self.lock:
            self.step_pending = True

    def handle(self, telegram: bytes) -> bytes | None:
        with self.lock:
            if self.step_pending and len(telegram) >= 2 and telegram[1] not in _COMMANDS:
                self.step_pending = False  # the step's motor command is in: advance before any read
                self._step_arm()
            return super().handle(telegram)

    def advance(self, now: float) -> None:
        self.last_time = now  # the world is the arm: nothing integrates in wall-clock time

    def _wanted(self, module: str) -> str:
        m = self.motors[MOTOR_PORTS[module][0]]
        if not m.running():
            return "stop"
        return "forward" if m.power > 0 else "backward"

    def _action(self, module: str, direction: str) -> int:
        k = self.arm_motors.index(module)
        return 3 * k + self.arm.catalogue.modules[module].motor.actions.index(direction)

    def _step_arm(self) -> None:
        attached = [m for m in self.arm_motors if m in self.arm.attached]
        for m in self.arm_motors:
            if m not in attached:
                self.arm_cmd[m] = "stop"  # a detached motor forgets its command (as in the arm)
        if not attached:
            raise RuntimeError("the arm has no motor attached: it cannot be stepped")
        changed = [m for m in attached if self._wanted(m) != self.arm_cmd[m]]
        if len(changed) > 1:  # more than one command changed: set the others through the arm's state
            sd = self.arm.state_dict()
            for m in changed[:-1]:
                sd["cmd"][0, self.arm_motors.index(m)] = _CMD[self._wanted(m)]
                self.arm_cmd[m] = self._wanted(m)
            self.arm.load_state_dict(sd)
        module = changed[-1] if changed else attached[0]
        direction = self._wanted(module) if changed else self.arm_cmd[module]
        td = self.td.clone()
        td.set("action", torch.tensor([self._action(module, direction)]))
        self.td = self.arm.step(td)["next"]
        self.arm_cmd[module] = direction
        self.arm_steps += 1
        self.sync()

    def sync(self) -> None:
        """Plug, unplug and set the brick's devices from the arm's modules and latest observation."""
        with self.lock:
            attached = set(self.arm.attached)
            labels = self.arm.slot_labels
            raw = self.td.get("raw")[0].tolist()
            present = self.td.get("present")[0].tolist()
            value = {lab: v for lab, v, p in zip(labels, raw, present, strict=True) if lab and p}
            for module, port in SENSOR_PORTS.items():
                dev = self.inputs[port].device
                if module not in attached:
                    self.inputs[port].device = None
                    continue
                if module == "compass":
                    dev = dev if isinstance(dev, Compass) else Compass()
                    dev.heading = value.get("degs", dev.heading)
                elif module == "accelerometer":
                    dev = dev if isinstance(dev, Accelerometer) else Accelerometer()
                    dev.counts = tuple(value.get(k, c) for k, c in zip(("xa", "ya", "za"), dev.counts,
                                                                       strict=True))
                else:
                    dev = dev if isinstance(dev, _ArmTouch) else _ArmTouch()
                    dev.value = round(value.get("ad1", dev.value))
                self.inputs[port].device = dev
            for module, (port, _) in MOTOR_PORTS.items():
                m = self.motors[port]
                m.plugged = module in attached
                if module in self.arm_motors:
                    joint = self.motor_joints[module]
                    angle = math.degrees(float(self.arm.joint_angle(joint)[0]))
                    delta = angle - m.tacho
                    m.tacho, m.block_tacho, m.rotation = angle, m.block_tacho + delta, m.rotation + delta


def motor_joints(arm: Any) -> dict[str, str]:
    """The joint each arm motor's actuator drives (its encoder on the brick): ``turn`` and ``crank`` on the
    paper's arm, ``shoulder`` for motor 2 of the limitless arm (envs/arm/variants/limitless.yaml)."""
    model = arm._layout(frozenset(arm.catalogue.modules)).model  # every module attached: every actuator
    out = {}
    for module, spec in arm.catalogue.modules.items():
        if spec.motor is not None:
            out[module] = model.joint(int(model.actuator(spec.motor.actuator).trnid[0])).name
    return out


def twin_port_map(port_map: str | Path | dict = "paper_robot") -> dict:
    """The paper's port map adapted to the twin (motor A declared, touch declared by the arm's schedule)."""
    pm = copy.deepcopy(port_map if isinstance(port_map, dict) else load_yaml(port_map))
    motors = pm.setdefault("motors", {})
    motors.setdefault("A", {})["detect"] = "always"
    motors.pop("C", None)  # the arm has two motors
    s1 = pm.setdefault("sensors", {}).get("S1")
    if s1 is not None and s1.get("kind") == "touch":
        s1["detect"] = "operator"
    return pm


class TwinEnv(NXTEnv):
    """``NXTEnv`` over a :class:`TwinBrick` served in this process (see the module docstring)."""

    def __init__(
        self,
        schedule: str | Path = "paper",
        seed: int = 0,
        total_steps: int | None = None,
        transport: str = "pty",
        latency_s: float = 0.0,
        faults: Faults | dict | None = None,
        port_map: str | Path | dict = "paper_robot",
        arm: dict | None = None,
        batch_size: int = 1,
        control_period: float | None = None,
        realtime: bool = False,
        **nxt_overrides: Any,
    ) -> None:
        from curiotorch.envs.arm import ArmEnv  # lazy: MuJoCo only for the twin

        if batch_size != 1:
            raise ValueError(f"the twin drives one brick: batch_size must be 1, not {batch_size}")
        arm = dict(arm or {})
        if control_period is not None:
            arm["control_period"] = control_period
        arm_env = ArmEnv(batch_size=1, schedule=schedule, seed=seed, total_steps=total_steps, **arm)
        brick = TwinBrick(arm_env)
        if isinstance(faults, dict):
            faults = Faults(**faults)
        server = BrickServer(brick, transport=transport, latency_s=latency_s, faults=faults).start()
        try:
            period = arm_env.control_period
            clock = nxt_overrides.pop("clock", None) or (lambda: brick.arm_steps * period)  # the arm's time
            super().__init__(port=server.url, port_map=twin_port_map(port_map), seed=seed,
                             control_period=period, realtime=realtime, clock=clock, **nxt_overrides)
        except BaseException:
            server.close()
            raise
        self.arm, self.brick, self.server = arm_env, brick, server
        self._sync_operator()

    @property
    def total_steps(self) -> int:
        return self.arm.total_steps

    def _sync_operator(self) -> None:
        """Declare the analog touch sensor when the arm has it (an operator would, on a real brick)."""
        attached = set(self.arm.attached)
        for sp in self.devices.sensors:
            if sp.kind == "touch" and sp.spec.get("detect") == "operator":
                sp.declared = "touch" in attached

    def _reset(self, tensordict=None, **kwargs: Any):
        """Restart the run as the arm does (fresh arm, schedule step 0); the brick is re-initialised and
        probed motors forgotten, so devices are detected again through the bytes."""
        with self.brick.lock:
            self.brick.td = self.arm.reset()
            self.brick.arm_cmd = dict.fromkeys(self.brick.arm_cmd, "stop")
            self.brick.step_pending = False
            self.brick.sync()
        for m in self.devices.motors:
            if m.cfg["detect"] == "probe":
                m.present = False
        self._sync_operator()
        if self.link.up:
            with contextlib.suppress(LinkDown):
                self.devices.initialise()
        return super()._reset(tensordict, **kwargs)

    def _poll_or_down(self, action: int | None, deadline: float | None = None):
        if action is not None:
            self.brick.begin_step()  # the arm advances at the step's first read that reaches the brick
        poll = super()._poll_or_down(action, deadline)
        self._sync_operator()
        return poll

    def attach(self, module: str) -> None:
        """Plug ``module`` into the arm now; the device manager finds it through the bytes."""
        with self.brick.lock:
            self.brick.td = self.arm.attach(module)
            self.brick.sync()
        self._sync_operator()

    def detach(self, module: str) -> None:
        with self.brick.lock:
            self.brick.td = self.arm.detach(module)
            self.brick.sync()
        self._sync_operator()

    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]:  # type: ignore[override]
        with self.brick.lock:
            return {"nxt": super().state_dict(), "arm": self.arm.state_dict(),
                    "arm_cmd": dict(self.brick.arm_cmd), "arm_steps": self.brick.arm_steps}

    def load_state_dict(self, state: dict[str, Any], *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        """Restore the arm (physics, schedule position) and the env's slots; devices are re-detected."""
        with self.brick.lock:
            self.arm.load_state_dict(state["arm"])
            self.brick.arm_cmd = dict(state["arm_cmd"])
            self.brick.arm_steps = int(state["arm_steps"])
            self.brick.sync()  # sensor registers follow the restored arm from its next step on
        super().load_state_dict(state["nxt"])
        self._sync_operator()
        self.observe()  # masks and devices as they are now; continue with env.step, not env.reset

    def _shutdown(self) -> None:
        try:
            super()._shutdown()
        finally:
            server = getattr(self, "server", None)
            if server is not None:
                server.close()


def make_twin_env(**overrides: Any) -> TwinEnv:
    """``make_env("nxt_twin", **overrides)``: see :class:`TwinEnv` (``schedule``, ``seed``, ``total_steps``,
    ``transport``, ``latency_s``, ``faults``, ``port_map``, ``arm`` = ArmEnv overrides, and every
    :class:`NXTEnv` override such as ``timeout_s``)."""
    return TwinEnv(**overrides)
