"""``agent.backend=compile`` against eager torch and the native kernel: µs per robot-step, back to back.

    PYTHONPATH=. python benches/compile.py                       # every stock composition, B = 1, 32, 256
    PYTHONPATH=. python benches/compile.py --only paper mlp --batch 32

For each composition and batch size three agents (``backend=torch``, ``compile``, and ``native`` where the
kernel computes the composition) take the same 12-label, 6-action sensations; after a warm-up that
compiles (its wall time is reported apart, with the number of graphs built), the best of ``--reps``
interleaved repetitions is kept for each. Ratios: eager / compile (the speed-up, the goal is >= 3 at
B = 32) and compile / native (the paper's composition: the goal is <= 2). A last part runs a growing stream
(labels at step 30, actions at 60) and a resume, and counts the compiles they cost.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benches.agent_step import _inputs
from curiotorch import compiled, native
from curiotorch.agent import CuriousAgent

#: Stock compositions: the paper's, then one part changed each (configs/network, motivation, perception).
COMPOSITIONS: dict[str, dict] = {
    "paper": {},
    **{n: {"network": n} for n in ("mlp", "dqn", "tabular", "random", "structure")},
    **{f"motivation={m}": {"motivation": m} for m in ("novelty", "progress", "none", "pain")},
    "motivation=curiosity_pain": {"motivation": {"name": "sum", "terms": {"curiosity": {"name": "wundt"},
                                                                          "pain": {"name": "pain"}}}},
    **{f"perception={p}": {"perception": p} for p in ("absolute", "largest", "topk", "per_label")},
}


def _timed(agents: dict, inputs: tuple, steps: int, reps: int) -> dict[str, float]:
    """Best µs per robot-step of each agent over ``reps`` interleaved repetitions of ``steps`` steps."""
    _, _, _, labels, actions, tpool, tm, tav = inputs
    b = tm.shape[0]
    best = dict.fromkeys(agents, float("inf"))
    for _ in range(reps):
        for name, agent in agents.items():
            t0 = time.perf_counter()
            for i in range(steps):
                agent.step(tpool[i % 16], tm, labels, tav, actions)
            best[name] = min(best[name], time.perf_counter() - t0)
    return {k: 1e6 * v / (steps * b) for k, v in best.items()}


def run(kw: dict, b: int, steps: int, reps: int, n_labels: int = 12, n_actions: int = 6) -> dict[str, float]:
    """µs per robot-step of ``torch``, ``compile`` (and ``native`` where it applies) for one composition,
    plus ``compile_seconds`` (the warm-up's compile wall), ``compiles`` (graphs built) and ``exact`` (False:
    the composition falls back on ``backend=compile``, compiled here only to time it)."""
    inputs = _inputs(b, n_labels, n_actions)
    _, _, _, labels, actions, tpool, tm, tav = inputs
    agents = {"torch": CuriousAgent(b, backend="torch", **kw),
              "compile": CuriousAgent(b, backend="compile", **kw)}
    core = agents["compile"].core
    exact = core._compiled is not None
    if not exact:  # the MLP networks fall back (not the same bits): compiled here all the same, to time them
        if compiled.unsupported_reason(core) is None:
            raise RuntimeError(core.backend_reason)
        core._compiled = compiled.CompiledStep(core)
    nat = CuriousAgent(b, backend="auto", **kw)
    if nat.backend == "native":
        agents["native"] = nat
    for i in range(5):  # warm-up: growth, both compiles (t = 0 and after), first allocations
        for agent in agents.values():
            agent.step(tpool[i % 16], tm, labels, tav, actions)
    out = _timed(agents, inputs, steps, reps)
    out.update(core._compiled.stats(), exact=exact)
    return out


def growth_and_resume(b: int = 3, steps: int = 100) -> dict[str, float]:
    """Compiles of the paper's composition over a growing stream (3 layouts after t = 0) and a resume."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_agent import ACTIONS, LABELS, stream

    agent = CuriousAgent(b, seed=5, backend="compile")
    t0 = time.perf_counter()
    for v, p, a in stream(b, steps, seed=b):
        agent.step(v, p, LABELS, a, ACTIONS)
    wall = time.perf_counter() - t0
    stats = agent.core._compiled.stats()
    resumed = CuriousAgent(b, seed=5, backend="compile")
    resumed.load_state_dict(agent.state_dict())
    v, p, a = next(iter(stream(b, 100, seed=b)))
    t1 = time.perf_counter()
    resumed.step(v, p, LABELS, a, ACTIONS)
    return {"steps": steps, "wall_s": wall, **stats, "resume_compiles": resumed.core._compiled.compiles,
            "resume_first_step_s": time.perf_counter() - t1}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", choices=list(COMPOSITIONS), default=list(COMPOSITIONS))
    p.add_argument("--batch", nargs="+", type=int, default=[1, 32, 256])
    p.add_argument("--steps", type=int, default=400, help="steps per repetition at B = 1 (fewer at larger B)")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--no-growth", action="store_true", help="skip the growth and resume part")
    a = p.parse_args()
    why = compiled.unavailable_reason()
    if why:
        raise SystemExit(f"backend=compile unavailable: {why}")
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, 12 labels, 6 actions, 1 thread, best of {a.reps}; load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; native: {native.library() is not None}")
    print(f"{'composition':<28} {'B':>4} {'eager':>9} {'compile':>9} {'native':>9} {'eager/comp':>10} "
          f"{'comp/nat':>8} {'graphs':>6} {'compile s':>9}")
    for name in a.only:
        for b in a.batch:
            steps = max(20, a.steps // max(1, b // 4))
            try:
                r = run(COMPOSITIONS[name], b, steps, a.reps)
            except Exception as exc:
                print(f"{name:<28} {b:4d} skipped: {type(exc).__name__}: {str(exc)[:120]}", flush=True)
                continue
            nat = r.get("native", float("nan"))
            print(f"{name:<28} {b:4d} {r['torch']:9.1f} {r['compile']:9.1f} {nat:9.1f} "
                  f"{r['torch'] / r['compile']:10.2f} {r['compile'] / nat:8.2f} {r['compiles']:6d} "
                  f"{r['compile_seconds']:9.1f}" + ("" if r["exact"] else "  (not the same bits)"),
                  flush=True)
    if not a.no_growth:
        g = growth_and_resume()
        print(f"growth (paper, B=3, {g['steps']} steps, labels at 30, actions at 60): {g['compiles']} graphs "
              f"compiled in {g['compile_seconds']:.1f} s of {g['wall_s']:.1f} s; resume: "
              f"{g['resume_compiles']} graphs, first step {g['resume_first_step_s']:.1f} s")
    print(f"load after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
