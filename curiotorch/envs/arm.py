"""The reconfigurable MuJoCo arm: the simulated twin of the paper's robot (§4.1, Figure 5).

A turntable on motor 1 carries a compass; an arm, driven by motor 2 through a crank-rocker four-bar (so
endless motor rotation gives a bounded oscillation), carries an accelerometer/tilt sensor and a touch
sensor that hits a sprung block. The robot is data (``envs/arm/``: MJCF, module catalogue, schedules);
modules are attached and detached while it runs, following a schedule keyed on :attr:`ArmEnv.step_count`
or by direct calls (:meth:`ArmEnv.attach`, :meth:`ArmEnv.detach`), without a reset: the model is
recompiled (``MjSpec``) and the physical state of what stays is carried over by joint name.

TorchRL ``EnvBase`` with ``batch_size=[B]`` (docs/interfaces.md): B independent robots share one MjModel
per configuration, each with its own physical state, stepped together by ``mujoco.rollout`` (no per-robot
Python work per step). Labels live in fixed-capacity slots (one per catalogue label) with a presence mask;
actions in fixed slots (three per catalogue motor: forward, backward, stop) with an availability mask, so
specs never change shape.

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

import ctypes
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from curiotorch.envs.catalogue import Catalogue, ModuleSpec, load_catalogue
from curiotorch.envs.mjcf import RobotDescriptionError, compile_model, compose_mjcf
from curiotorch.envs.noise import NoiseStream, fresh_seed
from curiotorch.envs.schedule import Schedule, load_schedule, resolve_schedule_path
from curiotorch.envs.specs import NO_ACTION, LiveMaskCategorical
from curiotorch.resources import data_dir
from curiotorch.sensation import format_actions, format_sensation
from curiotorch.tdcompat import entries, step_trusted, tensordict_trusted

log = logging.getLogger(__name__)

__all__ = ["ARM_DIR", "ArmEnv", "LiveMaskCategorical"]

ARM_DIR = data_dir("envs") / "arm"
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CMD = {"forward": 1.0, "backward": -1.0, "stop": 0.0}




@dataclass
class _Layout:
    """Everything compiled for one configuration (set of attached modules)."""

    modules: tuple[str, ...]
    model: mujoco.MjModel
    nstate: int
    present: np.ndarray  # bool [C]
    action_mask: np.ndarray  # bool [M]
    # label reading plan (slots into the C-vector, columns into sensordata)
    lin_slots: np.ndarray
    lin_cols: np.ndarray
    lin_scale: np.ndarray
    lin_offset: np.ndarray
    lin_none: np.ndarray | None  # bool per linear label: not rounded (None: all rounded)
    lin_lo: np.ndarray
    lin_hi: np.ndarray
    head_slots: np.ndarray
    head_cols: np.ndarray
    mov_slots: np.ndarray
    mov_cols: np.ndarray
    mov_thr: np.ndarray  # rad/s
    speed_slots: np.ndarray
    speed_vals: np.ndarray
    noise_cols: np.ndarray
    noise_std: np.ndarray
    norm_lo: np.ndarray  # [C]: range low where present, else 0
    norm_scale: np.ndarray  # [C]: 1 / span where present, else 0
    norm_clip: bool  # some raw value can leave its declared range
    # motors: model actuator ids, global motor index, speed (rad/s)
    act_ids: np.ndarray
    act_motor: np.ndarray
    act_speed: np.ndarray
    # fused reading plan (derived by _fuse): one gather of sensordata columns, segments per kind
    g_cols: np.ndarray | None = None
    noise_mat: np.ndarray | None = None  # None: no noisy column
    all_slots: np.ndarray | None = None
    seg: tuple[int, int, int] = (0, 0, 0)
    lh_scale: np.ndarray | None = None
    lh_offset: np.ndarray | None = None
    lh_lo: np.ndarray | None = None
    lh_hi: np.ndarray | None = None
    lh_none: np.ndarray | None = None  # bool per linear/heading value: not floored (None: all floored)
    lh_floor: bool = True  # some value is floored
    vals: np.ndarray | None = None
    raw: np.ndarray | None = None
    norm_lo32: np.ndarray | None = None
    norm_scale32: np.ndarray | None = None
    cmd_to_ctrl: np.ndarray | None = None
    plan: Any = None  # the C read-out's plan (curiotorch.native.ReadoutPlan), None: numpy read-out
    plan_arrays: tuple = ()  # the arrays the plan points into (kept alive with it)
    # rollout buffers (allocated per batch size)
    models: list | None = None
    scratch: list | None = None
    ctrl_buf: np.ndarray | None = None
    state_out: np.ndarray | None = None
    sd_out: np.ndarray | None = None
    warm: np.ndarray | None = None


class ArmEnv(EnvBase):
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
        nthread: MuJoCo rollout threads (default: 0, the calling thread, for B < 16; else min(2, cpus)).
        settle: robot time (s) simulated at reset, motors off, so the run starts at rest (clock then 0).
        native_readout: read the sensors with the C kernel of curiotorch/native.py when it can be built
            (same values as the numpy read-out, ~30 µs less per step at B = 1); False: numpy always.
    """

    batch_locked = True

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
        if isinstance(batch_size, int):
            b = batch_size
        else:
            bs = tuple(batch_size)
            if len(bs) != 1:
                raise ValueError(f"batch_size must be an int or [B], got {batch_size!r}")
            b = int(bs[0])
        if b < 1:
            raise ValueError(f"batch_size must be >= 1, got {b}")
        super().__init__(batch_size=torch.Size([b]), device=device)
        if torch.device(device).type != "cpu":
            raise ValueError("ArmEnv runs on the CPU (MuJoCo); move its outputs with a transform")
        self.B = b
        self.catalogue: Catalogue = load_catalogue(catalogue or ARM_DIR / "catalogue.yaml")
        sched_dir = self.catalogue.path.parent / "schedules"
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
            from curiotorch import native

            self._native = native.library()  # None without a C compiler: the numpy read-out
        if nthread is None:
            nthread = 0 if b < 16 else min(2, os.cpu_count() or 1)
        self.nthread = int(nthread)
        self._pool = mj_rollout.Rollout(nthread=self.nthread)

        # fixed slots in catalogue order: C labels, 3 actions per motor (A1-A3 the first motor, ...)
        order = list(self.catalogue.modules)
        self._module_order = order
        self._labels = [lab for m in order for lab in self.catalogue.modules[m].labels]
        self._slot_of = {lab.name: i for i, lab in enumerate(self._labels)}
        self._motors = [m for m in order if self.catalogue.modules[m].motor is not None]
        self.C = len(self._labels)
        self.M = 3 * len(self._motors)
        if self.C == 0 or self.M == 0:
            raise RobotDescriptionError(
                self.catalogue.path, "modules", "needs at least one label and one motor"
            )
        self.action_names: list[str] = [f"A{i + 1}" for i in range(self.M)]
        self.slot_labels: list[str | None] = [None] * self.C
        self.label_ranges: dict[str, tuple[float, float]] = {lab.name: lab.range for lab in self._labels}
        self._lo = np.array([lab.range[0] for lab in self._labels])
        self._span = np.array([lab.range[1] - lab.range[0] for lab in self._labels])
        # action slot -> (motor index, command)
        self._act_motor = np.zeros(self.M, dtype=np.int64)
        self._act_cmd = np.zeros(self.M)
        for k, m in enumerate(self._motors):
            for j, a in enumerate(self.catalogue.modules[m].motor.actions):
                self._act_motor[3 * k + j] = k
                self._act_cmd[3 * k + j] = _CMD[a]
        self._rows = np.arange(b)
        self._motor_list, self._cmd_list = self._act_motor.tolist(), self._act_cmd.tolist()
        self._t = [0]  # step_count, mutable without nn.Module.__setattr__ in the hot path

        self._layouts: dict[frozenset, _Layout] = {}
        self._config_index: dict[frozenset, int] = {}
        self._config_names: list[str] = []
        self._set_seed(seed)
        self._make_specs()
        self._initialise()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, C, M = self.B, self.C, self.M
        self.observation_spec = Composite(
            sensation=Bounded(0.0, 1.0, shape=(B, C), dtype=torch.float32),
            present=Binary(n=C, shape=(B, C), dtype=torch.bool),
            raw=Unbounded(shape=(B, C), dtype=torch.float32),
            action_mask=Binary(n=M, shape=(B, M), dtype=torch.bool),
            configuration=Unbounded(shape=(B,), dtype=torch.int64),
            shape=(B,),
        )
        self.action_spec = LiveMaskCategorical(
            n=M, shape=(B,), dtype=torch.int64, mask=torch.zeros(B, M, dtype=torch.bool)
        )
        self._spec_mask = self.action_spec.mask
        self.reward_spec = Unbounded(shape=(B, 1), dtype=torch.float32)
        self.done_spec = Composite(
            done=Categorical(2, shape=(B, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(B, 1), dtype=torch.bool),
            shape=(B,),
        )

    # ------------------------------------------------------------------ layouts
    def _layout(self, modules: frozenset) -> _Layout:
        lay = self._layouts.get(modules)
        if lay is None:
            lay = self._build_layout(modules)
            self._layouts[modules] = lay
        return lay

    def _build_layout(self, modules: frozenset) -> _Layout:
        cat = self.catalogue
        mods = [m for m in self._module_order if m in modules]
        xml = compose_mjcf(cat.robot, [cat.modules[m].mjcf for m in mods])
        where = f"{cat.path} (modules {'+'.join(mods) or 'none'})"
        model = compile_model(xml, where)
        model.opt.timestep = self.timestep
        present = np.zeros(self.C, dtype=bool)
        mask = np.zeros(self.M, dtype=bool)
        lin: list[tuple] = []
        head: list[tuple] = []
        mov: list[tuple] = []
        spd: list[tuple] = []
        noise: dict[int, float] = {}
        acts: list[tuple] = []
        clip_out = False

        def sensor_cols(mod: ModuleSpec, entry: str, name: str, need: int = 1) -> int:
            try:
                s = model.sensor(name)
            except KeyError:
                names = [model.sensor(i).name for i in range(model.nsensor)]
                raise RobotDescriptionError(
                    cat.path, entry, f"sensor {name!r} is not in the compiled model (sensors: {names})"
                ) from None
            if int(s.dim[0]) < need:
                raise RobotDescriptionError(cat.path, entry, f"sensor {name!r} has {int(s.dim[0])} values")
            return int(s.adr[0])

        for m in mods:
            mod = cat.modules[m]
            for sname, std in mod.noise.items():
                entry = f"modules.{m}.noise.{sname}"
                adr = sensor_cols(mod, entry, sname)
                for j in range(int(model.sensor(sname).dim[0])):
                    noise[adr + j] = std * self.noise_scale
            motor_k = self._motors.index(m) if mod.motor is not None else -1
            if mod.motor is not None:
                try:
                    aid = model.actuator(mod.motor.actuator).id
                except KeyError:
                    raise RobotDescriptionError(
                        cat.path,
                        f"modules.{m}.motor.actuator",
                        f"actuator {mod.motor.actuator!r} is not in the compiled model",
                    ) from None
                acts.append((aid, motor_k, np.deg2rad(mod.motor.speed) / mod.motor.gear))
                mask[3 * motor_k : 3 * motor_k + 3] = True
            for lab in mod.labels:
                slot = self._slot_of[lab.name]
                present[slot] = True
                entry = f"modules.{m}.labels.{lab.name}"
                if lab.kind == "linear":
                    col = sensor_cols(mod, entry, lab.sensor, lab.index + 1) + lab.index
                    lo, hi = lab.clip if lab.clip is not None else lab.range
                    half = 0.5 if lab.round == "nearest" else 0.0
                    lin.append((slot, col, lab.scale, lab.offset + half, lab.round == "none", lo, hi))
                    clip_out |= lo < lab.range[0] or hi > lab.range[1]
                elif lab.kind == "heading":
                    head.append((slot, sensor_cols(mod, entry, lab.sensor, 2)))
                elif lab.kind == "moving":
                    mov.append(
                        (slot, sensor_cols(mod, entry, lab.sensor) + lab.index, np.deg2rad(lab.threshold))
                    )
                else:  # speed
                    spd.append((slot, mod.motor.speed))

        def col(rows: list[tuple], i: int, dtype: Any = np.float64) -> np.ndarray:
            return np.array([r[i] for r in rows], dtype=dtype)

        ncols = sorted(noise)
        return _Layout(
            modules=tuple(mods),
            model=model,
            nstate=mujoco.mj_stateSize(model, _STATE),
            present=present,
            action_mask=mask,
            lin_slots=col(lin, 0, np.int64),
            lin_cols=col(lin, 1, np.int64),
            lin_scale=col(lin, 2),
            lin_offset=col(lin, 3),
            lin_none=col(lin, 4, bool) if any(r[4] for r in lin) else None,
            lin_lo=col(lin, 5),
            lin_hi=col(lin, 6),
            head_slots=col(head, 0, np.int64),
            head_cols=col(head, 1, np.int64),
            mov_slots=col(mov, 0, np.int64),
            mov_cols=col(mov, 1, np.int64),
            mov_thr=col(mov, 2),
            speed_slots=col(spd, 0, np.int64),
            speed_vals=col(spd, 1),
            noise_cols=np.array(ncols, dtype=np.int64),
            noise_std=np.array([noise[c] for c in ncols]),
            norm_lo=np.where(present, self._lo, 0.0),
            norm_scale=np.where(present, 1.0 / self._span, 0.0),
            norm_clip=clip_out,
            act_ids=col(acts, 0, np.int64),
            act_motor=col(acts, 1, np.int64),
            act_speed=col(acts, 2),
        )

    def _alloc_buffers(self, lay: _Layout) -> None:
        if lay.models is not None:
            return
        m, B, n = lay.model, self.B, self.substeps
        lay.models = [m] * B
        lay.scratch = [mujoco.MjData(m) for _ in range(max(1, self.nthread))]
        lay.ctrl_buf = np.zeros((B, n, m.nu))
        lay.state_out = np.zeros((B, n, lay.nstate))
        lay.sd_out = np.zeros((B, n, m.nsensordata))
        lay.warm = np.zeros((B, m.nv))
        # fused reading plan: columns [linear | heading x | heading y | moving], values [lin|head|mov|speed]
        nl, nh, nm = lay.lin_slots.size, lay.head_slots.size, lay.mov_slots.size
        lay.seg = (nl, nh, nm)
        lay.g_cols = np.concatenate([lay.lin_cols, lay.head_cols, lay.head_cols + 1, lay.mov_cols]).astype(
            np.int64
        )
        src = {int(c): i for i, c in enumerate(lay.noise_cols)}
        pos = [i for i, c in enumerate(lay.g_cols) if int(c) in src]
        # normals [B, k] @ noise_mat [k, G]: one std per (noise source, gathered column) it feeds, else 0, so
        # the product adds z·std to exactly those columns (one product and zeros: the same numbers)
        if pos:
            srcs = [src[int(lay.g_cols[i])] for i in pos]
            lay.noise_mat = np.zeros((lay.noise_std.size, lay.g_cols.size))
            lay.noise_mat[srcs, pos] = lay.noise_std[srcs]
        lay.all_slots = np.concatenate(
            [lay.lin_slots, lay.head_slots, lay.mov_slots, lay.speed_slots]
        ).astype(np.int64)
        # linear labels and headings share one affine-floor-clip pass (headings: degrees, then mod 360)
        lay.lh_scale = np.concatenate([lay.lin_scale, np.full(nh, 180.0 / np.pi)])
        lay.lh_offset = np.concatenate([lay.lin_offset, np.full(nh, 360.5)])
        lay.lh_lo = np.concatenate([lay.lin_lo, np.zeros(nh)])
        lay.lh_hi = np.concatenate([lay.lin_hi, np.full(nh, 359.0)])
        lin_none = np.zeros(nl, bool) if lay.lin_none is None else lay.lin_none
        none = np.concatenate([lin_none, np.zeros(nh, bool)])
        lay.lh_floor = not none.all()
        lay.lh_none = none if none.any() else None
        lay.vals = np.zeros((B, lay.all_slots.size))
        lay.vals[:, nl + nh + nm :] = lay.speed_vals
        lay.raw = np.zeros((B, self.C))
        lay.norm_lo32 = lay.norm_lo.astype(np.float32)
        lay.norm_scale32 = lay.norm_scale.astype(np.float32)
        lay.cmd_to_ctrl = np.zeros((len(self._motors), m.nu))
        for aid, k, speed in zip(lay.act_ids, lay.act_motor, lay.act_speed, strict=True):
            lay.cmd_to_ctrl[k, aid] = speed
        if self._native is not None:
            self._plan_readout(lay)

    def _plan_readout(self, lay: _Layout) -> None:
        """The C read-out's plan for this layout: pointers into contiguous copies of the fused plan."""
        from curiotorch.native import ReadoutPlan

        def arr(x: np.ndarray | None, dtype: Any) -> np.ndarray | None:
            return None if x is None else np.ascontiguousarray(x, dtype=dtype)

        nl, nh, nm = lay.seg
        f64 = np.float64
        keep = {
            "g_cols": arr(lay.g_cols, np.int64),
            "noise_mat": arr(lay.noise_mat, f64),
            "lh_scale": arr(lay.lh_scale, f64),
            "lh_offset": arr(lay.lh_offset, f64),
            "lh_lo": arr(lay.lh_lo, f64),
            "lh_hi": arr(lay.lh_hi, f64),
            "lh_none": arr(lay.lh_none, np.uint8),
            "mov_thr": arr(lay.mov_thr, f64),
            "speed_vals": arr(lay.speed_vals, f64),
            "all_slots": arr(lay.all_slots, np.int64),
            "norm_lo": arr(lay.norm_lo32, np.float32),
            "norm_scale": arr(lay.norm_scale32, np.float32),
            "g": np.zeros(max(1, lay.g_cols.size)),
            "vals": np.zeros(max(1, lay.all_slots.size)),
        }
        plan = ReadoutPlan(B=self.B, C=self.C, G=lay.g_cols.size, nl=nl, nh=nh, nm=nm)
        plan.ns = lay.speed_slots.size
        plan.K = 0 if lay.noise_mat is None else lay.noise_mat.shape[0]
        for name, a in keep.items():
            setattr(plan, name, None if a is None else a.ctypes.data)
        plan.lh_floor, plan.norm_clip = int(lay.lh_floor), int(lay.norm_clip)
        lay.plan, lay.plan_arrays = plan, tuple(keep.values())

    # ------------------------------------------------------------------ state
    def _initialise(self) -> None:
        """Fresh robots in the schedule's step-0 configuration."""
        self.step_count = 0
        self._attached: list[str] = []
        self._cmd = np.zeros((self.B, len(self._motors)))
        lay = self._layout(frozenset())
        d = mujoco.MjData(lay.model)
        st = np.empty(lay.nstate)
        mujoco.mj_getState(lay.model, d, st, _STATE)
        self._lay = lay
        self._state = np.tile(st, (self.B, 1))
        for e in self.schedule.at(0):
            self._apply_entry(e.op, e.module, where=f"{self.schedule.path}: step 0")
        self._switch(frozenset(self._attached))
        if self.settle > 0:  # let the robot come to rest in its step-0 configuration, motors holding
            lay = self._lay
            d = lay.scratch[0]
            mujoco.mj_setState(lay.model, d, self._state[0], _STATE)
            d.ctrl[:] = 0.0
            mujoco.mj_step(lay.model, d, nstep=max(1, round(self.settle / self.timestep)))
            d.time = 0.0
            st = np.empty(lay.nstate)
            mujoco.mj_getState(lay.model, d, st, _STATE)
            self._state = np.tile(st, (self.B, 1))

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
        old = self._lay
        new = self._layout(modules)
        self._alloc_buffers(new)
        if new is not old:
            self._state = self._carry(old, new, self._state)
        self._lay = new
        if modules not in self._config_index:
            self._config_index[modules] = len(self._config_names)
            self._config_names.append("+".join(new.modules) or "none")
        self.configuration_name = self._config_names[self._config_index[modules]]
        self._config_t = torch.full((self.B,), self._config_index[modules], dtype=torch.int64)
        for slot in np.flatnonzero(new.present):
            self.slot_labels[slot] = self._labels[slot].name
        self._present_t = torch.from_numpy(np.tile(new.present, (self.B, 1)))
        self._mask_t = torch.from_numpy(np.tile(new.action_mask, (self.B, 1)))
        self._spec_mask.copy_(self._mask_t)  # in place: clones of the spec follow (LiveMaskCategorical)
        self._mask_np = new.action_mask
        self._mask_list = new.action_mask.tolist()
        self._any_action = bool(new.action_mask.any())
        # the motors present drive their actuators; detached motors forget their command
        for k, m in enumerate(self._motors):
            if m not in modules:
                self._cmd[:, k] = 0.0

    def _carry(self, old: _Layout, new: _Layout, state: np.ndarray) -> np.ndarray:
        """Map each robot's state from ``old`` to ``new`` by name (paper §4.1: no reset on reconfiguration).

        Joint positions/velocities and actuator activations of what stays are copied; new joints start at
        their reference pose, and a new actuator's activation (an ``intvelocity`` servo's target angle) starts
        at its joint's current position, so a motor plugged in holds the arm where it is.
        """
        mo, mn = old.model, new.model
        do, dn = mujoco.MjData(mo), mujoco.MjData(mn)
        qmap, vmap, amap, anew = [], [], [], []
        for j in range(mn.njnt):
            try:
                jo = mo.joint(mn.joint(j).name)
            except KeyError:
                continue
            nq = {0: 7, 1: 4}.get(int(mn.jnt_type[j]), 1)
            nv = {0: 6, 1: 3}.get(int(mn.jnt_type[j]), 1)
            qmap += [(int(mn.jnt_qposadr[j]) + i, int(jo.qposadr[0]) + i) for i in range(nq)]
            vmap += [(int(mn.jnt_dofadr[j]) + i, int(jo.dofadr[0]) + i) for i in range(nv)]
        for a in range(mn.nu):
            adr, num = int(mn.actuator_actadr[a]), int(mn.actuator_actnum[a])
            if num == 0:
                continue
            try:
                ao = mo.actuator(mn.actuator(a).name)
                if int(mo.actuator_actnum[ao.id]) == num:
                    amap += [(adr + i, int(mo.actuator_actadr[ao.id]) + i) for i in range(num)]
                    continue
            except KeyError:
                pass
            if int(mn.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT) and num == 1:
                jq = int(mn.jnt_qposadr[mn.actuator_trnid[a, 0]])
                anew.append((adr, jq, float(mn.actuator_gear[a, 0]) or 1.0))
        out = np.empty((state.shape[0], new.nstate))
        for b in range(state.shape[0]):
            mujoco.mj_setState(mo, do, state[b], _STATE)
            mujoco.mj_resetData(mn, dn)
            for i, k in qmap:
                dn.qpos[i] = do.qpos[k]
            for i, k in vmap:
                dn.qvel[i] = do.qvel[k]
            for i, k in amap:
                dn.act[i] = do.act[k]
            for i, jq, gear in anew:
                dn.act[i] = dn.qpos[jq] * gear
            dn.time = do.time
            mujoco.mj_getState(mn, dn, out[b], _STATE)
        return out

    def _ctrl(self) -> np.ndarray:
        lay = self._lay
        ctrl = np.zeros((self.B, lay.model.nu))
        if lay.act_ids.size:
            ctrl[:, lay.act_ids] = self._cmd[:, lay.act_motor] * lay.act_speed
        return ctrl

    def _forward_sensordata(self, state: np.ndarray | None = None) -> np.ndarray:
        """Sensor values of ``state`` (default: the current state) in the current model."""
        lay = self._lay
        if state is None:
            state = self._state
        d = lay.scratch[0]
        ctrl = self._ctrl()
        sd = np.empty((self.B, lay.model.nsensordata))
        for b in range(self.B):
            mujoco.mj_setState(lay.model, d, state[b], _STATE)
            d.ctrl[:] = ctrl[b]
            d.qacc_warmstart[:] = 0.0
            mujoco.mj_forward(lay.model, d)
            sd[b] = d.sensordata
        return sd

    # ------------------------------------------------------------------ observation
    def _observe(self, sd: np.ndarray) -> TensorDictBase:
        """Observation, zero reward and done from sensordata ``[B, nsensordata]`` (hot path: few ops)."""
        lay, B = self._lay, self.B
        if lay.plan is not None:
            if sd.dtype != np.float64 or sd.strides[1] != 8:  # rows of float64 columns, as MuJoCo gives them
                sd = np.ascontiguousarray(sd, dtype=np.float64)
            norm, raw = torch.empty(B, self.C), torch.empty(B, self.C)
            z = self._noise.normal(lay.noise_std.size) if lay.noise_mat is not None else sd
            bad = self._native.arm_readout(
                ctypes.byref(lay.plan),
                sd.ctypes.data,
                sd.strides[0] // 8,
                z.ctypes.data,
                z.strides[0] // 8,
                norm.data_ptr(),
                raw.data_ptr(),
            )
            if not bad:
                return self._observation(norm, raw)
            self._noise.counter -= lay.noise_std.size if lay.noise_mat is not None else 0  # same draws again
        return self._observe_numpy(sd)

    def _observe_numpy(self, sd: np.ndarray) -> TensorDictBase:
        """:meth:`_observe` in numpy (the reference of csrc/arm_readout.c, and its fallback)."""
        lay = self._lay
        nl, nh, nm = lay.seg
        g = sd[:, lay.g_cols]  # a copy: [linear | heading x | heading y | moving]
        if lay.noise_mat is not None:  # each sensor's normal, times its std, onto its gathered columns
            g += self._noise.normal(lay.noise_std.size) @ lay.noise_mat
        vals = lay.vals
        nlh = nl + nh
        if nh:  # heading angle (rad) in place of its x column: then scaled and floored as a linear label
            np.arctan2(g[:, nl:nlh], g[:, nlh : nlh + nh], out=g[:, nl:nlh])
        if nlh:
            v = vals[:, :nlh]
            np.multiply(g[:, :nlh], lay.lh_scale, out=v)  # heading: x 180/pi
            v += lay.lh_offset  # +0.5 for round-to-nearest: floor(x + 0.5); heading: +360.5
            if lay.lh_floor:
                np.floor(v, out=v) if lay.lh_none is None else np.copyto(v, np.floor(v), where=~lay.lh_none)
            if nh:
                np.remainder(vals[:, nl:nlh], 360.0, out=vals[:, nl:nlh])
            np.minimum(v, lay.lh_hi, out=v)
            np.maximum(v, lay.lh_lo, out=v)
        if nm:
            np.greater(np.abs(g[:, nlh + nh :]), lay.mov_thr, out=vals[:, nlh : nlh + nm])
        if not np.isfinite(vals).all():
            bad = [self._labels[s].name for s in lay.all_slots[~np.isfinite(vals).all(0)]]
            raise FloatingPointError(f"non-finite sensor values for labels {bad} (physics diverged?)")
        lay.raw[:, lay.all_slots] = vals
        raw = lay.raw.astype(np.float32)
        norm = raw - lay.norm_lo32  # 0 where absent
        norm *= lay.norm_scale32
        if lay.norm_clip:
            np.minimum(norm, 1.0, out=norm)
            np.maximum(norm, 0.0, out=norm)
        return self._observation(torch.from_numpy(norm), torch.from_numpy(raw))

    def _observation(self, norm: torch.Tensor, raw: torch.Tensor) -> TensorDictBase:
        B = self.B
        return tensordict_trusted(
            {
                "sensation": norm,
                "present": self._present_t.clone(),
                "raw": raw,
                "action_mask": self._mask_t.clone(),
                "configuration": self._config_t.clone(),
                "reward": torch.zeros(B, 1),
                "done": torch.zeros(B, 1, dtype=torch.bool),
                "terminated": torch.zeros(B, 1, dtype=torch.bool),
            },
            batch_size=self.batch_size,
        )

    # ------------------------------------------------------------------ EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        """Restart the run: fresh robots, ``step_count`` 0, the schedule's step-0 configuration."""
        self._initialise()
        return self._observe(self._forward_sensordata()).exclude("reward")

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        lay = self._lay
        action = entries(tensordict).get("action")
        if action is None:
            raise KeyError("ArmEnv: the input TensorDict has no 'action' (int64 [B])")
        self._command(action)
        self._t[0] += 1
        change = self._t[0] in self._change_steps
        sd, sense = self._physics(lay, change)
        if change and self._run_schedule(self.step_count):
            # sensors are read one substep before the period's end: carry that state over too
            return self._observe(self._forward_sensordata(self._carry(lay, self._lay, sense)))
        return self._observe(sd)

    def _command(self, action: torch.Tensor) -> None:
        """Check the chosen actions against the mask and set each robot's motor commands."""
        if self.B == 1:  # hot path of single-robot runs: plain Python on one int
            a = int(action)  # an action tensor of shape [1] or [] (or a number)
            if not (0 <= a < self.M and self._mask_list[a]):
                if a == NO_ACTION and not self._any_action:
                    return  # no motor attached: nothing to command
                self._bad_action(np.array([a]))
            self._cmd[0, self._motor_list[a]] = self._cmd_list[a]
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
        self._cmd[self._rows, self._act_motor[a]] = self._act_cmd[a]

    def _physics(self, lay: _Layout, keep_sense: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Advance every robot one control period (``substeps`` physics steps, commands held).

        Returns the sensordata of the last substep ``[B, nsensordata]`` (computed by MuJoCo at the state one
        substep before the period's end) and, when ``keep_sense``, that state ``[B, nstate]``. One robot on
        the calling thread steps its MjData directly; more go through ``mujoco.rollout`` (same numbers:
        the warm start is zeroed at every period's start in both).
        """
        n = self.substeps
        if self.B == 1 and self.nthread == 0:
            m, d = lay.model, lay.scratch[0]
            mujoco.mj_setState(m, d, self._state[0], _STATE)
            d.qacc_warmstart[:] = 0.0
            d.ctrl[:] = self._cmd[0] @ lay.cmd_to_ctrl
            sense = None
            if keep_sense and n > 1:
                mujoco.mj_step(m, d, nstep=n - 1)
                sense = np.empty((1, lay.nstate))
                mujoco.mj_getState(m, d, sense[0], _STATE)
                mujoco.mj_step(m, d)
            else:
                mujoco.mj_step(m, d, nstep=n)
            mujoco.mj_getState(m, d, self._state[0], _STATE)
            if sense is None and keep_sense:
                sense = self._state.copy()
            return d.sensordata[None], sense
        lay.ctrl_buf[:] = (self._cmd @ lay.cmd_to_ctrl)[:, None, :]
        self._pool.rollout(
            lay.models,
            lay.scratch,
            self._state,
            lay.ctrl_buf,
            nstep=n,
            skip_checks=True,
            initial_warmstart=lay.warm,
            state=lay.state_out,
            sensordata=lay.sd_out,
        )
        self._state[:] = lay.state_out[:, -1]  # in place: attribute assignment on an nn.Module is slow
        sense = (lay.state_out[:, -2] if n > 1 else lay.state_out[:, -1]).copy() if keep_sense else None
        return lay.sd_out[:, -1], sense

    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``EnvBase.step`` without its generic per-step bookkeeping (the env's outputs are complete).

        Same result as ``EnvBase.step``: the input with ``"next"`` set (tens of µs less per step at B = 1,
        where the physics takes ~300 µs; :func:`curiotorch.tdcompat.step_trusted`). Inputs with TorchRL's
        partial-step key ``"_step"`` or a preset ``"next"`` go through ``EnvBase.step`` unchanged.
        """
        return step_trusted(self, tensordict, super().step)

    @property
    def step_count(self) -> int:
        """Agent steps taken since reset (schedules are keyed on it)."""
        return self._t[0]

    @step_count.setter
    def step_count(self, value: int) -> None:
        self._t[0] = int(value)

    def _run_schedule(self, step: int) -> bool:
        """Apply the schedule's entries for ``step``; True if the configuration changed."""
        changed = False
        for e in self.schedule.at(step):
            changed |= self._apply_entry(e.op, e.module, where=f"{self.schedule.path}: step {step}")
        if changed:
            self._switch(frozenset(self._attached))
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
        """Stop MuJoCo's rollout threads (if any) and mark the env closed."""
        pool = self.__dict__.get("_pool")
        if pool is not None and self.nthread > 0:
            pool.close()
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
        return self._observe(self._forward_sensordata()).exclude("reward")

    def detach(self, module: str) -> TensorDictBase:
        """Detach ``module`` now (fault injection); returns the observation in the new configuration."""
        self.catalogue.module(module, where="detach")
        if module not in self._attached:
            raise ValueError(f"detach: module {module!r} is not attached (attached: {self._attached})")
        self._attached.remove(module)
        self._switch(frozenset(self._attached))
        return self._observe(self._forward_sensordata()).exclude("reward")

    @property
    def attached(self) -> list[str]:
        """Modules attached now, in order of attachment."""
        return list(self._attached)

    # ------------------------------------------------------------------ strings
    @staticmethod
    def _obs(td: TensorDictBase, key: str) -> torch.Tensor:
        if key in td:
            return td.get(key)
        return td.get(("next", key))

    def sensation_strings(self, td: TensorDictBase) -> list[str]:
        """The paper's ``S((label:value)...)`` per robot (raw units, present labels, slot order)."""
        raw = self._obs(td, "raw").reshape(-1, self.C).tolist()
        pres = self._obs(td, "present").reshape(-1, self.C).tolist()
        names = [lab.name for lab in self._labels]
        return [
            format_sensation({n: v for n, v, p in zip(names, r, ps, strict=True) if p})
            for r, ps in zip(raw, pres, strict=True)
        ]

    def action_strings(self, td: TensorDictBase) -> list[str]:
        """The available action set per robot, e.g. ``A1 A2 A3``."""
        mask = self._obs(td, "action_mask").reshape(-1, self.M).tolist()
        return [format_actions([n for n, ok in zip(self.action_names, ms, strict=True) if ok]) for ms in mask]

    # ------------------------------------------------------------------ physics access, checkpoints
    def physics_state(self) -> dict[str, np.ndarray]:
        """Each robot's MuJoCo state: ``qpos [B, nq]``, ``qvel [B, nv]``, ``act``, ``ctrl``, ``time [B]``."""
        lay = self._lay
        m, d = lay.model, mujoco.MjData(lay.model)
        out: dict[str, list] = {"qpos": [], "qvel": [], "act": [], "time": []}
        for b in range(self.B):
            mujoco.mj_setState(m, d, self._state[b], _STATE)
            out["qpos"].append(d.qpos.copy())
            out["qvel"].append(d.qvel.copy())
            out["act"].append(d.act.copy())
            out["time"].append(d.time)
        res = {k: np.array(v) for k, v in out.items()}
        res["ctrl"] = self._ctrl()
        return res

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
            "state": torch.from_numpy(self._state.copy()),
            "qpos": torch.from_numpy(phys["qpos"]),
            "qvel": torch.from_numpy(phys["qvel"]),
            "act": torch.from_numpy(phys["act"]),
            "ctrl": torch.from_numpy(phys["ctrl"]),
            "time": torch.from_numpy(phys["time"]),
            "cmd": torch.from_numpy(self._cmd.copy()),
            "noise": self._noise.state_dict(),
            "slot_labels": list(self.slot_labels),
            "configurations": [list(n.split("+")) if n != "none" else [] for n in self._config_names],
            "schedule": str(self.schedule.path),
            "batch_size": self.B,
        }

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
        for mods in sd["configurations"]:
            fs = frozenset(mods)
            self._config_index[fs] = len(self._config_names)
            self._config_names.append("+".join(m for m in self._module_order if m in fs) or "none")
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
        self._lay = lay
        self._state = state.copy()
        self._switch(frozenset(attached))
        self._cmd = sd["cmd"].numpy().astype(np.float64).copy()
        self.step_count = int(sd["step_count"])
        self._noise.load_state_dict(noise)
        self.slot_labels = list(sd["slot_labels"])
