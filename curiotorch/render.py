"""``python -m curiotorch.render runs/<name>``: see a run's robot, replayed from its trace (docs/train.md).

The run's robot is built again from its ``config.yaml`` (robot b of a batch: one robot with seed
``seed + b``, which senses exactly what robot b sensed), the actions of its ``trace.csv.gz`` are replayed
from step 0, and every replayed sensation is checked against the trace, digit for digit as the trace
wrote it: a replay that differs stops with a one-line message naming the step and the label, because the
video is only worth showing when it is the run. The chosen steps (default: a window around each
reconfiguration, paper §4.1) are filmed with MuJoCo's offscreen renderer (:mod:`curiotorch.video`),
beside the attention panel: the action and what it does, novelty, reward and where the step sits on the
run's bifurcation diagram (paper §3.1). Each agent step gives ``--frames`` frames (``physics``: every
physics substep, 56 per step on the paper's arm); the substeps are re-simulated from the step's start
and must end where the env's step ended, bit for bit.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Replay", "ReplayMismatch", "default_windows", "main", "render_run"]


class ReplayMismatch(RuntimeError):
    """The replayed robot does not sense what the trace says it sensed (one line: step, label, values)."""


@dataclass
class Frame:
    """One filmed moment: the model and physical state, and what the agent did at that step."""

    step: int
    substep: int
    model: object
    state: np.ndarray
    info: object  # curiotorch.video.StepInfo


def _run_files(run: Path) -> tuple[Path, Path, Path]:
    files = run / "config.yaml", run / "trace.csv.gz", run / "metrics.json"
    for f in files:
        if not f.is_file():
            why = " (the run wrote no trace: logging.trace=false)" if f.name == "trace.csv.gz" else ""
            raise FileNotFoundError(f"{f} not found{why}: is {run} a finished curiotorch run folder?")
    return files


class Replay:
    """The robot of a run folder, driven by the actions of its trace and checked against its sensations.

    Args:
        run_dir: a finished run folder (``config.yaml``, ``trace.csv.gz``, ``metrics.json``).
        robot: which robot of the run's batch (0 .. B−1).
    """

    def __init__(self, run_dir: str | Path, robot: int = 0) -> None:
        import pandas as pd
        from omegaconf import OmegaConf

        self.run = Path(run_dir)
        cfg_path, trace_path, metrics_path = _run_files(self.run)
        cfg = OmegaConf.load(cfg_path)
        self.metrics = json.loads(metrics_path.read_text())
        b_all = int(cfg.batch_size)
        if not 0 <= robot < b_all:
            raise ValueError(f"--robot {robot}: the run has robots 0..{b_all - 1}")
        self.robot = robot
        head = pd.read_csv(trace_path, nrows=0).columns.tolist()
        self.label_cols = [c for c in head if c.startswith("s/")]
        cols = ["step", "robot", "configuration", "action", "reward", "novelty", *self.label_cols]
        strings = {c: str for c in self.label_cols}
        rows = pd.read_csv(trace_path, usecols=cols, dtype={**strings, "action": str}, keep_default_na=False)
        rows = rows[rows["robot"] == robot].sort_values("step")
        if rows.empty:
            raise ValueError(f"{trace_path} has no rows of robot {robot}")
        self.rows = rows.reset_index(drop=True)
        if self.rows["step"].iloc[0] != 0 or not (np.diff(self.rows["step"].to_numpy()) == 1).all():
            raise ValueError(f"{trace_path}: robot {robot}'s steps are not 0, 1, 2, ... (incomplete)")
        self.steps = len(self.rows)

        from curiotorch.train import make_env

        one = OmegaConf.merge(cfg, {"batch_size": 1, "seed": int(cfg.seed) + robot})
        self.env = make_env(one)
        if not hasattr(self.env, "layout") or not hasattr(self.env, "robot_state"):
            self.env.close()
            raise ValueError(f"{self.run}: env {cfg.env.name!r} is not a MuJoCo robot; only the arm "
                             "(env=arm) can be rendered")
        from curiotorch.envs.arm.layout import Slots

        slots = Slots.of(self.env.catalogue)
        self._act_motor, self._act_cmd = slots.act_motor, slots.act_cmd
        self._slot = {f"s/{lab}": slots.labels.index(lab) for lab in slots.labels}
        missing = [c for c in self.label_cols if c not in self._slot]
        if missing:
            raise ReplayMismatch(f"{self.run}: trace columns {missing} are not labels of the catalogue")
        self._names = list(self.env.action_names)
        self._want = self.rows[self.label_cols].to_numpy(dtype=object)  # [T, labels]: the trace's text
        self._cols = [(j, col, self._slot[col]) for j, col in enumerate(self.label_cols)]

    def close(self) -> None:
        self.env.close()

    def _check(self, t: int, obs) -> None:
        """The replayed S(t) against trace row t: every label's presence and printed value (``%.7g``)."""
        sens = obs["sensation"].reshape(-1).tolist()
        pres = obs["present"].reshape(-1).tolist()
        row = self._want[t]
        for j, col, i in self._cols:
            want = row[j]
            got = ("%.7g" % sens[i]) if pres[i] else ""  # noqa: UP031 (the trace's own format)
            if got != want:
                raise ReplayMismatch(
                    f"{self.run}: the replay differs from the trace at step {t} (robot {self.robot}): "
                    f"{col} is {want or 'absent'} in the trace, {got or 'absent'} replayed; the robot's "
                    "files, its config or MuJoCo changed since the run, so it cannot be shown as it ran"
                )

    def frames(self, wanted: Sequence[int], per_step: int) -> Iterator[Frame]:
        """Replay from step 0 to the last wanted step; yield ``per_step`` frames of every wanted step."""
        import torch
        from tensordict import TensorDict

        from curiotorch.video import ChangeNotes, StepInfo, period_states

        env = self.env
        want = sorted({int(t) for t in wanted if 0 <= int(t) < self.steps})
        if not want:
            raise ValueError(f"no steps to film: the run has steps 0..{self.steps - 1}")
        wanted_set = set(want)
        obs = env.reset()
        self._check(0, obs)
        acts = [self._names.index(a) if a in self._names else -1 for a in self.rows["action"].tolist()]
        nov = self.rows["novelty"].to_numpy(dtype=np.float64)
        rew = self.rows["reward"].to_numpy(dtype=np.float64)
        n, dt = env.substeps, env.timestep
        notes = ChangeNotes()
        for t in range(want[-1] + 1):
            event = notes.at(t, env.attached)
            lay = env.layout
            state, cmd = env.robot_state(0)
            a = acts[t]
            if 0 <= a < len(self._names):
                cmd[self._act_motor[a]] = self._act_cmd[a]  # the command held over this step's period
            mask = obs["action_mask"].reshape(-1).tolist()
            conf = env.configuration_name
            try:
                nxt = env.step(TensorDict({"action": torch.tensor([a])}, batch_size=[1]))["next"]
            except ValueError as exc:  # an action the replayed robot does not have
                raise ReplayMismatch(f"{self.run}: the replay differs from the trace at step {t} (robot "
                                     f"{self.robot}): {str(exc).splitlines()[0]}") from None
            if t + 1 < self.steps:
                self._check(t + 1, nxt)
            if t in wanted_set:
                states = period_states(lay, state, cmd, n, per_step)
                if env.layout is lay and not np.array_equal(states[-1], env.robot_state(0)[0]):
                    raise ReplayMismatch(f"step {t}: the re-simulated substeps do not end where the env's "
                                         "step ended (a bug: please report it)")
                at = sorted({round(j * n / per_step) for j in range(per_step)})
                avail = [name for name, ok in zip(self._names, mask, strict=True) if ok]
                for sub, st in zip(at, states, strict=False):
                    info = StepInfo(t, self._names[a] if a >= 0 else "", float(nov[t]), float(rew[t]), conf,
                                    avail, sub, (t * n + sub) * dt, event)
                    yield Frame(t, sub, lay.model, st, info)
            obs = nxt


def default_windows(reconfigurations: Sequence[int], steps: int, before: int, after: int) -> list[range]:
    """A window ``[R − before, R + after)`` around each reconfiguration R (merged where they overlap); the
    first ``before + after`` steps when there is none."""
    spans = [(max(0, r - before), min(steps, r + after)) for r in sorted(reconfigurations) if 0 < r < steps]
    if not spans:
        return [range(0, min(steps, before + after))]
    merged = [list(spans[0])]
    for s, e in spans[1:]:
        if s <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], e)
        else:
            merged.append([s, e])
    return [range(s, e) for s, e in merged]


def _span(text: str) -> range:
    try:
        a, b = (int(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected FIRST:END, e.g. 3990:4030") from None
    if not 0 <= a < b:
        raise argparse.ArgumentTypeError(f"{text!r}: expected 0 <= FIRST < END")
    return range(a, b)


def _around(text: str) -> tuple[int, int]:
    try:
        a, b = (int(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected BEFORE:AFTER, e.g. 10:30") from None
    if a < 0 or b < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected BEFORE >= 0 and AFTER >= 1")
    return a, b


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected WIDTHxHEIGHT, e.g. 384x288") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"{text!r}: each side in 16..4096 pixels")
    return w, h


def render_run(
    run_dir: str | Path,
    out: str | Path | None = None,
    *,
    robot: int = 0,
    windows: Sequence[range] | None = None,
    around: tuple[int, int] = (10, 30),
    frames: int | str = 4,
    fps: float = 12.0,
    size: tuple[int, int] = (384, 288),
    panel: bool = True,
    gif: bool = False,
) -> list[Path]:
    """Replay a run and write its video(s); returns the files written (see the module's docstring)."""
    from curiotorch.video import ArmCamera, Panel, VideoWriter, _imageio, action_meanings, gl_backend

    run = Path(run_dir)
    out = Path(out) if out is not None else run / f"video-r{robot}.mp4"
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"{out}: the video is .mp4 or .gif")
    gl_backend()  # OpenGL and the video extra are checked before the replay
    if out.suffix.lower() == ".mp4":
        _imageio()
    replay = Replay(run, robot)
    try:
        env = replay.env
        per_step = env.substeps if frames == "physics" else int(frames)
        if not 1 <= per_step <= env.substeps:
            raise ValueError(f"--frames {frames}: 1..{env.substeps} per agent step, or physics")
        meta = replay.metrics
        recon = meta["reconfiguration_steps"][robot]
        if windows is None:
            windows = default_windows(recon, replay.steps, *around)
        wanted = [t for w in windows for t in w]
        w, h = size
        cam = ArmCamera(w, h)
        pan = None
        if panel:
            m = len(meta["actions"])
            counts = np.asarray(meta["windows"]["histograms"]).reshape(meta["batch_size"], -1, m)[robot]
            rewards = replay.rows["reward"].to_numpy(dtype=np.float64)
            lo, hi = min(0.0, float(np.nanmin(rewards))), max(1.0, float(np.nanmax(rewards)))
            pan = Panel(max(160, int(h * 1.0)), h, meta["actions"], action_meanings(env), (lo, hi),
                        (counts, int(meta["window"]), recon, int(meta["steps"])))
        writers = [VideoWriter(out, fps)]
        if gif and out.suffix.lower() != ".gif":
            writers.append(VideoWriter(out.with_suffix(".gif"), fps))
        try:
            for f in replay.frames(wanted, per_step):
                img = cam.render(f.model, f.state)
                if pan is not None:
                    img = np.concatenate([img, pan.draw(f.info)], axis=1)
                for wr in writers:
                    wr.append(img)
        except BaseException:
            for wr in writers:
                wr.abort()
            raise
        finally:
            cam.close()
    finally:
        replay.close()
    return [wr.close() for wr in writers]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m curiotorch.render",
        description="Replay a run's robot from its trace (checked against it) and write a video of chosen "
        "steps beside the attention panel (paper §3.1, §4.1).",
    )
    parser.add_argument("run", help="run folder, e.g. runs/<name>")
    parser.add_argument("--robot", type=int, default=0, help="robot b of the run's batch (default 0)")
    parser.add_argument("--steps", type=_span, action="append", metavar="FIRST:END",
                        help="film steps FIRST..END-1 (repeatable; default: around each reconfiguration)")
    parser.add_argument("--around", type=_around, default=(10, 30), metavar="BEFORE:AFTER",
                        help="the default windows: BEFORE steps before each reconfiguration to AFTER after "
                        "(default 10:30)")
    parser.add_argument("--frames", default="4", help="frames per agent step: 1..56, or physics (every "
                        "physics substep); default 4")
    parser.add_argument("--fps", type=float, default=12.0, help="frames per second of the video (default 12)")
    parser.add_argument("--size", type=_size, default=(384, 288),
                        help="the robot's view, WxH (default 384x288)")
    parser.add_argument("--no-panel", action="store_true", help="the robot only, without the attention panel")
    parser.add_argument("--gif", action="store_true", help="also write a GIF beside the MP4")
    parser.add_argument("--out", default=None,
                        help="output file, .mp4 or .gif (default runs/<name>/video-r<b>.mp4)")
    args = parser.parse_args(argv)
    if args.frames != "physics" and not args.frames.isdigit():
        parser.error(f"--frames {args.frames!r}: a number of frames per agent step, or physics")
    if not args.fps > 0:
        parser.error(f"--fps {args.fps}: must be > 0")
    around = args.around
    from curiotorch.video import GLUnavailable, VideoUnavailable

    try:
        paths = render_run(args.run, args.out, robot=args.robot, windows=args.steps, around=around,
                           frames=args.frames if args.frames == "physics" else int(args.frames), fps=args.fps,
                           size=args.size, panel=not args.no_panel, gif=args.gif)
    except (FileNotFoundError, KeyError, ValueError, ReplayMismatch, GLUnavailable, VideoUnavailable) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
