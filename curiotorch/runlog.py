"""Run folder (DESIGN §5): ``runs/<name>/`` with config, trace, metrics, TensorBoard events, checkpoints.

Layout::

    runs/<name>/config.yaml          the resolved config
    runs/<name>/trace.csv.gz         one row per step and robot (see :meth:`Trace.write_csv`)
    runs/<name>/metrics.json         window histograms, reconfigurations, attention per phase
    runs/<name>/bifurcation.png      modified bifurcation diagram (+ bifurcation_r{b}.png when B > 1)
    runs/<name>/events.out.tfevents.*  TensorBoard
    runs/<name>/checkpoints/ckpt-<step>.pt, checkpoints/trace/seg-<start>-<end>.pt

Every file is written atomically (temp file in the same folder, then ``os.replace``), so a run killed at any
moment leaves either the old or the new version, never a torn one. Checkpoints load with
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

LIGHT_KEYS = ("configuration", "action", "reward", "novelty", "td_error")
HEAVY_KEYS = ("sensation", "present", "q")


# ---------------------------------------------------------------------------------------------- files
def atomic_write_bytes(path: Path, data: bytes) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj: Any, path: Path) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def torch_load(path: Path) -> Any:
    """Load a checkpoint or trace segment safely (``weights_only=True``: tensors and plain containers)."""
    return torch.load(path, map_location="cpu", weights_only=True)


def run_name(env: str, network: str, seed: int, now: float | None = None) -> str:
    """``<YYYYmmdd-HHMMSS>-<env>-<network>-s<seed>`` (local time)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return f"{stamp}-{env}-{network}-s{seed}"


def create_run_dir(runs_dir: str | Path, name: str) -> Path:
    """Create ``runs_dir/name`` (``name-2``, ``name-3``, ... if it exists) and return it."""
    root = Path(runs_dir)
    root.mkdir(parents=True, exist_ok=True)
    for i in range(1, 10_000):
        path = root / (name if i == 1 else f"{name}-{i}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise RuntimeError(f"cannot create a run folder for {name!r} in {root}")


# ---------------------------------------------------------------------------------------------- trace
def _floats(arr: np.ndarray) -> list[str]:
    return ["" if v != v else "%.7g" % v for v in arr.tolist()]  # noqa: UP031 (fast path)


class Trace:
    """Per-step rows of a run, kept as the collector's ``[T, B]`` tensors and written at the end.

    With ``full=False`` only the light columns (configuration, action, reward, novelty, td_error) are kept:
    enough for metrics and the bifurcation diagram, not for ``trace.csv.gz``.
    """

    def __init__(self, full: bool = True) -> None:
        self.full = full
        self.keys = LIGHT_KEYS + (HEAVY_KEYS if full else ())
        self.chunks: list[dict[str, torch.Tensor]] = []
        self.start = 0  # first step held
        self.end = 0  # one past the last step held
        self.flushed = 0  # rows before this step are saved in segments

    def append(self, batch) -> None:
        first = int(batch["step"][0, 0])
        if first != self.end:
            raise ValueError(f"trace rows must be contiguous: expected step {self.end}, got {first}")
        self.chunks.append({k: batch[k] for k in self.keys})
        self.end = first + batch.batch_size[0]

    def arrays(self) -> dict[str, np.ndarray]:
        """All rows as numpy arrays ``[T, B, ...]``."""
        if not self.chunks:
            return {}
        if len(self.chunks) > 1:
            self.chunks = [{k: torch.cat([c[k] for c in self.chunks]) for k in self.keys}]
        return {k: v.numpy() for k, v in self.chunks[0].items()}

    def save_segment(self, folder: Path) -> Path | None:
        """Save rows ``[flushed, end)`` as ``seg-<start>-<end>.pt`` (atomically); None if nothing new."""
        if self.end == self.flushed:
            return None
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {k: torch.from_numpy(v[self.flushed - self.start :]) for k, v in self.arrays().items()}
        path = folder / f"seg-{self.flushed:09d}-{self.end:09d}.pt"
        atomic_torch_save({"start": self.flushed, "end": self.end, "rows": arrays}, path)
        self.flushed = self.end
        return path

    def load_segments(self, folder: Path, upto: int) -> None:
        """Load the saved rows ``[0, upto)`` (resume) and delete segments past ``upto`` (a killed run's)."""
        segs = []
        for p in sorted(folder.glob("seg-*-*.pt")) if folder.is_dir() else []:
            m = re.fullmatch(r"seg-(\d+)-(\d+)\.pt", p.name)
            if not m:
                continue
            s, e = int(m.group(1)), int(m.group(2))
            if e <= upto:
                segs.append((s, e, p))
            else:
                p.unlink()
        pos = 0
        for s, e, p in sorted(segs):
            if s != pos:
                raise ValueError(f"trace segments in {folder} do not cover steps {pos}..{s}")
            seg = torch_load(p)
            missing = set(self.keys) - set(seg["rows"])
            if missing:
                raise ValueError(f"{p} lacks trace columns {sorted(missing)}")
            self.chunks.append({k: seg["rows"][k] for k in self.keys})
            pos = e
        if pos != upto:
            raise ValueError(f"trace segments in {folder} end at step {pos}, checkpoint is at {upto}")
        self.start, self.end, self.flushed = 0, upto, upto

    def write_csv(self, path: Path, slot_labels: list[str | None], action_names: list[str]) -> Path:
        """Write ``trace.csv.gz``: one row per step and robot, loadable with ``pandas.read_csv``.

        Columns: ``step, robot, configuration`` (index; names in metrics.json), ``action`` (name),
        ``reward, novelty, td_error``, then ``s/<label>`` (normalised sensation) per label slot and
        ``q/<action>`` per action slot; a cell is empty where the label is absent, the action unavailable
        or the value undefined (the TD error of a robot's first step).
        """
        if not self.full:
            raise ValueError("this trace keeps only light columns (logging.trace=false)")
        a = self.arrays()
        t, b = a["action"].shape
        header = ["step", "robot", "configuration", "action", "reward", "novelty", "td_error"]
        c = a["sensation"].shape[2]
        label_cols = [(i, lab) for i, lab in enumerate(slot_labels) if lab is not None and i < c]
        q_cols = [(j, name) for j, name in enumerate(action_names) if j < a["q"].shape[2]]
        header += [f"s/{lab}" for _, lab in label_cols] + [f"q/{name}" for _, name in q_cols]
        names = np.asarray([*action_names, ""], dtype=object)
        path = Path(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        rows_per_chunk = max(1, 50_000 // b)  # bounded memory for large B
        with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", compresslevel=6, mtime=0) as gz:
            gz.write((",".join(header) + "\n").encode())
            for s0 in range(0, t, rows_per_chunk):
                s1 = min(t, s0 + rows_per_chunk)
                n = (s1 - s0) * b
                chunk = {k: v[s0:s1].reshape(n, *v.shape[2:]) for k, v in a.items()}
                act = chunk["action"].astype(np.int64)
                act = np.where((act >= 0) & (act < len(action_names)), act, len(action_names))
                sens = np.where(chunk["present"], chunk["sensation"], np.nan)
                cols: list[list[str]] = [
                    list(map(str, np.repeat(np.arange(self.start + s0, self.start + s1), b).tolist())),
                    list(map(str, np.tile(np.arange(b), s1 - s0).tolist())),
                    list(map(str, chunk["configuration"].tolist())),
                    names[act].tolist(),
                    _floats(chunk["reward"]),
                    _floats(chunk["novelty"]),
                    _floats(chunk["td_error"]),
                ]
                cols += [_floats(sens[:, i]) for i, _ in label_cols]
                cols += [_floats(chunk["q"][:, j]) for j, _ in q_cols]
                gz.write(("\n".join(map(",".join, zip(*cols, strict=True))) + "\n").encode())
            gz.close()
            raw.flush()
            os.fsync(raw.fileno())
        os.replace(tmp, path)
        return path


# ---------------------------------------------------------------------------------------------- checkpoints
class Checkpoints:
    """Periodic and final checkpoints ``checkpoints/ckpt-<step>.pt`` (atomic; the newest ``keep`` kept)."""

    def __init__(self, run_dir: Path, keep: int = 2) -> None:
        self.dir = Path(run_dir) / "checkpoints"
        self.trace_dir = self.dir / "trace"
        self.keep = keep

    def paths(self) -> list[tuple[int, Path]]:
        out = []
        for p in self.dir.glob("ckpt-*.pt") if self.dir.is_dir() else []:
            m = re.fullmatch(r"ckpt-(\d+)\.pt", p.name)
            if m:
                out.append((int(m.group(1)), p))
        return sorted(out)

    def save(self, step: int, state: dict[str, Any]) -> Path:
        self.dir.mkdir(parents=True, exist_ok=True)
        path = atomic_torch_save(state, self.dir / f"ckpt-{step:09d}.pt")
        for _, old in self.paths()[: -self.keep]:
            old.unlink(missing_ok=True)
        return path

    def latest(self) -> tuple[int, Path] | None:
        paths = self.paths()
        return paths[-1] if paths else None


# ---------------------------------------------------------------------------------------------- TensorBoard
class TensorBoardLog:
    """TensorBoard events in the run folder; scalars are aggregated per collector batch (DESIGN §5).

    Scalars (at the batch's last step + 1): ``curiosity/reward``, ``curiosity/novelty`` (means),
    ``learning/td_error`` (mean, first steps excluded), ``learning/td_error_abs``, ``learning/q_max`` (mean of
    max over available actions), ``attention/share/<action>`` (share of the batch's choices, for actions
    available so far), ``attention/entropy`` (bits), ``env/labels`` and ``env/actions`` (mean count present /
    available), ``health/...`` (see :meth:`health`). ``purge_step`` on resume makes TensorBoard drop
    events a killed run wrote past the checkpoint.
    """

    def __init__(self, log_dir: Path, purge_step: int | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(log_dir), purge_step=purge_step, flush_secs=20)
        self.seen: torch.Tensor | None = None

    def batch(self, batch, action_names: list[str]) -> None:
        w = self.writer
        step = int(batch["step"][-1, 0]) + 1
        add = w.add_scalar
        add("curiosity/reward", float(batch["reward"].float().mean()), step)
        add("curiosity/novelty", float(batch["novelty"].float().mean()), step)
        td = batch["td_error"].float()
        ok = ~td.isnan()
        if bool(ok.any()):
            add("learning/td_error", float(td[ok].mean()), step)
            add("learning/td_error_abs", float(td[ok].abs().mean()), step)
        q = batch["q"].float().nan_to_num(nan=-math.inf).amax(-1)
        fin = q.isfinite()
        if bool(fin.any()):
            add("learning/q_max", float(q[fin].mean()), step)
        mask = batch["action_mask"]
        m = mask.shape[-1]
        seen = mask.any(0).any(0)
        self.seen = seen if self.seen is None else self.seen | seen
        acts = batch["action"].reshape(-1)
        counts = torch.bincount(acts[acts >= 0], minlength=m)[:m].double()  # −1: no action available
        share = counts / counts.sum().clamp_min(1)
        for j in self.seen.nonzero().flatten().tolist():
            if j < len(action_names):
                add(f"attention/share/{action_names[j]}", float(share[j]), step)
        p = share[share > 0]
        add("attention/entropy", float(-(p * p.log2()).sum()), step)
        add("env/labels", float(batch["present"].sum(-1).double().mean()), step)
        add("env/actions", float(mask.sum(-1).double().mean()), step)

    def health(self, totals: dict[str, int], step: int) -> None:
        """``health/clamped/<label>``, ``health/dropped/<label>``: cumulative counts of sensation values the
        agent's guard clamped or dropped (curiotorch/guard.py); only labels with a case are written."""
        for key, n in totals.items():
            self.writer.add_scalar(key, n, step)

    def reconfiguration(self, rec: dict[str, Any]) -> None:
        text = (
            f"step {rec['step']}: **{rec['name']}** — labels: {', '.join(rec['labels']) or '-'}; "
            f"actions: {', '.join(rec['actions']) or '-'}"
        )
        self.writer.add_text("env/reconfiguration", text, rec["step"])

    def image(self, rgb: np.ndarray, step: int) -> None:
        self.writer.add_image("attention/bifurcation", rgb, step, dataformats="HWC")

    def hparams(self, hparams: dict[str, Any], metrics: dict[str, float]) -> None:
        """Write hparams into this run's own events file (not a sub-folder, unlike ``add_hparams``)."""
        from torch.utils.tensorboard.summary import hparams as hp_summary

        exp, ssi, sei = hp_summary(hparams, metrics)
        fw = self.writer._get_file_writer()
        for s in (exp, ssi, sei):
            fw.add_summary(s)
        for k, v in metrics.items():
            self.writer.add_scalar(k, v)

    def close(self) -> None:
        self.writer.close()


def write_json(path: Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")
