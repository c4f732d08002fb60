"""The arm's sensor read-out: MuJoCo sensordata -> the raw and normalised values of the label slots.

Every label kind of the catalogue (:mod:`curiotorch.envs.catalogue`: ``linear``, ``heading``, ``moving``,
``speed``) is read here and nowhere else. :func:`plan_readout` compiles the labels of one configuration
into a :class:`ReadoutPlan`: one gather of sensordata columns ``[linear | heading x | heading y | moving]``,
the noise each column gets, one affine–floor–clip pass shared by linear labels and headings, and the slot
of every value. :class:`Readout` runs a plan for B robots, in numpy (:meth:`Readout.read_numpy`, the
reference) or in C (csrc/arm_readout.c, same bits, ~30 µs less per step at B = 1) on the same arrays: the
C kernel's plan (:class:`CPlan`) points into the plan's own numpy arrays.

A new label kind is: its schema in ``catalogue.py``, its entry in :func:`plan_readout`, its step in
:meth:`Readout.read_numpy` and in ``arm_readout.c`` (and the plan's fields they need, mirrored in
:class:`CPlan`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch

from curiotorch.envs.catalogue import Catalogue, LabelSpec
from curiotorch.envs.mjcf import RobotDescriptionError
from curiotorch.envs.noise import NoiseStream
from curiotorch.normaliser import Normaliser, normalise_rows

__all__ = ["CPlan", "Readout", "ReadoutPlan", "plan_readout"]


@dataclass
class ReadoutPlan:
    """How to read one configuration's labels (arrays in the dtypes and layout the C kernel takes)."""

    C: int  # label slots
    present: np.ndarray  # bool [C]: the slots this configuration's labels fill
    seg: tuple[int, int, int, int]  # values per kind: linear, heading, moving, speed
    g_cols: np.ndarray  # int64 [G] sensordata columns [linear | heading x | heading y | moving]
    noise_std: np.ndarray  # [K] std of each noisy sensordata column (K normals drawn per robot and step)
    noise_mat: np.ndarray | None  # [K, G] std of source k on gathered column j, else 0; None: noiseless
    lh_scale: np.ndarray  # [nl + nh] linear: scale; heading: 180 / pi * n / 360 (n counts per turn)
    lh_offset: np.ndarray  # [nl + nh] linear: offset (+0.5 when rounded to nearest); heading: n + 0.5
    lh_lo: np.ndarray  # [nl + nh] clip low
    lh_hi: np.ndarray  # [nl + nh] clip high
    lh_none: np.ndarray | None  # bool [nl + nh]: not floored (None: every value floored)
    lh_floor: bool  # some value is floored
    lh_abs: np.ndarray | None  # bool [nl + nh]: the sensor value's magnitude (None: no such label)
    mov_thr: np.ndarray  # [nm] rad/s
    speed_vals: np.ndarray  # [ns] constant speed settings
    all_slots: np.ndarray  # int64 [nl + nh + nm + ns] slot of each value
    norm_lo: np.ndarray  # float32 [C] declared range low where present, else 0 (Normaliser.table)
    norm_scale: np.ndarray  # float32 [C] 1 / span where present, else 0
    norm_clip: bool  # some raw value can leave its declared range: clip the normalised one to [0, 1]
    slot_names: tuple[str | None, ...]  # label name of every present slot (for error messages)


# A kind's entry: (label, slot, sensor column lookup, motor speed setting or None) -> the row it adds to its
# segment. ``cols(name, need)`` is the first sensordata column of sensor ``name`` (which must have ``need``
# values).
Cols = Callable[[str, int], int]


def _linear(lab: LabelSpec, cols: Cols, speed: float | None) -> tuple:
    lo, hi = lab.clip if lab.clip is not None else lab.range
    half = 0.5 if lab.round == "nearest" else 0.0  # round to nearest: floor(x + 0.5)
    col = cols(lab.sensor, lab.index + 1) + lab.index
    return col, lab.scale, lab.offset + half, lab.round == "none", lo, hi, lab.abs


def _heading(lab: LabelSpec, cols: Cols, speed: float | None) -> tuple:
    return cols(lab.sensor, 2), lab.range[1] + 1.0  # a framexaxis sensor: x, y; counts per turn


def _moving(lab: LabelSpec, cols: Cols, speed: float | None) -> tuple:
    return cols(lab.sensor, 1) + lab.index, np.deg2rad(lab.threshold)


def _speed(lab: LabelSpec, cols: Cols, speed: float | None) -> tuple:
    return (speed,)


KINDS: dict[str, Callable[[LabelSpec, Cols, float | None], tuple]] = {
    "linear": _linear,
    "heading": _heading,
    "moving": _moving,
    "speed": _speed,
}


def plan_readout(
    catalogue: Catalogue,
    model: mujoco.MjModel,
    modules: Sequence[str],
    slot_of: dict[str, int],
    noise_scale: float,
    normaliser: Normaliser,
) -> ReadoutPlan:
    """Compile the labels (and sensor noise) of the attached ``modules`` of ``model`` into a plan.

    Values are normalised by ``normaliser`` (float32, the catalogue's declared ranges).

    A sensor a label or a noise entry names must be in the compiled model (else
    :class:`RobotDescriptionError` naming the catalogue entry and the model's sensors).
    """
    C = len(slot_of)
    rows: dict[str, list[tuple]] = {k: [] for k in KINDS}
    noise: dict[int, float] = {}
    present = np.zeros(C, dtype=bool)
    names: list[str | None] = [None] * C

    def sensor_cols(entry: str, name: str, need: int = 1) -> int:
        try:
            s = model.sensor(name)
        except KeyError:
            have = [model.sensor(i).name for i in range(model.nsensor)]
            raise RobotDescriptionError(
                catalogue.path, entry, f"sensor {name!r} is not in the compiled model (sensors: {have})"
            ) from None
        if int(s.dim[0]) < need:
            raise RobotDescriptionError(catalogue.path, entry, f"sensor {name!r} has {int(s.dim[0])} values")
        return int(s.adr[0])

    clip_out = False
    for m in modules:
        mod = catalogue.modules[m]
        for sname, std in mod.noise.items():
            adr = sensor_cols(f"modules.{m}.noise.{sname}", sname)
            for j in range(int(model.sensor(sname).dim[0])):
                noise[adr + j] = std * noise_scale
        speed = mod.motor.speed if mod.motor is not None else None
        for lab in mod.labels:
            slot = slot_of[lab.name]
            present[slot], names[slot] = True, lab.name
            entry = f"modules.{m}.labels.{lab.name}"
            cols = lambda name, need=1, e=entry: sensor_cols(e, name, need)  # noqa: E731
            rows[lab.kind].append((slot, *KINDS[lab.kind](lab, cols, speed)))
            if lab.kind == "linear":
                lo, hi = lab.clip if lab.clip is not None else lab.range
                clip_out |= lo < lab.range[0] or hi > lab.range[1]

    def col(kind: str, i: int, dtype: Any = np.float64) -> np.ndarray:
        return np.array([r[i] for r in rows[kind]], dtype=dtype)

    lin, head, mov, spd = rows["linear"], rows["heading"], rows["moving"], rows["speed"]
    nl, nh, nm, ns = len(lin), len(head), len(mov), len(spd)
    head_cols = col("heading", 1, np.int64)
    g_cols = [col("linear", 1, np.int64), head_cols, head_cols + 1, col("moving", 1, np.int64)]
    g_cols = np.concatenate(g_cols).astype(np.int64)
    ncols = sorted(noise)
    noise_std = np.array([noise[c] for c in ncols])
    src = {c: i for i, c in enumerate(ncols)}
    pos = [i for i, c in enumerate(g_cols.tolist()) if c in src]
    noise_mat = None
    # normals [B, K] @ noise_mat [K, G]: one std per (noise source, gathered column) it feeds, else 0, so the
    # product adds z·std to exactly those columns (one product and zeros: the same numbers)
    if pos:
        srcs = [src[int(g_cols[i])] for i in pos]
        noise_mat = np.zeros((noise_std.size, g_cols.size))
        noise_mat[srcs, pos] = noise_std[srcs]
    lin_none = col("linear", 4, bool)
    none = np.concatenate([lin_none, np.zeros(nh, bool)])
    absolute = np.concatenate([col("linear", 7, bool), np.zeros(nh, bool)])
    norm_lo, norm_scale = normaliser.table(names)
    return ReadoutPlan(
        C=C,
        present=present,
        seg=(nl, nh, nm, ns),
        g_cols=g_cols,
        noise_std=noise_std,
        noise_mat=noise_mat,
        # heading in counts of 360/n degrees (n = 360: degrees): x 180/pi * n/360, round to nearest, mod n
        lh_scale=np.concatenate([col("linear", 2), 180.0 / np.pi * (col("heading", 2) / 360.0)]),
        lh_offset=np.concatenate([col("linear", 3), col("heading", 2) + 0.5]),
        lh_lo=np.concatenate([col("linear", 5), np.zeros(nh)]),
        lh_hi=np.concatenate([col("linear", 6), col("heading", 2) - 1.0]),
        lh_none=none if none.any() else None,
        lh_floor=not none.all(),
        lh_abs=absolute if absolute.any() else None,
        mov_thr=col("moving", 2),
        speed_vals=col("speed", 1),
        all_slots=np.concatenate(
            [col(k, 0, np.int64) for k in ("linear", "heading", "moving", "speed")]
        ).astype(np.int64),
        norm_lo=norm_lo,
        norm_scale=norm_scale,
        norm_clip=clip_out,
        slot_names=tuple(names),
    )


class CPlan(ctypes.Structure):
    """Mirror of ``readout_plan`` in csrc/arm_readout.c (same field order and types)."""

    _fields_ = [
        *[(n, ctypes.c_int64) for n in ("B", "C", "G", "nl", "nh", "nm", "ns", "K")],
        *[
            (n, ctypes.c_void_p)
            for n in (
                "g_cols",
                "noise_mat",
                "lh_scale",
                "lh_offset",
                "lh_lo",
                "lh_hi",
                "lh_none",
                "mov_thr",
                "speed_vals",
                "all_slots",
                "norm_lo",
                "norm_scale",
                "g",
                "vals",
            )
        ],
        ("lh_floor", ctypes.c_int32),
        ("norm_clip", ctypes.c_int32),
        ("lh_abs", ctypes.c_void_p),
    ]


def _bind(lib: ctypes.CDLL) -> Callable[..., int]:
    fn = lib.arm_readout
    p = ctypes.c_void_p
    fn.argtypes = [p, p, ctypes.c_int64, p, ctypes.c_int64, p, p]
    fn.restype = ctypes.c_int64
    return fn


class Readout:
    """A :class:`ReadoutPlan` run for B robots: ``read(sd, noise) -> (normalised, raw)`` float32 ``[B, C]``.

    Args:
        plan: the configuration's plan.
        batch_size: B.
        lib: the native library (:func:`curiotorch.native.library`), or None for the numpy read-out.
    """

    def __init__(self, plan: ReadoutPlan, batch_size: int, lib: ctypes.CDLL | None = None) -> None:
        self.plan, self.B = plan, int(batch_size)
        nl, nh, nm, ns = plan.seg
        self.nk = plan.noise_std.size if plan.noise_mat is not None else 0  # normals drawn per step
        self._vals = np.zeros((self.B, nl + nh + nm + ns))
        self._vals[:, nl + nh + nm :] = plan.speed_vals
        self._raw = np.zeros((self.B, plan.C))
        self.native: CPlan | None = None
        self._sd: np.ndarray | None = None  # the last sensordata view read, with its (address, row stride)
        self._sd_at = (0, 0)
        if lib is not None:
            self._call = _bind(lib)
            self._scratch = (np.zeros(max(1, plan.g_cols.size)), np.zeros(max(1, plan.all_slots.size)))
            c = CPlan(B=self.B, C=plan.C, G=plan.g_cols.size, nl=nl, nh=nh, nm=nm, ns=ns, K=self.nk)

            def ptr(a: np.ndarray | None) -> int | None:
                return None if a is None else a.ctypes.data

            for name in ("g_cols", "noise_mat", "lh_scale", "lh_offset", "lh_lo", "lh_hi", "mov_thr"):
                setattr(c, name, ptr(getattr(plan, name)))
            c.lh_none = None if plan.lh_none is None else plan.lh_none.view(np.uint8).ctypes.data
            c.lh_abs = None if plan.lh_abs is None else plan.lh_abs.view(np.uint8).ctypes.data
            c.speed_vals, c.all_slots = ptr(plan.speed_vals), ptr(plan.all_slots)
            c.norm_lo, c.norm_scale = ptr(plan.norm_lo), ptr(plan.norm_scale)
            c.g, c.vals = ptr(self._scratch[0]), ptr(self._scratch[1])
            c.lh_floor, c.norm_clip = int(plan.lh_floor), int(plan.norm_clip)
            self.native = c
            self._native_ref = ctypes.byref(c)

    def read(self, sd: np.ndarray, noise: NoiseStream) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised and raw values ``[B, C]`` from sensordata ``sd [B, nsensordata]`` (draws the noise)."""
        if self.native is not None:
            if sd is self._sd:  # the stepper's view of MuJoCo's sensordata, the same from step to step
                sd_ptr, sd_stride = self._sd_at
            else:
                if sd.dtype != np.float64 or sd.strides[1] != 8:  # rows of float64 columns, as MuJoCo's
                    sd = np.ascontiguousarray(sd, dtype=np.float64)
                else:  # a view's address and strides never change: look them up once
                    self._sd, self._sd_at = sd, (sd.ctypes.data, sd.strides[0] // 8)
                sd_ptr, sd_stride = sd.ctypes.data, sd.strides[0] // 8
            B, C = self.B, self.plan.C
            norm, raw = torch.empty(B, C), torch.empty(B, C)
            z_ptr, z_stride = noise.normal_address(self.nk) if self.nk else (sd_ptr, sd_stride)
            bad = self._call(
                self._native_ref,
                sd_ptr,
                sd_stride,
                z_ptr,
                z_stride,
                norm.data_ptr(),
                raw.data_ptr(),
            )
            if not bad:
                return norm, raw
            noise.counter -= self.nk  # the numpy read-out draws the same normals again and names the labels
        return self.read_numpy(sd, noise)

    def read_numpy(self, sd: np.ndarray, noise: NoiseStream) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`read` in numpy (the reference of csrc/arm_readout.c, and its fallback)."""
        p = self.plan
        nl, nh, nm, _ = p.seg
        g = sd[:, p.g_cols]  # a copy: [linear | heading x | heading y | moving]
        if self.nk:  # each sensor's normal, times its std, onto its gathered columns
            g += noise.normal(self.nk) @ p.noise_mat
        vals = self._vals
        nlh = nl + nh
        if nh:  # heading angle (rad) in place of its x column: then scaled and floored as a linear label
            np.arctan2(g[:, nl:nlh], g[:, nlh : nlh + nh], out=g[:, nl:nlh])
        if nlh:
            v = vals[:, :nlh]
            if p.lh_abs is not None:  # a strain's magnitude (the limit force's sign is the side it pushes)
                np.copyto(g[:, :nlh], np.abs(g[:, :nlh]), where=p.lh_abs)
            np.multiply(g[:, :nlh], p.lh_scale, out=v)  # heading: x 180/pi (x n/360)
            v += p.lh_offset  # +0.5 for round-to-nearest: floor(x + 0.5); heading: +n + 0.5
            if p.lh_floor:
                np.floor(v, out=v) if p.lh_none is None else np.copyto(v, np.floor(v), where=~p.lh_none)
            if nh:  # mod n, n = the heading's counts per turn (its range's top + 1)
                np.remainder(vals[:, nl:nlh], p.lh_hi[nl:nlh] + 1.0, out=vals[:, nl:nlh])
            np.minimum(v, p.lh_hi, out=v)
            np.maximum(v, p.lh_lo, out=v)
        if nm:
            np.greater(np.abs(g[:, nlh + nh :]), p.mov_thr, out=vals[:, nlh : nlh + nm])
        if not np.isfinite(vals).all():
            bad = [p.slot_names[s] for s in p.all_slots[~np.isfinite(vals).all(0)]]
            raise FloatingPointError(f"non-finite sensor values for labels {bad} (physics diverged?)")
        self._raw[:, p.all_slots] = vals
        raw = self._raw.astype(np.float32)
        norm = normalise_rows(raw, p.norm_lo, p.norm_scale, p.norm_clip)  # 0 where absent
        return torch.from_numpy(norm), torch.from_numpy(raw)
