"""The reconfigurable MuJoCo arm: the simulated twin of the paper's robot (§4.1, Figure 5).

A turntable on motor 1 carries a compass; an arm, driven by motor 2 through a crank-rocker four-bar (so
endless motor rotation gives a bounded oscillation), carries an accelerometer/tilt sensor and a touch
sensor that hits a sprung block. The robot is data (``envs/arm/``: MJCF, module catalogue, schedules);
modules are attached and detached while it runs, following a schedule keyed on :attr:`ArmEnv.step_count`
or by direct calls (:meth:`ArmEnv.attach`, :meth:`ArmEnv.detach`), without a reset: the model is
recompiled (``MjSpec``) and the physical state of what stays is carried over by joint name.

TorchRL ``EnvBase`` with ``batch_size=[B]`` (docs/interfaces.md): B independent robots share one MjModel
per configuration, each with its own physical state, stepped together by ``mujoco.batch`` (no per-robot
Python work per step). Labels live in fixed-capacity slots (one per catalogue label) with a presence mask;
actions in fixed slots (three per catalogue motor: forward, backward, stop) with an availability mask, so
specs never change shape.

This module is the façade; the parts are the layout compiler (:mod:`.layout`: catalogue + MJCF -> a
compiled configuration), the stepper (:mod:`.stepper`: physics, and carrying state across
reconfigurations) and the read-out (:mod:`.readout`: sensordata -> values, in numpy or C).

Choices (documented, parameters where it matters):
- ``speedN`` is the motor's speed *setting* (leJOS ``setSpeed``, deg/s; 180 as in the paper's strings),
  constant while the motor is attached; ``movN`` is 1 while the driven joint's measured speed exceeds a
  threshold (catalogue: 2 deg/s), so a commanded motor that is blocked, or still coasting after ``stop``,
  reads what it does. Motors drive their joints through gear trains (catalogue ``gear``).
- A motor is an integrated-velocity servo (MuJoCo ``intvelocity``, like leJOS's regulated motors):
  ``forward``/``backward`` move its target angle at +/- the speed setting, ``stop`` freezes the target, so
  the motor brakes and holds its position (leJOS ``stop()``).
- Sensor noise: Gaussian, per MuJoCo sensor (catalogue ``noise``), times ``noise_scale``; seeded,
  counter-based (:mod:`curiotorch.envs.noise`: robot b's draws depend only on ``seed + b`` and the counter).
- Sensations are read from the last physics substep of the control period (MuJoCo computes sensors at
  the start of ``mj_step``, i.e. one substep, 12.5 ms, before the end of the period).
- An unknown or unavailable action passed to ``step`` raises ``ValueError`` naming it.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase

from curiotorch.envs.arm.layout import Layout, Slots, compile_layout
from curiotorch.envs.arm.readout import Readout
from curiotorch.envs.arm.stepper import Stepper, carry_state
from curiotorch.envs.base import ReconfigurableEnv, batch_of
from curiotorch.envs.catalogue import Catalogue, load_catalogue
from curiotorch.envs.faults import Fault, SensorFaults, motor_arrays, parse_fault
from curiotorch.envs.noise import NoiseStream, fresh_seed
from curiotorch.envs.schedule import Schedule, load_schedule, resolve_schedule_path, schedules_dir
from curiotorch.envs.specs import NO_ACTION, LiveMaskCategorical
from curiotorch.normaliser import Normaliser, normalise_rows
from curiotorch.resources import data_dir
from curiotorch.tdcompat import entries, step_trusted, tensordict_trusted

log = logging.getLogger(__name__)

__all__ = ["ARM_DIR", "ArmEnv", "LiveMaskCategorical"]

ARM_DIR = data_dir("envs") / "arm"


class ArmEnv(ReconfigurableEnv):
    """The paper's reconfigurable arm as a batched TorchRL environment (paper §4.1; docs/interfaces.md).

    Args:
        batch_size: number B of independent robots (an int or ``[B]``).
        schedule: a schedule name under ``envs/arm/schedules/`` (``paper``, ``subtractive``, ``revisit``)
            or a path to a schedule YAML file.
        seed: seed of the sensor noise; robot b uses ``seed + b``.
        total_steps: override of the schedule's run length ``steps`` (entries beyond it are an error).
        catalogue: path of the module catalogue (default ``envs/arm/catalogue.yaml``).
        control_period: robot time per agent step, s (default from the catalogue: 0.7 s as the NXT).
        timestep: physics timestep, s (default from the catalogue: 12.5 ms; 56 substeps per agent step).
        noise_scale: multiplies every sensor noise std of the catalogue (0 = noiseless).
        nthread: threads stepping the robots (default: 0, the calling thread, for B < 16; else min(2, cpus)).
        settle: robot time (s) simulated at reset, motors off, so the run starts at rest (clock then 0).
        native_readout: read the sensors with the C kernel of curiotorch/native.py when it can be built
            (same values as the numpy read-out, ~30 µs less per step at B = 1); False: numpy always.
    """

    #: outputs of :meth:`_step_shared` that are the env's own tensors, unchanged from step to step until a
    #: reconfiguration replaces them (the collector keeps references to them instead of copies)
    SHARED_OUTPUTS = ("present", "action_mask", "configuration", "reward", "done", "terminated")

    def __init__(
        self,
        batch_size: int | list[int] | tuple[int, ...] | torch.Size = 1,
        schedule: str | Path = "paper",
        seed: int = 0,
        *,
        total_steps: int | None = None,
        catalogue: str | Path | None = None,
        control_period: float | None = None,
        timestep: float | None = None,
        noise_scale: float = 1.0,
        nthread: int | None = None,
        settle: float = 2.0,
        native_readout: bool = True,
        device: str | torch.device = "cpu",
    ) -> None:
        b = batch_of(batch_size)
        if torch.device(device).type != "cpu":
            raise ValueError("ArmEnv runs on the CPU (MuJoCo); move its outputs with a transform")
        cat: Catalogue = load_catalogue(catalogue or ARM_DIR / "catalogue.yaml")
        # fixed slots in catalogue order: C labels, 3 actions per motor (A1-A3 the first motor, ...)
        slots = Slots.of(cat)
        super().__init__(slots=slots.C, actions=slots.M, batch_size=b, label_ranges=cat.label_ranges(),
                         reserve=slots.labels, device=device)
        self.catalogue = cat
        sched_dir = schedules_dir(self.catalogue.path)  # a robot of its own may bring its own schedules
        self.schedule: Schedule = load_schedule(
            resolve_schedule_path(schedule, sched_dir), self.catalogue, total_steps
        )
        self.total_steps = self.schedule.steps
        self._change_steps = frozenset(self.schedule.change_steps)
        self.timestep = float(timestep if timestep is not None else self.catalogue.timestep)
        self.control_period = float(
            control_period if control_period is not None else self.catalogue.control_period
        )
        if self.timestep <= 0 or self.control_period <= 0:
            raise ValueError("timestep and control_period must be > 0")
        self.substeps = max(1, round(self.control_period / self.timestep))
        self.noise_scale = float(noise_scale)
        self.settle = float(settle)
        self._native = None
        if native_readout:
            from curiotorch.envs.arm import native_readout as native

            self._native = native.library()  # None without a C compiler: the numpy read-out
        if nthread is None:
            nthread = 0 if b < 16 else min(2, os.cpu_count() or 1)
        self.nthread = int(nthread)

        self._slots = slots
        no = torch.zeros(b, 1, dtype=torch.bool)
        self._zeros = (torch.zeros(b, 1), no, no.clone())  # reward, done, terminated (SHARED_OUTPUTS)
        self.normaliser = Normaliser(self.label_ranges, dtype=np.float32)  # declared ranges -> [0, 1]
        self._stepper = Stepper(b, len(slots.motors), self.substeps, self.nthread)
        self._rows = np.arange(b)
        self._act_motor, self._act_cmd = slots.act_motor, slots.act_cmd
        self._motor_list, self._cmd_list = slots.act_motor.tolist(), slots.act_cmd.tolist()

        self._layouts: dict[frozenset, Layout] = {}
        self._readouts: dict[frozenset, Readout] = {}
        self._config_index: dict[frozenset | tuple, int] = {}
        self._config_names: list[str] = []
        self._faults: list[list] = []  # [fault, step it began, a stuck sensor's held raw values] in order
        self._sensor_faults: SensorFaults | None = None  # the sensor faults' read-out (built when needed)
        self._set_seed(seed)
        self._initialise()

    # ------------------------------------------------------------------ configurations
    def _layout(self, modules: frozenset) -> Layout:
        lay = self._layouts.get(modules)
        if lay is None:
            lay = compile_layout(
                self.catalogue,
                self._slots,
                modules,
                timestep=self.timestep,
                noise_scale=self.noise_scale,
                normaliser=self.normaliser,
            )
            self._layouts[modules] = lay
        return lay

    @property
    def _lay(self) -> Layout:
        """The current configuration's compiled layout."""
        return self._stepper.lay

    @property
    def _state(self) -> np.ndarray:
        """Each robot's physical state ``[B, nstate]`` (``mjSTATE_FULLPHYSICS``) in the current model."""
        return self._stepper.state

    def _initialise(self) -> None:
        """Fresh robots in the schedule's step-0 configuration."""
        self.step_count = 0
        self._attached: list[str] = []
        self._faults = []
        self._stepper.gain = self._stepper.force = None
        self._stepper.start(self._layout(frozenset()))
        for e in self.schedule.at(0):
            if e.op in ("fault", "repair"):
                self._apply_fault(e.op, e.fault, configure=False)
            else:
                self._apply_entry(e.op, e.module, where=f"{self.schedule.path}: step 0")
        self._switch(frozenset(self._attached))  # names the faults' configurations too
        if self.settle > 0:  # let the robot come to rest in its step-0 configuration, motors holding
            self._stepper.settle(round(self.settle / self.timestep))

    def _apply_entry(self, op: str, module: str, where: str) -> bool:
        """Record an attach/detach in ``self._attached``; returns False (and logs) if it is a no-op."""
        if op == "attach":
            if module in self._attached:
                log.warning("%s: attach of %r, which is already attached: skipped", where, module)
                return False
            self._attached.append(module)
        else:
            if module not in self._attached:
                log.warning("%s: detach of %r, which is not attached: skipped", where, module)
                return False
            self._attached.remove(module)
        return True

    def _switch(self, modules: frozenset) -> None:
        """Make ``modules`` the current configuration, carrying each robot's physical state over."""
        new = self._layout(modules)
        self._stepper.switch(new)
        readout = self._readouts.get(modules)
        if readout is None:
            readout = self._readouts[modules] = Readout(new.readout, self.B, self._native)
        self._readout = readout
        if modules not in self._config_index:
            self._config_index[modules] = len(self._config_names)
            self._config_names.append(new.name)
        self.configuration_name = self._config_names[self._config_index[modules]]
        self._config_t = torch.full((self.B,), self._config_index[modules], dtype=torch.int64)
        for slot in np.flatnonzero(new.present):
            self.slot_labels[slot] = self._slots.labels[slot]
        self._present_t = torch.from_numpy(np.tile(new.present, (self.B, 1)))
        self._mask_t = torch.from_numpy(np.tile(new.action_mask, (self.B, 1)))
        self._spec_mask.copy_(self._mask_t)  # in place: clones of the spec follow (LiveMaskCategorical)
        self._mask = self._mask_t  # the contract's mask (ReconfigurableEnv)
        self._mask_np = new.action_mask
        self._mask_list = new.action_mask.tolist()
        self._any_action = bool(new.action_mask.any())
        # the motors present drive their actuators; detached motors forget their command
        for k, m in enumerate(self._slots.motors):
            if m not in modules:
                self._stepper.cmd[:, k] = 0.0
        if self._faults:
            self._fault_configurations()

    # ------------------------------------------------------------------ faults (curiotorch/envs/faults.py)
    def _apply_fault(self, op: str, fault: Fault, configure: bool = True) -> None:
        """Break (``op`` "fault") or mend ("repair") a part for the fault's robots; nothing is recompiled.

        ``configure``: set the robots' configuration indices now (else the caller does, after a switch of
        the modules attached at the same step)."""
        if op == "repair":
            keep = []
            for item in self._faults:
                f = item[0]
                if f.module != fault.module:
                    keep.append(item)
                elif fault.robots is not None:  # mend only those robots: the rest stay broken
                    left = tuple(r for r in (f.robots or range(self.B)) if r not in fault.robots)
                    if left:
                        keep.append([Fault(**{**f.to_dict(), "robots": left}), item[1], item[2]])
            self._faults = keep
        else:
            self._faults.append([fault, self.step_count, None])
        faults = [item[0] for item in self._faults]
        self._motor_faults(faults)
        cat = self.catalogue.modules
        if self._sensor_faults is None and any(cat[f.module].motor is None for f in faults):
            self._sensor_faults = SensorFaults(self.catalogue, self._slots.labels, self._noise.seeds)
        if configure:
            self._fault_configurations()

    def _motor_faults(self, faults: list[Fault]) -> None:
        """The stepper's per-robot command gains and torque scales for ``faults``."""
        gain, force = motor_arrays(faults, self.catalogue, self._slots.motors, self.B)
        self._stepper.gain, self._stepper.force = gain, force

    def _fault_configurations(self) -> None:
        """Each robot's configuration index: its attached modules and the faults it has among them."""
        mods = frozenset(self._attached)
        base = self._config_index.get(mods)
        idx = []
        for b in range(self.B):
            sig = tuple(f.describe() for f, *_ in self._faults if f.hits(b) and f.module in mods)
            key: frozenset | tuple = (mods, sig) if sig else mods
            if key not in self._config_index:
                self._config_index[key] = len(self._config_names)
                name = self._config_names[base] if base is not None else self._lay.name
                self._config_names.append(f"{name} [{'; '.join(sig)}]" if sig else name)
            idx.append(self._config_index[key])
        self._config_t = torch.tensor(idx, dtype=torch.int64)
        self.configuration_name = self._config_names[idx[0]]

    def fault(self, module: str, kind: str, **params: Any) -> TensorDictBase:
        """Break ``module`` now as ``kind`` (``fraction``, ``rate``, ``std``, ``level``, ``robots``: as a
        schedule's fault entry, :mod:`curiotorch.envs.faults`); returns the observation with the fault."""
        f, why = parse_fault({"fault": module, "kind": kind, **params}, self.catalogue)
        if why is not None:
            raise ValueError(f"fault: {why}")
        self._apply_fault("fault", f)
        return self._observe(self._stepper.sensordata()).exclude("reward")

    def repair(self, module: str, robots: list[int] | None = None) -> TensorDictBase:
        """Mend ``module``'s faults now (for ``robots``, default all)."""
        self.catalogue.module(module, where="repair")
        r = None if robots is None else tuple(int(x) for x in robots)
        self._apply_fault("repair", Fault(module=module, kind="repair", robots=r))
        return self._observe(self._stepper.sensordata()).exclude("reward")

    @property
    def faults(self) -> list[Fault]:
        """The faults in force now, in order of onset."""
        return [item[0] for item in self._faults]

    @property
    def configuration_names(self) -> list[str]:
        """The name of every configuration index seen so far (faults included: ``... [motor2 dead]``)."""
        return list(self._config_names)

    # ------------------------------------------------------------------ observation
    def _observe(self, sd: np.ndarray, shared: bool = False) -> TensorDictBase:
        """Observation, zero reward and done from sensordata ``[B, nsensordata]`` (:mod:`.readout`).

        ``shared``: the entries of :attr:`SHARED_OUTPUTS` are the env's own tensors (the same objects from
        step to step until a reconfiguration replaces them), not copies (:meth:`_step_shared`)."""
        norm, raw = self._readout.read(sd, self._noise)
        if self._faults and self._sensor_faults is not None:
            norm, raw = self._broken_sensors(norm, raw)
        return self._observation(norm, raw, shared)

    def _observation(self, norm: torch.Tensor, raw: torch.Tensor, shared: bool) -> TensorDictBase:
        """The observation TensorDict of read-out values ``norm`` and ``raw`` (:meth:`_observe`)."""
        present, mask, conf = self._present_t, self._mask_t, self._config_t
        reward, done, terminated = self._zeros
        if not shared:
            present, mask, conf = present.clone(), mask.clone(), conf.clone()
            reward, done, terminated = reward.clone(), done.clone(), terminated.clone()
        return tensordict_trusted(
            {
                "sensation": norm,
                "present": present,
                "raw": raw,
                "action_mask": mask,
                "configuration": conf,
                "reward": reward,
                "done": done,
                "terminated": terminated,
            },
            batch_size=self.batch_size,
        )

    def _broken_sensors(self, norm: torch.Tensor, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The sensor faults' readings in place of the true ones (curiotorch/envs/faults.py)."""
        active = [item for item in self._faults if self.catalogue.modules[item[0].module].motor is None]
        if not active:
            return norm, raw
        r = raw.numpy().astype(np.float64)
        hit = self._sensor_faults.apply(active, r, self.step_count) & self._present_t.numpy()
        p = self._readout.plan
        r32 = r.astype(np.float32)
        n = normalise_rows(r32, p.norm_lo, p.norm_scale)  # as the read-out normalises
        norm_np, raw_np = norm.numpy().copy(), raw.numpy().copy()
        norm_np[hit], raw_np[hit] = n[hit], r32[hit]
        return torch.from_numpy(norm_np), torch.from_numpy(raw_np)

    # ------------------------------------------------------------------ EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        """Restart the run: fresh robots, ``step_count`` 0, the schedule's step-0 configuration."""
        self._initialise()
        return self._observe(self._stepper.sensordata()).exclude("reward")

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._step_shared(tensordict, shared=False)

    # the collector steps through _step_shared only while _step is this one (a subclass or a patch that
    # replaces _step is called as it is)
    _step.calls_step_shared = True  # type: ignore[attr-defined]

    def _step_shared(self, tensordict: TensorDictBase, shared: bool = True) -> TensorDictBase:
        """``_step`` whose outputs named in :attr:`SHARED_OUTPUTS` are shared from step to step (read-only:
        the env replaces them at a reconfiguration, never writes into them); what the collector calls."""
        action = entries(tensordict).get("action")
        if action is None:
            raise KeyError("ArmEnv: the input TensorDict has no 'action' (int64 [B])")
        self._command(action)
        self._t[0] += 1
        change = self._t[0] in self._change_steps
        stepper = self._stepper
        lay = stepper.lay
        sd, sense = stepper.advance(change)
        if change and self._run_schedule(self.step_count):
            # sensors are read one substep before the period's end: carry that state over too
            return self._observe(stepper.sensordata(carry_state(lay, stepper.lay, sense)), shared)
        return self._observe(sd, shared)

    def fused_loop(self, agent: Any) -> Any:
        """A :class:`~curiotorch.envs.arm.fused.FusedLoop` stepping this env and ``agent`` together in C, for
        the collector (one robot on the calling thread, the native read-out, an agent with
        ``native_handle``, this class's own step); None when it does not apply or cannot be built."""
        from curiotorch.envs.arm import fused

        own = ("_step", "_step_shared", "_observe", "_observation", "_command")
        if (
            self.B != 1
            or not self._stepper._direct
            or self._native is None
            or not callable(getattr(agent, "native_handle", None))
            or any(getattr(type(self), name, None) is not getattr(ArmEnv, name, None) for name in own)
            or any(name in vars(self) for name in own)
        ):
            return None
        kept = self.__dict__.get("_fused")
        if kept is not None and kept[0] is agent:  # one loop per agent, made once
            return kept[1]
        lib = fused.library()
        loop = None if lib is None else fused.FusedLoop(self, agent, lib)
        self.__dict__["_fused"] = (agent, loop)
        return loop

    def _command(self, action: torch.Tensor) -> None:
        """Check the chosen actions against the mask and set each robot's motor commands."""
        if self.B == 1:  # hot path of single-robot runs: plain Python on one int
            a = int(action)  # an action tensor of shape [1] or [] (or a number)
            if not (0 <= a < self.M and self._mask_list[a]):
                if a == NO_ACTION and not self._any_action:
                    return  # no motor attached: nothing to command
                self._bad_action(np.array([a]))
            self._stepper.cmd[0, self._motor_list[a]] = self._cmd_list[a]
            return
        if action.device.type != "cpu":
            action = action.cpu()
        a = action.reshape(self.B).numpy()
        if not self._any_action and (a == NO_ACTION).all():
            return
        try:
            ok = self._mask_np[a].all() and a.min() >= 0
        except IndexError:
            ok = False
        if not ok:
            self._bad_action(a)
        self._stepper.cmd[self._rows, self._act_motor[a]] = self._act_cmd[a]

    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``EnvBase.step`` without its generic per-step bookkeeping (the env's outputs are complete).

        Same result as ``EnvBase.step``: the input with ``"next"`` set (tens of µs less per step at B = 1,
        where the physics takes ~300 µs; :func:`curiotorch.tdcompat.step_trusted`). Inputs with TorchRL's
        partial-step key ``"_step"`` or a preset ``"next"`` go through ``EnvBase.step`` unchanged.
        """
        return step_trusted(self, tensordict, super().step)

    def _run_schedule(self, step: int) -> bool:
        """Apply the schedule's entries for ``step``; True if the configuration changed."""
        changed = broke = False
        for e in self.schedule.at(step):
            if e.op in ("fault", "repair"):
                self._apply_fault(e.op, e.fault, configure=False)
                broke = True
                continue
            changed |= self._apply_entry(e.op, e.module, where=f"{self.schedule.path}: step {step}")
        if changed:
            self._switch(frozenset(self._attached))  # names the faults' configurations too
        elif broke:
            self._fault_configurations()
        return changed

    def _bad_action(self, a: np.ndarray) -> None:
        avail = [n for n, ok in zip(self.action_names, self._mask_np, strict=True) if ok]
        for b, ai in enumerate(a.tolist()):
            if ai == NO_ACTION and avail:
                raise ValueError(
                    f"robot {b}: no action ({NO_ACTION}) chosen, but configuration "
                    f"{self.configuration_name!r} has {' '.join(avail)}"
                )
            if ai == NO_ACTION:
                continue
            if not 0 <= ai < self.M:
                raise ValueError(f"robot {b}: action index {ai} is out of range 0..{self.M - 1}")
            if not self._mask_np[ai]:
                raise ValueError(
                    f"robot {b}: action {self.action_names[ai]} (index {ai}) is not available in "
                    f"configuration {self.configuration_name!r}; available: {' '.join(avail) or 'none'} "
                    f"(a robot with no action available takes {NO_ACTION})"
                )

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Stop the physics threads (if any) and mark the env closed."""
        stepper = self.__dict__.get("_stepper")
        if stepper is not None:
            stepper.close()
        super().close(raise_if_closed=raise_if_closed)

    def _set_seed(self, seed: int | None) -> None:
        """Robot b's sensor noise comes from its own stream seeded ``seed + b`` (as the agent's seeds), so
        robot b of a batch senses exactly what a single robot with seed ``seed + b`` senses. ``None``: a
        fresh seed from OS entropy. The stream is counter-based (:class:`~curiotorch.envs.noise.NoiseStream`):
        its whole state is (seeds, number of normals drawn)."""
        self._seed = seed
        base = fresh_seed() if seed is None else int(seed)
        self._noise = NoiseStream([base + b for b in range(self.B)])

    # ------------------------------------------------------------------ reconfiguration API
    def attach(self, module: str) -> TensorDictBase:
        """Attach ``module`` now (all robots, no reset); returns the observation in the new configuration."""
        self.catalogue.module(module, where="attach")
        if module in self._attached:
            raise ValueError(f"attach: module {module!r} is already attached (attached: {self._attached})")
        self._attached.append(module)
        self._switch(frozenset(self._attached))
        return self._observe(self._stepper.sensordata()).exclude("reward")

    def detach(self, module: str) -> TensorDictBase:
        """Detach ``module`` now (fault injection); returns the observation in the new configuration."""
        self.catalogue.module(module, where="detach")
        if module not in self._attached:
            raise ValueError(f"detach: module {module!r} is not attached (attached: {self._attached})")
        self._attached.remove(module)
        self._switch(frozenset(self._attached))
        return self._observe(self._stepper.sensordata()).exclude("reward")

    @property
    def attached(self) -> list[str]:
        """Modules attached now, in order of attachment."""
        return list(self._attached)

    # ------------------------------------------------------------------ physics access, checkpoints
    def physics_state(self) -> dict[str, np.ndarray]:
        """Each robot's MuJoCo state: ``qpos [B, nq]``, ``qvel [B, nv]``, ``act``, ``ctrl``, ``time [B]``."""
        return self._stepper.physics_state()

    @property
    def layout(self) -> Layout:
        """The current configuration, compiled: its ``model`` is what :mod:`curiotorch.video` renders."""
        return self._stepper.lay

    def robot_state(self, b: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Robot b's physical state (``mjSTATE_FULLPHYSICS`` of :attr:`layout`'s model) and its motor
        commands (+1/−1/0 per catalogue motor, held over the next period), as copies."""
        return self._stepper.state[b].copy(), self._stepper.cmd[b].copy()

    def joint_angle(self, joint: str) -> np.ndarray:
        """Position of a 1-DOF joint (rad for hinges), per robot."""
        adr = int(self._lay.model.joint(joint).qposadr[0])
        return self.physics_state()["qpos"][:, adr]

    def state_dict(self) -> dict[str, Any]:
        """All needed to resume bit-identically (plain tensors/lists/dicts, ``weights_only`` loadable)."""
        phys = self.physics_state()
        return {
            "step_count": self.step_count,
            "attached": list(self._attached),
            "state": torch.from_numpy(self._stepper.state.copy()),
            "qpos": torch.from_numpy(phys["qpos"]),
            "qvel": torch.from_numpy(phys["qvel"]),
            "act": torch.from_numpy(phys["act"]),
            "ctrl": torch.from_numpy(phys["ctrl"]),
            "time": torch.from_numpy(phys["time"]),
            "cmd": torch.from_numpy(self._stepper.cmd.copy()),
            "noise": self._noise.state_dict(),
            "slot_labels": list(self.slot_labels),
            "configurations": self._configuration_modules(),
            # faults (curiotorch/envs/faults.py): each configuration index's faults, the faults in force
            "configuration_faults": [list(k[1]) if isinstance(k, tuple) else [] for k in self._config_keys()],
            "faults": [
                {"fault": item[0].to_dict(), "since": int(item[1]),
                 "held": None if item[2] is None else torch.from_numpy(item[2].copy())}
                for item in self._faults
            ],
            "fault_noise": None if self._sensor_faults is None else self._sensor_faults.noise.state_dict(),
            "schedule": str(self.schedule.path),
            "batch_size": self.B,
        }

    def _config_keys(self) -> list[frozenset | tuple]:
        """The key of every configuration index: its modules, or (modules, faults)."""
        keys: list[Any] = [None] * len(self._config_names)
        for k, i in self._config_index.items():
            keys[i] = k
        return keys

    def _configuration_modules(self) -> list[list[str]]:
        """The modules of every configuration index, in catalogue order."""
        out = []
        for k in self._config_keys():
            mods = k[0] if isinstance(k, tuple) else k
            out.append([m for m in self._slots.modules if m in mods])
        return out

    def load_state_dict(self, sd: dict[str, Any], strict: bool = True, assign: bool = False) -> None:
        """Restore a :meth:`state_dict`; the next ``step`` continues exactly as the saved env would have.

        ``strict``/``assign`` exist for ``nn.Module`` compatibility and are ignored.
        """
        if int(sd["batch_size"]) != self.B:
            raise ValueError(f"state_dict is for batch size {sd['batch_size']}, this env has {self.B}")
        noise = sd.get("noise")
        if not isinstance(noise, dict) or len(noise.get("seeds", ())) != self.B or "counter" not in noise:
            raise ValueError("state_dict has no valid 'noise' entry {'seeds': [B ints], 'counter': int}")
        self._config_index, self._config_names = {}, []
        sigs = sd.get("configuration_faults") or [[] for _ in sd["configurations"]]
        for mods, sig in zip(sd["configurations"], sigs, strict=True):
            fs = frozenset(mods)
            name = "+".join(m for m in self._slots.modules if m in fs) or "none"
            self._config_index[(fs, tuple(sig)) if sig else fs] = len(self._config_names)
            self._config_names.append(f"{name} [{'; '.join(sig)}]" if sig else name)
        self._faults = [
            [Fault.from_dict(dict(f["fault"])), int(f["since"]),
             None if f["held"] is None else f["held"].numpy().astype(np.float64)]
            for f in sd.get("faults", [])
        ]
        self._motor_faults([item[0] for item in self._faults])
        if sd.get("fault_noise") is not None:
            self._sensor_faults = SensorFaults(self.catalogue, self._slots.labels, self._noise.seeds)
            self._sensor_faults.noise.load_state_dict(sd["fault_noise"])
        attached = list(sd["attached"])
        for m in attached:
            self.catalogue.module(m, where="load_state_dict")
        self._attached = attached
        lay = self._layout(frozenset(attached))
        state = sd["state"].numpy().astype(np.float64)
        if state.shape != (self.B, lay.nstate):
            raise ValueError(
                f"state_dict physics state has shape {tuple(state.shape)}, expected {(self.B, lay.nstate)}"
            )
        self._stepper.switch(lay, carry=False)
        self._stepper.state = state.copy()
        self._switch(frozenset(attached))
        self._stepper.cmd[:] = sd["cmd"].numpy().astype(np.float64)
        self.step_count = int(sd["step_count"])
        self._noise.load_state_dict(noise)
        self.slot_labels = list(sd["slot_labels"])
