"""Collector throughput against TorchRL's ``Collector`` and against the raw MuJoCo physics floor.

    python benches/collector.py [--env arm] [--steps 500] [--batch 1 256] [--repeat 12] [--repeat-large 3]
                                [--backend auto|torch|native]
                                [--paper-run]

Per batch size B, on the same env (``make_env(env, batch_size=B)``, its step-0 configuration: no
reconfiguration inside the timed window) and the same agent (``CuriousAgent``, paper parameters), it times:

- raw physics: the env's current model, B robots, ``env.substeps`` physics steps per agent step, sensors in
  the last of them, state carried over, motors driven (the physics work of one agent step, no Python env
  layer; ``time_raw_physics``);
- env only: ``env._step`` with a random available action (physics + the env's observation);
- torchrl: ``torchrl.collectors.Collector(env, policy)``, the policy calling ``agent.step`` (online learning);
- ours: ``curiotorch.collector.CuriousCollector(env, agent)`` (online learning);
- torchrl random / ours random: the same two loops with a policy that picks a random available action (no
  agent maths), which isolates each collector's own overhead over the env.

Ratios printed (throughput, higher is better) with the targets of issue 4:
  ours/trl   ours / torchrl with the agent              >= 1.5 at B = 1
  rnd/trl    the same with the random policy (collector overheads only)
  ours/raw   full loop (agent) / raw physics            >= 0.8 at B = 1, >= 0.9 at B = 256
  rnd/env    env only / ours with random policy         (our collector's overhead alone; 1.0 = none)
Best of ``--repeat`` interleaved runs each (``--repeat-large`` for B > 16, where a run takes seconds): on 2
shared cores single runs vary by 10–20 %, and many short runs find quiet moments better than few long ones.
"""

from __future__ import annotations

import argparse
import time
from types import SimpleNamespace

import torch

from curiotorch import make_env
from curiotorch.agent import CuriousAgent
from curiotorch.collector import CuriousCollector

KEYS = ("raw", "env", "torchrl", "ours", "torchrl_random", "ours_random")


class RandomPolicy:
    """Baseline policy with the agent's ``step`` signature: a uniformly random available action."""

    def __init__(self, batch_size: int, seed: int = 0) -> None:
        self.g = torch.Generator().manual_seed(seed)
        self.b = batch_size

    def step(self, values, present, labels, available, actions):  # the agent contract
        scores = torch.rand(available.shape, generator=self.g).masked_fill(~available, -1.0)
        a = scores.argmax(1)
        z = torch.zeros(self.b)
        return SimpleNamespace(action=a, novelty=z, reward=z, td_error=z, q=scores)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, sd: dict) -> None:
        pass


def time_raw_physics(env, steps: int, sensors: str = "last") -> float:
    """Seconds for ``steps`` agent steps of the env's physics alone (B robots, no Python env layer).

    The motors get a random command (forward / backward / stop at the env's speed setting) each agent
    step, like the random policy, so the physics does the same kind of work as in the loops. ``sensors``:
    ``"last"`` computes MuJoCo's sensors only in each agent step's last substep, all an agent step reads
    (``mujoco.batch`` for B robots, or ``mj_step`` on one ``MjData`` at B = 1, ``mjDSBL_SENSOR`` before the
    last substep); ``"every"`` is one ``mujoco.rollout`` per agent step, sensors in every substep (slower:
    ~10 % on the paper's arm). MuJoCo < 4.1 has no ``mujoco.batch``: B > 1 then always times ``"every"``.
    """
    import mujoco
    import numpy as np
    from mujoco import rollout

    lay = env._lay  # the compiled model of the current configuration and its actuator plan
    model, b, n = lay.model, env.B, env.substeps
    state = env._state.copy()
    rng = np.random.default_rng(0)
    cmds = rng.integers(-1, 2, size=(steps, b, lay.act_ids.size)) * lay.act_speed
    spec, quiet = mujoco.mjtState.mjSTATE_FULLPHYSICS, int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    try:
        from mujoco import batch as mj_batch
    except ImportError:
        mj_batch = None
    if sensors == "last" and b == 1 and env.nthread == 0:
        d, loud = mujoco.MjData(model), int(model.opt.disableflags)
        mujoco.mj_setState(model, d, state[0], spec)
        t = time.perf_counter()
        for i in range(steps):
            d.ctrl[:] = 0.0
            d.ctrl[lay.act_ids] = cmds[i][0]
            d.qacc_warmstart[:] = 0.0
            model.opt.disableflags = loud | quiet
            mujoco.mj_step(model, d, nstep=n - 1)
            model.opt.disableflags = loud
            mujoco.mj_step(model, d)
        return time.perf_counter() - t
    if sensors == "last" and mj_batch is not None:
        bt = mj_batch.Batch(model, b, nthread=max(1, env.nthread))
        datas = _datas(model, state, spec)
        for name in ("time", "qpos", "qvel", "act"):
            bt.bind(name)[:] = [getattr(dd, name) for dd in datas]
        ctrl, warm, flags = bt.bind("ctrl"), bt.bind("qacc_warmstart"), bt.expand("opt.disableflags")
        loud = int(model.opt.disableflags)
        t = time.perf_counter()
        for i in range(steps):
            ctrl[:, lay.act_ids] = cmds[i]
            warm[:] = 0.0
            flags[:] = loud | quiet
            bt.step(nstep=n - 1)
            flags[:] = loud
            bt.step(nstep=1)
        return time.perf_counter() - t
    pool = rollout.Rollout(nthread=env.nthread)
    datas = [mujoco.MjData(model) for _ in range(max(1, env.nthread))]
    ctrl = np.zeros((b, n, model.nu))
    out_state = np.zeros((b, n, state.shape[1]))
    out_sd = np.zeros((b, n, model.nsensordata))
    warm = np.zeros((b, model.nv))
    t = time.perf_counter()
    for i in range(steps):
        ctrl[:, :, lay.act_ids] = cmds[i][:, None, :]
        pool.rollout([model] * b, datas, state, ctrl, nstep=n, skip_checks=True, initial_warmstart=warm,
                     state=out_state, sensordata=out_sd)
        state = out_state[:, -1].copy()
    return time.perf_counter() - t


def _datas(model, state, spec) -> list:
    """One ``MjData`` per row of ``state`` (``spec``)."""
    import mujoco

    out = []
    for row in state:
        d = mujoco.MjData(model)
        mujoco.mj_setState(model, d, row, spec)
        out.append(d)
    return out


def time_raw_schedule(env_name: str, steps: int, schedule: str = "paper", batch_size: int = 1,
                      sensors: str = "last", **env_kwargs) -> float:
    """Raw physics of a whole scheduled run: each configuration's model for its share of steps.

    At B = 1 this is the physics floor of ``python -m curiotorch.train`` (the paper's 10 000 steps).
    """
    env = make_env(env_name, batch_size=batch_size, seed=0, schedule=schedule, **env_kwargs)
    env.reset()
    bounds = [s for s in env.schedule.change_steps if s < steps] + [steps]
    total, start = 0.0, 0
    for end in bounds:
        total += time_raw_physics(env, end - start, sensors)
        for e in env.schedule.at(end):
            getattr(env, e.op)(e.module)
        start = end
    env.close()
    return total


def time_env(env, steps: int) -> float:
    td = env.reset()
    pol = RandomPolicy(env.B)
    t = time.perf_counter()
    for _ in range(steps):
        td.set("action", pol.step(None, None, None, td["action_mask"], None).action)
        td = env._step(td)
    return time.perf_counter() - t


def time_ours(env, agent, steps: int) -> float:
    b = env.B
    col = CuriousCollector(env, agent, frames_per_batch=min(steps, 100) * b, total_frames=steps * b)
    col.start()
    t = time.perf_counter()
    for _ in col:
        pass
    return time.perf_counter() - t


def time_torchrl(env, agent, steps: int) -> float:
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector

    def act(sensation, present, action_mask):  # online learning inside the policy call
        return agent.step(sensation, present, env.slot_labels, action_mask, env.action_names).action

    policy = TensorDictModule(act, in_keys=["sensation", "present", "action_mask"], out_keys=["action"])
    b = env.B
    col = Collector(env, policy, frames_per_batch=min(steps, 100) * b, total_frames=steps * b,
                    auto_register_policy_transforms=False)
    t = time.perf_counter()
    for _ in col:
        pass
    dt = time.perf_counter() - t
    col.shutdown()
    return dt


def bench(env_name: str, b: int, steps: int, repeat: int, backend: str = "auto",
          sensors: str = "last") -> dict[str, float]:
    def fresh_env():
        return make_env(env_name, batch_size=b, seed=0)

    def agent():
        return CuriousAgent(batch_size=b, seed=0, backend=backend)

    res: dict[str, list[float]] = {k: [] for k in KEYS}
    for _ in range(repeat):
        env = fresh_env()
        env.reset()
        res["raw"].append(time_raw_physics(env, steps, sensors))
        res["env"].append(time_env(fresh_env(), steps))
        res["torchrl"].append(time_torchrl(fresh_env(), agent(), steps))
        res["ours"].append(time_ours(fresh_env(), agent(), steps))
        res["torchrl_random"].append(time_torchrl(fresh_env(), RandomPolicy(b), steps))
        res["ours_random"].append(time_ours(fresh_env(), RandomPolicy(b), steps))
    return {k: min(v) for k, v in res.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="arm")
    p.add_argument("--steps", type=int, default=500, help="agent steps at B = 1 (scaled down for large B)")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 256])
    p.add_argument("--repeat", type=int, default=12, help="runs per measurement for B <= 16")
    p.add_argument("--repeat-large", type=int, default=3, help="runs per measurement for B > 16")
    p.add_argument("--backend", default="auto", choices=["auto", "torch", "native"],
                   help="the agent's backend (docs/native.md)")
    p.add_argument("--raw-sensors", choices=("last", "every"), default="last",
                   help="raw physics computes MuJoCo's sensors in each agent step's last substep, as the env "
                        "does (default), or in every substep (one mujoco.rollout per agent step)")
    p.add_argument("--paper-run", action="store_true",
                   help="first time the raw physics of the zero-argument run (10 000 steps, paper schedule)")
    args = p.parse_args()
    torch.set_num_threads(1)
    if args.paper_run:
        raw = min(time_raw_schedule(args.env, 10_000) for _ in range(args.repeat_large))
        print(f"raw MuJoCo physics of the zero-argument run (paper schedule, 10 000 steps): {raw:.2f} s")
    print(f"agent backend: {CuriousAgent(backend=args.backend).backend}")
    print(f"env={args.env}; times are µs per agent step (all B robots); best of {args.repeat} runs "
          f"({args.repeat_large} for B > 16)")
    heads = ("raw", "env", "torchrl", "ours", "trl rnd", "ours rnd")
    print(f"{'B':>5} {'steps':>6} " + " ".join(f"{h:>8}" for h in heads)
          + f" | {'ours/trl':>8} {'rnd/trl':>8} {'ours/raw':>8} {'rnd/env':>8}")
    for b in args.batch:
        steps = max(100, args.steps // max(1, b // 16)) if b > 1 else args.steps
        r = bench(args.env, b, steps, args.repeat if b <= 16 else args.repeat_large, args.backend,
                  args.raw_sensors)
        us = {k: v / steps * 1e6 for k, v in r.items()}
        cols = " ".join(f"{us[k]:>8.1f}" for k in KEYS)
        ratios = (r["torchrl"] / r["ours"], r["torchrl_random"] / r["ours_random"], r["raw"] / r["ours"],
                  r["env"] / r["ours_random"])
        print(f"{b:>5} {steps:>6} {cols} | " + " ".join(f"{x:>8.2f}" for x in ratios), flush=True)
    print("targets: ours/trl >= 1.5 (B=1); ours/raw >= 0.8 (B=1), >= 0.9 (B=256)")


if __name__ == "__main__":
    main()
