"""The run's TensorBoard events (:class:`TensorBoardLog`): scalars per collector batch, reconfiguration
texts, clips, the bifurcation picture and hparams, and the rewrite that drops what a killed run logged past
its checkpoint. TensorBoard's private names go through :mod:`curiotorch.tbcompat`."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["TensorBoardLog"]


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
        from curiotorch import tbcompat
        from curiotorch.tbcompat import Summary

        step = int(batch["step"][-1, 0]) + 1
        values: list = []

        def add(tag: str, value: float) -> None:  # one event per batch holding them all, not one per scalar
            values.append(Summary.Value(tag=tag, simple_value=value))

        add("curiosity/reward", float(batch["reward"].float().mean()))
        add("curiosity/novelty", float(batch["novelty"].float().mean()))
        td = batch["td_error"].float()
        ok = ~td.isnan()
        if bool(ok.any()):
            add("learning/td_error", float(td[ok].mean()))
            add("learning/td_error_abs", float(td[ok].abs().mean()))
        q = batch["q"].float().nan_to_num(nan=-math.inf).amax(-1)
        fin = q.isfinite()
        if bool(fin.any()):
            add("learning/q_max", float(q[fin].mean()))
        mask = batch["action_mask"]
        m = mask.shape[-1]
        seen = mask.any(0).any(0)
        self.seen = seen if self.seen is None else self.seen | seen
        acts = batch["action"].reshape(-1)
        counts = torch.bincount(acts[acts >= 0], minlength=m)[:m].double()  # −1: no action available
        share = counts / counts.sum().clamp_min(1)
        for j in self.seen.nonzero().flatten().tolist():
            if j < len(action_names):
                add(f"attention/share/{action_names[j]}", float(share[j]))
        p = share[share > 0]
        add("attention/entropy", float(-(p * p.log2()).sum()))
        add("env/labels", float(batch["present"].sum(-1).double().mean()))
        add("env/actions", float(mask.sum(-1).double().mean()))
        tbcompat.add_summary(self.writer, Summary(value=values), step)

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
