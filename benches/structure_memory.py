"""Structure memory (paper §5.1) on the ``revisit`` schedule: steps until the TD error returns to its level
before a structure left, with ``agent.structure_memory=true`` against the same run without it.

On ``revisit`` the arm gets motor 2 at step 4000, loses it at 6000 (back to the structure of steps
2000–3999) and gets it again at 8000 (back to 4000–5999). For each return at step r to a structure last seen
in [a, b): the earlier level is the mean |X| over the last ``window`` steps before b; the recovery is the
smallest k such that the mean |X| over [r + k, r + k + window) is at most that level.

    python benches/structure_memory.py [--robots 4] [--window 200] [--steps 10000]
"""

from __future__ import annotations

import argparse
import gzip
import io
import tempfile
import time
from pathlib import Path

import numpy as np


def recovery_steps(td: np.ndarray, conf: np.ndarray, window: int) -> list[tuple[int, int | None]]:
    """(return step, steps to recover or None) for every return to an earlier configuration of one robot."""
    starts = [0, *list(np.flatnonzero(conf[1:] != conf[:-1]) + 1)]
    ends = [*starts[1:], len(conf)]
    out: list[tuple[int, int | None]] = []
    x = np.abs(np.nan_to_num(td, nan=0.0))
    csum = np.concatenate([[0.0], np.cumsum(x)])
    for i, r in enumerate(starts):
        earlier = [j for j in range(i) if conf[starts[j]] == conf[r]]
        if not earlier:
            continue
        b = ends[earlier[-1]]
        level = (csum[b] - csum[b - window]) / window
        k_found = None
        for k in range(0, ends[i] - r - window + 1):
            if (csum[r + k + window] - csum[r + k]) / window <= level:
                k_found = k
                break
        out.append((int(r), k_found))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--window", type=int, default=200)
    p.add_argument("--steps", type=int, default=10000)
    args = p.parse_args()
    import pandas as pd

    from curiotorch.config import compose
    from curiotorch.train import run

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for memory in (False, True):
            name = f"memory-{str(memory).lower()}"
            ov = ["schedule=revisit", f"batch_size={args.robots}", f"steps={args.steps}", "logging=minimal",
                  "logging.trace=true", f"agent.structure_memory={str(memory).lower()}", f"runs_dir={tmp}",
                  f"name={name}"]
            t0 = time.perf_counter()
            run(compose(ov), ov, out=io.StringIO())
            df = pd.read_csv(io.BytesIO(gzip.decompress((Path(tmp) / name / "trace.csv.gz").read_bytes())))
            per_robot = []
            for r in range(args.robots):
                d = df[df.robot == r].sort_values("step")
                td, conf = d.td_error.to_numpy(), d.configuration.to_numpy()
                per_robot.append(recovery_steps(td, conf, args.window))
            results[memory] = per_robot
            print(f"structure_memory={memory}: ran in {time.perf_counter() - t0:.1f} s")
    print(f"steps until the mean |TD error| over {args.window} steps is back at its level before the "
          f"structure left (revisit, {args.robots} robots, seeds 0..{args.robots - 1}; '-': not in phase)")
    for memory, per_robot in results.items():
        cells = []
        for r, rec in enumerate(per_robot):
            cells.append(f"robot {r}: " + ", ".join(f"@{s}: {'-' if k is None else k}" for s, k in rec))
        print(f"  memory {'on ' if memory else 'off'} | " + " | ".join(cells))
    for memory, per_robot in results.items():
        ks = [k for rec in per_robot for _, k in rec]
        done = [k for k in ks if k is not None]
        med = f"{np.median(done):.0f}" if done else "-"
        state = "on " if memory else "off"
        print(f"  memory {state}: median {med} steps, {len(done)}/{len(ks)} returns recovered")


if __name__ == "__main__":
    main()
