"""The private TensorBoard names of curiotorch/tbcompat.py: still there, same signatures, same results.

A failure here means a tensorboard or torch release changed a name the run log leans on: fix
curiotorch/tbcompat.py, nothing else.
"""

from __future__ import annotations

import inspect

from curiotorch import tbcompat


def params(fn) -> list[str]:
    return list(inspect.signature(fn).parameters)


def test_the_private_names_exist_with_the_signatures_used():
    from tensorboard.backend.event_processing.event_file_loader import RawEventFileLoader
    from tensorboard.summary.writer.event_file_writer import EventFileWriter
    from torch.utils.tensorboard import SummaryWriter

    assert params(RawEventFileLoader.__init__)[:2] == ["self", "file_path"] and RawEventFileLoader.Load
    assert params(EventFileWriter.__init__)[:2] == ["self", "logdir"]
    assert "filename_suffix" in params(EventFileWriter.__init__)
    assert {"add_event", "close"} <= set(dir(EventFileWriter))
    assert params(SummaryWriter._get_file_writer) == ["self"]


def test_written_summaries_and_events_read_back(tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(log_dir=str(tmp_path / "a"))
    w.add_scalar("x", 1.5, 3)
    tbcompat.add_summary(w, tbcompat.Summary(value=[tbcompat.Summary.Value(tag="t", simple_value=2.0)]), 7)
    w.close()
    (path,) = (tmp_path / "a").glob("events.out.tfevents.*")
    got = [(v.tag, ev.step) for ev in tbcompat.read_events(path) if ev.HasField("summary")
           for v in ev.summary.value]
    assert got == [("x", 3), ("t", 7)]
    (tmp_path / "b").mkdir()
    side = tbcompat.event_file_writer(tmp_path / "b", filename_suffix=".resumed")
    for ev in tbcompat.read_events(path):
        side.add_event(ev)
    side.close()
    (copy,) = (tmp_path / "b").glob("events.out.tfevents.*.resumed")
    assert [e.step for e in tbcompat.read_events(copy) if e.HasField("summary")] == [3, 7]


def test_a_torn_tail_ends_the_file_quietly(tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(log_dir=str(tmp_path))
    for i in range(3):
        w.add_scalar("x", float(i), i)
    w.close()
    (path,) = tmp_path.glob("events.out.tfevents.*")
    data = path.read_bytes()
    path.write_bytes(data[:-5])  # the last record cut, as a killed run leaves it
    steps = [e.step for e in tbcompat.read_events(path) if e.HasField("summary")]
    assert steps == [0, 1]
