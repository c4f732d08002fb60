"""Benchmark: what seeing the robot costs (issue 22), against the physics of the same agent steps.

A replay of the zero-argument robot (the paper's arm, all modules attached: schedule ``full``) with motor
commands changing every few steps. The baseline is the env's own agent step (``td = env.step(td)["next"]``:
56 physics substeps and the read-out). Measured on the same steps, side by side:

- the re-simulated substeps alone (:func:`curiotorch.video.period_states`, at 4 frames per step),
- one offscreen frame of the robot (:class:`curiotorch.video.ArmCamera`, 384x288, MuJoCo ``mjr_render``
  with the OpenGL backend :func:`curiotorch.video.gl_backend` chose: Mesa's software EGL here),
- one frame of the attention panel with the bifurcation diagram (:class:`curiotorch.video.Panel`),
- an agent step filmed at 1, 4 and 56 (physics rate) frames per step: substeps, frames and panels.

Ratios are filmed-step time / physics-step time (how many times slower than the physics a video is made);
CPU time of this process, best of ``--reps``: the machine is shared.

    PYTHONPATH=. python benches/render.py     # 40 steps per row (4 at the physics rate), 2 repetitions
    PYTHONPATH=. python benches/render.py --steps 10 --reps 1
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

CLOCK = time.process_time


def _env():
    from curiotorch.envs.arm import ArmEnv

    return ArmEnv(schedule="full", seed=0)


def _actions(n: int) -> list[int]:
    return [(3 * (i // 5) + (i % 3)) % 6 for i in range(n)]  # every action, the motors running mostly


def run(steps: int, reps: int) -> dict[str, float]:
    """Seconds per agent step (or per frame) of each row, best of ``reps``."""
    from curiotorch.envs.arm.layout import Slots
    from curiotorch.video import ArmCamera, Panel, StepInfo, action_meanings, period_states

    env = _env()
    slots = Slots.of(env.catalogue)
    acts = _actions(steps)
    cam = ArmCamera(384, 288)
    counts = np.random.default_rng(0).integers(0, 50, size=(50, env.M))
    pan = Panel(288, 288, env.action_names, action_meanings(env), (0.0, 1.0), (counts, 200, [2000], 10000))
    best: dict[str, float] = {}

    def keep(name: str, seconds: float) -> None:
        best[name] = min(best.get(name, float("inf")), seconds)

    for _ in range(reps):
        td = env.reset()
        starts = []
        t0 = CLOCK()
        for a in acts:  # the baseline: the physics of the agent steps
            starts.append((env.layout, *env.robot_state(0), a))
            td.set("action", torch.tensor([a]))
            td = env.step(td)["next"]
        keep("physics step", (CLOCK() - t0) / steps)

        def cmd_of(state_cmd_a):
            lay, st, cmd, a = state_cmd_a
            cmd = cmd.copy()
            cmd[slots.act_motor[a]] = slots.act_cmd[a]
            return lay, st, cmd

        t0 = CLOCK()
        for s in starts:
            lay, st, cmd = cmd_of(s)
            period_states(lay, st, cmd, env.substeps, 4)
        keep("substeps (4 frames)", (CLOCK() - t0) / steps)
        t0 = CLOCK()
        for lay, st, _, _ in starts:
            cam.render(lay.model, st)
        keep("robot frame", (CLOCK() - t0) / steps)
        info = StepInfo(4000, "A4", 0.8, 0.3, env.configuration_name, env.action_names)
        t0 = CLOCK()
        for i in range(steps):
            info.step = 4000 + i
            pan.draw(info)
        keep("panel frame", (CLOCK() - t0) / steps)
        for k in (1, 4, env.substeps):
            some = starts if k < 10 else starts[: max(2, steps // 10)]  # physics rate: 56 frames a step
            t0 = CLOCK()
            for s in some:
                lay, st, cmd = cmd_of(s)
                for state in period_states(lay, st, cmd, env.substeps, k)[:k]:
                    np.concatenate([cam.render(lay.model, state), pan.draw(info)], axis=1)
            keep(f"filmed step, {k} frame(s)", (CLOCK() - t0) / len(some))
    cam.close()
    env.close()
    return best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--reps", type=int, default=2)
    args = p.parse_args(argv)
    from curiotorch.video import gl_backend

    r = run(args.steps, args.reps)
    base = r["physics step"]
    print(f"OpenGL backend: {gl_backend()}; {args.steps} steps, best of {args.reps}")
    print(f"  {'row':<28} {'ms':>9} {'x physics step':>15}")
    for name, s in r.items():
        print(f"  {name:<28} {1e3 * s:9.3f} {s / base:15.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
