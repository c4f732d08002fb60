"""The arm's stepper: B robots' physics, control periods and reconfiguration (paper §4.1).

B independent robots share one MjModel per configuration (:class:`~.layout.Layout`), each with its own
physical state (a row of :attr:`Stepper.state`). A control period is ``substeps`` physics steps with the
motor commands held: one robot on the calling thread steps its ``MjData`` directly, more go through
``mujoco.batch`` (MuJoCo >= 4.1; ``mujoco.rollout`` before it). The numbers are the same on every path:
the warm start is zeroed at every period's start in all. The direct and batch paths compute the sensors,
which feed nothing back into the physics, only in a period's last substep (``mjDSBL_SENSOR`` before it:
~10 % of a substep's cost on the paper's arm); ``mujoco.rollout`` computes them in every substep. A
reconfiguration switches the model and carries each robot's state over by joint and actuator name
(:func:`carry_state`): no reset.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from curiotorch.envs.arm.layout import STATE, Layout

try:  # MuJoCo >= 4.1
    from mujoco import batch as mj_batch
except ImportError:  # pragma: no cover - older MuJoCo: mujoco.rollout
    mj_batch = None

__all__ = ["QUIET", "Stepper", "carry_state"]

#: ``disableflags`` bits added in the substeps before a period's last: no sensors
QUIET = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


def _columns(m: mujoco.MjModel, sub: int, spec: int) -> np.ndarray:
    """Columns of state ``sub``'s values in a state vector of ``spec`` (``mj_getState`` order: by bit)."""
    cols, at = [], 0
    for bit in sorted(int(b) for b in mujoco.mjtState.__members__.values() if int(b) & (int(b) - 1) == 0):
        if not bit & spec:
            continue
        size = mujoco.mj_stateSize(m, bit)
        if bit & sub:
            cols.extend(range(at, at + size))
        at += size
    return np.asarray(cols, dtype=np.int64)


class _Buffers:
    """Per-configuration buffers for B robots: a ``mujoco.batch.Batch`` or ``mujoco.rollout``'s arrays."""

    def __init__(self, lay: Layout, b: int, n: int, nthread: int, batched: bool) -> None:
        m = lay.model
        self.scratch = [mujoco.MjData(m) for _ in range(max(1, nthread))]
        self.batch = None
        # one robot on the calling thread (Stepper._advance_one): views of its MjData's arrays, made once
        d = self.scratch[0]
        self.d_ctrl, self.d_warm, self.d_sd = d.ctrl, d.qacc_warmstart, d.sensordata[None]
        self.opt, self.loud = m.opt, int(m.opt.disableflags)
        if batched:  # the state rows hold mjSTATE_INTEGRATION: STATE's columns of them, the warm start
            self.batch = mj_batch.Batch(m, b, nthread=max(1, nthread))
            self.cols = _columns(m, int(STATE), int(mujoco.mjtState.mjSTATE_INTEGRATION))
            self.warm = self.batch.bind("qacc_warmstart")
            self.ctrl = self.batch.bind("ctrl")
            self.sd = self.batch.bind("sensordata")
            self.flags = self.batch.expand("opt.disableflags")
            self.frc = None  # per-robot actuator torque limits, expanded at the first motor fault
            return
        self.models = [m] * b
        self.ctrl = np.zeros((b, n, m.nu))
        self.state_out = np.zeros((b, n, lay.nstate))
        self.sd_out = np.zeros((b, n, m.nsensordata))
        self.warm = np.zeros((b, m.nv))


class Stepper:
    """The physics of B robots in the current configuration.

    Args:
        batch_size: B.
        motors: number of motors of the catalogue (columns of :attr:`cmd`).
        substeps: physics steps per control period.
        nthread: threads stepping the robots (0: the calling thread).
        batched: step B > 1 robots through ``mujoco.batch`` (default: when MuJoCo has it), else through
            ``mujoco.rollout`` (same numbers).

    :attr:`state` ``[B, nstate]`` is each robot's physical state (``mjSTATE_FULLPHYSICS``), :attr:`cmd`
    ``[B, motors]`` each motor's command (+1 forward, −1 backward, 0 stop), held over a period.
    """

    def __init__(
        self, batch_size: int, motors: int, substeps: int, nthread: int, batched: bool | None = None
    ) -> None:
        self.B, self.substeps, self.nthread = int(batch_size), int(substeps), int(nthread)
        self.batched = mj_batch is not None and (batched is None or bool(batched))
        self.cmd = np.zeros((self.B, motors))
        # motor faults (curiotorch/envs/faults.py), [B, motors] or None (none): a command gain (reversed -1,
        # stalled 0) and a torque-limit scale (weakened, dead), per robot
        self.gain: np.ndarray | None = None
        self.force: np.ndarray | None = None
        # one robot on the calling thread (``_direct``): after a period its scratch MjData holds the state,
        # which is read out into ``_state`` only when asked for (``state``), and not set again before the
        # next period unless something else used that MjData or set the state (``_live`` False)
        self._live = False
        self._state = np.zeros((self.B, 0))
        self.lay: Layout | None = None
        self._bufs: dict[tuple[str, ...], _Buffers] = {}
        self._buf: _Buffers | None = None
        self._pool = None if self.batched else mj_rollout.Rollout(nthread=self.nthread)
        self._direct = self.B == 1 and self.nthread == 0  # one robot: step its MjData, no rollout

    @property
    def state(self) -> np.ndarray:
        """Each robot's physical state ``[B, nstate]`` (``mjSTATE_FULLPHYSICS``), current model."""
        if self._live:  # one robot: its MjData holds the state since the last period (_advance_one)
            mujoco.mj_getState(self.lay.model, self._buf.scratch[0], self._state[0], STATE)
            self._live = False  # the caller may change the rows: the next period sets them again
        return self._state

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self._live = False
        self._state = value

    def live_data(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """One robot on the calling thread: the model and the ``MjData`` that :meth:`advance` steps, holding
        the robot's state, for a caller that steps it the same way itself (the fused loop,
        :mod:`curiotorch.envs.arm.fused`)."""
        if not self._direct:
            raise RuntimeError("live_data: only one robot stepped on the calling thread has one MjData")
        lay, d = self.lay, self._buf.scratch[0]
        if not self._live:
            mujoco.mj_setState(lay.model, d, self._state[0], STATE)
            self._live = True
        return lay.model, d

    @property
    def data(self) -> mujoco.MjData:
        """The current configuration's scratch ``MjData`` (its state then is no longer the robot's)."""
        self.state  # noqa: B018 - read a live state out before the caller overwrites it
        return self._buf.scratch[0]

    def start(self, lay: Layout) -> None:
        """Fresh robots at the model's initial state in configuration ``lay``."""
        self.switch(lay, carry=False)
        st = np.empty(lay.nstate)
        mujoco.mj_getState(lay.model, mujoco.MjData(lay.model), st, STATE)
        self.state = np.tile(st, (self.B, 1))
        self.cmd[:] = 0.0

    def switch(self, lay: Layout, carry: bool = True) -> None:
        """Make ``lay`` the current configuration, carrying each robot's state over when ``carry``."""
        self.state  # noqa: B018 - a live state out of the old configuration's MjData first
        buf = self._bufs.get(lay.modules)
        if buf is None:
            buf = self._bufs[lay.modules] = _Buffers(lay, self.B, self.substeps, self.nthread, self.batched)
        if carry and self.lay is not None and lay is not self.lay:
            self.state = carry_state(self.lay, lay, self.state)
        self.lay, self._buf = lay, buf

    def _commands(self) -> np.ndarray:
        """Each robot's motor commands as the motors carry them out (a motor fault's gain applied)."""
        return self.cmd if self.gain is None else self.cmd * self.gain

    def _forcerange(self, lay: Layout) -> np.ndarray:
        """The actuators' torque limits ``[B, nu, 2]`` under the motor faults' scales (``self.force``)."""
        base = np.broadcast_to(lay.model.actuator_forcerange, (self.B, *lay.model.actuator_forcerange.shape))
        frc = base.copy()
        if self.force is not None and lay.act_ids.size:
            frc[:, lay.act_ids, :] = base[:, lay.act_ids, :] * self.force[:, lay.act_motor, None]
        return frc

    def settle(self, steps: int) -> None:
        """Let robot 0 come to rest (``steps`` physics steps, motors holding); every robot starts there at
        time 0."""
        lay, d = self.lay, self.data
        mujoco.mj_setState(lay.model, d, self.state[0], STATE)
        d.ctrl[:] = 0.0
        mujoco.mj_step(lay.model, d, nstep=max(1, steps))
        d.time = 0.0
        st = np.empty(lay.nstate)
        mujoco.mj_getState(lay.model, d, st, STATE)
        self.state = np.tile(st, (self.B, 1))

    def advance(self, keep_sense: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Advance every robot one control period (``substeps`` physics steps, commands held).

        Returns the sensordata of the last substep ``[B, nsensordata]`` (computed by MuJoCo at the state one
        substep before the period's end) and, when ``keep_sense``, that state ``[B, nstate]``.
        """
        lay, n = self.lay, self.substeps
        if self._direct:
            return self._advance_one(keep_sense)
        buf = self._buf
        if buf.batch is not None:
            rows, cols = buf.batch.state, buf.cols
            rows[:, cols] = self._state
            buf.warm[:] = 0.0
            buf.ctrl[:] = self._commands() @ lay.cmd_to_ctrl
            if self.force is not None or buf.frc is not None:  # motor faults: per-robot torque limits
                if buf.frc is None:
                    buf.frc = buf.batch.expand("actuator_forcerange")
                buf.frc[:] = self._forcerange(lay)
            sense = None
            if n > 1:
                buf.flags[:] = buf.loud | QUIET
                try:
                    buf.batch.step(nstep=n - 1)
                finally:
                    buf.flags[:] = buf.loud
                if keep_sense:
                    sense = rows[:, cols]
            buf.batch.step(nstep=1)
            self._state[:] = rows[:, cols]
            if sense is None and keep_sense:
                sense = self._state.copy()
            return buf.sd, sense
        if self.force is not None:
            raise ValueError("a weakened or dead motor needs mujoco.batch (MuJoCo >= 4.1) at B > 1")
        buf.ctrl[:] = (self._commands() @ lay.cmd_to_ctrl)[:, None, :]
        self._pool.rollout(
            buf.models,
            buf.scratch,
            self.state,
            buf.ctrl,
            nstep=n,
            skip_checks=True,
            initial_warmstart=buf.warm,
            state=buf.state_out,
            sensordata=buf.sd_out,
        )
        self.state[:] = buf.state_out[:, -1]
        sense = (buf.state_out[:, -2] if n > 1 else buf.state_out[:, -1]).copy() if keep_sense else None
        return buf.sd_out[:, -1], sense

    def _advance_one(self, keep_sense: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`advance` of one robot on the calling thread: its scratch ``MjData`` stepped directly.

        The state stays in that ``MjData`` between periods (``mj_getState``/``mj_setState`` only when
        something else reads or sets it: :attr:`state`); the state round trip is exact, so the numbers are
        those of setting it every period.
        """
        lay, n, buf = self.lay, self.substeps, self._buf
        m, d = lay.model, buf.scratch[0]
        if not self._live:
            mujoco.mj_setState(m, d, self._state[0], STATE)
        buf.d_warm[:] = 0.0
        if self.gain is None:
            np.dot(self.cmd[0], lay.cmd_to_ctrl, out=buf.d_ctrl)
        else:
            buf.d_ctrl[:] = (self.cmd[0] * self.gain[0]) @ lay.cmd_to_ctrl
        sense = None
        frc0 = None
        if self.force is not None:  # a weakened or dead motor: its torque limit for this period
            frc0 = m.actuator_forcerange.copy()
            m.actuator_forcerange[:] = self._forcerange(lay)[0]
        try:
            if n > 1:
                opt, loud = buf.opt, buf.loud
                opt.disableflags = loud | QUIET
                try:
                    mujoco.mj_step(m, d, nstep=n - 1)
                finally:
                    opt.disableflags = loud
                if keep_sense:
                    sense = np.empty((1, lay.nstate))
                    mujoco.mj_getState(m, d, sense[0], STATE)
            mujoco.mj_step(m, d)
        finally:
            if frc0 is not None:
                m.actuator_forcerange[:] = frc0
        self._live = True
        if sense is None and keep_sense:
            sense = self.state.copy()
        return buf.d_sd, sense

    def ctrl(self) -> np.ndarray:
        """Each robot's actuator controls ``[B, nu]`` (rad/s) from its motor commands."""
        lay = self.lay
        ctrl = np.zeros((self.B, lay.model.nu))
        if lay.act_ids.size:
            ctrl[:, lay.act_ids] = self._commands()[:, lay.act_motor] * lay.act_speed
        return ctrl

    def sensordata(self, state: np.ndarray | None = None) -> np.ndarray:
        """Sensor values ``[B, nsensordata]`` of ``state`` (default: the current state), current model."""
        lay = self.lay
        d = self.data  # reads a live state out first
        if state is None:
            state = self.state
        ctrl = self.ctrl()
        sd = np.empty((self.B, lay.model.nsensordata))
        frc = self._forcerange(lay) if self.force is not None else None
        frc0 = lay.model.actuator_forcerange.copy()
        try:
            for b in range(self.B):
                mujoco.mj_setState(lay.model, d, state[b], STATE)
                d.ctrl[:] = ctrl[b]
                d.qacc_warmstart[:] = 0.0
                if frc is not None:
                    lay.model.actuator_forcerange[:] = frc[b]
                mujoco.mj_forward(lay.model, d)
                sd[b] = d.sensordata
        finally:
            lay.model.actuator_forcerange[:] = frc0
        return sd

    def physics_state(self) -> dict[str, np.ndarray]:
        """Each robot's ``qpos [B, nq]``, ``qvel [B, nv]``, ``act``, ``ctrl`` and ``time [B]``."""
        lay = self.lay
        m, d = lay.model, mujoco.MjData(lay.model)
        out: dict[str, list] = {"qpos": [], "qvel": [], "act": [], "time": []}
        for b in range(self.B):
            mujoco.mj_setState(m, d, self.state[b], STATE)
            out["qpos"].append(d.qpos.copy())
            out["qvel"].append(d.qvel.copy())
            out["act"].append(d.act.copy())
            out["time"].append(d.time)
        res = {k: np.array(v) for k, v in out.items()}
        res["ctrl"] = self.ctrl()
        return res

    def close(self) -> None:
        """Stop the rollout threads (if any; a batch's threads end with it)."""
        if self.nthread > 0 and self._pool is not None:
            self._pool.close()


def carry_state(old: Layout, new: Layout, state: np.ndarray) -> np.ndarray:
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
        mujoco.mj_setState(mo, do, state[b], STATE)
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
        mujoco.mj_getState(mn, dn, out[b], STATE)
    return out
