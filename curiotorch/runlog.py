"""Run folder (docs/train.md): ``runs/<name>/`` with config, trace, metrics, TensorBoard events, checkpoints.

Layout::

    runs/<name>/config.yaml          the resolved config
    runs/<name>/trace.csv.gz         one row per step and robot (see :meth:`Trace.write_csv`)
    runs/<name>/metrics.json         window histograms, reconfigurations, attention per phase
    runs/<name>/bifurcation.png      modified bifurcation diagram (+ bifurcation_r{b}.png when B > 1)
    runs/<name>/events.out.tfevents.*  TensorBoard
    runs/<name>/checkpoints/ckpt-<step>.pt, checkpoints/trace/seg-<start>-<end>.pt
    runs/<name>/set-aside-<n>/       what a resume that went back past a checkpoint would have overwritten

A file a resume finds bad is renamed ``*.corrupt`` (:func:`mark_corrupt`) and kept; nothing is deleted.

Every file is written atomically (temp file in the same folder, then ``os.replace``), so a run killed at any
moment leaves either the old or the new version, never a torn one. Checkpoints load with
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import gzip
import itertools
import json
import math
import os
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

LIGHT_KEYS = ("configuration", "action", "reward", "novelty", "td_error")
HEAVY_KEYS = ("sensation", "present", "q")


# ---------------------------------------------------------------------------------------------- files
class CorruptFileError(ValueError):
    """A checkpoint or trace segment that cannot be read (truncated, empty, garbage); names the file.

    ``path``: the bad file, where known (resume renames that file, and only that one: :func:`mark_corrupt`);
    ``reason``: what is wrong with it, without its name (e.g. ``UnpicklingError``).
    """

    def __init__(self, msg: str, path: Path | None = None, reason: str | None = None) -> None:
        super().__init__(msg)
        self.path = Path(path) if path is not None else None
        self.reason = reason if reason is not None else msg


class TraceGapError(ValueError):
    """The saved trace segments lack the rows of steps ``[start, end)`` (a segment file is missing)."""

    def __init__(self, msg: str, start: int, end: int) -> None:
        super().__init__(msg)
        self.start, self.end = int(start), int(end)


def mark_corrupt(path: Path) -> Path:
    """Rename a bad file ``<name>.corrupt`` (``.corrupt-2``, ... if taken: an earlier one is never replaced);
    it is kept for inspection and no longer read. Returns the new path."""
    path = Path(path)
    for i in itertools.count(1):
        new = path.with_name(f"{path.name}.corrupt" + (f"-{i}" if i > 1 else ""))
        if not new.exists():
            path.rename(new)
            return new
    raise AssertionError("unreachable")


def set_aside(run_dir: Path, move: Sequence[Path] = (), copy: Sequence[Path] = ()) -> Path | None:
    """Move ``move`` (and copy ``copy``) into ``run_dir/set-aside-<n>/`` (the first free n), keeping their
    paths relative to the run folder; returns that folder (None when both are empty). Nothing is deleted:
    a resume that goes back past a checkpoint puts here what the run would overwrite (docs/train.md)."""
    import shutil

    run_dir = Path(run_dir)
    if not move and not copy:
        return None
    for n in itertools.count(1):
        dest = run_dir / f"set-aside-{n}"
        try:
            dest.mkdir()
            break
        except FileExistsError:
            continue
    for src, how in [*((p, shutil.copy2) for p in copy), *((p, shutil.move) for p in move)]:
        target = dest / Path(src).relative_to(run_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        how(str(src), str(target))
    return dest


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


_SEG = re.compile(r"seg-(\d+)-(\d+)\.pt")
_KNOWN = frozenset((*LIGHT_KEYS, *HEAVY_KEYS, "step", "action_mask"))


class Trace:
    """Per-step rows of a run, streamed to ``checkpoints/trace/seg-<start>-<end>.pt`` in segments.

    Rows are held in memory only until the next segment is saved: at every checkpoint, and whenever
    ``flush_frames`` robot-steps are held, so memory stays flat however long the run (docs/train.md,
    "Performance and reliability"). A checkpoint always ends a segment, so resuming from it keeps the
    segments up to its step and drops the later ones. :class:`AttentionStream` follows the rows as they
    come, so metrics need no second pass; ``trace.csv.gz`` is written from the segments at the end.

    With ``full=False`` only the light columns (configuration, action, reward, novelty, td_error) are kept:
    enough for metrics and the bifurcation diagram, not for ``trace.csv.gz``. Observation keys of a batch
    beyond the standard ones that are named in ``extra_keys`` (e.g. ``link_up``, ``raw``; None: all of them)
    are kept too, where the batches carry them (full traces only), and written as columns.
    """

    def __init__(
        self,
        folder: Path | None = None,
        full: bool = True,
        window: int = 200,
        flush_frames: int = 200_000,
        extra_keys: Sequence[str] | None = None,
    ) -> None:
        self.extra_keys = None if extra_keys is None else tuple(extra_keys)
        self.folder = Path(folder) if folder is not None else None
        self.full = full
        self.keys = LIGHT_KEYS + (HEAVY_KEYS if full else ())
        self.extra: tuple[str, ...] = ()  # further observation keys the batches carry (full traces)
        self.chunks: list[dict[str, torch.Tensor]] = []
        self.flush_frames = flush_frames
        self.start = 0  # first step of the run (rows are numbered from it)
        self.end = 0  # one past the last step appended
        self.flushed = 0  # rows before this step are saved in segments
        self.attention = AttentionStream(window)

    def append(self, batch) -> None:
        first = int(batch["step"][0, 0])
        if first != self.end:
            raise ValueError(f"trace rows must be contiguous: expected step {self.end}, got {first}")
        if self.full and not self.extra and not self.chunks and self.flushed == self.start:
            self.extra = tuple(
                sorted(k for k in batch.keys() if self._wanted(k) and isinstance(batch.get(k), torch.Tensor))  # noqa: SIM118
            )
        rows = {k: batch[k] for k in (*self.keys, *self.extra)}
        self.chunks.append(rows)
        self._follow(rows)
        self.end = first + batch.batch_size[0]
        held = (self.end - self.flushed) * int(batch.batch_size[1])
        if self.folder is not None and held >= self.flush_frames:
            self.save_segment()

    def _wanted(self, key: str) -> bool:
        return key not in _KNOWN and (self.extra_keys is None or key in self.extra_keys)

    def _follow(self, rows: dict[str, torch.Tensor]) -> None:
        self.attention.update(rows["configuration"].numpy(), rows["action"].numpy(), rows["reward"].numpy())

    def _held(self) -> dict[str, torch.Tensor]:
        if len(self.chunks) > 1:
            self.chunks = [{k: torch.cat([c[k] for c in self.chunks]) for k in self.chunks[0]}]
        return self.chunks[0] if self.chunks else {}

    def save_segment(self, folder: Path | None = None) -> Path | None:
        """Save rows ``[flushed, end)`` as ``seg-<start>-<end>.pt`` (atomically) and drop them from memory."""
        folder = Path(folder) if folder is not None else self.folder
        if self.end == self.flushed:
            return None
        folder.mkdir(parents=True, exist_ok=True)
        rows = {k: v.contiguous() for k, v in self._held().items()}
        path = folder / f"seg-{self.flushed:09d}-{self.end:09d}.pt"
        atomic_torch_save({"start": self.flushed, "end": self.end, "rows": rows}, path)
        self.flushed = self.end
        self.chunks = []
        return path

    def segments(self, folder: Path | None = None) -> list[tuple[int, int, Path]]:
        folder = Path(folder) if folder is not None else self.folder
        out = []
        for p in folder.glob("seg-*-*.pt") if folder is not None and folder.is_dir() else []:
            m = _SEG.fullmatch(p.name)
            if m:
                out.append((int(m.group(1)), int(m.group(2)), p))
        return sorted(out)

    def load_segments(self, folder: Path, upto: int, *, prune: bool = True) -> None:
        """Follow the saved rows ``[0, upto)`` (resume) and, with ``prune``, delete segments past ``upto``."""
        self.folder = Path(folder)
        keep = []
        for s, e, p in self.segments():
            if e <= upto:
                keep.append((s, e, p))
            elif prune:
                p.unlink()
        pos = 0
        for s, e, p in keep:
            if s != pos:
                raise TraceGapError(f"trace segments in {folder} do not cover steps {pos}..{s}", pos, s)
            rows = self._load(p)
            if pos == 0 and self.full:
                self.extra = tuple(sorted(k for k in rows if self._wanted(k)))
            self._follow(rows)
            pos = e
        if pos != upto:
            raise TraceGapError(f"trace segments in {folder} end at step {pos}, checkpoint is at {upto}",
                                pos, upto)
        self.start, self.end, self.flushed, self.chunks = 0, upto, upto, []

    def prune(self, upto: int) -> None:
        """Delete the segments past step ``upto`` (rows a killed run saved after its checkpoint)."""
        for _, e, p in self.segments():
            if e > upto:
                p.unlink(missing_ok=True)

    def _load(self, path: Path) -> dict[str, torch.Tensor]:
        try:
            seg = torch_load(path)
            rows = seg["rows"]
        except Exception as exc:  # any unreadable file: named, then an older checkpoint
            why = type(exc).__name__
            raise CorruptFileError(f"{path}: unreadable trace segment ({why})", path, why) from exc
        missing = set(self.keys) - set(rows) if isinstance(rows, dict) else {"rows"}
        if missing:
            why = f"lacks trace columns {sorted(missing)}"
            raise CorruptFileError(f"{path} {why}", path, why)
        return rows

    def iter_rows(self):
        """The rows ``[start, end)`` segment by segment (saved ones first, then those still held)."""
        for s, e, p in self.segments():
            if e <= self.flushed:
                yield s, self._load(p)
        if self.chunks:
            yield self.flushed, self._held()

    def write_csv(self, path: Path, slot_labels: list[str | None], action_names: list[str]) -> Path:
        """Write ``trace.csv.gz``: one row per step and robot, loadable with ``pandas.read_csv``.

        Columns: ``step, robot, configuration`` (index; names in metrics.json), ``action`` (name),
        ``reward, novelty, td_error``, then ``s/<label>`` (normalised sensation) per label slot and
        ``q/<action>`` per action slot; a cell is empty where the label is absent, the action unavailable
        or the value undefined (the TD error of a robot's first step). Observation keys the batches carry
        beyond these follow: ``<key>`` for one value per robot (``link_up``: 1/0), ``<key>/<label>`` per
        label slot (``raw/<label>``: device units, empty where absent), ``<key>/<i>`` otherwise.
        The gzip header holds no file name and no time: the same rows give the same bytes.
        """
        if not self.full:
            raise ValueError("this trace keeps only light columns (logging.trace=false)")
        path = Path(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as raw, gzip.GzipFile(
            filename="", fileobj=raw, mode="wb", compresslevel=6, mtime=0
        ) as gz:
            writer = _CsvRows(gz, slot_labels, action_names)
            for s0, rows in self.iter_rows():
                writer.add(s0, rows)
            writer.flush(final=True)
            gz.close()
            raw.flush()
            os.fsync(raw.fileno())
        os.replace(tmp, path)
        return path


class _CsvRows:
    """Formats trace rows as CSV in blocks of ``5 000 // B`` steps (bounded memory; deflate's output does not
    depend on how its input is split into writes, so neither do the bytes)."""

    def __init__(self, gz, slot_labels: list[str | None], action_names: list[str]) -> None:
        self.gz, self.slot_labels, self.action_names = gz, slot_labels, action_names
        self.names = np.asarray([*action_names, ""], dtype=object)
        self.pending: list[dict[str, np.ndarray]] = []
        self.pending_rows = 0
        self.next_step = 0
        self.block = 0
        self.header: list | None = None

    def add(self, s0: int, rows: dict[str, torch.Tensor]) -> None:
        a = {k: v.numpy() for k, v in rows.items()}
        if self.header is None:
            self._start(a)
        self.pending.append(a)
        self.pending_rows += a["action"].shape[0]
        self.flush()

    def _start(self, a: dict[str, np.ndarray]) -> None:
        b = a["action"].shape[1]
        self.block = max(1, 5_000 // b)
        c, mq = a["sensation"].shape[2], a["q"].shape[2]
        self.label_cols = [(i, lab) for i, lab in enumerate(self.slot_labels) if lab is not None and i < c]
        self.q_cols = [(j, name) for j, name in enumerate(self.action_names) if j < mq]
        header = ["step", "robot", "configuration", "action", "reward", "novelty", "td_error"]
        header += [f"s/{lab}" for _, lab in self.label_cols] + [f"q/{name}" for _, name in self.q_cols]
        self.extra_cols: list[tuple[str, Any]] = []
        for key in sorted(k for k in a if k not in _KNOWN):
            v = a[key]
            if v.ndim == 2:
                self.extra_cols.append((key, None))
                header.append(key)
            elif v.ndim == 3 and v.shape[2] == c:
                self.extra_cols += [(key, i) for i, _ in self.label_cols]
                header += [f"{key}/{lab}" for _, lab in self.label_cols]
            elif v.ndim == 3:
                self.extra_cols += [(key, i) for i in range(v.shape[2])]
                header += [f"{key}/{i}" for i in range(v.shape[2])]
        self.c = c
        self.gz.write((",".join(header) + "\n").encode())
        self.header = header

    def flush(self, final: bool = False) -> None:
        while self.pending_rows >= self.block or (final and self.pending_rows):
            n = min(self.block, self.pending_rows)
            a = {k: np.concatenate([p[k] for p in self.pending]) for k in self.pending[0]}
            self.pending = [{k: v[n:] for k, v in a.items()}] if n < self.pending_rows else []
            self.pending_rows -= n
            self._write(self.next_step, {k: v[:n] for k, v in a.items()})
            self.next_step += n

    def _write(self, s0: int, a: dict[str, np.ndarray]) -> None:
        t, b = a["action"].shape
        s1, n = s0 + t, t * b
        chunk = {k: v.reshape(n, *v.shape[2:]) for k, v in a.items()}
        act = chunk["action"].astype(np.int64)
        act = np.where((act >= 0) & (act < len(self.action_names)), act, len(self.action_names))
        pres = chunk["present"]
        sens = np.where(pres, chunk["sensation"], np.nan)
        cols: list[list[str]] = [
            list(map(str, np.repeat(np.arange(s0, s1), b).tolist())),
            list(map(str, np.tile(np.arange(b), s1 - s0).tolist())),
            list(map(str, chunk["configuration"].tolist())),
            self.names[act].tolist(),
            _floats(chunk["reward"]),
            _floats(chunk["novelty"]),
            _floats(chunk["td_error"]),
        ]
        cols += [_floats(sens[:, i]) for i, _ in self.label_cols]
        cols += [_floats(chunk["q"][:, j]) for j, _ in self.q_cols]
        for key, i in self.extra_cols:
            v = chunk[key] if i is None else chunk[key][:, i]
            if v.dtype == np.bool_:
                cols.append(list(map(str, v.astype(np.int8).tolist())))
            elif not np.issubdtype(v.dtype, np.floating):
                cols.append(list(map(str, v.tolist())))
            else:
                if i is not None and chunk[key].shape[1] == self.c:
                    v = np.where(pres[:, i], v, np.nan)  # per-label values: empty where the label is absent
                cols.append(_floats(v))
        self.gz.write(("\n".join(map(",".join, zip(*cols, strict=True))) + "\n").encode())


class _PhaseTrack:
    """Configuration phases of one configuration column, with the action counts of each (paper §3.1)."""

    def __init__(self) -> None:
        self.done: list[tuple[int, int, int, np.ndarray]] = []  # start, end, configuration, counts
        self.conf: int | None = None
        self.start = 0
        self.counts = np.zeros(0, dtype=np.int64)

    def update(self, conf: np.ndarray, act: np.ndarray, t0: int) -> None:
        n = conf.shape[0]
        if self.conf is None:
            self.conf, self.start = int(conf[0]), t0
        cuts = (np.flatnonzero(conf[1:] != conf[:-1]) + 1).tolist()
        for s, e in itertools.pairwise([0, *cuts, n]):
            c = int(conf[s])
            if c != self.conf:
                self.done.append((self.start, t0 + s, self.conf, self.counts))
                self.conf, self.start, self.counts = c, t0 + s, np.zeros(0, dtype=np.int64)
            a = act[s:e].reshape(-1)
            bc = np.bincount(a[a >= 0])
            if bc.size > self.counts.size:
                self.counts = np.concatenate([self.counts, np.zeros(bc.size - self.counts.size, np.int64)])
            self.counts[: bc.size] += bc

    def phases(self, t: int, m: int) -> list[dict]:
        from curiotorch.analysis.attention import entropy_bits, shares

        out = []
        rows = [*self.done, (self.start, t, self.conf, self.counts)] if self.conf is not None else []
        for start, end, conf, counts in rows:
            c = np.zeros(m, dtype=np.int64)
            c[: min(m, counts.size)] = counts[:m]
            out.append(
                {
                    "start": start,
                    "end": end,
                    "configuration": conf,
                    "counts": c.tolist(),
                    "shares": shares(c).round(6).tolist(),
                    "entropy": round(float(entropy_bits(c)), 6),
                    "focus": int(c.argmax()) if c.sum() else -1,
                }
            )
        return out


class AttentionStream:
    """Window histograms, configuration phases and mean reward of a run, accumulated block by block of rows.

    Gives what :mod:`curiotorch.analysis.attention`'s ``window_histograms``, ``phases`` and
    ``reconfiguration_steps`` give on the whole ``[T, B]`` arrays (paper §3.1) without keeping them: memory
    grows with the number of windows and phases, not of steps.
    """

    def __init__(self, window: int = 200) -> None:
        self.window = window
        self.t = 0
        self.b = 0
        self.counts = np.zeros((0, 0, 0), dtype=np.int64)  # [B, W, A] over action values 0..A-1 seen so far
        self.robots: list[_PhaseTrack] = []
        self.population = _PhaseTrack()  # robot 0's configuration, every robot's actions
        self.same_configuration = True  # every robot in the same configuration at every step so far
        self.reward_sum = 0.0

    def update(self, conf: np.ndarray, act: np.ndarray, reward: np.ndarray) -> None:
        n, b = act.shape
        if n == 0:
            return
        if self.t == 0:
            self.b, self.robots = b, [_PhaseTrack() for _ in range(b)]
            self.counts = np.zeros((b, 0, 0), dtype=np.int64)
        act, conf = act.astype(np.int64), conf.astype(np.int64)
        self.reward_sum += float(reward.astype(np.float64).sum())
        win = np.arange(self.t, self.t + n) // self.window
        w0, nw = int(win[0]), int(win[-1] - win[0] + 1)
        a_cap = max(self.counts.shape[2], int(act.max()) + 1)
        grow_w, grow_a = max(0, w0 + nw - self.counts.shape[1]), a_cap - self.counts.shape[2]
        if grow_w or grow_a:
            self.counts = np.pad(self.counts, ((0, 0), (0, grow_w), (0, grow_a)))
        valid = act >= 0
        rob = np.broadcast_to(np.arange(b)[None, :], act.shape)
        flat = ((rob * nw + (win - w0)[:, None]) * a_cap + act)[valid]
        self.counts[:, w0 : w0 + nw] += np.bincount(flat, minlength=b * nw * a_cap).reshape(b, nw, a_cap)
        for r, track in enumerate(self.robots):
            track.update(conf[:, r], act[:, r], self.t)
        if b > 1 and self.same_configuration:
            self.same_configuration = bool((conf == conf[:, :1]).all())
            self.population.update(conf[:, 0], act, self.t)
        self.t += n

    def histograms(self, m: int) -> np.ndarray:
        """``[B, W, m]`` counts with ``W = ceil(T / window)`` (as ``window_histograms``)."""
        w = -(-self.t // self.window)
        out = np.zeros((self.b, w, m), dtype=np.int64)
        k = min(m, self.counts.shape[2])
        out[:, :, :k] = self.counts[:, :w, :k]
        return out

    def phases(self, m: int) -> list[list[dict]]:
        return [track.phases(self.t, m) for track in self.robots]

    def population_phases(self, m: int) -> list[dict] | None:
        return self.population.phases(self.t, m) if self.b > 1 and self.same_configuration else None

    def mean_reward(self) -> float:
        return self.reward_sum / (self.t * self.b) if self.t else 0.0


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

    def load(self, step: int, path: Path) -> dict[str, Any]:
        """Checkpoint ``path`` (of ``step``) as a dict; :class:`CorruptFileError` naming it if not one."""
        try:
            state = torch_load(path)
        except Exception as exc:  # truncated, empty, garbage: named by its type
            why = type(exc).__name__
            raise CorruptFileError(f"{path}: unreadable checkpoint ({why})", path, why) from exc
        why = None
        if not isinstance(state, dict):
            why = "not a checkpoint"
        elif state.get("step") != step:
            why = f"holds step {state.get('step')!r}, its name says {step}"
        if why is not None:
            raise CorruptFileError(f"{path}: {why}", path, why)
        return state


# ---------------------------------------------------------------------------------------------- TensorBoard
class TensorBoardLog:
    """TensorBoard events in the run folder; scalars are aggregated per collector batch (docs/train.md).

    Scalars (at the batch's last step + 1): ``curiosity/reward``, ``curiosity/novelty`` (means),
    ``learning/td_error`` (mean, first steps excluded), ``learning/td_error_abs``, ``learning/q_max`` (mean of
    max over available actions), ``attention/share/<action>`` (share of the batch's choices, for actions
    available so far), ``attention/entropy`` (bits), ``env/labels`` and ``env/actions`` (mean count present /
    available), ``health/...`` (see :meth:`health`). On resume, :meth:`truncate` drops what a killed run
    logged past its checkpoint.
    """

    FINISH_TAGS = ("_hparams_/", "hparam/", "attention/bifurcation")  # written by the end of a run only
    RECONFIGURATION_TAG = "env/reconfiguration"  # :meth:`reconfiguration`'s text

    def __init__(self, log_dir: Path) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(log_dir), flush_secs=20)
        self.seen: torch.Tensor | None = None

    @staticmethod
    def has_steps(log_dir: Path) -> bool:
        """True if an events file in ``log_dir`` holds a logged value (not only the file's own header)."""
        from curiotorch import tbcompat

        for path in Path(log_dir).glob("events.out.tfevents.*"):
            if any(ev.HasField("summary") for ev in tbcompat.read_events(path)):  # a torn tail: what was read
                return True
        return False

    def flush(self) -> None:
        """Write pending events (before each checkpoint: every step up to it is then on disk)."""
        self.writer.flush()

    @classmethod
    def truncate(cls, log_dir: Path, upto: int, reconfigurations: int | None = None) -> None:
        """Keep only the events of steps <= ``upto`` (each (tag, step) once, no end-of-run summaries).

        Resume calls it with the checkpoint's step and the number of reconfiguration texts logged before
        it: what a killed run logged after its checkpoint, or at its end, is dropped, so TensorBoard shows
        each step once. (A reconfiguration's text carries its own step, which can precede the batch that
        logged it: the resumed run logs again every text after the first ``reconfigurations``, so those
        are dropped too.) The kept events are written to one new events file (made in a side folder, then
        moved in) before the old files are deleted.
        """
        from curiotorch import tbcompat
        from curiotorch.tbcompat import Event, Summary

        log_dir = Path(log_dir)
        side = log_dir / ".tb-rewrite"
        if side.exists():
            import shutil

            shutil.rmtree(side)
        old = sorted(log_dir.glob("events.out.tfevents.*"))
        if not old:
            return
        seen: set[tuple[str, int]] = set()
        texts = 0  # reconfiguration texts kept so far
        side.mkdir()
        writer = tbcompat.event_file_writer(side, filename_suffix=".resumed")
        for path in old:
            events = list(tbcompat.read_events(path))  # a torn tail of a killed run: keep what was read
            for ev in events:
                if not ev.HasField("summary") or ev.step > upto:
                    continue
                kept = []
                for v in ev.summary.value:
                    if v.tag.startswith(cls.FINISH_TAGS) or (v.tag, ev.step) in seen:
                        continue
                    if v.tag.startswith(cls.RECONFIGURATION_TAG):
                        if reconfigurations is not None and texts >= reconfigurations:
                            continue  # logged after the checkpoint: the resumed run logs it again
                        texts += 1
                    seen.add((v.tag, ev.step))
                    kept.append(v)
                if kept:
                    writer.add_event(Event(wall_time=ev.wall_time, step=ev.step, summary=Summary(value=kept)))
        writer.close()
        (new,) = side.glob("events.out.tfevents.*")
        os.replace(new, log_dir / new.name)
        side.rmdir()
        for path in old:
            path.unlink(missing_ok=True)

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
        self.writer.add_text(self.RECONFIGURATION_TAG, text, rec["step"])

    def image(self, rgb: np.ndarray, step: int) -> None:
        self.writer.add_image("attention/bifurcation", rgb, step, dataformats="HWC")

    def clip(self, tag: str, gif: bytes, height: int, width: int, step: int) -> None:
        """A video clip (an animated GIF, as ``add_video`` writes it; curiotorch/video.py) under ``tag``."""
        from curiotorch import tbcompat
        from curiotorch.tbcompat import Summary

        img = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=gif)
        tbcompat.add_summary(self.writer, Summary(value=[Summary.Value(tag=tag, image=img)]), step)

    def hparams(self, hparams: dict[str, Any], metrics: dict[str, float]) -> None:
        """Write hparams into this run's own events file (not a sub-folder, unlike ``add_hparams``)."""
        from torch.utils.tensorboard.summary import hparams as hp_summary

        from curiotorch import tbcompat

        exp, ssi, sei = hp_summary(hparams, metrics)
        for s in (exp, ssi, sei):
            tbcompat.add_summary(self.writer, s)
        for k, v in metrics.items():
            self.writer.add_scalar(k, v)

    def close(self) -> None:
        self.writer.close()


def write_json(path: Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")
