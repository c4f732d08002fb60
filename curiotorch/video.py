"""Frames of the MuJoCo arm: offscreen rendering, the attention panel, encoders and TensorBoard clips.

What a run looks like (paper §4.1, Figure 5: the robot whose attention the bifurcation diagram of §3.1
shows): :class:`ArmCamera` renders a robot's physical state with MuJoCo's offscreen renderer (no window),
:class:`Panel` draws beside it what the agent did, :func:`period_states` re-simulates one agent step
substep by substep (the same physics as the env's step, checked bit for bit by the replay), and the
encoders write MP4 (``imageio`` + ``imageio-ffmpeg``, the optional extra ``curiotorch[video]``) or GIF
(Pillow, which matplotlib already brings). :class:`ClipRecorder` films a training run for TensorBoard.

OpenGL: importing this module needs none. The first frame picks a backend (:func:`gl_backend`):
``MUJOCO_GL`` when it is set (``egl``, ``osmesa`` or ``glfw``), else the first offscreen backend whose
library loads, EGL (Mesa's or a GPU driver's) then OSMesa; when none works, :class:`GLUnavailable` says so
in one line naming ``MUJOCO_GL``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import io
import math
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ArmCamera",
    "CameraPose",
    "ChangeNotes",
    "ClipRecorder",
    "GLUnavailable",
    "Panel",
    "StepInfo",
    "VideoUnavailable",
    "VideoWriter",
    "action_meanings",
    "change_note",
    "encode_gif",
    "gl_backend",
    "observe_steps",
    "period_states",
    "write_video",
]

# tried in this order when MUJOCO_GL is not set (macOS: CGL; Windows: a hidden GLFW window)
OFFSCREEN = {"darwin": ("cgl", "glfw"), "win32": ("glfw",)}.get(sys.platform, ("egl", "osmesa"))
_LIBS = {"egl": ("EGL", "libEGL.so.1"), "osmesa": ("OSMesa", "libOSMesa.so.8", "libOSMesa.so.6")}


class GLUnavailable(RuntimeError):
    """No OpenGL backend can render offscreen here (one line, naming ``MUJOCO_GL``)."""


class VideoUnavailable(RuntimeError):
    """The MP4 encoder (the ``curiotorch[video]`` extra) is not installed."""


# ---------------------------------------------------------------------------------------------- OpenGL
def _loads(backend: str) -> str | None:
    """None if the backend's shared library loads, else why not."""
    names = _LIBS.get(backend)
    if names is None:
        return None  # glfw: the glfw package brings its library; a display is what it needs
    for name in names:
        path = ctypes.util.find_library(name) if "." not in name else name
        if path is None:
            continue
        try:
            ctypes.CDLL(path)
            return None
        except OSError:
            continue
    return f"lib{names[0]} not found"


_CHOSEN: list[str] = []


def gl_backend() -> str:
    """The OpenGL backend for offscreen frames: ``MUJOCO_GL`` if set, else EGL, else OSMesa (the first
    whose library loads; CGL on macOS). Raises :class:`GLUnavailable` naming ``MUJOCO_GL`` when there is
    none."""
    if _CHOSEN:
        return _CHOSEN[0]
    asked = os.environ.get("MUJOCO_GL", "").strip().lower()
    if asked:
        if asked not in ("egl", "osmesa", "glfw", "cgl"):
            raise GLUnavailable(f"MUJOCO_GL={asked!r} cannot render offscreen: use egl, osmesa, glfw or cgl")
        why = _loads(asked)
        if why:
            raise GLUnavailable(f"MUJOCO_GL={asked}: {why}; install it, or unset MUJOCO_GL to take the first "
                                f"backend that loads ({', '.join(OFFSCREEN)})")
        _CHOSEN.append(asked)
        return asked
    tried = []
    for backend in OFFSCREEN:
        why = _loads(backend)
        if why is None:
            _CHOSEN.append(backend)
            return backend
        tried.append(f"{backend}: {why}")
    raise GLUnavailable(
        f"no OpenGL for offscreen rendering ({'; '.join(tried)}): install Mesa's EGL (Debian: libegl1 "
        "libegl-mesa0) or OSMesa (libosmesa6), or set MUJOCO_GL"
    )


def _gl_context(width: int, height: int):
    """An OpenGL context of the chosen backend, made current."""
    backend = gl_backend()
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend == "cgl":
            from mujoco.cgl import GLContext
        else:
            from mujoco.glfw import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # a library that loads but gives no context (no device, no display, ...)
        _CHOSEN.clear()
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise GLUnavailable(f"MUJOCO_GL={backend}: no OpenGL context ({why}); set MUJOCO_GL to another "
                            "backend (egl, osmesa)") from None
    return ctx


# ---------------------------------------------------------------------------------------------- the camera
@dataclass
class CameraPose:
    """A free camera looking at ``lookat`` (m) from ``distance`` (m), ``azimuth``/``elevation`` (degrees)."""

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.12)
    distance: float = 0.6
    azimuth: float = 235.0
    elevation: float = -18.0


class ArmCamera:
    """Offscreen frames ``[height, width, 3]`` uint8 of a robot's physical state (MuJoCo ``mjr_render``).

    Args:
        width, height: frame size in pixels.
        pose: the camera (default: the turntable and the whole arm, from the front left, slightly above).

    One OpenGL context serves every configuration of the robot: each new model (a reconfiguration compiles
    one) gets its own render context once, so modules appear in the frame when they are attached.
    """

    def __init__(self, width: int = 384, height: int = 288, pose: CameraPose | None = None) -> None:
        import mujoco

        if width < 16 or height < 16:
            raise ValueError(f"frame size {width}x{height}: at least 16x16 pixels")
        self.width, self.height = int(width), int(height)
        self.pose = pose or CameraPose()
        self._gl = _gl_context(self.width, self.height)
        self._models: dict[int, tuple[Any, Any, Any, Any]] = {}  # id(model) -> (model, data, scene, ctx)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._cam.lookat[:] = self.pose.lookat
        self._cam.distance = self.pose.distance
        self._cam.azimuth = self.pose.azimuth
        self._cam.elevation = self.pose.elevation
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def _context(self, model):
        import mujoco

        hit = self._models.get(id(model))
        if hit is not None and hit[0] is model:
            return hit
        vis = model.vis.global_  # visual-only fields: the physics never reads them
        vis.offwidth, vis.offheight = max(vis.offwidth, self.width), max(vis.offheight, self.height)
        light = model.vis.headlight  # the robot's MJCF lights it from above only: a brighter headlight
        light.ambient[:], light.diffuse[:] = (0.35,) * 3, (0.6,) * 3
        self._gl.make_current()
        ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        hit = (model, mujoco.MjData(model), mujoco.MjvScene(model, maxgeom=1000), ctx)
        self._models[id(model)] = hit
        return hit

    def render(self, model, state: np.ndarray) -> np.ndarray:
        """The frame of ``state`` (``mjSTATE_FULLPHYSICS`` of ``model``); a new array each call."""
        import mujoco

        from curiotorch.envs.arm.layout import STATE

        model, data, scene, ctx = self._context(model)
        mujoco.mj_setState(model, data, np.asarray(state, dtype=np.float64), STATE)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # cameras and lights that track bodies need it
        self._gl.make_current()
        cat = mujoco.mjtCatBit.mjCAT_ALL
        mujoco.mjv_updateScene(model, data, self._opt, self._pert, self._cam, cat, scene)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        mujoco.mjr_render(self._rect, scene, ctx)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, ctx)
        return self._rgb[::-1].copy()  # OpenGL's rows start at the bottom

    def close(self) -> None:
        """Free the render contexts and the OpenGL context."""
        if self._gl is None:
            return
        self._gl.make_current()
        for _, _, _, ctx in self._models.values():
            ctx.free()
        self._models.clear()
        self._gl.free()
        self._gl = None

    def __enter__(self) -> ArmCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------- physics
def period_states(layout, state: np.ndarray, cmd: np.ndarray, substeps: int, frames: int) -> list[np.ndarray]:
    """One agent step (a control period of ``substeps`` physics steps, commands held) substep by substep.

    Returns ``frames + 1`` states: those at substeps ``round(j * substeps / frames)`` for j < ``frames``
    (the first is ``state``) and the state at the period's end, which must equal the env's own step
    (:mod:`curiotorch.envs.arm.stepper`: warm start zeroed at the period's start; sensors, which feed
    nothing back into the physics, left on). ``layout`` is the period's :class:`~.envs.arm.layout.Layout`.
    """
    import mujoco

    from curiotorch.envs.arm.layout import STATE

    if not 1 <= frames <= substeps:
        raise ValueError(f"frames per agent step must be in 1..{substeps} (the physics rate), got {frames}")
    m = layout.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, np.asarray(state, dtype=np.float64), STATE)
    d.qacc_warmstart[:] = 0.0
    d.ctrl[:] = np.asarray(cmd, dtype=np.float64) @ layout.cmd_to_ctrl
    at = sorted({round(j * substeps / frames) for j in range(frames)})
    out, st = [], np.empty(mujoco.mj_stateSize(m, STATE))
    for i in range(substeps + 1):
        if i in at or i == substeps:
            mujoco.mj_getState(m, d, st, STATE)
            out.append(st.copy())
        if i < substeps:
            mujoco.mj_step(m, d)
    return out


# ---------------------------------------------------------------------------------------------- the panel
def _font(size: int):
    from matplotlib import font_manager
    from PIL import ImageFont

    try:
        return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)
    except OSError:  # pragma: no cover - matplotlib ships DejaVu Sans
        return ImageFont.load_default()


@dataclass
class StepInfo:
    """What the agent did at one step (a trace row): shown by :class:`Panel`."""

    step: int
    action: str  # e.g. "A4" ("" where no action was available)
    novelty: float
    reward: float
    configuration: str
    available: Sequence[str] = ()
    substep: int = 0  # physics substep within the step shown
    time: float = 0.0  # robot time, s
    event: str = ""  # a recent reconfiguration, e.g. "step 4000: + motor2"


class ChangeNotes:
    """The note of the latest reconfiguration, shown for ``keep`` steps after it (consecutive steps only)."""

    def __init__(self, keep: int = 10) -> None:
        self.keep, self.note, self.since = keep, "", -keep
        self._last: tuple[int, list[str]] | None = None

    def at(self, step: int, attached: Sequence[str]) -> str:
        """The note for ``step``, given the modules attached during it."""
        if self._last is not None and self._last[0] == step - 1:
            note = change_note(step, self._last[1], attached)
            if note:
                self.note, self.since = note, step
        self._last = (step, list(attached))
        return self.note if 0 <= step - self.since < self.keep else ""


def change_note(step: int, before: Sequence[str], now: Sequence[str]) -> str:
    """``step 4000: + motor2`` (modules attached, ``−`` detached) or "" when nothing changed."""
    plus = [f"+ {m}" for m in now if m not in before]
    minus = [f"\u2212 {m}" for m in before if m not in now]
    return f"step {step}: {', '.join(plus + minus)}" if plus or minus else ""


@dataclass
class Panel:
    """The attention panel beside the robot: step, configuration, the action (each action's meaning),
    novelty and reward as bars, and where the step sits on the bifurcation diagram (paper §3.1).

    Args:
        width, height: panel size in pixels (the height is the frame's).
        actions: action names in slot order, ``meanings`` what each does (``motor1 forward``, ...).
        reward_range: the reward bar's range.
        diagram: ``(counts [W, M], window, reconfigurations, total_steps)`` of the run for the diagram;
            None: no diagram (TensorBoard clips while training).
    """

    width: int
    height: int
    actions: Sequence[str]
    meanings: Sequence[str]
    reward_range: tuple[float, float] = (0.0, 1.0)
    diagram: tuple[np.ndarray, int, Sequence[int], int] | None = None
    _bg: np.ndarray | None = field(default=None, repr=False)
    _plot_x: tuple[float, float, int, int] = field(default=(0.0, 1.0, 0, 0), repr=False)

    def __post_init__(self) -> None:
        self._big, self._small = _font(max(10, self.height // 20)), _font(max(9, self.height // 26))
        self._bg = np.full((self.height, self.width, 3), 24, dtype=np.uint8)
        self._diagram_top = self.height
        if self.diagram is not None:
            self._draw_diagram()

    def _draw_diagram(self) -> None:
        """The run's bifurcation diagram at the panel's foot, drawn once (matplotlib, Agg)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator

        from curiotorch.analysis.bifurcation import draw

        counts, window, recon, steps = self.diagram
        h = max(60, int(self.height * 0.36))
        dpi = 100
        fig = Figure(figsize=(self.width / dpi, h / dpi), dpi=dpi, facecolor=(24 / 255,) * 3)
        ax = fig.add_axes((0.13, 0.2, 0.8, 0.62))
        draw(ax, counts, self.actions, window, recon, steps, legend=False)
        ax.xaxis.set_major_locator(MaxNLocator(3, integer=True))
        ax.set_xlabel("")
        ax.set_ylabel("")
        for lab in (*ax.get_xticklabels(), *ax.get_yticklabels()):
            lab.set_fontsize(6)
            lab.set_color("white")
        ax.tick_params(colors="white", length=2, pad=1)
        ax.set_title("bifurcation diagram (§3.1)", fontsize=7, color="white", pad=2)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        rgb = np.asarray(canvas.buffer_rgba())[..., :3]
        top = self.height - rgb.shape[0]
        self._bg[top:] = rgb[: self.height - top, : self.width]
        box = ax.get_window_extent()  # display pixels, origin at the bottom left
        hgt = rgb.shape[0]
        self._plot_x = (float(box.x0), float(box.x1), top + int(hgt - box.y1), top + int(hgt - box.y0))
        self._diagram_top = top
        self._steps = max(int(steps), 1)

    def draw(self, info: StepInfo) -> np.ndarray:
        """The panel for one frame ``[height, width, 3]`` uint8."""
        from PIL import Image, ImageDraw

        img = Image.fromarray(self._bg.copy())
        g = ImageDraw.Draw(img)
        white, grey, hot = (235, 235, 235), (110, 110, 110), (255, 190, 40)
        pad = max(4, self.width // 40)
        y = pad
        line = self._big.size + 4
        g.text((pad, y), f"step {info.step}", font=self._big, fill=white)
        g.text((self.width - pad, y), f"t = {info.time:.1f} s", font=self._small, fill=grey, anchor="ra")
        y += line
        conf = info.configuration.replace("+", " + ")
        for part in _wrap(conf, self._small, self.width - 2 * pad):
            g.text((pad, y), part, font=self._small, fill=grey)
            y += self._small.size + 2
        if info.event:
            g.text((pad, y), info.event, font=self._small, fill=(90, 230, 255))
        y += self._small.size + 2
        y += 4
        row = self._small.size + 3
        for name, meaning in zip(self.actions, self.meanings, strict=True):
            chosen = name == info.action
            avail = name in info.available
            colour = (20, 20, 20) if chosen else (white if avail else grey)
            if chosen:
                g.rectangle((pad - 2, y - 1, self.width - pad, y + row - 2), fill=hot)
            g.text((pad, y), f"{name}  {meaning}", font=self._small, fill=colour)
            y += row
        y += 4
        for label, value, lo, hi in (("novelty", info.novelty, 0.0, 1.0),
                                     ("reward", info.reward, *self.reward_range)):
            g.text((pad, y), f"{label} {value:.3f}", font=self._small, fill=white)
            x0, x1 = pad + self.width * 0.42, self.width - pad
            g.rectangle((x0, y + 2, x1, y + row - 4), outline=grey)
            ok = math.isfinite(value) and hi > lo
            frac = min(max((value - lo) / (hi - lo), 0.0), 1.0) if ok else 0.0
            g.rectangle((x0, y + 2, x0 + frac * (x1 - x0), y + row - 4), fill=hot)
            y += row
        out = np.asarray(img).copy()
        if self.diagram is not None:  # the cursor: where this step sits on the diagram
            x0, x1, ytop, ybot = self._plot_x
            x = round(x0 + (x1 - x0) * min(max(info.step / self._steps, 0.0), 1.0))
            out[max(ytop, 0):ybot, max(x - 1, 0):x + 1] = (80, 255, 80)
        return out


def _wrap(text: str, font, width: float) -> list[str]:
    words, lines, cur = text.split(" "), [], ""
    for w in words:
        nxt = f"{cur} {w}".strip()
        if cur and font.getlength(nxt) > width:
            lines.append(cur)
            cur = w
        else:
            cur = nxt
    return [*lines, cur] if cur else lines


def action_meanings(env) -> list[str]:
    """``motor1 forward`` etc. for each action slot of an arm env (3 per catalogue motor)."""
    out = []
    for m in env.catalogue.modules.values():
        if m.motor is not None:
            out += [f"{m.name} {a}" for a in m.motor.actions]
    return out if len(out) == len(env.action_names) else [""] * len(env.action_names)


# ---------------------------------------------------------------------------------------------- encoders
def encode_gif(frames: Iterable[np.ndarray], fps: float, colors: int = 128) -> bytes:
    """An animated GIF (looping) of ``frames`` ``[H, W, 3]`` uint8 (Pillow; no extra package)."""
    from PIL import Image

    imgs = [Image.fromarray(np.ascontiguousarray(f)).quantize(colors=colors, dither=Image.Dither.NONE)
            for f in frames]
    return _gif_bytes(imgs, fps)


def _gif_bytes(imgs: list, fps: float) -> bytes:
    if not imgs:
        raise ValueError("no frames to encode")
    buf = io.BytesIO()
    imgs[0].save(buf, format="GIF", save_all=True, append_images=imgs[1:], duration=round(1000 / fps),
                 loop=0, optimize=True, disposal=1)
    return buf.getvalue()


def _imageio():
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise VideoUnavailable(
            "writing MP4 needs the video extra: pip install 'curiotorch[video]' (imageio, imageio-ffmpeg); "
            "a GIF needs nothing more (--format gif)"
        ) from None
    return imageio


class VideoWriter:
    """Frames ``[H, W, 3]`` uint8 to ``.mp4`` (H.264 through imageio-ffmpeg: ``curiotorch[video]``) or
    ``.gif`` (Pillow), chosen by the suffix, one frame at a time; :meth:`close` makes the file appear complete
    (a temp file, then a rename), :meth:`abort` leaves nothing."""

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = Path(path)
        self.suffix = self.path.suffix.lower()
        if self.suffix not in (".mp4", ".gif"):
            raise ValueError(f"{self.path}: a video is .mp4 or .gif")
        if not fps > 0:
            raise ValueError(f"fps={fps}: must be > 0")
        self.fps, self.n = float(fps), 0
        self._tmp = self.path.with_name(f".{self.path.stem}.{os.getpid()}.tmp{self.suffix}")
        self._gif: list = []
        self._mp4 = None
        if self.suffix == ".mp4":
            self._mp4 = _imageio().get_writer(self._tmp, fps=self.fps, codec="libx264", quality=7,
                                              macro_block_size=8, ffmpeg_log_level="error")

    def append(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if self._mp4 is not None:
            self._mp4.append_data(frame)
        else:
            from PIL import Image

            self._gif.append(Image.fromarray(frame).quantize(colors=128, dither=Image.Dither.NONE))
        self.n += 1

    def close(self) -> Path:
        try:
            if not self.n:
                raise ValueError(f"{self.path}: no frames to encode")
            if self._mp4 is not None:
                self._mp4.close()
                self._mp4 = None
            else:
                self._tmp.write_bytes(_gif_bytes(self._gif, self.fps))
            os.replace(self._tmp, self.path)
        finally:
            self.abort()
        return self.path

    def abort(self) -> None:
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        self._gif = []
        self._tmp.unlink(missing_ok=True)


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float) -> Path:
    """Write ``frames`` as ``.mp4`` or ``.gif`` by the suffix (:class:`VideoWriter`)."""
    w = VideoWriter(path, fps)
    try:
        for f in frames:
            w.append(f)
    except BaseException:
        w.abort()
        raise
    return w.close()


# ---------------------------------------------------------------------------------------------- training
def observe_steps(env, observer) -> None:
    """Call ``observer.before(env, td)`` and ``observer.after(env, td, out)`` around each of the env's
    steps from now on (``td``: the step's input with its ``action``; ``out``: its output).

    Only an env given an observer changes: the hook wraps that env's own ``_step`` (the method TorchRL's
    ``step`` and curiotorch's collector call), so a run without one pays nothing.
    """
    hooks = env.__dict__.get("_step_observers")
    if hooks is None:
        hooks = env.__dict__["_step_observers"] = []
        inner = env._step

        def _step(td):
            for h in hooks:
                h.before(env, td)
            out = inner(td)
            for h in hooks:
                h.after(env, td, out)
            return out

        env.__dict__["_step"] = _step
    hooks.append(observer)


@dataclass
class _Window:
    tag: str  # video/reconfiguration or video/step
    anchor: int  # the reconfiguration's step or the chosen step (the clip's TensorBoard step)
    start: int
    end: int  # one past the last step filmed


class ClipRecorder:
    """Clips of a training run for TensorBoard (``logging.video``, docs/train.md): around each
    reconfiguration and at chosen steps, filmed from the env's own state as the run goes.

    The env's steps inside a window leave a copy of the robot's physical state and motor commands (an
    :func:`observe_steps` observer: nothing is observed when ``logging.video`` is off); when a window is
    complete, :meth:`batch` renders its frames (:func:`period_states`, :class:`ArmCamera`) beside a panel
    of what the agent did, and writes the clip as an animated GIF (the format of TensorBoard's own
    ``add_video``, encoded here with Pillow, so moviepy is not needed) under ``video/reconfiguration`` or
    ``video/step`` at the reconfiguration's or the chosen step. A resumed run films the windows that start
    after its checkpoint.

    Args:
        env: the arm (:class:`~curiotorch.envs.arm.ArmEnv`; anything with ``layout`` and ``robot_state``).
        when: ``"reconfigurations"`` and/or steps.
        before, after: steps filmed before and from the anchor step.
        frames: frames per agent step (1 .. the env's substeps).
        fps, size, robot: the clip's frame rate, the robot view's ``(width, height)``, which robot.
        steps: the run's length (default: the env schedule's); a clip ends with the run at the latest.
    """

    def __init__(
        self,
        env,
        when: Sequence[str | int],
        *,
        before: int = 5,
        after: int = 25,
        frames: int = 2,
        fps: float = 8.0,
        size: tuple[int, int] = (320, 240),
        robot: int = 0,
        steps: int | None = None,
    ) -> None:
        if not hasattr(env, "layout") or not hasattr(env, "robot_state"):
            raise ValueError("logging.video films a MuJoCo robot (env=arm); this env has no physical "
                             "state to render")
        bad = [w for w in when if not (w == "reconfigurations" or (isinstance(w, int) and not isinstance(
            w, bool) and w >= 0))]
        if bad or not when:
            raise ValueError(f"logging.video={list(when)!r}: expected a list of steps and/or "
                             "reconfigurations, e.g. [reconfigurations, 500]")
        n = env.substeps
        if before < 0 or after < 1 or not 1 <= frames <= n or not fps > 0 or not 0 <= robot < env.B:
            raise ValueError(f"logging.video_clip: before >= 0, after >= 1, frames in 1..{n}, fps > 0 and "
                             f"robot in 0..{env.B - 1} (got before={before}, after={after}, "
                             f"frames={frames}, fps={fps}, robot={robot})")
        self.env, self.frames, self.fps, self.robot = env, int(frames), float(fps), int(robot)
        total = int(steps or getattr(env, "total_steps", 0) or 0)  # a clip ends with the run at the latest
        wins = []
        if "reconfigurations" in when:
            wins += [_Window("video/reconfiguration", r, max(0, r - before), r + after)
                     for r in sorted(env.schedule.change_steps) if r > 0]
        wins += [_Window("video/step", s, max(0, s - before), s + after) for s in sorted(
            {w for w in when if isinstance(w, int)})]
        if total:
            wins = [_Window(w.tag, w.anchor, w.start, min(w.end, total)) for w in wins if w.start < total]
        self.windows = wins
        self._steps: dict[int, list[_Window]] = {}
        for w in self.windows:
            for t in range(w.start, w.end):
                self._steps.setdefault(t, []).append(w)
        self._held: dict[int, dict[str, Any]] = {}  # step -> what was filmed
        self._notes = ChangeNotes()
        self._first: int | None = None
        self.camera = ArmCamera(*size)  # fails now, before the run, where there is no OpenGL
        from curiotorch.envs.arm.layout import Slots

        slots = Slots.of(env.catalogue)
        self._act_motor, self._act_cmd = slots.act_motor, slots.act_cmd
        self.panel = Panel(max(160, size[1] * 2 // 3), size[1], list(env.action_names), action_meanings(env),
                           (0.0, 1.0))
        self.written: list[tuple[str, int, int]] = []  # (tag, step, frames) of each clip written
        observe_steps(env, self)

    @classmethod
    def from_config(cls, env, log, steps: int | None = None) -> ClipRecorder | None:
        """The recorder ``logging.video`` / ``logging.video_clip`` ask for; None when ``video`` is empty."""
        from omegaconf import OmegaConf

        when = log.get("video")
        if not when:
            return None
        if not log.get("tensorboard", False):
            raise ValueError("logging.video writes clips into TensorBoard: it needs logging.tensorboard=true")
        when = OmegaConf.to_container(when) if OmegaConf.is_config(when) else when
        if isinstance(when, str | int):
            when = [when]
        clip = OmegaConf.to_container(log.get("video_clip") or {}, resolve=True)
        unknown = set(clip) - {"before", "after", "frames", "fps", "size", "robot"}
        if unknown:
            raise ValueError(f"logging.video_clip: unknown key(s) {sorted(unknown)}; valid: before, "
                             "after, frames, fps, size, robot")
        size = tuple(clip.pop("size", (320, 240)))
        try:
            return cls(env, list(when), size=(int(size[0]), int(size[1])), steps=steps, **clip)
        except GLUnavailable as exc:
            raise ValueError(f"logging.video: {exc}") from None

    # observer of the env's steps
    def before(self, env, td) -> None:
        t = env.step_count
        if self._first is None:  # a resumed run: windows that began before it cannot be complete
            self._first = t
            self._steps = {s: [w for w in ws if w.start >= t] for s, ws in self._steps.items()}
        if not self._steps.get(t):
            return
        state, cmd = env.robot_state(self.robot)
        a = int(td["action"].reshape(-1)[self.robot])
        if 0 <= a < len(self._act_motor):
            cmd[self._act_motor[a]] = self._act_cmd[a]  # the command held over this step's period
        mask = env.layout.action_mask
        avail = [n for n, ok in zip(env.action_names, mask.tolist(), strict=True) if ok]
        self._held[t] = {"layout": env.layout, "state": state, "cmd": cmd, "conf": env.configuration_name,
                         "available": avail, "action": env.action_names[a] if a >= 0 else "",
                         "event": self._notes.at(t, env.attached)}

    def after(self, env, td, out) -> None:
        pass

    def batch(self, batch, tb) -> None:
        """After each collector batch: note what the agent did at the filmed steps, write complete clips."""
        if not self._held:
            return
        steps = batch["step"][:, 0].tolist()
        nov, rew = batch["novelty"][:, self.robot].tolist(), batch["reward"][:, self.robot].tolist()
        for i, t in enumerate(steps):
            if t in self._held:
                self._held[t]["novelty"], self._held[t]["reward"] = float(nov[i]), float(rew[i])
        done_to = steps[-1] + 1
        for w in [w for w in self.windows if w.end <= done_to and w.start >= (self._first or 0)]:
            self.windows.remove(w)
            frames = list(self._clip(w))
            if frames:
                gif = encode_gif(frames, self.fps)
                tb.clip(w.tag, gif, frames[0].shape[0], frames[0].shape[1], w.anchor)
                self.written.append((w.tag, w.anchor, len(frames)))
        need = {t for w in self.windows for t in range(w.start, w.end)}
        self._held = {t: v for t, v in self._held.items() if t in need}

    def _clip(self, w: _Window):
        env = self.env
        n, dt = env.substeps, env.timestep
        at = sorted({round(j * n / self.frames) for j in range(self.frames)})
        for t in range(w.start, w.end):
            h = self._held.get(t)
            if h is None or "novelty" not in h:
                continue
            states = period_states(h["layout"], h["state"], h["cmd"], n, self.frames)
            for sub, st in zip(at, states, strict=False):
                info = StepInfo(t, h["action"], h["novelty"], h["reward"], h["conf"], h["available"], sub,
                                (t * n + sub) * dt, h["event"])
                view = self.camera.render(h["layout"].model, st)
                yield np.concatenate([view, self.panel.draw(info)], axis=1)

    def close(self) -> None:
        self.camera.close()
