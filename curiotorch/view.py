"""``python -m curiotorch.view``: watch the arm live in MuJoCo's viewer while the curious agent runs it.

``python -m curiotorch.view [key=value ...]`` runs the experiment the same overrides give
``python -m curiotorch.train`` (robot 0 of the batch is shown; nothing is written) and
``python -m curiotorch.view runs/<name>`` replays a finished run's robot from its trace, checked against it
(:class:`curiotorch.render.Replay`). The viewer is MuJoCo's passive viewer (``mujoco.viewer``): it shows
the robot's state after each agent step, paced at ``--speed`` times the robot's own time (0.7 s per step
on the paper's arm), and opens again on the new model at each reconfiguration, so the modules appear as
they are plugged in (paper §4.1). Closing the window ends the run. Without a display it says so in one
line (record a video instead: ``python -m curiotorch.render``).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Sequence

__all__ = ["LiveView", "display_missing", "main"]


def display_missing() -> str | None:
    """Why no window can open here (None where a display exists: ``DISPLAY``/``WAYLAND_DISPLAY`` on Linux)."""
    screen = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if sys.platform.startswith("linux") and not screen:
        return ("no display for the live viewer (DISPLAY is not set); record a video instead: "
                "python -m curiotorch.render runs/<name>")
    return None


class LiveView:
    """MuJoCo's passive viewer on robot ``robot`` of an arm env, updated after each of its steps.

    Args:
        env: the arm (anything with ``layout`` and ``robot_state``).
        speed: robot seconds per wall-clock second (0: as fast as it runs).
        robot: which robot of the batch.
        launch: the viewer's launcher (default ``mujoco.viewer.launch_passive``; tests pass their own).
    """

    def __init__(self, env, speed: float = 5.0, robot: int = 0, launch=None) -> None:
        import mujoco

        if launch is None:
            import mujoco.viewer

            launch = mujoco.viewer.launch_passive
        self.env, self.speed, self.robot, self._launch = env, float(speed), int(robot), launch
        self._mj = mujoco
        self.handle = None
        self._threads: list[threading.Thread] = []
        self.model = None
        self.data = None
        self.opened = 0  # viewers opened: one per configuration shown
        self._next = time.perf_counter()
        self.show()

    @property
    def running(self) -> bool:
        return self.handle is not None and self.handle.is_running()

    def show(self) -> None:
        """Show the robot's current state (a new viewer window when its model changed)."""
        from curiotorch.envs.arm.layout import STATE
        from curiotorch.video import CameraPose

        mj, model = self._mj, self.env.layout.model
        if model is not self.model:
            self.close()
            self.model, self.data = model, mj.MjData(model)
            running = set(threading.enumerate())
            self.handle = self._launch(model, self.data, show_left_ui=False, show_right_ui=False)
            self._threads = [t for t in threading.enumerate() if t not in running]  # the window's thread
            self.opened += 1
            cam, pose = self.handle.cam, CameraPose()  # the videos' camera (curiotorch/video.py)
            with self.handle.lock():
                cam.lookat[:] = pose.lookat
                cam.distance, cam.azimuth, cam.elevation = pose.distance, pose.azimuth, pose.elevation
        state, _ = self.env.robot_state(self.robot)
        with self.handle.lock():
            mj.mj_setState(model, self.data, state, STATE)
            mj.mj_forward(model, self.data)
        self.handle.sync()
        if self.speed > 0:  # pace: one agent step per control period / speed of wall time
            self._next += self.env.control_period / self.speed
            time.sleep(max(0.0, self._next - time.perf_counter()))
            self._next = max(self._next, time.perf_counter() - 1.0)

    # observer of the env's steps (curiotorch.video.observe_steps)
    def before(self, env, td) -> None:
        pass

    def after(self, env, td, out) -> None:
        if not self.running:
            raise KeyboardInterrupt  # the window was closed: the run ends as after Ctrl-C
        self.show()

    def close(self) -> None:
        """Close the window and wait for its thread (a daemon: left running, it would draw into a window
        that the interpreter's exit destroys, an X error)."""
        if self.handle is not None:
            self.handle.close()
            self.handle = None
            for t in self._threads:
                t.join(timeout=5.0)


def _live(overrides: list[str], speed: float, launch=None) -> int:
    from curiotorch.collector import CuriousCollector
    from curiotorch.config import compose
    from curiotorch.train import make_agent, make_env, run_length
    from curiotorch.video import observe_steps

    cfg = compose(overrides)
    env = make_env(cfg)
    if not hasattr(env, "layout"):
        raise ValueError(f"env {cfg.env.name!r} is not a MuJoCo robot; the viewer shows the arm (env=arm)")
    agent = make_agent(cfg)
    b = int(cfg.batch_size)
    collector = CuriousCollector(env, agent, frames_per_batch=b, total_frames=run_length(cfg, env) * b)
    view = LiveView(env, speed, launch=launch)
    observe_steps(env, view)
    try:
        for _ in collector:
            pass
    except KeyboardInterrupt:
        pass
    finally:
        view.close()
        env.close()
    print(f"viewer: {collector.step} step(s) shown")
    return 0


def _replay(run: str, speed: float, robot: int, launch=None) -> int:
    from curiotorch.render import Replay

    replay = Replay(run, robot)
    view = None
    try:
        last = replay.steps - 1
        view = LiveView(replay.env, speed, launch=launch)
        shown = 0
        for f in replay.frames(range(replay.steps), 1):
            if not view.running:
                break
            if f.step > 0:
                view.show()
            shown = f.step
        print(f"viewer: steps 0..{shown} of {last} replayed (they match the trace)")
    finally:
        if view is not None:
            view.close()
        replay.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(__doc__.strip())
        print("\noptions: --speed X (robot seconds per second, default 5; 0: unpaced), --robot B (a replay's "
              "robot)")
        return 0
    speed, robot, rest = 5.0, 0, []
    it = iter(args)
    try:
        for a in it:
            if a == "--speed":
                speed = float(next(it))
            elif a == "--robot":
                robot = int(next(it))
            else:
                rest.append(a)
    except (StopIteration, ValueError):
        print("error: --speed takes a number, --robot an integer", file=sys.stderr)
        return 2
    why = display_missing()
    if why:
        print(why, file=sys.stderr)
        return 2
    from curiotorch.render import ReplayMismatch

    try:
        if rest and "=" not in rest[0] and os.path.isdir(rest[0]):
            return _replay(rest[0], speed, robot)
        return _live(rest, speed)
    except KeyboardInterrupt:
        return 130
    except (ValueError, FileNotFoundError, KeyError, ReplayMismatch) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception as exc:  # a config error, a viewer that cannot open: one line
        from curiotorch.train import report_failure

        return report_failure(exc)


if __name__ == "__main__":
    raise SystemExit(main())
