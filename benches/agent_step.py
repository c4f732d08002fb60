"""Agent steps/s at B = 1, 256, 4096 (torch and native backends) against a plain-numpy reference step, and
µs per robot-step of every network type at B = 1, 32, 256 (docs/agent.md).

The reference below is written for numpy directly (fixed label/action sets, no growth bookkeeping): the
same perception, HSOM, Wundt curve, perceptron update with the stepwise derivative and ε-greedy with the
same counter-based random draws. It is also checked to choose the same actions as the agent.

    python benches/agent_step.py [--steps N] [--labels 12] [--actions 6] [--only networks|backends]

Targets (issue 2): B = 1 ratio torch/numpy ≥ 0.33; B = 256 per-robot throughput ≥ 20× numpy's at B = 1.
The agent is timed with ``backend="torch"`` (the PyTorch modules) and ``backend="native"`` (the C kernel of
curiotorch/native.py, which computes the same bits); "native" is skipped where no C compiler is found.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from curiotorch import native
from curiotorch.agent import CuriousAgent
from curiotorch.curiosity import grid_distances
from curiotorch.rng import DRAWS_PER_STEP, stream_key, uniforms

U64 = np.uint64


class NumpyAgent:
    """The paper's agent step in plain numpy, batched over B robots (reference for the bench)."""

    def __init__(
        self,
        b: int,
        n_labels: int,
        n_actions: int,
        seed: int = 0,
        rows: int = 6,
        cols: int = 6,
        lr: float = 0.25,
        sigma: float = 1.0,
        tau: float = 14.3,
        beta: float = 1.05,
        alpha: float = 0.5,
        gamma: float = 0.9,
        epsilon: float = 0.1,
    ) -> None:
        k = rows * cols
        d2 = grid_distances(rows, cols).numpy()
        self.rate = (lr * np.exp(-d2 / (2 * sigma**2))).astype(np.float32)
        self.recovery = ((beta - np.eye(k)) / tau).astype(np.float32)
        self.decay = np.float32(1 - beta / tau)
        self.w_som = np.zeros((b, k, n_labels), np.float32)
        self.eff = np.ones((b, k), np.float32)
        self.w_q = np.zeros((b, n_labels, n_actions), np.float32)
        self.last_in = np.zeros((b, n_actions), np.float32)
        self.prev = np.zeros((b, n_labels), np.float32)
        self.prev_m = np.zeros((b, n_labels), bool)
        self.prev_a = np.full(b, -1)
        self.alpha, self.gamma, self.epsilon = alpha, gamma, epsilon
        self.keys = np.array([stream_key(seed + i) for i in range(b)], dtype=U64)[:, None]
        self.offsets = np.arange(1 + n_actions, dtype=U64)
        self.t = 0
        self.rows = np.arange(b)

    def uniforms(self) -> np.ndarray:
        return uniforms(self.keys, U64(self.t * DRAWS_PER_STEP) + self.offsets)

    def step(self, s: np.ndarray, m: np.ndarray, avail: np.ndarray) -> np.ndarray:
        s = s * m
        e = (s - self.prev) * (m & self.prev_m)
        diff = e[:, None, :] - self.w_som
        win = np.einsum("bkl,bkl->bk", diff, diff).argmin(1)
        nov = self.eff[self.rows, win]
        self.eff = self.eff * self.decay + self.recovery[win]
        self.w_som += self.rate[win][:, :, None] * diff
        x = 2 * nov
        r = 1 / (1 + np.exp(-10 * (x - 0.5))) - 1 / (1 + np.exp(-10 * (x - 1.5)))
        in_next = np.einsum("bl,bla->ba", s, self.w_q)
        if self.t > 0:
            a = self.prev_a
            q_next = (in_next + 1) / 2
            best = np.where(avail, q_next, -np.inf).max(1)
            target = r + self.gamma * best
            in_prev = self.last_in[self.rows, a]
            q_prev = (in_prev + 1) / 2
            td = target - q_prev
            delta = in_next[self.rows, a] - in_prev
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = np.where(np.abs(delta) >= 1e-6, (q_next[self.rows, a] - q_prev) / delta, 0.5)
            self.w_q[self.rows, :, a] += (self.alpha * td * slope)[:, None] * self.prev
            in_next = np.einsum("bl,bla->ba", s, self.w_q)
        self.last_in = in_next
        q = (in_next + 1) / 2
        u = self.uniforms()
        qm = np.where(avail, q, -np.inf)
        greedy = avail & (qm == qm.max(1, keepdims=True))
        cand = np.where(u[:, :1] < self.epsilon, avail, greedy)
        action = np.where(cand, u[:, 1:], -1.0).argmax(1)
        self.prev, self.prev_m, self.prev_a = s, m, action
        self.t += 1
        return action


def _inputs(b: int, n_labels: int, n_actions: int) -> tuple:
    """A pool of 16 random sensations with full masks, as numpy arrays and as tensors with slot names."""
    rng = np.random.default_rng(0)
    pool = rng.random((16, b, n_labels), dtype=np.float32)
    m = np.ones((b, n_labels), bool)
    avail = np.ones((b, n_actions), bool)
    labels = [f"l{i}" for i in range(n_labels)]
    actions = [f"A{i + 1}" for i in range(n_actions)]
    tpool = [torch.from_numpy(p) for p in pool]
    return pool, m, avail, labels, actions, tpool, torch.from_numpy(m), torch.from_numpy(avail)


def _best_times(ref, agents: dict, inputs: tuple, steps: int, reps: int) -> dict[str, float]:
    """Best seconds for ``steps`` steps of numpy's reference and of each agent, over interleaved repetitions
    (best of each: robust to a noisy shared machine)."""
    pool, m, avail, labels, actions, tpool, tm, tav = inputs
    best = dict.fromkeys(["numpy", *agents], float("inf"))
    for _ in range(reps):
        t0 = time.perf_counter()
        for i in range(steps):
            ref.step(pool[i % 16], m, avail)
        best["numpy"] = min(best["numpy"], time.perf_counter() - t0)
        for name, agent in agents.items():
            t0 = time.perf_counter()
            for i in range(steps):
                agent.step(tpool[i % 16], tm, labels, tav, actions)
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def run(b: int, steps: int, n_labels: int, n_actions: int, reps: int) -> dict[str, float]:
    """Robot-steps/s of numpy and of each available backend; also the warm-up's share of equal actions."""
    inputs = _inputs(b, n_labels, n_actions)
    pool, m, avail, labels, actions, tpool, tm, tav = inputs

    ref = NumpyAgent(b, n_labels, n_actions)
    agents = {"torch": CuriousAgent(b, seed=0, som_shape=(6, 6), backend="torch")}
    if native.library() is not None:
        agents["native"] = CuriousAgent(b, seed=0, som_shape=(6, 6), backend="native")
    same = 0.0
    for i in range(50):  # warm-up, and check that both choose the same actions (rounding may diverge late)
        a_np = ref.step(pool[i % 16], m, avail)
        outs = [a.step(tpool[i % 16], tm, labels, tav, actions).action.numpy() for a in agents.values()]
        same += float((a_np == outs[0]).mean()) / 50
    best = _best_times(ref, agents, inputs, steps, reps)
    rates = {k: b * steps / v for k, v in best.items()}
    rates["same"] = same
    return rates


def run_networks(b: int, steps: int, n_labels: int, n_actions: int, reps: int) -> dict[str, float]:
    """µs per robot-step of numpy's reference and of the agent with each registered network (torch backend;
    the perceptron also native), the other parts the paper's."""
    from curiotorch.parts import REGISTRY

    inputs = _inputs(b, n_labels, n_actions)
    pool, m, avail, labels, actions, tpool, tm, tav = inputs
    ref = NumpyAgent(b, n_labels, n_actions)
    agents = {name: CuriousAgent(b, network=name, backend="torch") for name in REGISTRY["network"]}
    if native.library() is not None:
        agents["perceptron/native"] = CuriousAgent(b, backend="native")
    for i in range(20):  # warm-up (growth, first allocations)
        ref.step(pool[i % 16], m, avail)
        for agent in agents.values():
            agent.step(tpool[i % 16], tm, labels, tav, actions)
    best = _best_times(ref, agents, inputs, steps, reps)
    return {k: 1e6 * v / (steps * b) for k, v in best.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--labels", type=int, default=12)
    p.add_argument("--actions", type=int, default=6)
    p.add_argument("--reps", type=int, default=5, help="interleaved repetitions (best of each is kept)")
    p.add_argument("--only", choices=("networks", "backends"), default=None, help="run one of the two parts")
    args = p.parse_args()
    torch.set_num_threads(1)
    print(
        f"torch {torch.__version__}, numpy {np.__version__}, {args.labels} labels, {args.actions} actions, "
        f"SOM 6x6, 1 thread, best of {args.reps} interleaved repetitions"
    )
    if args.only != "backends":
        print("µs per robot-step by network (torch backend unless marked; x: ratio to numpy at the same B)")
        for b in (1, 32, 256):
            steps = max(20, args.steps // (1 if b == 1 else b // 8)) // 4
            r = run_networks(b, steps, args.labels, args.actions, max(1, args.reps // 2))
            cells = [f"{k} {v:9.1f} ({v / r['numpy']:5.1f}x)" for k, v in r.items() if k != "numpy"]
            print(f"B={b:4d}: numpy {r['numpy']:8.1f} | " + " | ".join(cells))
    if args.only == "networks":
        return
    base = None
    for b in (1, 256, 4096):
        steps = args.steps if b == 1 else max(10, args.steps // (b // 4))
        r = run(b, steps, args.labels, args.actions, args.reps)
        base = base or r["numpy"]
        line = f"B={b:5d}: numpy {r['numpy']:12,.0f} robot-steps/s"
        for name in ("torch", "native"):
            if name in r:
                line += (
                    f" | {name} {r[name]:12,.0f} ({1e6 * b / r[name]:8.1f} µs/step)"
                    f" {name}/numpy {r[name] / r['numpy']:6.2f} {name}/(numpy B=1) {r[name] / base:7.1f}"
                )
        print(line + f" | same actions in warm-up: {r['same']:.0%}")
    if native.library() is None:
        print(f"native backend skipped: {native.unavailable_reason()}")


if __name__ == "__main__":
    main()
