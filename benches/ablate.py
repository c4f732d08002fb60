"""Sweep throughput of ``curiotorch.ablate`` against raw MuJoCo physics doing the same robot-steps.

    python benches/ablate.py [--ablate options] [--variants 4] [--seeds 8] [--steps 2000] [--jobs 2]
                             [--default-sweep]

Both sides run side by side in this process's session, on ``--jobs`` processes:

- sweep: the first ``--variants`` variants of ``configs/ablate/<ablate>.yaml``, ``--seeds`` robots each for
  ``--steps`` steps on the paper schedule, through the joblib launcher (``hydra.launcher.n_jobs=<jobs>``):
  process start, env and agent, the agent's online learning, checkpoints, metrics.json, pictures;
- raw: the same number of jobs, each ``mujoco.rollout`` of ``--seeds`` robots for ``--steps`` agent steps of
  the schedule's models (``benches/collector.py``'s ``time_raw_physics``), on a ``--jobs`` process pool.

Printed: robot-steps per second of each over all workers (wall clock of the whole batch of jobs) and the
ratio sweep / raw (target >= 0.8). ``raw physics only`` leaves out the pool's process start and env build.
``--default-sweep`` also times ``python -m curiotorch.ablate`` with its defaults (wall clock, target
<= 8 minutes on 2 cores).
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


def raw_job(args: tuple[int, int, str]) -> float:
    """One variant's physics: B robots, each schedule model for its share of the steps; returns seconds."""
    seeds, steps, schedule = args
    from collector import time_raw_schedule

    return time_raw_schedule("arm", steps, schedule, batch_size=seeds, nthread=0)


def time_raw(n_jobs: int, seeds: int, steps: int, jobs: int) -> tuple[float, float]:
    """(wall seconds of the pool, summed physics seconds) for ``n_jobs`` raw jobs on ``jobs`` processes."""
    ctx = mp.get_context("spawn")
    t = time.perf_counter()
    with ctx.Pool(jobs) as pool:
        secs = pool.map(raw_job, [(seeds, steps, "paper")] * n_jobs, chunksize=1)
    return time.perf_counter() - t, sum(secs)


def time_sweep(ablate: str, variants: int, seeds: int, steps: int, jobs: int) -> float:
    """Wall seconds of the launch of ``variants`` variants through the joblib launcher."""
    from curiotorch import ablate as ab
    from curiotorch.launch import failures, launch

    with tempfile.TemporaryDirectory() as tmp:
        p = ab.plan([f"ablate={ablate}", f"seeds={seeds}", f"steps={steps}", f"runs_dir={tmp}", "name=bench",
                     f"hydra.launcher.n_jobs={jobs}"])
        names = list(p["variants"])[:variants]
        jobs_ = [p["variants"][n] for n in names]
        t = time.perf_counter()
        returns = launch(jobs_, ab.run_variant, Path(tmp) / "bench", p["launcher"], labels=names)
        wall = time.perf_counter() - t
        if failures(returns):
            raise RuntimeError(f"sweep failed: {failures(returns)[0]}")
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ablate", default="options")
    ap.add_argument("--variants", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--default-sweep", action="store_true")
    a = ap.parse_args()
    work = a.variants * a.seeds * a.steps
    print(f"{a.variants} variants x {a.seeds} robots x {a.steps} steps = {work} robot-steps "
          f"on {a.jobs} processes")
    sweep = time_sweep(a.ablate, a.variants, a.seeds, a.steps, a.jobs)
    raw_wall, raw_phys = time_raw(a.variants, a.seeds, a.steps, a.jobs)
    phys_wall = raw_phys / min(a.jobs, a.variants)  # the pool's physics alone, spread over its workers
    print(f"sweep (joblib launcher)  {sweep:8.1f} s  {work / sweep:10.0f} robot-steps/s")
    print(f"raw physics (pool)       {raw_wall:8.1f} s  {work / raw_wall:10.0f} robot-steps/s")
    print(f"raw physics only         {phys_wall:8.1f} s  {work / phys_wall:10.0f} robot-steps/s")
    print(f"ratio sweep/raw          {raw_wall / sweep:.2f}   (target >= 0.8)")
    print(f"ratio sweep/raw-only     {phys_wall / sweep:.2f}")
    if a.default_sweep:
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "curiotorch.ablate", f"runs_dir={tmp}"], check=True,
                           cwd=ROOT, stdout=subprocess.DEVNULL)
            print(f"default sweep            {time.perf_counter() - t:8.1f} s  (target <= 480 s on 2 cores)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
