"""The run's per-step rows (:class:`Trace`): streamed to trace segments at checkpoints, and ``trace.csv.gz``.

Segments are ``checkpoints/trace/seg-<start>-<end>.pt``, each written atomically (:mod:`.files`).
"""

from __future__ import annotations

import gzip
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from curiotorch.runlog import files
from curiotorch.runlog.attention import AttentionStream
from curiotorch.runlog.files import CorruptFileError, TraceGapError, torch_load

__all__ = ["HEAVY_KEYS", "LIGHT_KEYS", "Trace"]

LIGHT_KEYS = ("configuration", "action", "reward", "novelty", "td_error")
HEAVY_KEYS = ("sensation", "present", "q")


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
        files.atomic_torch_save({"start": self.flushed, "end": self.end, "rows": rows}, path)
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
