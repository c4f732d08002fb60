"""Sweep throughput of ``curiotorch.ablate`` against raw MuJoCo physics doing the same robot-steps.

    python benches/ablate.py [--ablate options] [--variants 4] [--seeds 8] [--steps 2000] [--jobs 2]
    python benches/ablate.py --default-sweep [--keep runs]     # the issue's figures (~20 min on 2 cores)

Both sides run one after the other in this process's session, on ``--jobs`` processes:

- sweep: the first ``--variants`` variants of ``configs/ablate/<ablate>.yaml``, ``--seeds`` robots each for
  ``--steps`` steps, through the joblib launcher (``hydra.launcher.n_jobs=<jobs>``): process start, env and
  agent, the agent's online learning, checkpoints, metrics.json, each job's metrics. ``--default-sweep``
  times the whole command ``python -m curiotorch.ablate`` instead (its defaults: 10 variants x 32 seeds x
  10 000 steps, start-up and aggregation included) and, with ``--keep DIR``, keeps its sweep folder;
- raw: one job per variant, the raw MuJoCo physics of ``--seeds`` robots for ``--steps`` agent steps of the
  variant's schedule and env (``schedule=``, ``env.<key>=`` overrides; ``benches/collector.py``'s
  ``time_raw_schedule``), on a ``--jobs`` process pool: ``mujoco.batch``, sensors in each agent step's last
  substep as the env computes them (``--raw-sensors every``: one ``mujoco.rollout`` per agent step, sensors
  in every substep, ~10 % slower).

Printed: robot-steps per second of each over all workers (wall clock of the whole batch of jobs) and the
ratio sweep / raw (target >= 0.8). ``raw physics only`` leaves out the pool's process start and env build.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benches"))


def raw_job(args: tuple[int, int, str, dict, str]) -> float:
    """One variant's physics: B robots, each schedule model for its share of the steps; returns seconds."""
    seeds, steps, schedule, env_kwargs, sensors = args
    from collector import time_raw_schedule

    return time_raw_schedule("arm", steps, schedule, batch_size=seeds, sensors=sensors,
                             **{"nthread": 0, **env_kwargs})


def physics_of(job: list[str]) -> tuple[str, dict]:
    """The schedule and the env keywords that shape a variant's physics: the ``schedule=`` and
    ``env.<key>=`` overrides of its job (which holds the sweep's overrides, then the variant's)."""
    import yaml

    schedule, kw = "paper", {}
    for o in job:
        key, _, value = o.partition("=")
        if key == "schedule":
            schedule = value
        elif key.startswith("env.") and key not in ("env.nthread", "env.noise_scale", "env.seed"):
            kw[key[4:]] = yaml.safe_load(value)
    return schedule, kw


def time_raw(jobs: list[tuple[str, dict]], seeds: int, steps: int, procs: int,
             sensors: str = "last") -> tuple[float, float]:
    """(wall seconds of the pool, summed physics seconds) for one raw job per variant on ``procs``."""
    ctx = mp.get_context("spawn")
    t = time.perf_counter()
    with ctx.Pool(procs) as pool:
        secs = pool.map(raw_job, [(seeds, steps, sch, kw, sensors) for sch, kw in jobs], chunksize=1)
    return time.perf_counter() - t, sum(secs)


def sweep_plan(ablate: str, variants: int | None, seeds: int, steps: int, jobs: int, runs_dir: str):
    from curiotorch import ablate as ab

    p = ab.plan([f"ablate={ablate}", f"seeds={seeds}", f"steps={steps}", f"runs_dir={runs_dir}",
                 "name=bench", f"hydra.launcher.n_jobs={jobs}"])
    names = list(p["variants"])[:variants]
    physics = [physics_of(p["variants"][n]) for n in names]
    return p, names, physics


def time_sweep(p: dict, names: list[str]) -> float:
    """Wall seconds of the launch of the named variants through the joblib launcher (no aggregation)."""
    from curiotorch import ablate as ab
    from curiotorch.launch import failures, launch

    jobs_ = [p["variants"][n] for n in names]
    t = time.perf_counter()
    returns = launch(jobs_, ab.run_variant, Path(p["sweep_dir"]), p["launcher"], labels=names)
    wall = time.perf_counter() - t
    if failures(returns):
        raise RuntimeError(f"sweep failed: {failures(returns)[0]}")
    return wall


def time_cli(args: list[str]) -> float:
    """Wall seconds of the whole ``python -m curiotorch.ablate <args>`` command (start-up, the jobs, the
    aggregation)."""
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "curiotorch.ablate", *args], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ablate", default="options")
    ap.add_argument("--variants", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--default-sweep", action="store_true",
                    help="time the whole default command (10 variants x 32 seeds x 10 000 steps) instead")
    ap.add_argument("--keep", default=None, help="with --default-sweep: keep its sweep folder under this dir")
    ap.add_argument("--raw-sensors", choices=("last", "every"), default="last",
                    help="raw physics computes MuJoCo's sensors in each agent step's last substep (as the "
                         "env does) or in every substep (one mujoco.rollout per agent step)")
    a = ap.parse_args()
    if a.default_sweep:
        a.ablate, a.variants, a.seeds, a.steps = "default", None, 32, 10000
    with tempfile.TemporaryDirectory() as tmp:
        runs_dir = a.keep or tmp
        p, names, physics = sweep_plan(a.ablate, a.variants, a.seeds, a.steps, a.jobs, runs_dir)
        work = len(names) * a.seeds * a.steps
        print(f"{len(names)} variants x {a.seeds} robots x {a.steps} steps = {work} robot-steps "
              f"on {a.jobs} processes", flush=True)
        if a.default_sweep:
            name = time.strftime("ablate-%Y%m%d-%H%M%S")
            sweep = time_cli([f"runs_dir={runs_dir}", f"name={name}"])
            what = "default sweep (whole command)"
            if a.keep:
                print(f"sweep folder: {Path(runs_dir) / name}")
        else:
            sweep = time_sweep(p, names)
            what = "sweep (joblib launcher)"
    raw_wall, raw_phys = time_raw(physics, a.seeds, a.steps, a.jobs, a.raw_sensors)
    phys_wall = raw_phys / min(a.jobs, len(names))  # the pool's physics alone, spread over its workers
    print(f"{what:<30} {sweep:8.1f} s  {work / sweep:10.0f} robot-steps/s")
    print(f"{'raw physics (pool)':<30} {raw_wall:8.1f} s  {work / raw_wall:10.0f} robot-steps/s")
    print(f"{'raw physics only':<30} {phys_wall:8.1f} s  {work / phys_wall:10.0f} robot-steps/s")
    print(f"ratio sweep/raw          {raw_wall / sweep:.2f}   (target >= 0.8)")
    print(f"ratio sweep/raw-only     {phys_wall / sweep:.2f}")
    if a.default_sweep:
        print(f"default sweep wall time  {sweep:.1f} s  (target <= 480 s on 2 cores; the raw physics of the "
              f"same robot-steps alone takes {raw_wall:.1f} s here)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
