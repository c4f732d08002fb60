"""Attention focus statistics (paper §3.1): action shares, entropy and configuration phases.

Actions are integer indices into the env's action slots; ``-1`` marks "no action" and is ignored.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np


def window_histograms(actions: np.ndarray, n_actions: int, window: int = 200) -> np.ndarray:
    """Histogram of actions per window of ``window`` steps (paper §3.1).

    ``actions`` is ``[T]`` or ``[T, B]`` (int). Returns counts ``[W, M]`` or ``[B, W, M]`` with
    ``W = ceil(T / window)``; the last window may be partial (its counts are not rescaled).
    """
    if window <= 0:
        raise ValueError(f"window must be positive, got {window}")
    a = np.asarray(actions, dtype=np.int64)
    single = a.ndim == 1
    if single:
        a = a[:, None]
    t, b = a.shape
    w = max(math.ceil(t / window), 1) if t else 0
    counts = np.zeros((b, w, n_actions), dtype=np.int64)
    if t:
        valid = (a >= 0) & (a < n_actions)
        win = np.broadcast_to((np.arange(t) // window)[:, None], a.shape)
        rob = np.broadcast_to(np.arange(b)[None, :], a.shape)
        flat = (rob[valid] * w + win[valid]) * n_actions + a[valid]
        counts = np.bincount(flat, minlength=b * w * n_actions).reshape(b, w, n_actions)
    return counts[0] if single else counts


def shares(counts: np.ndarray) -> np.ndarray:
    """Normalise counts over the last axis to shares (0 where a row is empty)."""
    c = np.asarray(counts, dtype=np.float64)
    total = c.sum(-1, keepdims=True)
    return np.divide(c, total, out=np.zeros_like(c), where=total > 0)


def entropy_bits(counts: np.ndarray) -> np.ndarray:
    """Shannon entropy (bits) of the action distribution over the last axis: 0 = a single focus."""
    p = shares(counts)
    logp = np.log2(p, out=np.zeros_like(p), where=p > 0)
    return 0.0 - (p * logp).sum(-1)  # 0.0 − x, not −x: no "-0.00 bits" for a single focus


def phases(configuration: np.ndarray, actions: np.ndarray, n_actions: int) -> list[dict]:
    """Split one robot's run into configuration phases (constant ``configuration``) with attention stats.

    Returns one dict per phase: ``start``/``end`` (steps, end exclusive), ``configuration`` (index),
    ``counts`` (per action slot), ``shares``, ``entropy`` (bits) and ``focus`` (most chosen action slot).
    """
    conf = np.asarray(configuration, dtype=np.int64)
    act = np.asarray(actions, dtype=np.int64)
    if conf.size == 0:
        return []
    cuts = np.flatnonzero(conf[1:] != conf[:-1]) + 1
    bounds = [0, *cuts.tolist(), conf.size]
    out = []
    for s, e in itertools.pairwise(bounds):
        a = act[s:e]
        a = a[(a >= 0) & (a < n_actions)]
        counts = np.bincount(a, minlength=n_actions)
        out.append(
            {
                "start": s,
                "end": e,
                "configuration": int(conf[s]),
                "counts": counts.tolist(),
                "shares": shares(counts).round(6).tolist(),
                "entropy": round(float(entropy_bits(counts)), 6),
                "focus": int(counts.argmax()) if counts.sum() else -1,
            }
        )
    return out


def reconfiguration_steps(configuration: np.ndarray) -> list[int]:
    """Steps at which a robot's configuration index changes (the first step of each new configuration)."""
    conf = np.asarray(configuration, dtype=np.int64)
    return (np.flatnonzero(conf[1:] != conf[:-1]) + 1).tolist()


def summary_paragraph(
    phase_list: list[dict], action_names: list[str], config_names: dict[int, str], robot: int | None = None
) -> str:
    """One paragraph: where attention went in each configuration phase (the paper's reading of Fig. 6)."""
    who = "The robot" if robot is None else f"Robot {robot}"
    parts = []
    for i, ph in enumerate(phase_list, 1):
        sh = ph["shares"]
        order = sorted(range(len(sh)), key=lambda k: -sh[k])
        top = [f"{action_names[k]} {100 * sh[k]:.0f}%" for k in order[:3] if sh[k] > 0]
        name = config_names.get(ph["configuration"], str(ph["configuration"]))
        parts.append(
            f"phase {i} (steps {ph['start']}–{ph['end'] - 1}, {name}): {', '.join(top) or 'no actions'}, "
            f"entropy {ph['entropy']:.2f} bits"
        )
    return f"{who} went through {len(phase_list)} configuration phase(s): " + "; ".join(parts) + "."


def describe(meta: dict[str, Any]) -> dict[int, str]:
    """Configuration names from metrics.json (keys are strings in JSON)."""
    return {int(k): v for k, v in meta.get("configurations", {}).items()}
