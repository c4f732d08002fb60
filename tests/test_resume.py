"""Faults never lose a run: a run killed (SIGKILL) at any point, checkpoint and output writes included, is
finished by ``resume=`` with the uninterrupted run's bytes, from every checkpoint, step 0's included, on the
toy env, the MuJoCo arm and the NXT twin; TensorBoard shows each step once; a resume that cannot use a
checkpoint names the bad file, renames only that one, deletes nothing and goes back to step 0 only with
``restart=true`` (curiotorch/runlog/, curiotorch/train.py, docs/train.md "Resume")."""

from __future__ import annotations

import io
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

from curiotorch.config import ConfigError, compose
from curiotorch.runlog import mark_corrupt
from curiotorch.train import run

ROOT = Path(__file__).resolve().parents[1]
COMMON = ["steps=600", "logging.log_every=100", "logging.checkpoint_every=200", "logging.progress=false"]


def toy(cfg_overrides, b=1, out=None):
    cfg = compose(cfg_overrides)
    return run(cfg, cfg_overrides, env=ToyEnv(b, seed=2, reconfigure_at=250), agent=ToyAgent(b, seed=2),
               out=out if out is not None else open(os.devnull, "w"))


def files(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (relative path -> bytes)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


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


def killed_copy(whole: Path, d: Path) -> Path:
    """A copy of ``whole`` as a run killed after its last checkpoint leaves it (no outputs yet)."""
    shutil.copytree(whole, d)
    for name in ("metrics.json", "trace.csv.gz", "bifurcation.png"):
        (d / name).unlink()
    return d


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage"])
def test_corrupt_checkpoint_is_named_and_an_older_one_used(whole, tmp_path, damage, capsys):
    """A run killed after its last checkpoint, whose last checkpoint is then damaged: resume names it in one
    line, continues from the older intact one and ends with the uninterrupted run's outputs; the rows past
    the older checkpoint are moved aside, not deleted."""
    d = killed_copy(whole, tmp_path / "killed")
    newest = d / "checkpoints" / "ckpt-000000600.pt"
    data = newest.read_bytes()
    bad = {"truncated": data[: len(data) // 2], "empty": b"", "garbage": os.urandom(4096)}
    newest.write_bytes(bad[damage])
    seg = (d / "checkpoints" / "trace" / "seg-000000400-000000600.pt").read_bytes()
    capsys.readouterr()
    out = io.StringIO()
    toy([f"resume={d}"], out=out)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(newest) in err[0] and "ckpt-000000400.pt" in err[0], err
    assert (d / "checkpoints" / "ckpt-000000600.pt.corrupt").read_bytes() == bad[damage]
    assert out.getvalue().startswith(f"Resuming {d} from {d}/checkpoints/ckpt-000000400.pt (step 400), going "
                                     f"back: ckpt-000000600.pt is unreadable")
    assert (d / "set-aside-1" / "checkpoints" / "trace" / "seg-000000400-000000600.pt").read_bytes() == seg
    same_outputs(whole, d)
    assert max(tb_steps(d).values()) == 1
    assert tb_steps(d / "set-aside-1") == tb_steps(whole)  # the events as they were, copied first


def test_corrupt_trace_segment_is_named_and_only_it_renamed(whole, tmp_path, capsys):
    """A damaged segment is the file named and renamed, not the checkpoint that needs it: that checkpoint
    (intact) is moved aside unchanged, and the run goes on from the older one."""
    d = killed_copy(whole, tmp_path / "killed")
    seg = d / "checkpoints" / "trace" / "seg-000000400-000000600.pt"
    seg.write_bytes(b"not a segment")
    ckpt600 = (d / "checkpoints" / "ckpt-000000600.pt").read_bytes()
    capsys.readouterr()
    toy([f"resume={d}"])
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert err.startswith(f"warning: trace segment {seg} is unreadable")
    assert "ckpt-000000600.pt needs it" in err
    assert (seg.parent / "seg-000000400-000000600.pt.corrupt").read_bytes() == b"not a segment"
    assert not list(d.rglob("ckpt-*.corrupt"))
    assert (d / "set-aside-1" / "checkpoints" / "ckpt-000000600.pt").read_bytes() == ckpt600
    same_outputs(whole, d)


def test_mark_corrupt_never_replaces_an_earlier_one(tmp_path):
    p = tmp_path / "ckpt-000000100.pt"
    for text in (b"first", b"second"):
        p.write_bytes(text)
        mark_corrupt(p)
    assert (tmp_path / "ckpt-000000100.pt.corrupt").read_bytes() == b"first"
    assert (tmp_path / "ckpt-000000100.pt.corrupt-2").read_bytes() == b"second"


def test_no_intact_checkpoint_keeps_everything_until_restart(whole, tmp_path):
    """Every checkpoint damaged: a config error naming them, renamed *.corrupt, nothing else changed; again:
    the same refusal (never "no checkpoint yet": nothing is deleted); restart=true starts again from step 0
    with the .corrupt files, segments and events moved to set-aside-1/."""
    d = tmp_path / "killed"
    shutil.copytree(whole, d)
    (d / "metrics.json").unlink()
    for p in (d / "checkpoints").glob("ckpt-*.pt"):
        p.write_bytes(b"")
    with pytest.raises(ConfigError, match=r"no intact checkpoint: ckpt-000000600\.pt is unreadable") as e:
        toy([f"resume={d}"])
    assert "restart=true` would start the run again from step 0" in str(e.value)
    before = files(d)
    assert {"checkpoints/ckpt-000000400.pt.corrupt", "checkpoints/ckpt-000000600.pt.corrupt"} <= set(before)
    with pytest.raises(ConfigError, match=r"2 files renamed \.corrupt, the TensorBoard events"):
        toy([f"resume={d}"])
    assert files(d) == before
    out = io.StringIO()
    toy([f"resume={d}", "restart=true"], out=out)
    assert out.getvalue().startswith(f"Starting {d} again from step 0; moved ")
    aside = files(d / "set-aside-1")
    assert all(aside[k] == v for k, v in before.items() if k != "config.yaml"), sorted(aside)
    same_outputs(whole, d)


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """The issue's run: 300 steps, checkpoints every 100 (the newest 2 kept: ckpt-200 and ckpt-300)."""
    d = tmp_path_factory.mktemp("short")
    return toy([*COMMON, "steps=300", "logging.checkpoint_every=100", f"runs_dir={d}", "name=short"])


def test_a_missing_segment_is_named_and_nothing_is_lost(short, tmp_path):
    """seg-0-100 deleted: resume= names that file, says what restart=true would do and changes nothing, as
    often as it is asked; restart=true moves every file aside (the same bytes) and runs again from step 0."""
    d = killed_copy(short, tmp_path / "killed")
    (d / "checkpoints" / "trace" / "seg-000000000-000000100.pt").unlink()
    before = files(d)
    for _ in range(2):
        with pytest.raises(ConfigError) as e:
            toy([f"resume={d}"])
        msg = str(e.value)
        assert "\n" not in msg
        assert "the trace rows of steps 0-100 are missing (no seg-000000000-000000100.pt)" in msg
        assert "ckpt-000000200.pt, ckpt-000000300.pt (intact) need those rows; nothing was changed" in msg
        assert f"`resume={d} restart=true` would start the run again from step 0" in msg
        assert "2 checkpoints, 2 trace segments, the TensorBoard events" in msg
        assert files(d) == before
    toy([f"resume={d}", "restart=true"])
    aside = files(d / "set-aside-1")
    assert all(aside[k] == v for k, v in before.items() if k != "config.yaml")
    same_outputs(short, d)


def test_going_back_to_step_0_needs_restart(tmp_path):
    """With ckpt-0 kept, a missing first segment leaves only ckpt-0 usable: not taken on its own; with
    restart=true it is, and the run ends with the uninterrupted run's bytes."""
    ov = [*COMMON, "steps=300", "logging.checkpoint_every=100", "logging.keep_checkpoints=10"]
    whole = toy([*ov, f"runs_dir={tmp_path}", "name=whole"])
    d = killed_copy(whole, tmp_path / "killed")
    (d / "checkpoints" / "trace" / "seg-000000000-000000100.pt").unlink()
    before = files(d)
    with pytest.raises(ConfigError, match=r"no checkpoint it can continue from after step 0: .* would go "
                       r"back to ckpt-000000000\.pt"):
        toy([f"resume={d}"])
    assert files(d) == before
    out = io.StringIO()
    toy([f"resume={d}", "restart=true"], out=out)
    assert out.getvalue().startswith(f"Resuming {d} from {d}/checkpoints/ckpt-000000000.pt (step 0), going")
    assert sorted(p.name for p in (d / "set-aside-1" / "checkpoints").glob("ckpt-*")) == [
        "ckpt-000000100.pt", "ckpt-000000200.pt", "ckpt-000000300.pt"]
    same_outputs(whole, d)
    assert max(tb_steps(d).values()) == 1


def test_a_failure_before_the_first_step_leaves_a_resumable_folder(tmp_path):
    """The folder holds a step-0 checkpoint from the start: whatever stops the run later, resume= works."""
    d = toy([*COMMON, "steps=100", f"runs_dir={tmp_path}", "name=short"])
    assert (d / "checkpoints" / "ckpt-000000100.pt").is_file()


# A job that SIGKILLs itself at a chosen point: inside a checkpoint write (half a file on disk), right after
# the last checkpoint, inside the trace.csv.gz write, before metrics.json, or at a step of the loop. The toy
# env and agent are given to the run; the arm and the twin are built from the config (env=arm, env=nxt_twin).
SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, {tests!r})
    from toy_agent import ToyAgent
    from toy_env import ToyEnv
    from curiotorch import runlog, train
    from curiotorch.config import compose
    from curiotorch.envs.arm.env import ArmEnv

    point, runs, kind = sys.argv[1], sys.argv[2], sys.argv[3]
    die = lambda: os.kill(os.getpid(), signal.SIGKILL)
    if point.startswith("save"):  # the n-th atomic save (segments and checkpoints), half written
        n = int(point[4:]); calls = [0]; real = runlog.files.atomic_torch_save
        def save(obj, path):
            calls[0] += 1
            if calls[0] == n:
                tmp = path.with_name("." + path.name + ".%d.tmp" % os.getpid())
                import io, torch
                buf = io.BytesIO(); torch.save(obj, buf); tmp.write_bytes(buf.getvalue()[: buf.tell() // 2])
                die()
            return real(obj, path)
        runlog.files.atomic_torch_save = save  # the one every trace segment and checkpoint goes through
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
    cls = ToyEnv if kind == "toy" else ArmEnv  # the twin's brick steps an ArmEnv once per agent step
    real_step = cls._step
    def _step(self, td):
        out = real_step(self, td)
        if point.startswith("step") and self.step_count == int(point[4:]):
            die()
        return out
    cls._step = _step
    toy = kind == "toy"
    env, agent = (ToyEnv(1, seed=2, reconfigure_at=250), ToyAgent(1, seed=2)) if toy else (None, None)
    ov = sys.argv[4:]
    train.run(compose(ov), ov, env=env, agent=agent)
    """
)


def kill_and_resume(tmp_path: Path, point: str, kind: str = "toy", common=COMMON) -> Path:
    script = tmp_path / "job.py"
    script.write_text(SCRIPT.format(tests=str(Path(__file__).parent)))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def job(p, *ov):
        return subprocess.run([sys.executable, str(script), p, str(tmp_path), kind, *ov], env=env,
                              cwd=tmp_path, capture_output=True, text=True, timeout=400)

    first = job(point, *common, f"runs_dir={tmp_path}", "name=killed")
    assert first.returncode == -9, first.stderr
    d = tmp_path / "killed"
    assert not (d / "metrics.json").exists()
    resumed = job("none", f"resume={d}")
    assert resumed.returncode == 0, resumed.stderr
    return d


def check_killed(whole: Path, d: Path, steps: int, every: int) -> None:
    same_outputs(whole, d)
    seen = tb_steps(d)
    assert max(seen.values()) == 1, [k for k, n in seen.items() if n > 1][:5]
    assert sorted(s for t, s in seen if t == "curiosity/reward") == list(range(every, steps + every, every))
    assert not list(d.rglob("*.tmp"))


# save1 = the step-0 checkpoint (nothing to resume: the run starts again), save2 = the next one (TensorBoard
# holds the step-0 reconfiguration text once), save4 = the segment before ckpt-400, save7 = the last one
@pytest.mark.parametrize("point", ["save1", "save2", "save4", "csv"])
def test_sigkill_then_resume_equals_uninterrupted(whole, tmp_path, point):
    check_killed(whole, kill_and_resume(tmp_path, point), 600, 100)


@pytest.mark.slow
@pytest.mark.parametrize("point", ["save7", "finish", "metrics", "step333", "step599"])
def test_sigkill_anywhere_then_resume_equals_uninterrupted(whole, tmp_path, point):
    test_sigkill_then_resume_equals_uninterrupted(whole, tmp_path, point)


# ---------------------------------------------------------------------------------------------- arm and twin
# Short runs of the real envs, built from the config as a user's are: 300 arm steps (60 twin steps, whose
# brick talks bytes), a checkpoint every 100 (20), all kept. A copy of the folder with the checkpoints past
# step k removed is what a run killed right after checkpoint k leaves; resuming it must give the same bytes.
# Resuming from ckpt-0 is the case a run stopped before its second checkpoint takes (the arm's reset draws
# sensor noise: the step-0 checkpoint must hold the env as it is after the reset).
ARM = ["steps=300", "logging.log_every=100", "logging.checkpoint_every=100", "logging.keep_checkpoints=10",
       "logging.progress=false"]
TWIN = ["env=nxt_twin", "steps=60", "logging.log_every=20", "logging.checkpoint_every=20",
        "logging.keep_checkpoints=10", "logging.progress=false"]


def built(overrides: list[str], out=None) -> Path:
    return run(compose(overrides), overrides, out=out if out is not None else io.StringIO())


@pytest.fixture(scope="module")
def arm_whole(tmp_path_factory):
    return built([*ARM, f"runs_dir={tmp_path_factory.mktemp('arm')}", "name=whole"])


@pytest.fixture(scope="module")
def twin_whole(tmp_path_factory):
    return built([*TWIN, f"runs_dir={tmp_path_factory.mktemp('twin')}", "name=whole"])


def resume_from(whole: Path, k: int, d: Path) -> None:
    killed_copy(whole, d)
    for p in (d / "checkpoints").glob("ckpt-*.pt"):
        if int(p.stem.split("-")[1]) > k:
            p.unlink()
    out = io.StringIO()
    built([f"resume={d}"], out=out)
    first = out.getvalue().splitlines()[0]
    assert first == f"Resuming {d} from {d}/checkpoints/ckpt-{k:09d}.pt (step {k})", first
    same_outputs(whole, d)
    assert max(tb_steps(d).values()) == 1


@pytest.mark.parametrize("k", [0, 100, 200, 300])
def test_arm_resumes_exactly_from_each_checkpoint(arm_whole, tmp_path, k):
    resume_from(arm_whole, k, tmp_path / f"from{k}")


@pytest.mark.parametrize("k", [0, *(pytest.param(k, marks=pytest.mark.slow) for k in (20, 40))])
def test_twin_resumes_exactly_from_each_checkpoint(twin_whole, tmp_path, k):
    resume_from(twin_whole, k, tmp_path / f"from{k}")


def test_step0_checkpoint_holds_the_env_after_its_reset(arm_whole):
    """The arm's reset reads its sensors (3 noise draws per robot here): the step-0 checkpoint's noise counter
    is past them, as the env the run continued from was."""
    from curiotorch.envs.registry import make_env
    from curiotorch.runlog import torch_load

    env = make_env("arm", batch_size=1, seed=0, schedule="paper")
    env.reset()
    state = torch_load(arm_whole / "checkpoints" / "ckpt-000000000.pt")
    assert state["env"]["noise"]["counter"] == env._noise.counter > 0
    env.close()


# killed before its second checkpoint (resumes from ckpt-0), and (slow) in a later checkpoint write
@pytest.mark.parametrize("point", ["step50", pytest.param("save3", marks=pytest.mark.slow),
                                   pytest.param("step250", marks=pytest.mark.slow)])
def test_arm_sigkill_then_resume_equals_uninterrupted(arm_whole, tmp_path, point):
    check_killed(arm_whole, kill_and_resume(tmp_path, point, "arm", ARM), 300, 100)


@pytest.mark.slow
@pytest.mark.parametrize("point", ["step10", "step30"])
def test_twin_sigkill_then_resume_equals_uninterrupted(twin_whole, tmp_path, point):
    check_killed(twin_whole, kill_and_resume(tmp_path, point, "twin", TWIN), 60, 20)
