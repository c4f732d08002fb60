"""``python -m benches``: every bench, one table of ratios, each measured side by side with its baseline.

    PYTHONPATH=. python -m benches            # the full set (~4 min on a free 2-core machine)
    PYTHONPATH=. python -m benches --quick    # shorter runs of each (~2 min), noisier ratios
    PYTHONPATH=. python -m benches --ablate   # also the quick ablation sweep's wall time

Rows (throughputs: higher is better; ratio = ours / baseline unless the row says otherwise):

- agent step vs the numpy reference of the same equations (benches/agent_step.py), B = 1, 256, 4096, per
  backend (torch, native);
- env ``_step`` vs raw MuJoCo physics of the same work (benches/env_step.py), B = 1;
- full loop (collector + agent + env) vs raw physics, and our collector vs TorchRL's ``Collector`` on the same
  env and agent (benches/collector.py), B = 1 and 256;
- NXT env over the emulated brick at 30 ms reply latency vs a naive client (benches/nxt_link.py);
- the zero-argument run's wall time vs the raw physics of its 10 000 steps (``--quick``: 2 000 steps);
- memory soak (benches/memory_soak.py, in its own process): RSS growth after warm-up, loop and outputs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _row(rows: list, name: str, ours: float, base: float, unit: str, ratio: float | None = None) -> None:
    if ratio is None:
        ratio = ours / base if base else float("nan")
    rows.append((name, ours, base, unit, ratio))
    print(f"  {name:<44} {ours:12.4g} {base:12.4g} {unit:<14} {rows[-1][4]:7.2f}", flush=True)


def bench_agent(rows: list, quick: bool) -> None:
    from benches import agent_step

    for b in (1, 256, 4096):
        steps = max(2, (300 if quick else 2000) // b) if b > 1 else (300 if quick else 2000)
        r = agent_step.run(b, steps, 12, 6, 2 if quick else 5)
        for be in ("torch", "native"):
            if be in r:
                _row(rows, f"agent {be} vs numpy, B={b}", r[be], r["numpy"], "robot-steps/s")


def bench_env(rows: list, quick: bool) -> None:
    from benches import env_step

    env = env_step.make(1, nthread=0)
    steps, best = (300 if quick else 2000), {"raw": 0.0, "env": 0.0}
    for _ in range(2 if quick else 5):
        best["raw"] = max(best["raw"], env_step.bench_raw(env, steps))
        best["env"] = max(best["env"], env_step.bench_private_step(env, steps))
    _row(rows, "env._step vs raw MuJoCo, B=1", best["env"], best["raw"], "steps/s")


def bench_loop(rows: list, quick: bool) -> None:
    from benches import collector

    sizes = ((1, 300, 3), (256, 10, 1)) if quick else ((1, 500, 12), (256, 100, 3))
    for b, steps, rep in sizes:
        r = collector.bench("arm", b, steps, rep)
        _row(rows, f"full loop vs raw physics, B={b}", b * steps / r["ours"], b * steps / r["raw"],
             "robot-steps/s")
        _row(rows, f"our collector vs TorchRL Collector, B={b}", b * steps / r["ours"],
             b * steps / r["torchrl"], "robot-steps/s")


def bench_nxt(rows: list, quick: bool) -> None:
    from benches import nxt_link
    from curiotorch.envs.nxt.emulator import BrickServer

    steps = 20 if quick else 60
    with BrickServer(transport="pty", latency_s=0.03) as srv:
        hz, _, _, _ = nxt_link.bench_env(srv.url, steps)
        base, _ = nxt_link.bench_naive(srv.url, steps)
    _row(rows, "NXT env vs naive client, 30 ms latency", hz, base, "steps/s")


def bench_zero_arg(rows: list, quick: bool) -> None:
    from benches import collector

    steps = 2000 if quick else 10_000
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "curiotorch.train", f"runs_dir={tmp}", "logging.progress=false",
               *([f"steps={steps}"] if quick else [])]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=_env())
        wall = time.perf_counter() - t0
    raw = collector.time_raw_schedule("arm", steps, "paper")
    _row(rows, f"zero-arg run ({steps} steps): raw physics / wall", wall, raw, "s (wall, raw)", raw / wall)


def bench_soak(rows: list, quick: bool) -> None:
    steps = 20_000 if quick else 200_000
    code = ("import json, sys; sys.path.insert(0, 'benches'); import memory_soak; "
            f"print('SOAK', json.dumps(memory_soak.soak({steps})))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=ROOT,
                         env=_env()).stdout
    res = json.loads(out.split("SOAK", 1)[1])
    _row(rows, f"memory soak {steps} steps: loop RSS / warm-up", res["loop_max_mb"], res["warm_rss_mb"], "MB")
    _row(rows, f"memory soak {steps} steps: outputs RSS / warm-up", res["finish_max_mb"], res["warm_rss_mb"],
         "MB")


def bench_ablate(rows: list, quick: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "curiotorch.ablate", "preset=quick", f"runs_dir={tmp}"],
                       check=True, capture_output=True, cwd=ROOT, env=_env())
        wall = time.perf_counter() - t0
    _row(rows, "ablation sweep preset=quick (wall s)", wall, wall, "s", 1.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benches", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (noisier ratios)")
    ap.add_argument("--ablate", action="store_true", help="also time the quick ablation sweep")
    ap.add_argument("--only", nargs="+", choices=["agent", "env", "loop", "nxt", "zero", "soak", "ablate"])
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    benches = {"agent": bench_agent, "env": bench_env, "loop": bench_loop, "nxt": bench_nxt,
               "zero": bench_zero_arg, "soak": bench_soak}
    if a.ablate:
        benches["ablate"] = bench_ablate
    chosen = a.only or list(benches)
    rows: list = []
    print(f"{'bench':<46} {'ours':>12} {'baseline':>12} {'unit':<14} {'ratio':>7}")
    t0 = time.perf_counter()
    for name in chosen:
        try:
            benches[name](rows, a.quick)
        except Exception as exc:  # one failing bench (e.g. no pty for the emulator) must not hide the rest
            print(f"  {name}: skipped ({type(exc).__name__}: {exc})", flush=True)
    print(f"({len(rows)} rows in {time.perf_counter() - t0:.0f} s; {'quick' if a.quick else 'full'} mode; "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
