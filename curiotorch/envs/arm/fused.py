"""One arm and its agent stepped together in C at B = 1: the collector's fused loop (docs/arm.md).

At B = 1 a control period's physics takes ~270 µs here, and the Python between two periods (the agent's
checks and its kernel call, the command, the read-out call, the observation's TensorDict, the collector's
bookkeeping) ~80 µs more, most of it memory traffic after MuJoCo has evicted the interpreter's data. The
fused loop (``csrc/arm_loop.c``) runs a stretch of steps without returning to Python: the guard's check,
the agent's native step (``csrc/agent_step.c``, called through its address), the command, the period's
``mj_step`` calls and the read-out (``csrc/arm_readout.c``), on the same buffers and in the same order as
the Python path, so the numbers are the same bits (tests/test_fused_loop.py).

:class:`FusedLoop` stops before every step the Python path handles differently: a step that reconfigures
the robot (the schedule's change steps), a sensation the guard repairs, a read-out with a non-finite value
(finished here through the Python read-out), an action the env refuses (raised as the env raises it). It
applies to an :class:`~curiotorch.envs.arm.env.ArmEnv` of one robot on the calling thread without faults
in force, with its native read-out, and to an agent whose native kernel runs (``agent.native_handle``);
otherwise :meth:`ArmEnv.fused_loop <curiotorch.envs.arm.env.ArmEnv.fused_loop>` gives None and the
collector steps through Python. This module is also the one place that reads MuJoCo's raw struct
addresses (``MjModel._address``, ``MjData._address``) and its library's ``mj_step`` address.
"""

from __future__ import annotations

import ctypes
import functools
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch

from curiotorch import cbuild
from curiotorch.envs.arm.stepper import QUIET

__all__ = ["FusedLoop", "library", "unavailable_reason"]

_MUJOCO_DIR = Path(mujoco.__file__).resolve().parent
_INCLUDE = _MUJOCO_DIR / "include"
SOURCES = (cbuild.CSRC / "arm_loop.c", cbuild.CSRC / "arm_readout.c")
# the mujoco headers give the model and data layouts: a new MuJoCo is a new library
HEADERS = (cbuild.CSRC / "arm_readout.h", cbuild.CSRC / "unit_range.h",
           *sorted((_INCLUDE / "mujoco").glob("*.h")))

#: Version of the ``arm_loop`` layout; csrc/arm_loop.c's ``ARM_LOOP_VERSION`` must be the same.
ARM_LOOP_VERSION = 1

# csrc/arm_loop.c's statuses
DONE, OUTSIDE_UNIT, AGENT_REFUSED, BAD_ACTION, BAD_READOUT = range(5)


class LoopCtx(ctypes.Structure):
    """Mirror of ``arm_loop`` in csrc/arm_loop.c (same field order and types; checked against the
    library's ``arm_loop_size()`` and ``arm_loop_version()`` when it is loaded)."""

    _fields_ = [
        *[(n, ctypes.c_void_p) for n in ("agent_step", "agent_ctx", "present", "available")],
        *[(n, ctypes.c_int64) for n in ("C", "MA", "t0")],
        *[(n, ctypes.c_void_p) for n in ("out_f", "out_q", "out_i")],
        *[(n, ctypes.c_int64) for n in ("f_row", "q_row", "i_row")],
        *[(n, ctypes.c_void_p) for n in ("mj_step", "model", "data")],
        ("substeps", ctypes.c_int64),
        ("loud", ctypes.c_int32),
        ("quiet", ctypes.c_int32),
        *[(n, ctypes.c_void_p) for n in ("cmd", "act_motor", "act_cmd", "cmd_to_ctrl")],
        *[(n, ctypes.c_int64) for n in ("motors", "any_action")],
        *[(n, ctypes.c_void_p) for n in ("plan", "normals")],
        ("nk", ctypes.c_int64),
        *[(n, ctypes.c_void_p) for n in ("sens", "raw")],
    ]


def _bind(lib: ctypes.CDLL) -> None:
    p = ctypes.c_void_p
    lib.arm_loop_run.argtypes = [p, ctypes.c_int64, p]
    lib.arm_loop_run.restype = ctypes.c_int64
    cbuild.check_layout(lib, "arm_loop", LoopCtx, ARM_LOOP_VERSION, "csrc/arm_loop.c")


_KERNEL = cbuild.Kernel(
    "curiotorch_arm_loop", SOURCES, HEADERS, _bind, flags=(f"-I{_INCLUDE}",)
)


def library() -> ctypes.CDLL | None:
    """The compiled fused loop (built on first call), or None (:func:`unavailable_reason` says why)."""
    return _KERNEL.library()


def unavailable_reason() -> str | None:
    """Why :func:`library` is None (None when it is available or was not asked for yet)."""
    return _KERNEL.unavailable_reason()


@functools.cache
def _mj_step_address() -> int:
    """The address of ``mj_step`` in the MuJoCo library the mujoco package loaded."""
    pattern = {"win32": "mujoco*.dll", "darwin": "libmujoco*.dylib"}.get(sys.platform, "libmujoco.so*")
    found = sorted(p for p in _MUJOCO_DIR.glob(pattern) if "filament" not in p.name)
    if not found:
        raise RuntimeError(f"no MuJoCo library ({pattern}) in {_MUJOCO_DIR}")
    lib = ctypes.CDLL(str(found[0]))  # loaded already by the mujoco package: the same library
    return ctypes.cast(lib.mj_step, ctypes.c_void_p).value


class FusedLoop:
    """Steps of one ``ArmEnv`` robot and its agent in C (module doc); made by ``ArmEnv.fused_loop``."""

    def __init__(self, env: Any, agent: Any, lib: ctypes.CDLL) -> None:
        self.env, self.agent, self.lib = env, agent, lib
        self._run = lib.arm_loop_run
        self._mj_step = _mj_step_address()
        self._ctx = LoopCtx()
        self._ref = ctypes.byref(self._ctx)
        self._done = ctypes.c_int64(0)
        self._done_ref = ctypes.byref(self._done)
        self._change = sorted(env._change_steps)
        self._kept: list[np.ndarray] = []
        self._layouts: dict[int, tuple[Any, bool]] = {}

    def applies(self) -> bool:
        """True while the env is in a state the C loop reproduces: no fault, the native read-out, one motor
        per actuator (one robot on the calling thread is fixed for the env's life: ``ArmEnv.fused_loop``)."""
        env = self.env
        st = env._stepper
        return (
            st.gain is None
            and st.force is None
            and not env._faults
            and env._readout.native is not None
            and self._one_motor_per_actuator(st.lay)
        )

    def _one_motor_per_actuator(self, lay: Any) -> bool:
        """Whether every actuator's control has one term at most (C's sum is then numpy's dot, bitwise)."""
        ok = self._layouts.get(id(lay))
        if ok is None or ok[0] is not lay:
            ok = self._layouts[id(lay)] = (lay, bool((np.count_nonzero(lay.cmd_to_ctrl, axis=0) <= 1).all()))
        return ok[1]

    def _array(self, a: np.ndarray, dtype: Any) -> np.ndarray:
        """``a`` as a C-ordered array of ``dtype``, kept alive (the env's own arrays are already)."""
        if a.dtype != dtype or not a.flags.c_contiguous:
            a = np.ascontiguousarray(a, dtype=dtype)
            self._kept.append(a)
        return a

    def steps_before_change(self) -> int:
        """How many steps may run before the next one that reconfigures (a large number when none does)."""
        t = self.env._t[0]
        nxt = next((c for c in self._change if c > t), None)
        return sys.maxsize if nxt is None else nxt - t - 1

    def run(
        self,
        sens: torch.Tensor,
        present: torch.Tensor,
        mask: torch.Tensor,
        rows: Any,
        j: int,
        n: int,
        sens_rows: torch.Tensor,
        raw_rows: torch.Tensor,
    ) -> tuple[int, Any]:
        """Up to ``n`` steps from S(t) = ``sens`` into the agent's ``rows`` from row ``j``; S(t + 1..) go to
        ``sens_rows`` / ``raw_rows`` ``[n + 1, 1, C]`` from row 1 (row 0 is set to ``sens``).

        Returns the number of steps taken, and the observation TensorDict of the last one when the Python
        read-out made it (a non-finite reading), else None (its values are ``sens_rows[k]``, ``raw_rows[k]``).
        0 means the next step must go through the Python path.
        """
        env = self.env
        self._kept.clear()
        k = min(n, self.steps_before_change())
        if k <= 0 or not self.applies():
            return 0, None
        handle = self.agent.native_handle(sens, present, env.slot_labels, mask, env.action_names, rows, j)
        if handle is None:
            return 0, None
        step_fn, agent_ctx, t0, present, mask = handle
        st = env._stepper
        model, data = st.live_data()
        lay, readout, noise = st.lay, env._readout, env._noise
        if sens_rows[0].data_ptr() != sens.data_ptr():
            sens_rows[0].copy_(sens)
        c = self._ctx
        c.agent_step, c.agent_ctx, c.t0 = step_fn, agent_ctx, t0
        c.present, c.available = present.data_ptr(), mask.data_ptr()
        c.C, c.MA = sens.shape[1], mask.shape[1]
        (f, q, i), (fb, qb, ib) = rows.ptrs, rows.row_bytes
        c.out_f, c.out_q, c.out_i = f + j * fb, q + j * qb, i + j * ib
        c.f_row, c.q_row, c.i_row = fb // rows.f.element_size(), qb // rows.q.element_size(), ib // 8
        c.mj_step, c.model, c.data = self._mj_step, model._address, data._address
        c.substeps, c.loud, c.quiet = st.substeps, st._buf.loud, QUIET
        cmd, ctc = st.cmd, self._array(lay.cmd_to_ctrl, np.float64)
        c.cmd = cmd.ctypes.data  # float64 [1, motors], C order (Stepper)
        c.act_motor = self._array(env._act_motor, np.int64).ctypes.data
        c.act_cmd = self._array(env._act_cmd, np.float64).ctypes.data
        c.cmd_to_ctrl = ctc.ctypes.data
        c.motors, c.any_action = ctc.shape[0], int(env._any_action)
        c.plan, c.nk = ctypes.addressof(readout.native), readout.nk
        start = noise.counter
        c.normals = noise.normal_address(k * readout.nk)[0] if readout.nk else None
        c.sens, c.raw = sens_rows[0].data_ptr(), raw_rows[0].data_ptr()
        status = self._run(self._ref, k, self._done_ref)
        done = self._done.value
        noise.counter = start + done * readout.nk
        self.agent.native_steps_done(rows, done)
        env._t[0] += done
        if status == BAD_ACTION:  # the agent stepped; the env refuses its action as _command would
            self.agent.native_steps_done(rows, 1)
            env._bad_action(np.array([int(rows.i[j + done, 0, 0])]))
            raise RuntimeError("fused loop: the env refused an action it accepts")  # pragma: no cover
        if status == BAD_READOUT:  # agent, command and physics done: the Python read-out names the fault
            self.agent.native_steps_done(rows, 1)
            env._t[0] += 1
            return done + 1, env._observe(st._buf.d_sd, shared=True)
        return done, None
