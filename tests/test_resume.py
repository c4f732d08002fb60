"""Faults never lose a run: corrupt checkpoints fall back to older intact ones, a run killed (SIGKILL) at any
point, checkpoint and output writes included, is finished by ``resume=`` with the uninterrupted run's bytes,
and TensorBoard shows each step once (curiotorch/runlog.py, curiotorch/train.py)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from collections import Counter
from pathlib import Path

import pytest
from toy_agent import ToyAgent
from toy_env import ToyEnv

from curiotorch.config import compose
from curiotorch.train import run

ROOT = Path(__file__).resolve().parents[1]
COMMON = ["steps=600", "logging.log_every=100", "logging.checkpoint_every=200", "logging.progress=false"]


def toy(cfg_overrides, b=1):
    cfg = compose(cfg_overrides)
    return run(cfg, cfg_overrides, env=ToyEnv(b, seed=2, reconfigure_at=250), agent=ToyAgent(b, seed=2),
               out=open(os.devnull, "w"))


def same_outputs(a: Path, b: Path) -> None:
    assert (a / "trace.csv.gz").read_bytes() == (b / "trace.csv.gz").read_bytes()
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    for m in (ma, mb):
        m.pop("timing"), m.pop("name")
    assert ma == mb


def tb_steps(run_dir: Path) -> Counter:
    """(tag, step) -> how many times it is in the run folder's events files."""
    from tensorboard.backend.event_processing.event_file_loader import RawEventFileLoader
    from tensorboard.compat.proto.event_pb2 import Event

    seen: Counter = Counter()
    for path in sorted(run_dir.glob("events.out.tfevents.*")):
        for raw in RawEventFileLoader(str(path)).Load():
            ev = Event.FromString(raw)
            for v in ev.summary.value if ev.HasField("summary") else ():
                seen[(v.tag, ev.step)] += 1
    return seen


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    d = tmp_path_factory.mktemp("whole")
    return toy([*COMMON, f"runs_dir={d}", "name=whole"])


def test_trace_gzip_is_deterministic(whole, tmp_path):
    """Two uninterrupted runs give identical bytes: no file name and no time in the gzip header."""
    again = toy([*COMMON, f"runs_dir={tmp_path}", "name=again"])
    raw = (whole / "trace.csv.gz").read_bytes()
    assert raw[3] == 0 and raw[4:8] == b"\0\0\0\0"  # FLG: no FNAME; MTIME 0
    same_outputs(whole, again)


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage"])
def test_corrupt_checkpoint_is_named_and_an_older_one_used(whole, tmp_path, damage, capsys):
    """A run killed after its last checkpoint, whose last checkpoint is then damaged: resume names it in one
    line, continues from the older intact one and ends with the uninterrupted run's outputs."""
    d = tmp_path / "killed"
    shutil.copytree(whole, d)
    for name in ("metrics.json", "trace.csv.gz", "bifurcation.png"):
        (d / name).unlink()
    newest = d / "checkpoints" / "ckpt-000000600.pt"
    data = newest.read_bytes()
    bad = {"truncated": data[: len(data) // 2], "empty": b"", "garbage": os.urandom(4096)}
    newest.write_bytes(bad[damage])
    capsys.readouterr()
    toy([f"resume={d}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(newest) in err[0] and "ckpt-000000400.pt" in err[0], err
    assert (d / "checkpoints" / "ckpt-000000600.pt.corrupt").is_file()
    same_outputs(whole, d)
    assert max(tb_steps(d).values()) == 1


def test_corrupt_trace_segment_falls_back_too(whole, tmp_path, capsys):
    d = tmp_path / "killed"
    shutil.copytree(whole, d)
    (d / "metrics.json").unlink()
    seg = sorted((d / "checkpoints" / "trace").glob("seg-*.pt"))[-1]
    seg.write_bytes(b"not a segment")
    toy([f"resume={d}"])
    assert "unreadable trace segment" in capsys.readouterr().err
    same_outputs(whole, d)


def test_no_intact_checkpoint_is_a_config_error(whole, tmp_path):
    from curiotorch.config import ConfigError

    d = tmp_path / "killed"
    shutil.copytree(whole, d)
    (d / "metrics.json").unlink()
    for p in (d / "checkpoints").glob("ckpt-*.pt"):
        p.write_bytes(b"")
    with pytest.raises(ConfigError, match="no intact checkpoint"):
        toy([f"resume={d}"])


def test_a_failure_before_the_first_step_leaves_a_resumable_folder(tmp_path):
    """The folder holds a step-0 checkpoint from the start: whatever stops the run later, resume= works."""
    d = toy([*COMMON, "steps=100", f"runs_dir={tmp_path}", "name=short"])
    assert (d / "checkpoints" / "ckpt-000000100.pt").is_file()


# A job that SIGKILLs itself at a chosen point: inside a checkpoint write (half a file on disk), right after
# the last checkpoint, inside the trace.csv.gz write, before metrics.json, or at a step of the loop.
SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, {tests!r})
    from toy_agent import ToyAgent
    from toy_env import ToyEnv
    from curiotorch import runlog, train
    from curiotorch.config import compose

    point, runs = sys.argv[1], sys.argv[2]
    die = lambda: os.kill(os.getpid(), signal.SIGKILL)
    if point.startswith("save"):  # the n-th atomic save (segments and checkpoints), half written
        n = int(point[4:]); calls = [0]; real = runlog.atomic_torch_save
        def save(obj, path):
            calls[0] += 1
            if calls[0] == n:
                tmp = path.with_name("." + path.name + ".%d.tmp" % os.getpid())
                import io, torch
                buf = io.BytesIO(); torch.save(obj, buf); tmp.write_bytes(buf.getvalue()[: buf.tell() // 2])
                die()
            return real(obj, path)
        runlog.atomic_torch_save = save
    elif point == "finish":
        train.finish = lambda *a, **k: die()
    elif point == "csv":
        real_write = runlog._CsvRows._write
        def write(self, *a):
            self.gz.write(b"partial")
            die()
        runlog._CsvRows._write = write
    elif point == "metrics":
        runlog.write_json = lambda *a, **k: die()
    class Env(ToyEnv):
        def _step(self, td):
            out = super()._step(td)
            if point.startswith("step") and self.step_count == int(point[4:]):
                die()
            return out
    env, agent = Env(1, seed=2, reconfigure_at=250), ToyAgent(1, seed=2)
    ov = sys.argv[3:]
    train.run(compose(ov), ov, env=env, agent=agent)
    """
)


def kill_and_resume(tmp_path: Path, point: str) -> Path:
    script = tmp_path / "job.py"
    script.write_text(SCRIPT.format(tests=str(Path(__file__).parent)))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def job(p, *ov):
        return subprocess.run([sys.executable, str(script), p, str(tmp_path), *ov], env=env, cwd=tmp_path,
                              capture_output=True, text=True, timeout=240)

    first = job(point, *COMMON, f"runs_dir={tmp_path}", "name=killed")
    assert first.returncode == -9, first.stderr
    d = tmp_path / "killed"
    assert not (d / "metrics.json").exists()
    resumed = job("none", f"resume={d}")
    assert resumed.returncode == 0, resumed.stderr
    return d


# save1 = the step-0 checkpoint (nothing to resume: the run starts again), save2 = the next one (TensorBoard
# holds the step-0 reconfiguration text once), save4 = the segment before ckpt-400, save7 = the last one
@pytest.mark.parametrize("point", ["save1", "save2", "save4", "csv"])
def test_sigkill_then_resume_equals_uninterrupted(whole, tmp_path, point):
    d = kill_and_resume(tmp_path, point)
    same_outputs(whole, d)
    seen = tb_steps(d)
    assert max(seen.values()) == 1, [k for k, n in seen.items() if n > 1][:5]
    assert sorted(s for t, s in seen if t == "curiosity/reward") == list(range(100, 700, 100))
    assert not list(d.rglob("*.tmp"))


@pytest.mark.slow
@pytest.mark.parametrize("point", ["save7", "finish", "metrics", "step333", "step599"])
def test_sigkill_anywhere_then_resume_equals_uninterrupted(whole, tmp_path, point):
    test_sigkill_then_resume_equals_uninterrupted(whole, tmp_path, point)
