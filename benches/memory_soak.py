"""Memory soak: resident memory of a long training run (B = 1, trace on) after warm-up, in the loop and while
the outputs are written.

The run is ``python -m curiotorch.train`` in-process (the arm, the paper schedule, ``steps`` long); a thread
samples the process's resident set size every ``--sample`` seconds and notes the step the trace reached.
Growth is measured against the largest RSS of the warm-up (the first ``--warm`` share of the steps)::

    PYTHONPATH=. python benches/memory_soak.py                 # 10^6 steps (~10 min on 2 cores)
    PYTHONPATH=. python benches/memory_soak.py --steps 100000  # quicker
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from typing import Any


def rss_bytes() -> int:
    """Resident set size of this process (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def soak(steps: int = 1_000_000, warm: float = 0.1, sample_s: float = 0.2, overrides: tuple = (),
         runs_dir: str | None = None, env=None, agent=None) -> dict[str, Any]:
    """Run ``steps`` agent steps with the trace on and return RSS figures (MB) and growth ratios."""
    from curiotorch import runlog, train
    from curiotorch.config import compose

    where = {"step": 0, "phase": "setup"}
    samples: list[tuple[str, int, int]] = []
    real_append, real_finish = runlog.Trace.append, train.finish

    def append(self, batch):
        real_append(self, batch)
        where["step"], where["phase"] = self.end, "loop"

    def finish(*a, **k):
        where["phase"] = "finish"
        try:
            return real_finish(*a, **k)
        finally:
            where["phase"] = "done"

    stop = threading.Event()

    def sampler() -> None:
        while not stop.is_set():
            samples.append((where["phase"], where["step"], rss_bytes()))
            stop.wait(sample_s)

    runlog.Trace.append, train.finish = append, finish
    thread = threading.Thread(target=sampler, daemon=True)
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            ov = [f"steps={steps}", "logging.progress=false", "logging.tensorboard=true",
                  "logging.trace=true", f"runs_dir={runs_dir or tmp}", "name=soak", *overrides]
            thread.start()
            with open(os.devnull, "w") as quiet:
                run_dir = train.run(compose(ov), ov, env=env, agent=agent, out=quiet)
            trace_mb = (run_dir / "trace.csv.gz").stat().st_size / 1e6
    finally:
        stop.set()
        thread.join()
        runlog.Trace.append, train.finish = real_append, real_finish
    wall = time.perf_counter() - t0
    mb = 1e6
    warm_rss = max([r for p, s, r in samples if p == "loop" and s <= warm * steps] or [samples[0][2]])
    loop = [r for p, s, r in samples if p == "loop" and s > warm * steps] or [warm_rss]
    fin = [r for p, _, r in samples if p == "finish"] or [loop[-1]]
    return {
        "steps": steps,
        "wall_s": round(wall, 1),
        "samples": len(samples),
        "warm_rss_mb": round(warm_rss / mb, 1),
        "loop_max_mb": round(max(loop) / mb, 1),
        "finish_max_mb": round(max(fin) / mb, 1),
        "loop_growth": round(max(loop) / warm_rss - 1, 4),
        "finish_growth": round(max(fin) / warm_rss - 1, 4),
        "trace_mb": round(trace_mb, 1),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--warm", type=float, default=0.1, help="warm-up share of the steps (default 0.1)")
    ap.add_argument("--sample", type=float, default=0.2, help="seconds between RSS samples")
    ap.add_argument("overrides", nargs="*", help="extra key=value overrides of the run")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    res = soak(args.steps, args.warm, args.sample, tuple(args.overrides))
    print(f"memory soak: {res['steps']} steps at B = 1 with the trace on, {res['wall_s']} s")
    print(f"  RSS after warm-up {res['warm_rss_mb']} MB; loop max {res['loop_max_mb']} MB "
          f"(growth {100 * res['loop_growth']:+.1f} %); writing outputs max {res['finish_max_mb']} MB "
          f"(growth {100 * res['finish_growth']:+.1f} %); trace.csv.gz {res['trace_mb']} MB")
    return res


if __name__ == "__main__":
    main()
