"""Why the simulated arm's attention differs from the paper's Figure 6 (§4.2): ``python -m
curiotorch.analysis.fidelity runs/<name>``.

A run's saved trace rows (``checkpoints/trace/seg-*.pt``: the normalised sensations, actions, novelty,
reward, Q-values of every step) are replayed through a fresh agent built from the run's ``config.yaml``. The
agent is deterministic given its sensations and seeds, so the replay repeats the run's actions exactly
(checked) and exposes what the trace does not hold: each step's SOM winner and the perceptron's weights.
From these come the tables and figures of docs/fidelity.md:

* attention per period of §4.2 (pooled shares and each robot's focus);
* what each action does after the second motor is added: the next event's novelty and reward, and which
  labels change, for the arm at rest and the arm moving;
* novelty as a function of how often the winning SOM neuron has won lately (its recent win share), and
  where that puts each kind of event on the Wundt curve;
* the Q-values per action and the perceptron's weights per label (what a linear Q over sensations holds).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from curiotorch.analysis.runs import Run, load_run

PERIODS = ((0, 2000), (2000, 4000), (4000, 4500), (4500, 6000), (6000, 10000))  # as §4.2 reads Figure 6


# ---------------------------------------------------------------------------------------------- replay
@dataclass
class Replay:
    """What the replay exposes: each step's SOM winner ``[T, B]`` and weight snapshots ``{step: [B, L, M]}``.

    ``labels``/``actions`` are the agent's vocabularies (the weight matrix's row and column names).
    """

    winner: np.ndarray
    weights: dict[int, np.ndarray] = field(default_factory=dict)
    labels: list[str] = field(default_factory=list)
    actions: list[str] = field(default_factory=list)


def available_actions(run: Run) -> np.ndarray:
    """Bool ``[T, B, M]``: the action slots of each step's attached motors (from the configuration names)."""
    names = {int(k): v.split("+") for k, v in run.metrics["configurations"].items()}
    motors = sorted({m for mods in names.values() for m in mods if m.startswith("motor")})
    per_conf = np.zeros((max(names) + 1, len(run.actions)), dtype=bool)
    for c, mods in names.items():
        for j, m in enumerate(motors):  # three action slots per motor, in catalogue order
            per_conf[c, 3 * j : 3 * j + 3] = m in mods
    return per_conf[run.rows["configuration"]]


def replay(run: Run, every: int = 100) -> Replay:
    """Replay the run's sensations through a fresh agent; check the actions; keep winners and weights.

    Weights are kept every ``every`` steps, at each reconfiguration step and at the end (``weights[t]``: after
    the first t steps).
    """
    from curiotorch.train import agent_kwargs, make_agent

    rows = run.rows
    t_steps, b = rows["action"].shape
    if agent_kwargs(run.cfg)["batch_size"] != b:
        raise ValueError(f"{run.path}: config batch_size differs from the trace's {b} robots")
    agent = make_agent(run.cfg)
    avail = available_actions(run)
    labels, names = run.slot_labels, run.actions
    winner = np.empty((t_steps, b), dtype=np.int64)
    keep = set(run.reconfigurations)
    out = Replay(winner)
    for t in range(t_steps):
        res = agent.step(
            torch.from_numpy(rows["sensation"][t]),
            torch.from_numpy(rows["present"][t]),
            labels,
            torch.from_numpy(avail[t]),
            names,
        )
        if not np.array_equal(res.action.numpy(), rows["action"][t]):
            raise ValueError(f"{run.path}: the replay chose other actions than the run at step {t}")
        winner[t] = res.winner.numpy()
        if (t + 1) % every == 0 or t == t_steps - 1 or t + 1 in keep:
            out.weights[t + 1] = agent.network.weight.detach().numpy().copy()
    out.labels, out.actions = list(agent.labels), list(agent.actions)
    return out


# ---------------------------------------------------------------------------------------------- habituation
def _curiosity_params(cfg) -> SimpleNamespace:
    """The HSOM's and the motivation's parameters of a run (τ, β, N0, the Wundt curve's; docs/agent.md)."""
    from omegaconf import OmegaConf

    merged: dict = {}
    for group in ("agent", "motivation", "novelty"):  # run folders of older versions keep them under agent
        if group in cfg:
            merged.update(OmegaConf.to_container(cfg[group], resolve=True))
    return SimpleNamespace(**merged)


def periodic_novelty(k: np.ndarray | float, tau: float, beta: float, n0: float = 1.0) -> np.ndarray:
    """Novelty of an event whose SOM neuron wins every ``k`` steps, in the periodic steady state.

    The winner's efficacy before its habituation step, when τ dN/dt = β[N0 − N] − S (Euler, one step per
    agent step; docs/equations.md) alternates one stimulated step with k − 1 unstimulated ones:
    N* = N0 − d^(k−1) / (τ (1 − d^k)), d = 1 − β/τ. k = 1 gives the floor N0 − 1/β, k → ∞ gives N0.
    """
    k = np.asarray(k, dtype=np.float64)
    d = 1.0 - beta / tau
    return n0 - d ** (k - 1) / (tau * (1.0 - d**k))


def recent_win_share(winner: np.ndarray, tau: float, beta: float) -> np.ndarray:
    """Each step's winner's discounted share of the earlier steps it won, ρ(t) (``[T, B]``).

    ρ(t) = (1 − d) Σ_{s<t} d^(t−1−s) [winner(s) = winner(t)], d = 1 − β/τ: the share of the last ≈ τ/β steps
    (13.6 with the paper's τ, β) on which this event's neuron won, recent steps weighted most. Unrolling the
    habituation recurrence from N0 gives the winner's efficacy exactly: N(t) = N0 − ρ(t)/β. So an event's
    novelty says nothing but how often its neuron has won lately.
    """
    t_steps, b = winner.shape
    d = 1.0 - beta / tau
    k_max = int(winner.max()) + 1 if winner.size else 0
    count = np.zeros((b, k_max))  # Σ_{s<t} d^(t−1−s) [winner(s) = i], per robot and neuron
    rob = np.arange(b)
    out = np.empty((t_steps, b))
    for t in range(t_steps):
        out[t] = (1.0 - d) * count[rob, winner[t]]
        count *= d
        count[rob, winner[t]] += 1.0
    return out


def wundt_of(run: Run, novelty: np.ndarray) -> np.ndarray:
    """The run's Wundt curve applied to ``novelty`` (numpy in, numpy out)."""
    from curiotorch.curiosity import wundt

    a = _curiosity_params(run.cfg)
    return wundt(
        torch.as_tensor(np.asarray(novelty, dtype=np.float64)),
        a.f_plus_max,
        a.f_minus_max,
        a.rho_plus,
        a.rho_minus,
        a.f_plus_min,
        a.f_minus_min,
        a.novelty_scale,
    ).numpy()


# ---------------------------------------------------------------------------------------------- tables
def attention_table(run: Run) -> list[dict]:
    """Per §4.2 period: pooled action shares and how many robots have each action as their focus."""
    act = run.rows["action"]
    m = len(run.actions)
    out = []
    for s, e in PERIODS:
        a = act[s:e]
        if not a.size:
            continue
        counts = np.stack([(a == j).sum(0) for j in range(m)], 1)  # [B, M]
        focus = np.bincount(counts.argmax(1), minlength=m)
        pooled = counts.sum(0) / max(counts.sum(), 1)
        out.append({"steps": f"{s}–{e}", "pooled": pooled, "focus": focus})
    return out


def _next(rows_t: np.ndarray) -> np.ndarray:
    """Row t+1 aligned to row t (NaN at the end): the consequence of the action chosen at t."""
    out = np.full(rows_t.shape, np.nan)
    out[:-1] = rows_t[1:]
    return out


def action_effects(run: Run, start: int = 4000, end: int | None = None) -> list[dict]:
    """What each action chosen in ``[start, end)`` led to, split by the arm's state when it was chosen.

    For action a at step t (state: ``mov5`` at t, 1 = the arm is moving): the share of choices, the novelty
    and reward of the next event E(t+1) = S(t+1) − S(t), and the mean |E(t+1)| per label.
    """
    rows, li = run.rows, run.label_index
    sens = np.where(rows["present"], rows["sensation"], np.nan)
    event = np.abs(np.diff(sens, axis=0, append=np.nan))  # |E(t+1)| at row t
    nov, rew = _next(rows["novelty"].astype(np.float64)), _next(rows["reward"].astype(np.float64))
    end = rows["action"].shape[0] - 1 if end is None else min(end, rows["action"].shape[0] - 1)
    sl = slice(start, end)
    act, moving = rows["action"][sl], sens[sl, :, li["mov5"]] > 0.5
    out = []
    for state, mask in (("arm at rest", ~moving), ("arm moving", moving)):
        n_state = int(mask.sum())
        for j, name in enumerate(run.actions):
            sel = mask & (act == j)
            n = int(sel.sum())
            row = {
                "state": state,
                "action": name,
                "share": n / max(n_state, 1),
                "n": n,
                "novelty": float(np.nanmean(nov[sl][sel])) if n else float("nan"),
                "reward": float(np.nanmean(rew[sl][sel])) if n else float("nan"),
                "change": {
                    lab: float(np.nanmean(event[sl, :, i][sel])) if n else float("nan")
                    for lab, i in li.items()
                    if not np.isnan(event[sl, :, i]).all()
                },
            }
            out.append(row)
    return out


def _event_masks(run: Run, start: int, end: int | None = None) -> list[tuple[str, np.ndarray]]:
    """Bool ``[T', B]`` masks of event kinds over rows ``max(start, 1)..end`` (see :func:`event_classes`)."""
    rows, li = run.rows, run.label_index
    sens = np.where(rows["present"], rows["sensation"], np.nan)
    end = rows["action"].shape[0] if end is None else end
    e = np.diff(sens[max(start, 1) - 1 : end], axis=0)  # E(t) for t in max(start, 1)..end−1
    d4, d5 = np.nan_to_num(e[:, :, li["mov4"]]), np.nan_to_num(e[:, :, li["mov5"]])
    wrap = np.abs(np.nan_to_num(e[:, :, li["degs"]])) > 0.5
    return [
        ("no motor flag flips", (d4 == 0) & (d5 == 0) & ~wrap),
        ("motor 1 starts or stops", (d4 != 0) & (d5 == 0)),
        ("arm starts (mov5 +1)", d5 > 0),
        ("arm stops (mov5 −1)", d5 < 0),
        ("compass passes north", wrap & (d4 == 0) & (d5 == 0)),
    ]


def event_classes(run: Run, rep: Replay, start: int = 4000, end: int | None = None) -> list[dict]:
    """Events of ``[start, end)`` by which motor flags flip, with novelty, reward and the neuron's win share.

    Kinds: the signs of E(mov4) and E(mov5) (a motor starting +1, stopping −1), and a compass wrap-around
    (|E(degs)| > 0.5: the heading passed north, 359 → 0, a full-range jump of the difference).
    """
    rows = run.rows
    end = rows["action"].shape[0] if end is None else end
    sl = slice(max(start, 1), end)
    a = _curiosity_params(run.cfg)
    rho = recent_win_share(rep.winner, a.tau, a.beta)[sl]
    nov, rew, win = rows["novelty"][sl], rows["reward"][sl], rep.winner[sl]
    out = []
    for name, mask in _event_masks(run, start, end):
        n = int(mask.sum())
        out.append(
            {
                "event": name,
                "share": n / nov.size,
                "novelty": float(nov[mask].mean()) if n else float("nan"),
                "reward": float(rew[mask].mean()) if n else float("nan"),
                "win_share": float(rho[mask].mean()) if n else float("nan"),
                "rewarding": float((rew[mask] > 0.5).mean()) if n else float("nan"),
                "neurons": float(
                    np.mean([len(np.unique(win[:, r][mask[:, r]])) for r in range(mask.shape[1])])
                ),
            }
        )
    return out


WIN_SHARE_BINS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)


def win_share_table(run: Run, rep: Replay, start: int = 4000) -> list[dict]:
    """Events of steps ``start``.. binned by their neuron's recent win share ρ: novelty (measured and
    N0 − ρ/β) and reward."""
    a = _curiosity_params(run.cfg)
    rho = recent_win_share(rep.winner, a.tau, a.beta)[start:]
    nov, rew = run.rows["novelty"][start:], run.rows["reward"][start:]
    out = []
    for lo, hi in itertools.pairwise(WIN_SHARE_BINS):
        sel = (rho >= lo) & ((rho < hi) | (hi == WIN_SHARE_BINS[-1]))
        n = int(sel.sum())
        out.append(
            {
                "bin": f"{lo:.2f}–{hi:.2f}",
                "share": n / rho.size,
                "novelty": float(nov[sel].mean()) if n else float("nan"),
                "predicted": float((a.n0 - rho[sel] / a.beta).mean()) if n else float("nan"),
                "reward": float(rew[sel].mean()) if n else float("nan"),
            }
        )
    return out


def q_table(run: Run, start: int, end: int) -> list[dict]:
    """Mean Q(S(t), a) per action in ``[start, end)``, arm at rest and moving; how often a is greedy."""
    rows, li = run.rows, run.label_index
    q = rows["q"][start:end].astype(np.float64)
    moving = rows["sensation"][start:end, :, li["mov5"]] > 0.5
    best = np.nanargmax(np.where(np.isnan(q), -np.inf, q), axis=2)
    out = []
    for j, name in enumerate(run.actions):
        qa = q[:, :, j]
        out.append(
            {
                "action": name,
                "q_rest": float(np.nanmean(qa[~moving])),
                "q_moving": float(np.nanmean(qa[moving])),
                "greedy_rest": float((best[~moving] == j).mean()),
                "greedy_moving": float((best[moving] == j).mean()),
            }
        )
    return out


def weight_table(run: Run, rep: Replay, step: int) -> dict:
    """The perceptron's weights at ``step`` (mean over robots, ``[L, M]``) and each label's contribution
    ½·s_n·w_na to Q(S, a) = ½ + ½ Σ_n s_n w_na for the mean sensation with the arm at rest and moving."""
    w = rep.weights[step]  # [B, L, M]
    rows, li = run.rows, run.label_index
    lo = max(0, step - 1000)
    s = rows["sensation"][lo:step].astype(np.float64) * rows["present"][lo:step]
    moving = s[:, :, li["mov5"]] > 0.5
    labels = rep.labels[: w.shape[1]]  # the vocabulary at ``step`` (later labels had no neuron yet)
    slots = [li[lab] for lab in labels]
    mean_w = w.mean(0)
    contrib = {}
    for state, mask in (("rest", ~moving), ("moving", moving)):
        # per robot: that robot's mean sensation in this state times its own weights
        c = np.full((w.shape[0], len(slots), w.shape[2]), np.nan)
        for r in range(w.shape[0]):
            if mask[:, r].any():
                c[r] = 0.5 * s[:, r][mask[:, r]][:, slots].mean(0)[:, None] * w[r]
        contrib[state] = np.nanmean(c, 0)
    return {"labels": labels, "actions": rep.actions[: w.shape[2]], "weights": mean_w, "contrib": contrib}


# ---------------------------------------------------------------------------------------------- markdown
def _f(v: float, nd: int = 3) -> str:
    return "–" if v != v else f"{v:.{nd}f}"


def attention_markdown(run: Run) -> str:
    """The attention-per-period table (pooled shares, each robot's focus) as markdown."""
    names = run.actions
    lines: list[str] = []
    lines += ["## Attention per period (pooled share %; robots with that action as focus)", ""]
    lines += ["| steps | " + " | ".join(names) + " | focus (robots) |", "|---|" + "---|" * (len(names) + 1)]
    for row in attention_table(run):
        focus = ", ".join(
            f"{names[j]} {n}" for j, n in sorted(enumerate(row["focus"]), key=lambda x: -x[1]) if n
        )
        lines.append(
            f"| {row['steps']} | " + " | ".join(f"{100 * p:.0f}" for p in row["pooled"]) + f" | {focus} |"
        )
    return "\n".join(lines)


def markdown(run: Run, rep: Replay) -> str:
    """All tables as markdown (what docs/fidelity.md quotes)."""
    b = run.rows["action"].shape[1]
    lines = [f"# Fidelity tables of {run.path} ({b} robots)", ""]
    lines.append(attention_markdown(run))
    spans = run.spans_after("motor2")
    m2, t_end = spans[0][0], spans[-1][1]
    for start, end in spans:
        eff = action_effects(run, start, end)
        labs = [lab for lab in ("degs", "mov4", "xa", "za", "mov5", "ad1") if lab in eff[0]["change"]]
        lines += [
            "",
            f"## What each action led to, steps {start}–{end} (the next event's novelty, reward, mean |E|)",
            "",
            "| state | action | share of choices | novelty | reward | "
            + " | ".join(f"\\|E {lab}\\|" for lab in labs)
            + " |",
            "|---|---|---|---|---|" + "---|" * len(labs),
        ]
        for r in eff:
            lines.append(
                f"| {r['state']} | {r['action']} | {100 * r['share']:.1f} % | {_f(r['novelty'])} | "
                f"{_f(r['reward'])} | "
                + " | ".join(_f(r["change"].get(lab, float("nan"))) for lab in labs)
                + " |"
            )
    lines += [
        "",
        f"## Event classes, steps {m2}–{t_end}",
        "",
        "| event | share of events | novelty | reward | share with R > 0.5 | neuron's recent win share ρ | "
        "neurons per robot |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in event_classes(run, rep, m2):
        lines.append(
            f"| {r['event']} | {100 * r['share']:.1f} % | {_f(r['novelty'])} | {_f(r['reward'])} | "
            f"{100 * r['rewarding']:.0f} % | {_f(r['win_share'])} | {_f(r['neurons'], 1)} |"
        )
    lines += [
        "",
        f"## Novelty by the winner's recent win share ρ, steps {m2}–{t_end}",
        "",
        "| ρ | share of events | novelty (measured) | N0 − ρ/β | reward |",
        "|---|---|---|---|---|",
    ]
    for r in win_share_table(run, rep, m2):
        lines.append(
            f"| {r['bin']} | {100 * r['share']:.1f} % | {_f(r['novelty'])} | {_f(r['predicted'])} | "
            f"{_f(r['reward'])} |"
        )
    for start, end in spans:
        lines += [
            "",
            f"## Q-values, steps {start}–{end}",
            "",
            "| action | Q arm at rest | Q arm moving | greedy at rest | greedy moving |",
            "|---|---|---|---|---|",
        ]
        for r in q_table(run, start, end):
            lines.append(
                f"| {r['action']} | {_f(r['q_rest'], 2)} | {_f(r['q_moving'], 2)} | "
                f"{100 * r['greedy_rest']:.0f} % | {100 * r['greedy_moving']:.0f} % |"
            )
    for step in (spans[0][1], int(run.metrics["steps"])):
        if step not in rep.weights:
            continue
        wt = weight_table(run, rep, step)
        acts = wt["actions"]
        lines += [
            "",
            f"## Perceptron weights at step {step} (mean over robots) and ½·s·w for the mean sensation",
            "",
            "| label | "
            + " | ".join(f"w {a}" for a in acts)
            + " | "
            + " | ".join(f"rest {a}" for a in acts)
            + " | "
            + " | ".join(f"moving {a}" for a in acts)
            + " |",
            "|---|" + "---|" * (3 * len(acts)),
        ]
        for i, lab in enumerate(wt["labels"]):
            lines.append(
                f"| {lab} | "
                + " | ".join(_f(v, 2) for v in wt["weights"][i])
                + " | "
                + " | ".join(_f(v, 2) for v in wt["contrib"]["rest"][i])
                + " | "
                + " | ".join(_f(v, 2) for v in wt["contrib"]["moving"][i])
                + " |"
            )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------- sensitivity
def run_statements(path: str | Path, loose: bool = False) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The Figure 6 statements (curiotorch.analysis.metrics; 1.0 / 0.0 / NaN where a robot never reached
    the span) per robot of a run, ``all`` (every statement holds; NaN if one is undecided), and two
    attention figures: ``a6_focus`` (share of robots whose focus over 6000–10000 is A6) and ``a45_share``
    (pooled share of A4 and A5 over 4500–10000). ``loose``: the looser readings instead of the statements
    (and no ``all``)."""
    from curiotorch.analysis.metrics import figure6_statements, looser_readings
    from curiotorch.analysis.metrics import load_run as load_arrays

    data = load_arrays(path)
    meta, act = data["meta"], data["action"]
    names = list(meta["actions"])
    recon = sorted({s for r in meta["reconfiguration_steps"] for s in r})
    reading = looser_readings if loose else figure6_statements
    st = reading(act, names, recon, int(meta.get("window", 200)))
    if not loose:
        vals = np.stack(list(st.values()))
        st["all"] = np.where(np.isnan(vals).any(0), np.nan, (vals == 1).all(0).astype(float))
    late = act[6000:]
    counts = np.stack([(late == j).sum(0) for j in range(len(names))], 1)
    after = act[4500:]
    extra = {
        "a6_focus": float((counts.argmax(1) == names.index("A6")).mean())
        if "A6" in names and late.size
        else float("nan"),
        "a45_share": float(np.isin(after, [names.index(x) for x in ("A4", "A5") if x in names]).mean())
        if after.size
        else float("nan"),
    }
    return st, extra


def sensitivity_markdown(runs: Sequence[tuple[str, str | Path]], loose: bool = False) -> str:
    """One row per (variant name, run folder): for each Figure 6 statement, robots for which it holds
    (k/n, n = the robots that reached its span, and the 95 % Wilson interval of the share); the mean number
    of the statements a robot meets (± the 95 % t interval's half-width); the A6 focus share and the A4+A5
    share. ``loose``: the looser readings (:func:`curiotorch.analysis.metrics.looser_readings`) instead."""
    from curiotorch.analysis.stats import mean_ci, wilson

    rows, keys = [], None
    for name, path in runs:
        st, extra = run_statements(path, loose)
        keys = keys or [k for k in st if k != "all"] + ([] if loose else ["all"])
        rows.append((name, st, extra))
    if not rows:
        return ""
    stated = [k for k in keys if k != "all"]
    met_head = "readings met" if loose else "statements met"
    head = (
        "| variant | " + " | ".join(keys) + f" | {met_head} (of {len(stated)}) | A6 focus 6000–10000 | "
        "A4+A5 share 4500–10000 |"
    )
    lines = [head, "|---|" + "---|" * (len(keys) + 3)]
    for name, st, extra in rows:
        cells = []
        for k in keys:
            v = st.get(k, np.zeros(0))
            v = v[~np.isnan(v)]
            if v.size == 0:
                cells.append("–")
                continue
            _, lo, hi = wilson(int(v.sum()), v.size)
            cells.append(f"{int(v.sum())}/{v.size} ({100 * lo:.0f}–{100 * hi:.0f} %)")
        met = np.nansum([st[k] for k in stated if k in st], axis=0)
        mean, half, _ = mean_ci(met)
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {mean:.2f} ± {half:.2f} | {100 * extra['a6_focus']:.0f} %"
            + f" | {100 * extra['a45_share']:.1f} % |"
        )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------- figures
def _figure(w: float = 8, h: float = 3.6):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout="constrained")


ACTION_COLOURS = {
    "A1": "tab:blue",
    "A2": "tab:cyan",
    "A3": "tab:gray",
    "A4": "tab:red",
    "A5": "tab:orange",
    "A6": "tab:green",
}


def figures(run: Run, rep: Replay, out: Path, prefix: str = "fidelity-") -> list[Path]:
    """Write the figures of docs/fidelity.md into ``out``: attention, wundt, winshare, q."""
    from curiotorch.analysis.attention import window_histograms
    from curiotorch.analysis.bifurcation import figure, save

    out.mkdir(parents=True, exist_ok=True)
    rows, names = run.rows, run.actions
    b = rows["action"].shape[1]
    steps = rows["action"].shape[0]
    recon = run.reconfigurations
    a = _curiosity_params(run.cfg)
    m2 = run.spans_after("motor2")[0][0]
    paths = []

    counts = window_histograms(rows["action"], len(names), 200).sum(0)
    fig = figure(counts, names, 200, recon, f"all {b} robots pooled", steps)
    paths.append(save(fig, out / f"{prefix}attention.png"))

    # the Wundt curve, the periodic steady states N*(k), and the events after each action from the rest state
    fig = _figure()
    ax = fig.add_subplot()
    n = np.linspace(0, 1, 401)
    ax.plot(n, wundt_of(run, n), color="black", label="Wundt curve R(N)")
    ks = np.arange(1, 11)
    ns = periodic_novelty(ks, a.tau, a.beta, a.n0)
    ax.scatter(ns, wundt_of(run, ns), color="black", marker="|", s=200, zorder=3)
    for k, x, y in zip(ks, ns, wundt_of(run, ns), strict=True):
        if k <= 6 or k == 10:
            ax.annotate(
                f"k={k}", (x, y), textcoords="offset points", xytext=(-10 if k == 10 else 3, 6), fontsize=7
            )
    for r in action_effects(run, m2):
        if r["n"] == 0:
            continue
        marker = "o" if r["state"] == "arm at rest" else "s"
        ax.scatter(
            r["novelty"],
            r["reward"],
            color=ACTION_COLOURS.get(r["action"], "k"),
            marker=marker,
            s=50,
            label=f"{r['action']} ({r['state']})",
            zorder=4,
            edgecolors="black",
            linewidths=0.5,
        )
    ax.set_xlabel("novelty N of the next event (winner's efficacy)")
    ax.set_ylabel("reward R")
    ax.set_title(
        f"After step {m2}: mean novelty and reward of the event each action leads to;\n"
        "ticks: a neuron winning every k steps (periodic steady state)",
        fontsize=9,
    )
    ax.legend(fontsize=6.5, ncol=2, loc="upper left")
    paths.append(save(fig, out / f"{prefix}wundt.png"))

    # how often each kind of event's neuron has won lately, and the reward that share gives
    rho = recent_win_share(rep.winner, a.tau, a.beta)
    fig = _figure(8, 3.6)
    ax = fig.add_subplot()
    masks = _event_masks(run, m2)
    bins = np.linspace(0, 1, 41)
    colours = ("tab:blue", "tab:purple", "tab:red", "tab:green", "tab:olive")
    for (name, mask), colour in zip(masks, colours, strict=True):
        if mask.any():
            ax.hist(
                rho[max(m2, 1) :][mask],
                bins=bins,
                density=True,
                histtype="step",
                linewidth=1.5,
                color=colour,
                label=f"{name} ({100 * mask.mean():.1f} %)",
            )
    ax.set_xlabel("ρ: recent win share of the event's SOM neuron (novelty N = 1 − ρ/β)")
    ax.set_ylabel("density of events")
    ax.set_yscale("log")
    ax2 = ax.twinx()
    r = np.linspace(0, 1, 201)
    ax2.plot(r, wundt_of(run, a.n0 - r / a.beta), color="black", linestyle="--", label="reward R(1 − ρ/β)")
    ax2.set_ylabel("reward")
    ax2.set_ylim(0, 1.05)
    ax.legend(fontsize=7, loc="upper right")
    ax2.legend(fontsize=7, loc="upper center")
    ax.set_title(
        f"Events after step {m2} by kind: an event is rewarding only if its neuron won on "
        "≈ 25–80 % of the last ≈ 14 steps",
        fontsize=9,
    )
    paths.append(save(fig, out / f"{prefix}winshare.png"))

    # Q-values and the next event's reward per action over time (means over robots per 200-step window)
    win = 200
    t_w = np.arange(0, steps, win)
    fig = _figure(8, 5.2)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    rew_next = _next(rows["reward"].astype(np.float64))
    for j, name in enumerate(names):
        q = rows["q"][:, :, j].astype(np.float64)
        qm = [np.nanmean(q[s : s + win]) if np.isfinite(q[s : s + win]).any() else np.nan for s in t_w]
        ax1.plot(t_w + win / 2, qm, color=ACTION_COLOURS.get(name, "k"), label=name)
        chosen = rows["action"] == j
        rm = [
            np.nanmean(rew_next[s : s + win][chosen[s : s + win]]) if chosen[s : s + win].any() else np.nan
            for s in t_w
        ]
        ax2.plot(t_w + win / 2, rm, color=ACTION_COLOURS.get(name, "k"), label=name)
    for ax in (ax1, ax2):
        for s in recon:
            ax.axvline(s, color="black", linestyle=":", linewidth=0.8)
    ax1.set_ylabel("mean Q(S, a)")
    ax1.legend(fontsize=7, ncol=6, loc="lower right")
    ax1.set_title(
        f"Q-values and the reward that follows each action ({b} robots, {win}-step windows)", fontsize=9
    )
    ax2.set_ylabel("mean R(t+1) after a")
    ax2.set_xlabel("time (steps)")
    paths.append(save(fig, out / f"{prefix}q.png"))
    return paths


# ---------------------------------------------------------------------------------------------- command line
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m curiotorch.analysis.fidelity",
        description="Tables and figures of docs/fidelity.md from a run folder (needs logging.trace=true).",
    )
    parser.add_argument("run", nargs="+", help="run folder, e.g. runs/<name> (with --statements: several)")
    parser.add_argument("--images", default=None, help="folder for the figures (default: <run>/fidelity)")
    parser.add_argument(
        "--statements",
        action="store_true",
        help="only the Figure 6 statements table, one row per run folder (NAME=FOLDER names a row)",
    )
    parser.add_argument("--loose", action="store_true",
                        help="with --statements: the looser readings of Figure 6 instead (docs/ablate.md)")
    args = parser.parse_args(argv)
    if args.statements:
        pairs = [r.split("=", 1) if "=" in r else (Path(r).name, r) for r in args.run]
        try:
            print(sensitivity_markdown([(n, p) for n, p in pairs], args.loose), end="")
        except (FileNotFoundError, KeyError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    if len(args.run) != 1:
        parser.error("give one run folder (several only with --statements)")
    args.run = args.run[0]
    try:
        run = load_run(args.run)
        if "sensation" not in run.rows:
            print(attention_markdown(run))
            print(f"({run.path} has a light trace: run with logging.trace=true for the other tables)")
            return 0
        rep = replay(run)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = markdown(run, rep)
    out = Path(args.images) if args.images else run.path / "fidelity"
    paths = figures(run, rep, out)
    (run.path / "fidelity.md").write_text(text)
    print(text)
    for p in [run.path / "fidelity.md", *paths]:
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
