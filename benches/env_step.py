"""Benchmark: ArmEnv steps/s against raw MuJoCo doing the same physics work (issue 3).

The baseline is ``mujoco.mj_step(model, data, nstep=substeps)`` on the env's own compiled model (the
paper's final configuration, all modules attached: schedule ``full``), one MjData per robot, looped on
one thread, with the motors running. The env is stepped as a user loop does it (``env.step`` +
``step_mdp``), and also through ``_step`` alone (the env's own overhead without TorchRL's
``EnvBase.step``) and ``env.rollout``.
Measurements are interleaved and the best of ``--reps`` repetitions is kept (the machine is shared).

    PYTHONPATH=. python benches/env_step.py            # B = 1 and B = 256
    PYTHONPATH=. python benches/env_step.py --batch 1 64 --steps 500

Targets (issue 3): env/raw >= 0.8 at B = 1, >= 0.9 at B = 256.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch
from torchrl.envs.utils import step_mdp

from curiotorch.envs.arm import ArmEnv


def make(batch: int, nthread: int | None) -> ArmEnv:
    return ArmEnv(batch_size=batch, schedule="full", seed=0, nthread=nthread)


def bench_raw(env: ArmEnv, steps: int) -> float:
    m = env._lay.model
    datas = [mujoco.MjData(m) for _ in range(env.B)]
    for d in datas:
        d.ctrl[:] = np.pi
    t = time.perf_counter()
    for _ in range(steps):
        for d in datas:
            mujoco.mj_step(m, d, nstep=env.substeps)
    return steps / (time.perf_counter() - t)


def bench_env(env: ArmEnv, steps: int) -> float:
    td = env.reset()
    action = torch.zeros(env.B, dtype=torch.int64)  # A1: motor 1 forward
    t = time.perf_counter()
    for _ in range(steps):
        td.set("action", action)
        td = step_mdp(env.step(td))
    return steps / (time.perf_counter() - t)


def bench_private_step(env: ArmEnv, steps: int) -> float:
    td = env.reset()
    td.set("action", torch.zeros(env.B, dtype=torch.int64))
    t = time.perf_counter()
    for _ in range(steps):
        env._step(td)
    return steps / (time.perf_counter() - t)


def bench_rollout(env: ArmEnv, steps: int) -> float:
    td = env.reset()
    t = time.perf_counter()
    env.rollout(steps, policy=None, break_when_any_done=False, auto_reset=False, tensordict=td)
    return steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 256])
    ap.add_argument("--steps", type=int, default=0, help="agent steps per repetition (default: by B)")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    for B in args.batch:
        steps = args.steps or max(4, 2000 // B)
        env1 = make(B, nthread=0)
        envs = {"env (1 thread)": env1}
        if B >= 16:
            envs["env (rollout threads)"] = make(B, nthread=None)
        best: dict[str, float] = {}
        for _ in range(args.reps):
            for name, fn, e in (
                [("raw mj_step", bench_raw, env1)]
                + [(name, bench_env, e) for name, e in envs.items()]
                + [("env._step", bench_private_step, env1), ("env.rollout", bench_rollout, env1)]
            ):
                best[name] = max(best.get(name, 0.0), fn(e, steps))
        raw = best["raw mj_step"]
        print(
            f"B = {B}: substeps {env1.substeps}, timestep {env1.timestep} s, "
            f"{steps} agent steps x {args.reps}"
        )
        for name, v in best.items():
            us = 1e6 / v
            print(f"  {name:24s} {v * B:10.0f} robot-steps/s  {us:9.1f} us/step  ratio {v / raw:5.2f}")


if __name__ == "__main__":
    main()
