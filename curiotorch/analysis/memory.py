"""Why restoring a structure's network did not help, measured (paper §5.1; docs/experiments.md "Memory").

For every return to a structure seen before (the ``revisit`` schedule's 8000, the ``alternate`` one's
every other 1000 steps) and every robot, from a run folder with a full trace (``logging.trace=true``):

* **novelty and reward** of the events over the first ``w`` steps of the structure's first arrival, the
  last ``w`` steps before the robot left it, and the first ``w`` steps of the return;
* **the Q-values against the rewards now earned**: ``Q(S(t), a(t))`` of the action taken (the trace's Q, what
  the policy chose from) against the discounted return actually earned after it,
  ``G(t) = Σ_{k<H} γ^k R(t+1+k)``, as mean ``|Q − G|`` and mean ``Q − G`` over the ``w`` steps before
  leaving (ending ``H`` steps early, so that G stays inside the structure) and the first ``w`` of the return;
* **the SOM's state** (from a replay of the run through a fresh agent, which must choose the run's actions):
  the neurons that won in the last ``w`` steps before leaving, their mean efficacy when the robot left and
  when it came back (how much of their habituation they lost while away), how far their weight vectors
  moved meanwhile ("came back": as the return's first event met them, after the writes of a structure
  memory that keeps the novelty detector, ``agent.structure_memory=novelty|both``), and the share of the
  return's first ``w`` events that those same neurons won;
* **relearning** (``relearn_<step>`` of :mod:`curiotorch.analysis.metrics`: steps until the mean ``|δ|`` of
  a window is back at the level the previous visit ended with).

``python -m curiotorch.analysis.memory runs/<sweep or run>`` prints the table (one row per variant).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from curiotorch.analysis.folders import finished_runs

WINDOW = 200  # steps compared on each side of a return
HORIZON = 60  # steps of the discounted return G (γ^60 < 0.002 at the paper's γ = 0.9)


def visits(configuration: np.ndarray) -> list[tuple[int, int, int]]:
    """``(start, end, configuration)`` of each span of one configuration (robot 0's column)."""
    conf = np.asarray(configuration)
    cut = (np.flatnonzero(conf[1:] != conf[:-1]) + 1).tolist()
    bounds = [0, *cut, len(conf)]
    return [(s0, s1, int(conf[s0])) for s0, s1 in itertools.pairwise(bounds)]


def returns(configuration: np.ndarray) -> list[dict[str, int]]:
    """Each return to a configuration seen before: its span, the previous visit's, and the first arrival."""
    seen: dict[int, tuple[int, int]] = {}
    first: dict[int, int] = {}
    out = []
    for s0, s1, c in visits(configuration):
        if c in seen:
            out.append({"start": s0, "end": s1, "left_start": seen[c][0], "left": seen[c][1],
                        "arrival": first[c], "configuration": c})
        else:
            first[c] = s0
        seen[c] = (s0, s1)
    return out


def discounted_return(reward: np.ndarray, gamma: float, horizon: int = HORIZON) -> np.ndarray:
    """``G(t) = Σ_{k<horizon} γ^k R(t+1+k)`` per row ``[T, B]`` (NaN where it would run past the end)."""
    r = np.asarray(reward, float)
    t = r.shape[0]
    g = np.full(r.shape, np.nan)
    if t <= horizon:
        return g
    acc = np.zeros((t - horizon, *r.shape[1:]))
    for k in range(horizon):
        acc += gamma**k * r[1 + k : t - horizon + 1 + k]
    g[: t - horizon] = acc
    return g


def taken_q(q: np.ndarray, action: np.ndarray) -> np.ndarray:
    """``Q(S(t), a(t))`` ``[T, B]`` from the trace's Q-values ``[T, B, M]`` (NaN where no action)."""
    a = np.asarray(action, np.int64)
    out = np.take_along_axis(np.asarray(q, float), np.clip(a, 0, None)[..., None], 2)[..., 0]
    return np.where(a >= 0, out, np.nan)


def replay_som(run: Any, steps: Sequence[int]) -> tuple[np.ndarray, dict[int, dict[str, np.ndarray]]]:
    """Replay ``run`` (:class:`curiotorch.analysis.fidelity.Run`); returns each step's SOM winner ``[T, B]``
    and the SOM's efficacies ``[B, K]`` and weights ``[B, K, L]`` before each step of ``steps`` and, with a
    structure memory, also as the step's event met them (``efficacy_met``, ``weights_met``: after the
    memory's writes, which ``agent.structure_memory=novelty|both`` makes to the SOM)."""
    from curiotorch.analysis.fidelity import available_actions
    from curiotorch.train import make_agent

    rows = run.rows
    t_steps, b = rows["action"].shape
    agent = make_agent(run.cfg)
    avail = available_actions(run)
    labels, names = run.slot_labels, run.actions
    keep = set(steps)
    winner = np.empty((t_steps, b), np.int64)
    snaps: dict[int, dict[str, np.ndarray]] = {}
    for t in range(t_steps):
        values, present = torch.from_numpy(rows["sensation"][t]), torch.from_numpy(rows["present"][t])
        available = torch.from_numpy(avail[t])
        if t in keep:
            snaps[t] = {"efficacy": agent.som.efficacy.numpy().copy(),
                        "weights": agent.som.weights.numpy().copy()}
            if agent._structures is not None:  # the step's growth and memory writes now (the step skips them)
                agent._prepare(*agent.guard(values, present.to(torch.bool), labels), labels,
                               available.to(torch.bool), names)
                snaps[t].update(efficacy_met=agent.som.efficacy.numpy().copy(),
                                weights_met=agent.som.weights.numpy().copy())
        out = agent.step(values, present, labels, available, names)
        if not np.array_equal(out.action.numpy(), rows["action"][t]):
            raise ValueError(f"{run.path}: the replay chose other actions than the run at step {t}")
        winner[t] = out.winner.numpy()
    return winner, snaps


def _mean(x: np.ndarray) -> np.ndarray:
    """Mean over the first axis ignoring NaN (NaN where all are)."""
    x = np.asarray(x, float)
    ok = ~np.isnan(x)
    n = ok.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.where(ok, x, 0).sum(0) / n, np.nan)


def return_table(run_dir: str | Path, window: int = WINDOW, horizon: int = HORIZON, som: bool = True):
    """One row per return and robot with the measures of the module docstring."""
    import pandas as pd

    from curiotorch.analysis.fidelity import load_run

    run = load_run(run_dir)
    if "sensation" not in run.rows:
        raise ValueError(f"{run_dir}: the trace keeps no sensations (run with logging.trace=true)")
    rows = run.rows
    b = rows["action"].shape[1]
    gamma = float(run.cfg.network.get("gamma", 0.9))
    rets = returns(rows["configuration"][:, 0])
    g = discounted_return(rows["reward"], gamma, horizon)
    qa = taken_q(rows["q"], rows["action"])
    snaps: dict[int, dict[str, np.ndarray]] = {}
    winner = None
    if som and rets:
        winner, snaps = replay_som(run, sorted({s for r in rets for s in (r["left"], r["start"])}))
    out = []
    for r in rets:
        s0, left, arrival = r["start"], r["left"], r["arrival"]
        ret = slice(s0, min(s0 + window, r["end"]))
        before = slice(max(r["left_start"], left - window - horizon), left - horizon)
        last = slice(max(r["left_start"], left - window), left)
        arrive = slice(arrival, arrival + window)
        cols = {
            "novelty_arrival": _mean(rows["novelty"][arrive]),
            "novelty_left": _mean(rows["novelty"][last]),
            "novelty_return": _mean(rows["novelty"][ret]),
            "reward_arrival": _mean(rows["reward"][arrive]),
            "reward_left": _mean(rows["reward"][last]),
            "reward_return": _mean(rows["reward"][ret]),
            "q_gap_left": _mean(np.abs(qa[before] - g[before])),
            "q_gap_return": _mean(np.abs(qa[ret] - g[ret])),
            "q_bias_left": _mean(qa[before] - g[before]),
            "q_bias_return": _mean(qa[ret] - g[ret]),
            "q_return": _mean(qa[ret]),
            "g_return": _mean(g[ret]),
        }
        if winner is not None:
            back = snaps[s0]  # the SOM the return's first event met (after a novelty memory's writes)
            e_left, e_back = snaps[left]["efficacy"], back.get("efficacy_met", back["efficacy"])
            w_left, w_back = snaps[left]["weights"], back.get("weights_met", back["weights"])
            for key in ("eff_left", "eff_return", "moved", "same_winners"):
                cols[key] = np.full(b, np.nan)
            for robot in range(b):
                used = np.unique(winner[last, robot])
                cols["eff_left"][robot] = e_left[robot, used].mean()
                cols["eff_return"][robot] = e_back[robot, used].mean()
                wl = w_left[robot, used]  # labels added since start at 0 in every neuron (curiosity.py)
                wl = np.pad(wl, ((0, 0), (0, w_back.shape[2] - wl.shape[1])))
                moved = np.linalg.norm(w_back[robot, used] - wl, axis=1)
                cols["moved"][robot] = moved.mean()
                cols["same_winners"][robot] = np.isin(winner[ret, robot], used).mean()
        for robot in range(b):
            values = {k: float(v[robot]) for k, v in cols.items()}
            out.append({"robot": robot, "return": s0, "left": left, **values})
    return pd.DataFrame(out)


MEASURES = (
    ("relearn", "relearning (steps)", 0),
    ("novelty_arrival", "novelty, arrival", 3), ("novelty_left", "novelty, left", 3),
    ("novelty_return", "novelty, return", 3),
    ("reward_left", "reward, left", 3), ("reward_return", "reward, return", 3),
    ("q_gap_left", "abs(Q − G), left", 3), ("q_gap_return", "abs(Q − G), return", 3),
    ("q_bias_return", "Q − G, return", 3),
    ("eff_left", "winners' efficacy, left", 3), ("eff_return", "winners' efficacy, return", 3),
    ("moved", "winners' weights moved", 3), ("same_winners", "same winners", 2),
)


def variant_summary(run_dir: str | Path, som: bool = True) -> dict[str, Any]:
    """Per-robot means over the returns of one run, then ``{measure: (mean, ci95, n robots)}``."""
    import pandas as pd

    from curiotorch.analysis.stats import mean_ci

    run = Path(run_dir)
    table = return_table(run, som=som)
    per_robot = table.drop(columns=["return", "left"]).groupby("robot").mean()
    rm = run / "robot_metrics.csv"
    if rm.is_file():
        df = pd.read_csv(rm)
        cols = [c for c in df.columns if c.startswith("relearn_")]
        if cols:
            per_robot["relearn"] = df[cols].mean(axis=1, skipna=True).to_numpy()
    out = {"returns": int(table["return"].nunique()), "robots": int(table["robot"].nunique())}
    if "relearn" in per_robot:
        out["relearn_values"] = per_robot["relearn"].to_numpy()  # for the difference against a baseline
    for key, _, _ in MEASURES:
        if key in per_robot:
            out[key] = mean_ci(per_robot[key].to_numpy())
    return out


def markdown(summaries: dict[str, dict[str, Any]], baseline: str | None = None) -> str:
    """One table: a row per measure, a column per variant (mean ± 95 % CI over robots).

    With ``baseline`` (a variant's name), a row under relearning gives each variant's difference from it:
    mean ± the 95 % Welch interval over the robots' relearning times (0 inside the interval: no
    difference shown)."""
    from curiotorch.analysis.stats import welch_diff

    names = list(summaries)
    lines = ["| measure | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    counts = [f"{s['returns']} × {s['robots']}" for s in summaries.values()]
    lines.append("| returns × robots | " + " | ".join(counts) + " |")
    base = summaries.get(baseline, {}).get("relearn_values") if baseline else None
    for key, label, nd in MEASURES:
        cells = []
        for s in summaries.values():
            m, ci, _ = s.get(key, (math.nan, math.nan, 0))
            if math.isnan(m):
                cells.append("–")
            else:
                cells.append(f"{m:.{nd}f}" if math.isnan(ci) else f"{m:.{nd}f} ± {ci:.{nd}f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        if key == "relearn" and base is not None:
            cells = []
            for name, s in summaries.items():
                vals = s.get("relearn_values")
                if name == baseline or vals is None:
                    cells.append("–")
                    continue
                d, half, _ = welch_diff(vals, base)
                text = f"{d:+.0f}" if math.isnan(half) else f"{d:+.0f} ± {half:.0f}"
                cells.append("–" if math.isnan(d) else text)
            lines.append(f"| relearning − {baseline} (Welch) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m curiotorch.analysis.memory",
                                     description="What differs when a robot returns to a structure.")
    parser.add_argument("path", help="a run folder, or a sweep folder of runs, with a full trace")
    parser.add_argument("--no-som", action="store_true", help="skip the replay (no SOM columns)")
    args = parser.parse_args(argv)
    path = Path(args.path)
    runs = finished_runs(path)
    if not runs:
        print(f"error: {path} holds no finished run folder", file=sys.stderr)
        return 2
    groups: dict[str, list[Path]] = {}
    for p in runs:
        groups.setdefault(p.name.split("-")[0], []).append(p)
    try:
        for group, members in groups.items():
            summaries = {p.name: variant_summary(p, som=not args.no_som) for p in members}
            print(f"\n{group}:\n" + markdown(summaries, group if group in summaries else None))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
