"""``python -m benches``: every bench, one table of ratios, each measured side by side with its baseline.

    PYTHONPATH=. python -m benches            # the full set (~6 min on a free 2-core machine)
    PYTHONPATH=. python -m benches --quick    # shorter runs of each (~3 min), noisier ratios
    PYTHONPATH=. python -m benches --ablate   # also the quick ablation sweep's wall time

Each row is a ratio (never an absolute time), with its target and whether this run meets it (``pass`` /
``FAIL``; ``–`` where a row has no target). Throughput rows: ours / baseline, higher is better; time rows
(start-up, networks): ours / baseline, lower is better. The targets of issue 23:

- full loop (collector + agent + env) / raw physics at B = 1 >= 0.85 and at B = 256 >= 0.95
  (benches/collector.py);
- start-up: (one-step run's wall − a bare import of torch, tensordict, torchrl, mujoco and hydra) / that
  bare import <= 0.075 (0.5 s over the 6.7 s bare import of the 2-core machine), each timed in its own
  subprocess in this run (best of several); a second row takes the wall of a bare import that freezes its
  heap before exiting as the command does (its exit then skips the same last collection), the stricter one;
- the zero-argument run's wall / (bare import + raw physics of its steps) <= 1.15 (``--quick``: 2 000 steps);
- µs per robot-step at B = 32 (benches/agent_step.py): DQN / MLP <= 1.3, MLP / the torch perceptron <= 1.5;
- the paper's composition at B = 32 with ``agent.backend=compile`` (benches/compile.py): eager torch /
  compile >= 3, compile / native <= 2;
- agent on the torch backend / the plain-numpy reference at B = 4096 (robot-steps/s) >= 1.0 (no issue
  states one: torch at a large batch is at least numpy's speed).

Other rows, without targets: agent vs the numpy reference at B = 1, 256, 4096 per backend; env ``_step`` vs
raw MuJoCo at B = 1; our collector vs TorchRL's ``Collector``; the NXT env over the emulated brick vs a
naive client; memory soak RSS growth.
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


def _row(rows: list, name: str, ours: float, base: float, target: str = "",
         ratio: float | None = None) -> None:
    """One row: the ratio ``ours / base`` (or ``ratio``) against ``target`` (">= x", "<= x" or none)."""
    if ratio is None:
        ratio = ours / base if base else float("nan")
    verdict = "–"
    if target:
        op, bound = target.split()
        verdict = "pass" if (ratio >= float(bound) if op == ">=" else ratio <= float(bound)) else "FAIL"
    rows.append((name, ratio, target, verdict))
    print(f"  {name:<58} {ratio:8.3f} {target or '–':>8} {verdict:>6}", flush=True)


def _best_wall(cmd: list[str], repeat: int) -> float:
    """Best wall seconds of ``repeat`` runs of ``cmd`` in fresh subprocesses."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=_env())
        best = min(best, time.perf_counter() - t0)
    return best


BARE_IMPORT = "import torch, tensordict, torchrl, mujoco, hydra"
#: The bare import that, like the command line (docs/train.md "Start-up"), freezes its heap before it
#: exits, so that the interpreter's last collection (~0.6 s after these imports) is skipped by both sides.
FROZEN_IMPORT = BARE_IMPORT + "; import gc; gc.freeze()"


def bare_import(repeat: int) -> float:
    """Wall seconds of a bare ``python -c 'import torch, tensordict, torchrl, mujoco, hydra'`` (best of)."""
    return _best_wall([sys.executable, "-c", BARE_IMPORT], repeat)


def bench_agent(rows: list, quick: bool) -> None:
    from benches import agent_step

    for b in (1, 256, 4096):
        steps = max(2, (300 if quick else 2000) // b) if b > 1 else (300 if quick else 2000)
        r = agent_step.run(b, steps, 12, 6, 2 if quick else 5)
        for be in ("torch", "native"):
            if be in r:
                target = ">= 1.0" if (be, b) == ("torch", 4096) else ""
                _row(rows, f"agent {be} / numpy reference, B={b} (robot-steps/s)", r[be], r["numpy"], target)


def bench_env(rows: list, quick: bool) -> None:
    from benches import env_step

    env = env_step.make(1, nthread=0)
    steps, best = (300 if quick else 2000), {"raw": 0.0, "env": 0.0}
    for _ in range(2 if quick else 5):
        best["raw"] = max(best["raw"], env_step.bench_raw(env, steps))
        best["env"] = max(best["env"], env_step.bench_private_step(env, steps))
    _row(rows, "env._step / raw MuJoCo, B=1 (steps/s)", best["env"], best["raw"])


def bench_loop(rows: list, quick: bool) -> None:
    from benches import collector

    # B = 256: five interleaved runs in full mode (with three, the ratio moved by 0.8-1.0 between runs)
    sizes = ((1, 300, 3), (256, 10, 1)) if quick else ((1, 500, 12), (256, 100, 5))
    for b, steps, rep in sizes:
        r = collector.bench("arm", b, steps, rep)
        _row(rows, f"full loop / raw physics, B={b} (robot-steps/s)", r["raw"], r["ours"],
             ">= 0.85" if b == 1 else ">= 0.95")
        _row(rows, f"our collector / TorchRL Collector, B={b} (robot-steps/s)", r["torchrl"], r["ours"])


def bench_nxt(rows: list, quick: bool) -> None:
    from benches import nxt_link
    from curiotorch.envs.nxt.emulator import BrickServer

    steps = 20 if quick else 60
    with BrickServer(transport="pty", latency_s=0.03) as srv:
        hz, _, _, _ = nxt_link.bench_env(srv.url, steps)
        base, _ = nxt_link.bench_naive(srv.url, steps)
    _row(rows, "NXT env / naive client, 30 ms latency (steps/s)", hz, base)


def bench_networks(rows: list, quick: bool) -> None:
    """µs per robot-step at B = 32 of the agent with the perceptron (torch backend), the MLP and DQN."""
    from benches import agent_step
    from curiotorch.agent import CuriousAgent

    b, steps = 32, (100 if quick else 200)
    inputs = agent_step._inputs(b, 12, 6)
    _, _, _, labels, actions, tpool, tm, tav = inputs
    agents = {n: CuriousAgent(b, network=n, backend="torch") for n in ("perceptron", "mlp", "dqn")}
    for i in range(20):  # warm-up: growth, first allocations, a full replay minibatch
        for agent in agents.values():
            agent.step(tpool[i % 16], tm, labels, tav, actions)
    best = agent_step._best_times(agent_step.NumpyAgent(b, 12, 6), agents, inputs, steps, 3 if quick else 5)
    _row(rows, "DQN / MLP, B=32 (µs per robot-step)", best["dqn"], best["mlp"], "<= 1.3")
    _row(rows, "MLP / torch perceptron, B=32 (µs per robot-step)", best["mlp"], best["perceptron"], "<= 1.5")


def bench_compile(rows: list, quick: bool) -> None:
    """agent.backend=compile for the paper's composition at B = 32 (benches/compile.py), against eager torch
    and the native kernel in the same run (the compiles themselves are not timed)."""
    from benches import compile as compile_bench

    r = compile_bench.run({}, 32, 40 if quick else 100, 2 if quick else 3)
    _row(rows, "eager torch / compile, paper, B=32 (µs per robot-step)", r["torch"], r["compile"], ">= 3")
    if "native" in r:
        _row(rows, "compile / native, paper, B=32 (µs per robot-step)", r["compile"], r["native"], "<= 2")


def bench_startup(rows: list, quick: bool) -> None:
    """A one-step run and the zero-argument run against a bare import of the big packages (and, for the
    zero-argument run, the raw physics of its steps), every wall time in its own subprocess.

    The samples are interleaved (bare import, frozen bare import, one-step run, zero-argument run, raw
    physics; again) and the best of each kept, so that a ratio and its baseline see the same moments of a
    shared machine (taken one after the other, a drift of the host moved the zero-argument row by ~0.2).
    """
    from benches import collector

    repeat = 2 if quick else 3
    steps = 2000 if quick else 10_000
    best = dict.fromkeys(("bare", "frozen", "one", "wall", "raw"), float("inf"))
    with tempfile.TemporaryDirectory() as tmp:
        train = [sys.executable, "-m", "curiotorch.train", f"runs_dir={tmp}", "logging.progress=false"]
        for _ in range(repeat):
            best["bare"] = min(best["bare"], bare_import(1))
            best["frozen"] = min(best["frozen"], _best_wall([sys.executable, "-c", FROZEN_IMPORT], 1))
            best["one"] = min(best["one"], _best_wall([*train, "steps=1", "logging=minimal"], 1))
            best["wall"] = min(best["wall"], _best_wall([*train, *([f"steps={steps}"] if quick else [])], 1))
            best["raw"] = min(best["raw"], collector.time_raw_schedule("arm", steps, "paper"))
    bare, frozen, one, wall, raw = (best[k] for k in ("bare", "frozen", "one", "wall", "raw"))
    _row(rows, "start-up: (one-step run - bare import) / bare import", one - bare, bare, "<= 0.075")
    _row(rows, "start-up: (one-step run - frozen bare import) / bare import", one - frozen, bare, "<= 0.075")
    _row(rows, f"zero-arg run ({steps} steps) / (bare import + raw physics)", wall, bare + raw, "<= 1.15")


def bench_soak(rows: list, quick: bool) -> None:
    steps = 20_000 if quick else 200_000
    code = ("import json, sys; sys.path.insert(0, 'benches'); import memory_soak; "
            f"print('SOAK', json.dumps(memory_soak.soak({steps})))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=ROOT,
                         env=_env()).stdout
    res = json.loads(out.split("SOAK", 1)[1])
    _row(rows, f"memory soak {steps} steps: loop RSS / warm-up RSS", res["loop_max_mb"], res["warm_rss_mb"])
    _row(rows, f"memory soak {steps} steps: outputs RSS / warm-up RSS", res["finish_max_mb"],
         res["warm_rss_mb"])


def bench_ablate(rows: list, quick: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "curiotorch.ablate", "preset=quick", f"runs_dir={tmp}"],
                       check=True, capture_output=True, cwd=ROOT, env=_env())
        wall = time.perf_counter() - t0
    from benches import collector

    raw = collector.time_raw_schedule("arm", 2000, "paper")  # a quick variant's steps, one robot
    _row(rows, "ablation sweep preset=quick: wall / one run's raw physics", wall, raw)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benches", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (noisier ratios)")
    ap.add_argument("--ablate", action="store_true", help="also time the quick ablation sweep")
    ap.add_argument("--only", nargs="+",
                    choices=["agent", "networks", "compile", "env", "loop", "startup", "nxt", "soak",
                             "ablate"])
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    benches = {"agent": bench_agent, "networks": bench_networks, "compile": bench_compile, "env": bench_env,
               "loop": bench_loop, "startup": bench_startup, "nxt": bench_nxt, "soak": bench_soak}
    if a.ablate:
        benches["ablate"] = bench_ablate
    chosen = a.only or list(benches)
    rows: list = []
    print(f"  {'bench':<58} {'ratio':>8} {'target':>8} {'':>6}")
    t0 = time.perf_counter()
    for name in chosen:
        try:
            benches[name](rows, a.quick)
        except Exception as exc:  # one failing bench (e.g. no pty for the emulator) must not hide the rest
            print(f"  {name}: skipped ({type(exc).__name__}: {exc})", flush=True)
    failed = [r[0] for r in rows if r[3] == "FAIL"]
    print(f"({len(rows)} rows in {time.perf_counter() - t0:.0f} s; {'quick' if a.quick else 'full'} mode; "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; {len(failed)} below target)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
