"""Seeing the robot (issue 22): offscreen frames, the replay check, videos, TensorBoard clips, the viewer.

Frames need OpenGL for offscreen rendering (Mesa's EGL here and on CI; OSMesa elsewhere): those tests skip
with the reason where there is none. MP4 needs the ``video`` extra (imageio + imageio-ffmpeg, in the
``test`` extra too); GIF needs nothing beyond the core dependencies.
"""

from __future__ import annotations

import gzip
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from curiotorch import video
from curiotorch.video import GLUnavailable, VideoUnavailable

ROOT = Path(__file__).resolve().parents[1]
SCHEDULE = """\
name: tiny
steps: 30
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 10, attach: accelerometer}
  - {step: 20, attach: motor2}
"""


def _gl_reason() -> str | None:
    try:
        video.gl_backend()
        cam = video.ArmCamera(32, 32)
        cam.close()
    except GLUnavailable as exc:
        return str(exc)
    return None


GL_MISSING = _gl_reason()
needs_gl = pytest.mark.skipif(GL_MISSING is not None, reason=f"no offscreen OpenGL: {GL_MISSING}")


def _step(env, a: int):
    return env.step(TensorDict({"action": torch.tensor([a])}, batch_size=[1]))["next"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A 30-step run of two arms (a batch) with two reconfigurations (steps 10 and 20)."""
    from curiotorch.config import compose
    from curiotorch.train import run

    tmp = tmp_path_factory.mktemp("render")
    (tmp / "tiny.yaml").write_text(SCHEDULE)
    cfg = compose([f"schedule.name={tmp / 'tiny.yaml'}", f"runs_dir={tmp}", "name=r",
                   "logging.progress=false", "logging.log_every=10", "logging.checkpoint_every=0",
                   "logging.tensorboard=false", "batch_size=2"])
    return run(cfg, out=io.StringIO())


# ---------------------------------------------------------------------------------------------- OpenGL
def test_import_and_train_need_no_gl():
    code = ("import sys, curiotorch.video, curiotorch.render, curiotorch.view, curiotorch.train; "
            "assert not [m for m in sys.modules if m.startswith('OpenGL')], 'OpenGL imported'")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MUJOCO_GL": "nonsense"})
    assert res.returncode == 0, res.stderr


def test_no_gl_backend_is_one_line_naming_mujoco_gl(monkeypatch):
    monkeypatch.setattr(video, "_CHOSEN", [])
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(video, "_loads", lambda backend: f"lib{backend} not found")
    with pytest.raises(GLUnavailable) as e:
        video.gl_backend()
    msg = str(e.value)
    assert "MUJOCO_GL" in msg and "egl" in msg and "osmesa" in msg and "\n" not in msg


def test_mujoco_gl_is_respected(monkeypatch):
    monkeypatch.setattr(video, "_CHOSEN", [])
    monkeypatch.setenv("MUJOCO_GL", "wgl")
    with pytest.raises(GLUnavailable, match="MUJOCO_GL='wgl'"):
        video.gl_backend()
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(video, "_loads", lambda b: "libOSMesa not found" if b == "osmesa" else None)
    with pytest.raises(GLUnavailable, match="MUJOCO_GL=osmesa: libOSMesa not found"):
        video.gl_backend()
    monkeypatch.setattr(video, "_CHOSEN", [])
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(video, "_loads", lambda backend: None)
    assert video.gl_backend() == "egl"


# ---------------------------------------------------------------------------------------------- frames
@needs_gl
def test_frames_show_the_arm_and_attached_modules():
    from curiotorch.envs.arm import ArmEnv

    env = ArmEnv(schedule="paper")
    env.reset()
    for a in (0, 0, 2):
        _step(env, a)
    with video.ArmCamera(160, 120) as cam:
        before = cam.render(env.layout.model, env.robot_state(0)[0])
        assert before.shape == (120, 160, 3) and before.dtype == np.uint8
        assert before.std() > 10 and len(np.unique(before.reshape(-1, 3), axis=0)) > 50  # not blank
        for module in ("accelerometer", "motor2"):
            env.attach(module)  # the pose is carried over: only the module itself changes the picture
            after = cam.render(env.layout.model, env.robot_state(0)[0])
            changed = (np.abs(after.astype(int) - before.astype(int)).sum(-1) > 30).sum()
            assert changed > 40, (module, changed)  # the module's own pixels
            before = after
        again = cam.render(env.layout.model, env.robot_state(0)[0])
        assert np.array_equal(again, before)  # the same state, the same frame
    env.close()


def test_substeps_end_where_the_env_step_ends():
    from curiotorch.envs.arm import ArmEnv
    from curiotorch.envs.arm.layout import Slots

    env = ArmEnv(schedule="paper")
    env.reset()
    env.attach("motor2")
    slots = Slots.of(env.catalogue)
    for a in (0, 3, 3, 1, 5, 2, 4):
        lay, (state, cmd) = env.layout, env.robot_state(0)
        cmd[slots.act_motor[a]] = slots.act_cmd[a]
        states = video.period_states(lay, state, cmd, env.substeps, 4)
        _step(env, a)
        assert len(states) == 5 and np.array_equal(states[0], state)
        assert np.array_equal(states[-1], env.robot_state(0)[0])  # bit for bit
    assert not np.array_equal(states[1], states[0])  # the substeps move
    with pytest.raises(ValueError, match="physics rate"):
        video.period_states(lay, state, cmd, env.substeps, env.substeps + 1)
    env.close()


def test_panel_draws_the_step_and_the_diagram_cursor():
    counts = np.zeros((5, 6))
    counts[:, 0] = 3
    pan = video.Panel(200, 240, [f"A{i}" for i in range(1, 7)], ["m"] * 6, (0.0, 1.0),
                      (counts, 10, [20], 50))
    info = video.StepInfo(10, "A2", 0.5, 0.25, "compass+motor1", ["A1", "A2", "A3"])
    a, b = pan.draw(info), pan.draw(video.StepInfo(40, "A2", 0.5, 0.25, "compass+motor1", ["A1", "A2", "A3"]))
    assert a.shape == (240, 200, 3) and a.std() > 10
    cursor = (a == (80, 255, 80)).all(-1)
    moved = (b == (80, 255, 80)).all(-1)
    assert cursor.any() and moved.any() and np.argwhere(moved)[:, 1].mean() > np.argwhere(cursor)[:, 1].mean()


# ---------------------------------------------------------------------------------------------- encoders
def test_gif_frames_round_trip(tmp_path):
    from PIL import Image, ImageSequence

    frames = [np.full((24, 32, 3), 40 * i, dtype=np.uint8) for i in range(5)]
    path = video.write_video(tmp_path / "x.gif", frames, fps=10)
    got = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(path))]
    assert len(got) == 5 and got[0].shape == (24, 32, 3) and abs(int(got[3][0, 0, 0]) - 120) <= 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.gif"]  # no temp file left
    with pytest.raises(ValueError, match="no frames"):
        video.write_video(tmp_path / "y.gif", [], fps=10)
    assert not (tmp_path / "y.gif").exists()


def test_mp4_frames_round_trip(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    frames = [np.full((48, 64, 3), 30 * i, dtype=np.uint8) for i in range(6)]
    path = video.write_video(tmp_path / "x.mp4", frames, fps=6)
    got = imageio.mimread(path)
    assert len(got) == 6 and got[0].shape == (48, 64, 3) and abs(int(got[4][10, 10, 0]) - 120) <= 6


def test_mp4_without_the_video_extra_says_how_to_get_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    with pytest.raises(VideoUnavailable, match=r"curiotorch\[video\]"):
        video.write_video(tmp_path / "x.mp4", [np.zeros((16, 16, 3), np.uint8)], fps=5)


# ---------------------------------------------------------------------------------------------- replay
@needs_gl
def test_render_replays_a_run_with_reconfigurations(run_dir, tmp_path):
    from PIL import Image, ImageSequence

    from curiotorch.render import main

    out = tmp_path / "v.gif"
    assert main([str(run_dir), "--around", "2:3", "--frames", "2", "--size", "96x72", "--out", str(out)]) == 0
    frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(out))]
    assert len(frames) == 2 * (5 + 5)  # steps 8..12 and 18..22, two frames each
    assert frames[0].shape == (72, 96 + 160, 3)  # the view and the panel beside it
    # motor2 arrives at step 20: the robot's view changes more across it than across a step before it
    view = [f[:, :96].astype(int) for f in frames]
    jump = np.abs(view[14] - view[13]).sum()  # step 19's last frame -> step 20's first
    assert jump > 0


def test_replay_stops_where_the_trace_differs(run_dir, tmp_path, capsys):
    import shutil

    from curiotorch.render import Replay, ReplayMismatch, main

    bad = tmp_path / "bad"
    shutil.copytree(run_dir, bad)
    lines = gzip.decompress((bad / "trace.csv.gz").read_bytes()).decode().splitlines()
    head = lines[0].split(",")
    col = head.index("s/degs")
    row = lines[1 + 2 * 25].split(",")  # step 25, robot 0
    assert row[:2] == ["25", "0"]
    row[col] = "%.7g" % (float(row[col]) + 1e-4)
    lines[1 + 2 * 25] = ",".join(row)
    (bad / "trace.csv.gz").write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    replay = Replay(bad)
    with pytest.raises(ReplayMismatch, match=r"step 25 \(robot 0\): s/degs"):
        for _ in replay.frames([27], 1):
            pass
    replay.close()
    assert main([str(bad), "--steps", "26:28", "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "step 25" in err and not (tmp_path / "x.gif").exists()


def test_replay_matches_the_trace_through_reconfigurations(run_dir):
    from curiotorch.render import Replay

    replay = Replay(run_dir)
    try:
        got = [(f.step, f.info.configuration, f.info.action) for f in replay.frames([9, 10, 29], 1)]
    finally:
        replay.close()
    acts = replay.rows["action"].tolist()
    assert got == [(9, "compass+motor1", acts[9]), (10, "compass+motor1+accelerometer", acts[10]),
                   (29, "compass+motor1+accelerometer+motor2", acts[29])]


def test_replay_of_robot_b_of_a_batch(run_dir):
    """Robot 1 of the batch is replayed as one robot with seed + 1: it senses what robot 1 sensed."""
    from curiotorch.render import Replay

    replay = Replay(run_dir, robot=1)
    try:
        got = [f.step for f in replay.frames([29], 1)]  # every step 0..29 checked against robot 1's rows
    finally:
        replay.close()
    assert got == [29] and replay.rows["robot"].eq(1).all()


def test_render_errors_are_one_line(run_dir, tmp_path, capsys):
    from curiotorch.render import main

    assert main([str(tmp_path / "nope")]) == 2
    assert main([str(run_dir), "--robot", "3", "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "config.yaml not found" in err[0] and "robots 0..1" in err[1]


# ---------------------------------------------------------------------------------------------- training
@needs_gl
def test_tensorboard_clips_around_reconfigurations(tmp_path):
    from PIL import Image, ImageSequence
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from curiotorch.config import compose
    from curiotorch.train import run

    (tmp_path / "tiny.yaml").write_text(SCHEDULE)
    cfg = compose([f"schedule.name={tmp_path / 'tiny.yaml'}", f"runs_dir={tmp_path}", "name=v",
                   "logging.progress=false", "logging.log_every=10", "logging.video=[reconfigurations,2]",
                   "logging.video_clip.before=1", "logging.video_clip.after=3",
                   "logging.video_clip.size=[64,48]"])
    d = run(cfg, out=io.StringIO())
    ea = EventAccumulator(str(d), size_guidance={"images": 0})
    ea.Reload()
    assert {"video/reconfiguration", "video/step"} <= set(ea.Tags()["images"])
    clips = ea.Images("video/reconfiguration")
    assert [c.step for c in clips] == [10, 20]
    gif = Image.open(io.BytesIO(clips[1].encoded_image_string))
    frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
    assert len(frames) == 4 * 2 and frames[0].shape[0] == 48 and frames[0].std() > 5  # 4 steps, 2 frames each
    assert [c.step for c in ea.Images("video/step")] == [2]


@needs_gl
def test_a_clip_at_the_end_of_a_run_ends_with_it(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from curiotorch.config import compose
    from curiotorch.train import run

    (tmp_path / "tiny.yaml").write_text(SCHEDULE)
    cfg = compose([f"schedule.name={tmp_path / 'tiny.yaml'}", f"runs_dir={tmp_path}", "name=e", "steps=22",
                   "logging.progress=false", "logging.log_every=10", "logging.video=[reconfigurations]",
                   "logging.video_clip.after=9", "logging.video_clip.frames=1",
                   "logging.video_clip.size=[32,24]"])
    ea = EventAccumulator(str(run(cfg, out=io.StringIO())), size_guidance={"images": 0})
    ea.Reload()
    assert [c.step for c in ea.Images("video/reconfiguration")] == [10, 20]  # 20's clip: steps 15..21


def test_video_off_leaves_the_env_alone(run_dir):
    from curiotorch.config import compose
    from curiotorch.train import make_env, video_clips

    cfg = compose([])
    env = make_env(cfg)
    assert video_clips(cfg, env) is None and "_step" not in env.__dict__
    env.close()


def test_bad_video_options_fail_before_the_run(tmp_path):
    from curiotorch.config import ConfigError, compose
    from curiotorch.train import run

    for bad, why in ((["logging.video=[sometimes]"], "expected a list of steps"),
                     (["logging.video=[5]", "logging.tensorboard=false"], "needs logging.tensorboard=true"),
                     (["logging.video=[5]", "logging.video_clip.frames=99"], "frames in 1..56")):
        if "tensorboard" not in why and GL_MISSING:
            continue
        with pytest.raises(ConfigError, match=why):
            run(compose([*bad, f"runs_dir={tmp_path}", "name=x"]), out=io.StringIO())
        assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------------------------------------- viewer
def test_viewer_without_a_display_says_so_in_one_line(monkeypatch, capsys):
    from curiotorch import view

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert view.main(["steps=5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no display" in err and "curiotorch.render" in err


class _FakeViewer:
    def __init__(self, model, data, **kw):
        import types

        self.model, self.syncs, self.open = model, 0, True
        self.cam = types.SimpleNamespace(lookat=np.zeros(3), distance=0.0, azimuth=0.0, elevation=0.0)

    def is_running(self):
        return self.open

    def lock(self):
        import contextlib

        return contextlib.nullcontext()

    def sync(self):
        self.syncs += 1

    def close(self):
        self.open = False


def test_viewer_follows_the_running_arm_and_its_reconfigurations(tmp_path, capsys):
    from curiotorch import view

    (tmp_path / "tiny.yaml").write_text(SCHEDULE)
    opened = []

    def launch(model, data, **kw):
        opened.append(_FakeViewer(model, data))
        return opened[-1]

    assert view._live([f"schedule.name={tmp_path / 'tiny.yaml'}"], speed=0, launch=launch) == 0
    assert len(opened) == 3  # one window per configuration: steps 0, 10 and 20
    assert [v.syncs for v in opened] == [10, 10, 11]  # the start, then one per step
    assert "30 step(s) shown" in capsys.readouterr().out
    assert opened[0].cam.distance == video.CameraPose().distance and not opened[-1].open  # all closed
