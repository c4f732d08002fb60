"""The TensorBoard names curiotorch uses beyond ``SummaryWriter``'s public methods, in one place.

The run log (:class:`curiotorch.runlog.TensorBoardLog`) and the sweep's TensorBoard folder
(:mod:`curiotorch.ablate`) read events files back and write summaries that ``SummaryWriter`` has no public
call for. They do it only through these functions; ``tests/test_tbcompat.py`` fails when a tensorboard or
torch release renames or changes one of the names below.

- ``tensorboard.backend.event_processing.event_file_loader.RawEventFileLoader``: reads the records of an
  events file (the loader TensorBoard itself uses; not a documented API);
- ``tensorboard.summary.writer.event_file_writer.EventFileWriter``: writes ``Event`` protos to a new file;
- ``SummaryWriter._get_file_writer()`` (torch, private): the writer under a ``SummaryWriter``, to add a
  prebuilt ``Summary`` (an animated GIF, the hparams of the run's own folder);
- the protos ``tensorboard.compat.proto.event_pb2.Event`` and ``summary_pb2.Summary``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tensorboard.compat.proto.event_pb2 import Event
from tensorboard.compat.proto.summary_pb2 import Summary

__all__ = ["Event", "Summary", "add_summary", "event_file_writer", "read_events"]


def read_events(path: str | Path) -> Iterator[Event]:
    """The events of one events file, in order; a torn tail (a killed run) ends the file quietly."""
    from tensorboard.backend.event_processing.event_file_loader import RawEventFileLoader

    with contextlib.suppress(Exception):  # a torn tail: what was read counts
        for raw in RawEventFileLoader(str(path)).Load():
            yield Event.FromString(raw)


def event_file_writer(folder: str | Path, filename_suffix: str = "") -> Any:
    """A writer of ``Event`` protos (``add_event``, ``close``) into a new events file in ``folder``."""
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    return EventFileWriter(str(folder), filename_suffix=filename_suffix)


def add_summary(writer: Any, summary: Summary, step: int | None = None) -> None:
    """Add a prebuilt ``Summary`` to a ``torch.utils.tensorboard.SummaryWriter``'s events file."""
    writer._get_file_writer().add_summary(summary, step)
