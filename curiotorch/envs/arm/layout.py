"""The arm's layout compiler: catalogue + attached modules -> a compiled configuration (paper §4.1).

A :class:`Layout` is everything fixed for one set of attached modules: the MuJoCo model composed from the
robot's MJCF and the modules' fragments, which label slots are present and which action slots available,
how motor commands drive the actuators, and the sensor read-out plan (:mod:`.readout`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from curiotorch.envs.arm.readout import ReadoutPlan, plan_readout
from curiotorch.envs.catalogue import Catalogue
from curiotorch.envs.mjcf import RobotDescriptionError, compile_model, compose_mjcf
from curiotorch.normaliser import Normaliser

__all__ = ["STATE", "Layout", "Slots", "compile_layout"]

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS  # the physical state carried between steps and configurations
_NO_AUTORESET = int(getattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET", 0))
COMMANDS = {"forward": 1.0, "backward": -1.0, "stop": 0.0}


@dataclass(frozen=True)
class Slots:
    """The fixed slots of a catalogue: C labels and 3 actions per motor, in catalogue order."""

    modules: tuple[str, ...]  # catalogue order
    labels: tuple[str, ...]  # slot -> label
    motors: tuple[str, ...]  # the modules with a motor; motor k has action slots 3k, 3k + 1, 3k + 2
    act_motor: np.ndarray  # int64 [M] action slot -> motor index
    act_cmd: np.ndarray  # [M] action slot -> command (+1 forward, -1 backward, 0 stop)

    @classmethod
    def of(cls, catalogue: Catalogue) -> Slots:
        order = tuple(catalogue.modules)
        labels = tuple(lab.name for m in order for lab in catalogue.modules[m].labels)
        motors = tuple(m for m in order if catalogue.modules[m].motor is not None)
        if not labels or not motors:
            raise RobotDescriptionError(catalogue.path, "modules", "needs at least one label and one motor")
        act_motor, act_cmd = np.zeros(3 * len(motors), dtype=np.int64), np.zeros(3 * len(motors))
        for k, m in enumerate(motors):
            for j, a in enumerate(catalogue.modules[m].motor.actions):
                act_motor[3 * k + j], act_cmd[3 * k + j] = k, COMMANDS[a]
        return cls(order, labels, motors, act_motor, act_cmd)

    @property
    def C(self) -> int:
        return len(self.labels)

    @property
    def M(self) -> int:
        return 3 * len(self.motors)


@dataclass(frozen=True)
class Layout:
    """One configuration, compiled."""

    modules: tuple[str, ...]  # attached, in catalogue order
    model: mujoco.MjModel
    nstate: int  # size of the physical state (``STATE``)
    present: np.ndarray  # bool [C]
    action_mask: np.ndarray  # bool [M]
    act_ids: np.ndarray  # int64: the model's actuator of each attached motor
    act_motor: np.ndarray  # int64: that motor's index
    act_speed: np.ndarray  # its joint speed, rad/s (speed setting / gear)
    cmd_to_ctrl: np.ndarray  # [motors, nu]: ctrl = commands @ cmd_to_ctrl
    readout: ReadoutPlan

    @property
    def name(self) -> str:
        return "+".join(self.modules) or "none"


def compile_layout(
    catalogue: Catalogue,
    slots: Slots,
    modules: frozenset[str],
    *,
    timestep: float,
    noise_scale: float,
    normaliser: Normaliser,
) -> Layout:
    """Compose and compile the MJCF of ``modules`` and plan their labels, motors and noise."""
    mods = [m for m in slots.modules if m in modules]
    xml = compose_mjcf(catalogue.robot, [catalogue.modules[m].mjcf for m in mods])
    model = compile_model(xml, f"{catalogue.path} (modules {'+'.join(mods) or 'none'})")
    model.opt.timestep = timestep
    # A robot whose physics blows up (NaN or huge qpos/qvel/qacc) is not silently reset to its initial pose
    # by MuJoCo: its values stay non-finite and the read-out stops the run with an error (readout.py).
    model.opt.disableflags |= _NO_AUTORESET
    mask = np.zeros(slots.M, dtype=bool)
    acts: list[tuple[int, int, float]] = []
    for m in mods:
        motor = catalogue.modules[m].motor
        if motor is None:
            continue
        k = slots.motors.index(m)
        try:
            aid = model.actuator(motor.actuator).id
        except KeyError:
            raise RobotDescriptionError(
                catalogue.path,
                f"modules.{m}.motor.actuator",
                f"actuator {motor.actuator!r} is not in the compiled model",
            ) from None
        acts.append((aid, k, np.deg2rad(motor.speed) / motor.gear))
        mask[3 * k : 3 * k + 3] = True
    slot_of = {n: i for i, n in enumerate(slots.labels)}
    plan = plan_readout(catalogue, model, mods, slot_of, noise_scale, normaliser)
    act_ids = np.array([a[0] for a in acts], dtype=np.int64)
    act_motor = np.array([a[1] for a in acts], dtype=np.int64)
    act_speed = np.array([a[2] for a in acts], dtype=np.float64)
    cmd_to_ctrl = np.zeros((len(slots.motors), model.nu))
    for aid, k, speed in acts:
        cmd_to_ctrl[k, aid] = speed
    return Layout(
        modules=tuple(mods),
        model=model,
        nstate=mujoco.mj_stateSize(model, STATE),
        present=plan.present,
        action_mask=mask,
        act_ids=act_ids,
        act_motor=act_motor,
        act_speed=act_speed,
        cmd_to_ctrl=cmd_to_ctrl,
        readout=plan,
    )
