"""Behaviour metrics of a run, per robot and per configuration phase (paper §3.1, §4.2, §5.1; docs/ablate.md).

``python -m curiotorch.analysis.metrics runs/<name>`` reads any run folder and writes
``robot_metrics.csv`` (one row per robot) and ``window_shares.csv`` (one row per robot and window) into it,
printing the main columns. The functions below work on plain arrays so that they can be checked against
hand-made traces: actions are ``[T, B]`` integer slot indices (``-1`` = no action, ignored), configurations
``[T, B]`` integer indices, TD errors ``[T, B]`` (NaN where undefined), Q values ``[T, B, M]`` (NaN where
an action is unavailable).

The operational definitions (all in steps; ``window`` = 200 as in the paper's Figure 6):

* **window shares / entropy / focus**: windows on the grid ``[k·w, (k+1)·w)``; share = count / actions in the
  window; entropy in bits; focus = the action with the largest count (lowest index on ties), -1 if empty.
  ``window_entropy`` is the mean over the non-empty full windows (an empty window has no distribution).
* **dwell**: lengths (in steps, ``windows × w``) of maximal runs of consecutive windows with the same focus;
  empty windows are dropped first (A1, empty, A1 is one run of two windows and no switch).
* **shift latency** after a reconfiguration at ``s`` that makes actions newly available: windows
  ``[s + k·w, s + (k+1)·w)`` up to the next reconfiguration; latency = ``k·w`` for the first window whose
  focus is a newly available action (0 = the first window after the change), NaN if none.
  **focus-change latency**: the same, for the first non-empty window whose focus differs from the focus of
  ``[s - w, s)`` (NaN if that window is empty).
* **boundary divergence**: Jensen–Shannon divergence (bits, in [0, 1]) between the action distributions of
  ``[s - w, s)`` and ``[s, s + w)``, each clamped to its phase (a phase shorter than ``w`` gives a shorter
  window); the baseline ``jsd_within`` is the mean JSD of adjacent grid windows inside a phase; their ratio
  is NaN when the baseline is 0 (every within-phase pair identical) or undefined.
* **Lempel–Ziv complexity**: the LZ76 phrase count ``c`` (Kaspar & Schuster's scheme) of the action sequence
  and its normalised value ``c · log_k(n) / n`` (``k`` distinct actions, ``n`` actions; ≈ 1 for i.i.d.
  uniform choices, → 0 for regular ones).
* **repeated cycles**: spans where a block of ``2 ≤ p ≤ max_period`` actions, not all equal and of minimal
  period ``p``, repeats at least ``min_repeats`` times back to back; ``cycle_share`` = share of steps in such
  spans, ``cycle_count`` = their number.
* **relearning** of a configuration seen before (a revisited structure): ``level`` = mean ``|δ|`` over the
  last ``w`` steps of its first visit; learning (relearning) time = steps from the start of the first
  visit (of the revisit) to the start of the first window of ``w`` steps whose mean ``|δ|`` ≤ ``level``.
* **TD error**: mean ``|δ|``; **Q range**: mean over steps of max − min of Q over the available actions.
* **control of a stimulus** (paper §5.1, "learning to control individual stimuli"): for label ``j`` the sign
  of its change after the action, ``σ_j(t) = sign(S_j(t+1) − S_j(t))`` (0 when ``|change| ≤ tol``; steps
  where the label is absent at t or t+1, or no action was taken, are left out), and per window the mutual
  information ``I(a(t); σ_j(t))`` in bits of the window's counts, less the Miller–Madow bias
  ``(k_a − 1)(k_σ − 1) / (2 n ln 2)`` (``k``: categories seen), at least 0. It is the sum over actions of
  ``P(a)·KL(P(σ | a) ‖ P(σ))``, each action's share (:func:`control_by_action`). A robot *controls* label
  ``j`` over a span when the mean of its windows' information there is at least ``CONTROL_BITS``: its
  actions then predict which way the label moves. A robot that always takes the same action has 0 bits
  however well that action moves the label: the measure needs the actions to vary.
* **strain** (paper §5.1; the limitless arm's ``strainN``, normalised to [0, 1] of the motor's stall torque,
  the largest over the strain labels at each step, NaN where none is present): ``limit_share`` = share of
  the steps with a strain label whose strain exceeds ``STRAIN_AT_LIMIT`` (the arm pushes into a stop),
  ``strain_integral`` = the sum of the strain over the run's steps (stall-torque × steps: one step at full
  stall torque adds 1).
* **fault response** (a fault at ``s`` on a motor with action slots ``K``, from the configuration names'
  ``[module kind]`` suffix, curiotorch/envs/faults.py): ``fault_share_before`` / ``fault_share_after`` =
  share of actions in ``K`` over ``[s − FAULT_SPAN, s)`` / ``[s, s + FAULT_SPAN)`` (NaN for a sensor fault),
  ``fault_latency`` = the focus-change latency at ``s``, ``fault_refocus`` = steps from ``s`` to the start
  of the first ``REFOCUS_WINDOWS`` consecutive windows after ``s`` with one focus (attention settled on
  something again), NaN if it never settles before the run ends.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from curiotorch.analysis.attention import entropy_bits, shares, window_histograms

STRAIN_AT_LIMIT = 0.05  # limit_share: a step whose strain exceeds 5 % of the stall torque is at a limit
FAULT_SPAN = 1000  # fault_share_before/after: steps before and after the fault
REFOCUS_WINDOWS = 3  # fault_refocus: consecutive windows with one focus that count as settled attention


# ---------------------------------------------------------------------------------------------- windows
def window_focus(counts: np.ndarray) -> np.ndarray:
    """Focus (argmax over the last axis, lowest index on ties) of window counts; -1 for an empty window."""
    c = np.asarray(counts)
    return np.where(c.sum(-1) > 0, c.argmax(-1), -1)


def run_lengths(seq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of equal values of a 1-d array: ``(values, starts, lengths)``."""
    s = np.asarray(seq)
    if s.size == 0:
        e = np.zeros(0, np.int64)
        return s[:0], e, e
    cut = np.flatnonzero(s[1:] != s[:-1]) + 1
    starts = np.concatenate([[0], cut])
    lengths = np.diff(np.concatenate([starts, [s.size]]))
    return s[starts], starts, lengths


def dwell_steps(focus: np.ndarray, window: int) -> np.ndarray:
    """Dwell times in steps: runs of equal focus over consecutive windows. Empty windows (focus -1) are
    dropped first: they neither end a run nor count in it (A1, empty, A1 is one run of 2 windows)."""
    f = np.asarray(focus)
    _, _, lengths = run_lengths(f[f >= 0])
    return (lengths * window).astype(np.int64)


def focus_switches(focus: np.ndarray) -> tuple[int, int]:
    """``(switches, returns)``: focus changes between runs, and those back to a focus held earlier. Empty
    windows are dropped first (A1, empty, A1 is no switch)."""
    f = np.asarray(focus)
    vals, _, _ = run_lengths(f[f >= 0])
    seen: set[int] = set()
    returns = 0
    for i, v in enumerate(vals.tolist()):
        if i and v in seen:
            returns += 1
        seen.add(v)
    return max(len(vals) - 1, 0), returns


def _counts(a: np.ndarray, m: int) -> np.ndarray:
    a = np.asarray(a, np.int64)
    return np.bincount(a[(a >= 0) & (a < m)], minlength=m)[:m]


def jsd_bits(p_counts: np.ndarray, q_counts: np.ndarray) -> float:
    """Jensen–Shannon divergence (bits, in [0, 1]) between two count vectors; NaN if either is empty."""
    p, q = np.asarray(p_counts, float), np.asarray(q_counts, float)
    if p.sum() <= 0 or q.sum() <= 0:
        return math.nan
    p, q = p / p.sum(), q / q.sum()
    mid = (p + q) / 2

    def kl(x: np.ndarray) -> float:
        ok = x > 0
        return float((x[ok] * np.log2(x[ok] / mid[ok])).sum())

    return max(0.0, 0.5 * kl(p) + 0.5 * kl(q))


# ---------------------------------------------------------------------------------------------- structure
def lz76(seq: Sequence[int] | np.ndarray) -> int:
    """Lempel–Ziv (1976) complexity: the number of phrases of the exhaustive parsing (Kaspar & Schuster).

    Each phrase is the longest prefix of the rest that already occurs starting earlier (overlap allowed),
    plus one new symbol. ``0001101001000101`` parses as ``0·001·10·100·1000·101``: 6.
    """
    s = np.asarray(seq, np.int64)
    s = s[s >= 0]
    n = s.size
    if n == 0:
        return 0
    if s.max() >= 255:
        raise ValueError("lz76: symbols must be < 255")
    b = s.astype(np.uint8).tobytes()
    c, i = 0, 0
    while i < n:
        lo, p = 0, 0  # the longest reproducible prefix b[i:i+lo] lies in b[:i+lo-1], first at p
        while i + lo < n:
            # a longer prefix's first occurrence cannot lie before the shorter one's: search on from p
            if not (lo and p + lo < i + lo and b[p + lo] == b[i + lo]):
                p = b.find(b[i : i + lo + 1], p, i + lo)
                if p < 0:
                    break
            lo += 1
        c += 1
        i += lo + 1
    return c


def lz_normalised(seq: Sequence[int] | np.ndarray) -> float:
    """``c · log_k(n) / n`` (k = distinct symbols, >= 2): ≈ 1 for i.i.d. uniform choices; NaN if none."""
    s = np.asarray(seq, np.int64)
    s = s[s >= 0]
    n = s.size
    if n == 0:
        return math.nan
    k = max(len(np.unique(s)), 2)
    return lz76(s) * math.log(n, k) / n


def repeated_cycles(seq: Sequence[int] | np.ndarray, max_period: int = 6, min_repeats: int = 3) -> dict:
    """Back-to-back repeats of non-constant action blocks (the paper's "action-by-action cycles", §4.2).

    Returns ``share`` (share of the steps inside such spans), ``count`` (number of spans, each counted at
    its minimal period) and ``period`` (the period covering the most steps, 0 if none).
    """
    s = np.asarray(seq, np.int64)
    s = s[s >= 0]
    n = s.size
    covered = np.zeros(n, bool)
    count = 0
    per_period: dict[int, int] = {}
    if n == 0:
        return {"share": math.nan, "count": 0, "period": 0}
    for p in range(2, max_period + 1):
        if n < 2 * p:
            break
        eq = s[p:] == s[:-p]
        vals, starts, lengths = run_lengths(eq)
        for v, j0, ln in zip(vals.tolist(), starts.tolist(), lengths.tolist(), strict=True):
            span_len = ln + p
            if not v or span_len < min_repeats * p:
                continue
            span = s[j0 : j0 + span_len]
            if any(p % d == 0 and (span[d:] == span[:-d]).all() for d in range(1, p)):
                continue  # constant, or a shorter period
            covered[j0 : j0 + span_len] = True
            count += 1
            per_period[p] = per_period.get(p, 0) + span_len
    period = max(per_period, key=lambda k: (per_period[k], -k)) if per_period else 0
    return {"share": float(covered.mean()), "count": count, "period": period}


# ---------------------------------------------------------------------------------------------- latency
def shift_latency(
    actions: np.ndarray, step: int, new_actions: Sequence[int], window: int = 200, end: int | None = None
) -> float:
    """Steps after ``step`` until a newly available action first leads a window (see the module docstring)."""
    a = np.asarray(actions, np.int64)
    end = a.size if end is None else min(end, a.size)
    m = int(max(a.max(initial=0), *new_actions, 0)) + 1
    new = set(int(x) for x in new_actions)
    for k, s0 in enumerate(range(step, end - window + 1, window)):
        f = int(window_focus(_counts(a[s0 : s0 + window], m)))
        if f in new:
            return float(k * window)
    return math.nan


def focus_change_latency(actions: np.ndarray, step: int, window: int = 200, end: int | None = None) -> float:
    """Steps after ``step`` until a window's focus differs from the focus of ``[step - window, step)``."""
    a = np.asarray(actions, np.int64)
    end = a.size if end is None else min(end, a.size)
    if step < window:
        return math.nan
    m = int(a.max(initial=0)) + 1
    before = int(window_focus(_counts(a[step - window : step], m)))
    if before < 0:
        return math.nan  # no action before the change: no focus to change from
    for k, s0 in enumerate(range(step, end - window + 1, window)):
        f = int(window_focus(_counts(a[s0 : s0 + window], m)))
        if f >= 0 and f != before:  # an empty window is no change of focus
            return float(k * window)
    return math.nan


def relearning(td_abs: np.ndarray, first: tuple[int, int], again: tuple[int, int], window: int = 200):
    """``(learn_steps, relearn_steps)`` for a structure visited over ``first`` and again over ``again``.

    ``first``/``again`` are ``(start, end)`` step spans; see the module docstring for the definition.
    """
    d = np.asarray(td_abs, float)

    def mean(s0: int, s1: int) -> float:
        x = d[s0:s1]
        x = x[~np.isnan(x)]
        return float(x.mean()) if x.size else math.nan

    s0, s1 = first
    level = mean(max(s0, s1 - window), s1)
    if math.isnan(level):
        return math.nan, math.nan

    def time_to(start: int, stop: int) -> float:
        for t in range(start, stop, window):
            v = mean(t, min(t + window, stop))
            if not math.isnan(v) and v <= level * (1 + 1e-9):
                return float(t - start)
        return math.nan

    return time_to(*first), time_to(*again)


# ---------------------------------------------------------------------------------------------- Figure 6
@dataclass(frozen=True)
class Figure6Thresholds:
    """The parameters of :func:`figure6_statements`, with the defaults argued in docs/ablate.md.

    Steps are counted from the reconfigurations: on the paper schedule ``r1`` = 2000 (accelerometer),
    ``r2`` = 4000 (second motor), ``r3`` = 6000 (touch sensor).
    """

    shared_min: float = 0.2  # phase1_shared: each of A1, A2, A3 has at least this share of phase 1
    clear_windows: float = 0.5  # a "clear" preference: the focus of more than this share of the windows
    rise_min: float = 0.05  # phase2_prefers_A1: A1's share rises by at least this at r1
    a2_span: int = 500  # shift_to_A2_at_4000: the span [r2, r2 + a2_span) ("t=4000-4500")
    new_motor_at: int = 500  # new_motor_around_4500: r2 + new_motor_at ("around t=4500")
    new_motor_tolerance: int = 400  # ... the first A4/A5 window starts within this of it
    new_motor_actions: tuple[str, ...] = ("A4", "A5")  # the second motor's actions the paper sees focused
    first_motor_actions: tuple[str, ...] = ("A1", "A2")  # the first motor's actions it sees focused
    motor_shifts_min: int = 4  # motor_shifts_after_4500: at least this many changes of motor


PAPER_STATEMENTS = ("phase1_shared", "phase1_prefers_A3", "phase2_prefers_A1", "shift_to_A2_at_4000",
                    "new_motor_around_4500", "motor_shifts_after_4500")


class _Trace:
    """One batch's actions cut into the paper's phases and the diagram's grid windows (for the statements)."""

    def __init__(self, actions: np.ndarray, action_names: Sequence[str], reconfiguration_steps: Sequence[int],
                 window: int) -> None:
        a = np.asarray(actions, np.int64)
        self.a = a[:, None] if a.ndim == 1 else a
        self.t, self.b = self.a.shape
        self.names = list(action_names)
        self.m = len(self.names)
        self.w = int(window)
        # the reconfigurations the run reached; the last phase runs to the run's end
        self.rs = sorted({int(s) for s in reconfiguration_steps if 0 < int(s) < self.t})
        self.bounds = [0, *self.rs, self.t]
        self.win = window_histograms(self.a, self.m, self.w)[:, : self.t // self.w]  # [B, W, M] full windows

    def phase(self, i: int) -> tuple[int, int] | None:
        """``(start, end)`` of phase ``i`` (1 = before the first reconfiguration), None if never reached."""
        if i >= len(self.bounds) or self.t == 0:
            return None
        return self.bounds[i - 1], self.bounds[i]

    def counts(self, s0: int, s1: int) -> np.ndarray:  # [B, M]
        out = np.zeros((self.b, self.m), np.int64)
        seg = self.a[s0:s1]
        for j in range(self.m):
            out[:, j] = (seg == j).sum(0)
        return out

    def windows(self, s0: int, s1: int) -> tuple[np.ndarray, np.ndarray]:
        """Starts and focus ``[B, K]`` of the full grid windows ``[k·w, (k+1)·w)`` inside ``[s0, s1)``."""
        k0, k1 = math.ceil(s0 / self.w), min(s1 // self.w, self.win.shape[1])
        k1 = max(k1, k0)
        return np.arange(k0, k1) * self.w, window_focus(self.win[:, k0:k1])

    def index(self, names: Sequence[str]) -> list[int]:
        return [self.names.index(x) for x in names if x in self.names]


def _decided(holds: np.ndarray, known: np.ndarray) -> np.ndarray:
    """1.0 / 0.0 where ``known``, NaN elsewhere."""
    return np.where(known, np.asarray(holds, bool).astype(float), math.nan)


def _nan(b: int) -> np.ndarray:
    return np.full(b, math.nan)


def motor_shifts(focus: np.ndarray, first: Sequence[int], second: Sequence[int]) -> np.ndarray:
    """Changes of motor along each row of window foci ``[B, K]``: a window led by an action of ``first``
    is motor 1, by one of ``second`` motor 2; windows led by any other action (or empty) are skipped."""
    f = np.asarray(focus, np.int64)
    lut = np.zeros(max(f.max(initial=0), *first, *second, 0) + 2, np.int64)  # index -1 (empty) -> 0
    lut[list(second)] = 2
    lut[list(first)] = 1
    mm = lut[f]
    k = mm.shape[-1]
    pos = np.where(mm > 0, np.arange(k), -1)
    last = np.maximum.accumulate(pos, axis=-1)  # the latest motor window at or before each window
    prev = np.concatenate([np.full((*mm.shape[:-1], 1), -1), last[..., :-1]], -1)
    prev_motor = np.take_along_axis(mm, np.maximum(prev, 0), -1)
    return ((mm > 0) & (prev >= 0) & (prev_motor != mm)).sum(-1)


def figure6_statements(
    actions: np.ndarray,
    action_names: Sequence[str],
    reconfiguration_steps: Sequence[int],
    window: int = 200,
    thresholds: Figure6Thresholds | None = None,
) -> dict[str, np.ndarray]:
    """The sentences of the paper's §4.2 about its Figure 6, one statement each, per robot (docs/ablate.md).

    ``actions`` is ``[T, B]`` (int slot indices, -1 ignored); ``reconfiguration_steps`` the steps at which
    the configuration changes (2000, 4000, 6000 on the paper schedule): phase 1 = ``[0, r1)``, phase 2 =
    ``[r1, r2)``, phase 3 = ``[r2, r3)``; the last phase a run reached ends at its last step. Each value is a
    float ``[B]``: 1.0 (holds), 0.0 (does not), NaN (the run never reached the span the sentence is about, or
    chose no action in it). A statement about an action the run does not have is 0.0. Keys:
    :data:`PAPER_STATEMENTS`; thresholds: :class:`Figure6Thresholds`.
    """
    th = thresholds or Figure6Thresholds()
    tr = _Trace(actions, action_names, reconfiguration_steps, window)
    b = tr.b
    idx = {n: tr.names.index(n) for n in ("A1", "A2", "A3") if n in tr.names}
    out: dict[str, np.ndarray] = {k: _nan(b) for k in PAPER_STATEMENTS}

    p1, p2, p3 = tr.phase(1), tr.phase(2), tr.phase(3)
    sh1 = None
    if p1 is not None:
        c1 = tr.counts(*p1)
        known = c1.sum(-1) > 0
        sh1 = shares(c1)
        # "the focus of attention is shared between A1, A2 and A3"
        if len(idx) == 3:
            shared = (sh1[:, [idx["A1"], idx["A2"], idx["A3"]]] >= th.shared_min).all(-1)
        else:
            shared = np.zeros(b, bool)
        out["phase1_shared"] = _decided(shared, known)
        # "... with a slight preference for A3": A3 leads the counts, but not clearly (not the focus of
        # more than clear_windows of the windows)
        if "A3" in idx:
            j = idx["A3"]
            others = np.delete(c1, j, axis=1)
            leads = c1[:, j] > (others.max(-1) if others.shape[1] else 0)
            _, f = tr.windows(*p1)
            nwin = np.maximum((f >= 0).sum(-1), 1)
            slight = (f == j).sum(-1) / nwin <= th.clear_windows
            out["phase1_prefers_A3"] = _decided(shared & leads & slight, known)
        else:
            out["phase1_prefers_A3"] = _decided(np.zeros(b, bool), known)
    if p2 is not None and sh1 is not None:
        c2 = tr.counts(*p2)
        _, f = tr.windows(*p2)
        nwin = (f >= 0).sum(-1)
        known = (c2.sum(-1) > 0) & (c1.sum(-1) > 0) & (nwin > 0)
        # "for t=2000-4000 the robot displays a clear preference for A1 in response to the addition of the
        # accelerometer": A1 the focus of most windows of phase 2, and its share up from phase 1
        if "A1" in idx:
            j = idx["A1"]
            clear = (f == j).sum(-1) / np.maximum(nwin, 1) > th.clear_windows
            rise = shares(c2)[:, j] - sh1[:, j] >= th.rise_min
            out["phase2_prefers_A1"] = _decided(clear & rise, known)
        else:
            out["phase2_prefers_A1"] = _decided(np.zeros(b, bool), known)
    if p3 is not None:
        r2, end3 = p3
        # "initially this motivates a shift in attention focus to a preference for A2 at t=4000-4500"
        span_end = r2 + th.a2_span
        if span_end <= end3:
            ca = tr.counts(r2, span_end)
            cb = tr.counts(*p2)
            known = (ca.sum(-1) > 0) & (cb.sum(-1) > 0)
            if "A2" in idx:
                j = idx["A2"]
                holds = (window_focus(ca) == j) & (window_focus(cb) != j)
            else:
                holds = np.zeros(b, bool)
            out["shift_to_A2_at_4000"] = _decided(holds, known)
        # "Around t=4500 the agent identifies the availability of new actions ... It then begins to
        # experiment with these actions": the first window of phase 3 led by A4 or A5 starts around 4500
        target, tol = r2 + th.new_motor_at, th.new_motor_tolerance
        starts, f = tr.windows(r2, end3)
        motor = tr.index(th.new_motor_actions)
        led = np.isin(f, motor) & (f >= 0)
        first = np.full(b, -1, np.int64)
        if starts.size:
            first = np.where(led.any(-1), starts[led.argmax(-1)], -1)
        found = first >= 0
        near = found & (np.abs(first - target) <= tol)
        # none yet: decided when phase 3 ended at r3, or the run holds every window that starts near 4500
        last_start = ((target + tol) // tr.w) * tr.w
        complete = end3 < tr.t or end3 >= last_start + tr.w
        out["new_motor_around_4500"] = _decided(near, (found | complete) & (f >= 0).any(-1))
        # "the agent's focus of attention shifts from A5 and A4 (the second motor) back to A2 (the first
        # motor), then back to A4 ..., then again to A1 ... This represents repeated shifts back and forth":
        # windows from the one holding 4500 to the end of phase 3, focus mapped to its motor
        starts, f = tr.windows(max(r2, (target // tr.w) * tr.w), end3)
        if starts.size and target < end3:
            shifts = motor_shifts(f, tr.index(th.first_motor_actions), tr.index(th.new_motor_actions))
            out["motor_shifts_after_4500"] = _decided(shifts >= th.motor_shifts_min, (f >= 0).any(-1))
    return out


def looser_readings(
    actions: np.ndarray,
    action_names: Sequence[str],
    reconfiguration_steps: Sequence[int],
    window: int = 200,
    thresholds: Figure6Thresholds | None = None,
) -> dict[str, np.ndarray]:
    """Looser readings of Figure 6 that earlier versions reported under the statements' names; kept, under
    other names, for comparison only (docs/ablate.md). Same conventions as :func:`figure6_statements`:

    * ``phase1_no_majority``: no action has more than half of phase 1;
    * ``phase2_A1_plurality``: A1 has the largest count of phase 2 (ties go to the lower slot);
    * ``focus_change_at_<s>`` for each reconfiguration ``s`` the run reached: the focus (largest count) of
      the phase before ``s`` differs from the focus of the phase after it;
    * ``new_motor_focus_after_4500``: A4 or A5 is the focus of at least one grid window starting at or
      after ``r2 + 500``, up to the run's end.
    """
    th = thresholds or Figure6Thresholds()
    tr = _Trace(actions, action_names, reconfiguration_steps, window)
    b = tr.b
    out: dict[str, np.ndarray] = {"phase1_no_majority": _nan(b), "phase2_A1_plurality": _nan(b)}
    p1, p2 = tr.phase(1), tr.phase(2)
    if p1 is not None:
        c = tr.counts(*p1)
        out["phase1_no_majority"] = _decided(shares(c).max(-1) <= 0.5, c.sum(-1) > 0)
    if p2 is not None:
        c = tr.counts(*p2)
        holds = window_focus(c) == tr.names.index("A1") if "A1" in tr.names else np.zeros(b, bool)
        out["phase2_A1_plurality"] = _decided(holds, c.sum(-1) > 0)
    for i, s in enumerate(tr.rs):
        before, after = tr.counts(tr.bounds[i], s), tr.counts(s, tr.bounds[i + 2])
        fb, fa = window_focus(before), window_focus(after)
        out[f"focus_change_at_{s}"] = _decided(fb != fa, (fb >= 0) & (fa >= 0))
    out["new_motor_focus_after_4500"] = _nan(b)
    if len(tr.rs) >= 2:
        starts, f = tr.windows(tr.rs[1] + th.new_motor_at, tr.t)
        if starts.size:
            motor = tr.index(th.new_motor_actions)
            held = np.isin(f, motor).any(-1) if motor else np.zeros(b, bool)
            out["new_motor_focus_after_4500"] = _decided(held, (f >= 0).any(-1))
    return out


# ---------------------------------------------------------------------------------------------- one run
def robot_metrics(
    actions: np.ndarray,
    configuration: np.ndarray,
    action_names: Sequence[str],
    window: int = 200,
    td_error: np.ndarray | None = None,
    q: np.ndarray | None = None,
    available: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    """Every metric of the module docstring, one dict per robot (keys become the columns of a table).

    ``available`` (``[T, B, M]`` bool) says which actions a robot could choose (from the Q values where the
    trace has them, else from the run's reconfiguration records); without it an action counts as newly
    available at ``s`` when no robot chose it in the phase before ``s`` and some robot chose it after.
    """
    a = np.asarray(actions, np.int64)
    conf = np.asarray(configuration, np.int64)
    t, b = a.shape
    names = list(action_names)
    m = len(names)
    if available is None and q is not None:
        available = ~np.isnan(np.asarray(q, float))
    counts = window_histograms(a, m, window)  # [B, W, M]
    full = t // window
    rows = []
    for r in range(b):
        ar, cr = a[:, r], conf[:, r]
        row: dict[str, Any] = {"robot": r, "steps": t}
        c_all = _counts(ar, m)
        row["entropy"] = float(entropy_bits(c_all))
        f_all = int(window_focus(c_all))
        row["focus"] = names[f_all] if f_all >= 0 else ""
        row["focus_share"] = float(shares(c_all).max()) if c_all.sum() else math.nan
        wc = counts[r, :full]
        wf = window_focus(wc)
        busy = wc.sum(-1) > 0  # an empty window has no distribution: left out, not counted as 0 bits
        row["window_entropy"] = float(entropy_bits(wc[busy]).mean()) if busy.any() else math.nan
        dw = dwell_steps(wf, window)
        row["dwell_mean"] = float(dw.mean()) if dw.size else math.nan
        row["dwell_max"] = int(dw.max()) if dw.size else 0
        row["focus_switches"], row["focus_returns"] = focus_switches(wf)
        row["lz"] = lz_normalised(ar)
        row["lz_phrases"] = lz76(ar)
        cyc = repeated_cycles(ar)
        for key in ("share", "count", "period"):
            row[f"cycle_{key}"] = cyc[key]
        td_abs = np.abs(np.asarray(td_error, float)[:, r]) if td_error is not None else None
        q_range = None
        if q is not None:
            qr = np.asarray(q, float)[:, r]
            ok = ~np.isnan(qr).all(-1)
            q_range = np.full(t, np.nan)
            q_range[ok] = np.nanmax(qr[ok], -1) - np.nanmin(qr[ok], -1)
        row["td_abs"] = _nanmean(td_abs, 0, t)
        row["q_range"] = _nanmean(q_range, 0, t)
        # phases
        cut = (np.flatnonzero(cr[1:] != cr[:-1]) + 1).tolist()
        bounds = [0, *cut, t]
        recon = cut
        pairs = [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]
        for i, (s0, s1) in enumerate(pairs, 1):
            p = f"p{i}_"
            c = _counts(ar[s0:s1], m)
            row[p + "start"], row[p + "end"], row[p + "configuration"] = s0, s1, int(cr[s0])
            row[p + "entropy"] = float(entropy_bits(c))
            f = int(window_focus(c))
            row[p + "focus"] = names[f] if f >= 0 else ""
            sh = shares(c)
            row[p + "focus_share"] = float(sh.max()) if c.sum() else math.nan
            for j, name in enumerate(names):
                row[p + f"share_{name}"] = float(sh[j])
            k0, k1 = math.ceil(s0 / window), s1 // window  # grid windows inside the phase
            pf = window_focus(counts[r, k0:k1]) if k1 > k0 else np.zeros(0, int)
            pdw = dwell_steps(pf, window)
            row[p + "dwell_mean"] = float(pdw.mean()) if pdw.size else math.nan
            row[p + "lz"] = lz_normalised(ar[s0:s1])
            row[p + "td_abs"] = _nanmean(td_abs, s0, s1)
            row[p + "q_range"] = _nanmean(q_range, s0, s1)
        # boundaries
        base = []
        for s0, s1 in pairs:
            for k in range(math.ceil(s0 / window) + 1, s1 // window):
                base.append(jsd_bits(counts[r, k - 1], counts[r, k]))
        base_arr = np.asarray([x for x in base if not math.isnan(x)])
        row["jsd_within"] = float(base_arr.mean()) if base_arr.size else math.nan
        for i, s in enumerate(recon):
            prev, nxt = bounds[i], bounds[i + 2]
            lo, hi = max(prev, s - window), min(nxt, s + window)
            jsd = jsd_bits(_counts(ar[lo:s], m), _counts(ar[s:hi], m))
            row[f"jsd_{s}"] = jsd
            row[f"jsd_ratio_{s}"] = jsd / row["jsd_within"] if row["jsd_within"] > 0 else math.nan
            if available is not None:
                av = np.asarray(available)[:, r]
                new = np.flatnonzero(av[s] & ~av[s - 1]).tolist()
            else:
                before = _counts(a[prev:s].reshape(-1), m) > 0
                after = _counts(a[s:nxt].reshape(-1), m) > 0
                new = np.flatnonzero(after & ~before).tolist()
            row[f"shift_latency_{s}"] = shift_latency(ar, s, new, window, nxt) if new else math.nan
            row[f"focus_change_latency_{s}"] = focus_change_latency(ar, s, window, nxt)
        # revisited structures
        if td_abs is not None:
            first_visit: dict[int, tuple[int, int]] = {}
            for s0, s1 in pairs:
                c0 = int(cr[s0])
                if c0 in first_visit:
                    learn, relearn = relearning(td_abs, first_visit[c0], (s0, s1), window)
                    row[f"learn_{s0}"], row[f"relearn_{s0}"] = learn, relearn
                else:
                    first_visit[c0] = (s0, s1)
        rows.append(row)
    recon_all = sorted({int(s) for r in range(b) for s in (np.flatnonzero(conf[1:, r] != conf[:-1, r]) + 1)})
    for prefix, reading in (("fig6_", figure6_statements), ("loose_", looser_readings)):
        for key, vals in reading(a, names, recon_all, window).items():
            for r in range(b):
                rows[r][prefix + key] = math.nan if math.isnan(vals[r]) else bool(vals[r])
    return rows


def _nanmean(x: np.ndarray | None, s0: int, s1: int) -> float:
    if x is None:
        return math.nan
    y = x[s0:s1]
    y = y[~np.isnan(y)]
    return float(y.mean()) if y.size else math.nan


def window_table(actions: np.ndarray, action_names: Sequence[str], window: int = 200):
    """Action shares per window (long format: robot, start, share_<action>..., entropy, focus)."""
    import pandas as pd

    a = np.asarray(actions, np.int64)
    names = list(action_names)
    counts = window_histograms(a, len(names), window)  # [B, W, M]
    b, w, _ = counts.shape
    sh = shares(counts)
    f = window_focus(counts)
    df = pd.DataFrame({"robot": np.repeat(np.arange(b), w), "start": np.tile(np.arange(w) * window, b)})
    for j, name in enumerate(names):
        df[f"share_{name}"] = sh[:, :, j].reshape(-1)
    df["entropy"] = entropy_bits(counts).reshape(-1)
    labels = np.asarray([*names, ""], dtype=object)
    df["focus"] = labels[np.where(f >= 0, f, len(names)).reshape(-1)]
    return df


# ---------------------------------------------------------------------------------------------- control
CONTROL_BITS = 0.1  # a robot controls a label over a span when its windows' mean I(a; σ) reaches this
CONTROL_TOL = 1e-3  # |S_j(t+1) − S_j(t)| at most this (normalised units) counts as no change


def change_signs(sensation: np.ndarray, present: np.ndarray, tol: float = CONTROL_TOL) -> np.ndarray:
    """``σ(t) = sign(S(t+1) − S(t))`` as 0 (down), 1 (no change), 2 (up), -1 where undefined: ``[T, B, L]``
    (the last step has no next one); ``sensation``/``present`` are ``[T, B, L]``."""
    s = np.asarray(sensation, float)
    ok = np.asarray(present, bool)
    out = np.full(s.shape, -1, np.int64)
    d = s[1:] - s[:-1]
    code = np.where(d > tol, 2, np.where(d < -tol, 0, 1))
    out[:-1] = np.where(ok[1:] & ok[:-1] & np.isfinite(d), code, -1)
    return out


def _control_counts(actions: np.ndarray, signs: np.ndarray, window: int) -> np.ndarray:
    """Counts ``[B, W, L, M, 3]`` of (action, sign) pairs per robot, grid window and label."""
    a = np.asarray(actions, np.int64)
    t, b = a.shape
    n_labels = signs.shape[2]
    m = int(a.max(initial=-1)) + 1
    w = -(-t // window)
    ok = (a[:, :, None] >= 0) & (signs >= 0)
    tt, bb, ll = np.nonzero(ok)
    idx = (((bb * w + tt // window) * n_labels + ll) * max(m, 1) + a[tt, bb]) * 3 + signs[tt, bb, ll]
    size = b * w * n_labels * max(m, 1) * 3
    return np.bincount(idx, minlength=size).reshape(b, w, n_labels, max(m, 1), 3)


def _information(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plug-in I(a; σ) in bits and its per-action terms ``P(a)·KL(P(σ|a) ‖ P(σ))``, from counts
    ``[..., M, 3]``."""
    c = counts.astype(float)
    n = c.sum((-1, -2), keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = c / n
        pa = p.sum(-1, keepdims=True)
        ps = p.sum(-2, keepdims=True)
        terms = np.where(p > 0, p * np.log2(p / (pa * ps)), 0.0)
    terms = np.nan_to_num(terms)
    by_action = terms.sum(-1)
    return by_action.sum(-1), by_action


def control_windows(
    actions: np.ndarray, signs: np.ndarray, window: int = 200
) -> tuple[np.ndarray, np.ndarray]:
    """``(bits, n)``: bias-corrected ``I(a; σ_j)`` per robot, window and label ``[B, W, L]`` (NaN for a
    window with fewer than 2 defined steps) and the steps it counted (see the module docstring)."""
    counts = _control_counts(actions, signs, window)
    mi, _ = _information(counts)
    n = counts.sum((-1, -2))
    ka = (counts.sum(-1) > 0).sum(-1)
    ks = (counts.sum(-2) > 0).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        bias = (np.maximum(ka - 1, 0) * np.maximum(ks - 1, 0)) / (2 * n * math.log(2))
    bits = np.where(n >= 2, np.maximum(mi - bias, 0.0), np.nan)
    return bits, n


def control_by_action(
    actions: np.ndarray, signs: np.ndarray, s0: int = 0, s1: int | None = None
) -> np.ndarray:
    """Each action's share ``P(a)·KL(P(σ_j|a) ‖ P(σ_j))`` of the plug-in information over steps ``[s0, s1)``,
    per robot, label and action ``[B, L, M]`` (bits; they sum over actions to the span's plug-in I)."""
    a = np.asarray(actions, np.int64)[s0:s1]
    counts = _control_counts(a, np.asarray(signs)[s0:s1], max(len(a), 1))[:, 0]
    return _information(counts)[1]


def control_table(
    actions: np.ndarray,
    sensation: np.ndarray,
    present: np.ndarray,
    labels: Sequence[str],
    spans: Sequence[tuple[int, int]],
    window: int = 200,
    tol: float = CONTROL_TOL,
):
    """One row per robot, span and label: mean window information (bits), whether the robot controls the
    label there (mean ≥ :data:`CONTROL_BITS`), and the action that carries most of it."""
    import pandas as pd

    signs = change_signs(sensation, present, tol)
    bits, _ = control_windows(actions, signs, window)
    a = np.asarray(actions, np.int64)
    rows = []
    for s0, s1 in spans:
        k0, k1 = math.ceil(s0 / window), s1 // window
        by_action = control_by_action(a, signs, s0, s1)
        for r in range(a.shape[1]):
            for j, lab in enumerate(labels):
                w = bits[r, k0:k1, j]
                w = w[~np.isnan(w)]
                mean = float(w.mean()) if w.size else math.nan
                top = int(np.argmax(by_action[r, j])) if by_action.shape[2] else -1
                rows.append({"robot": r, "start": s0, "end": s1, "label": lab, "bits": mean,
                             "controls": bool(mean >= CONTROL_BITS), "top_action": top})
    return pd.DataFrame(rows)


def controlled_labels(table) -> dict[tuple[int, int], list[str]]:
    """``{(robot, span start): [labels it controls]}`` from a :func:`control_table`."""
    out: dict[tuple[int, int], list[str]] = {}
    for (r, s0), g in table.groupby(["robot", "start"]):
        out[(int(r), int(s0))] = g.loc[g["controls"], "label"].tolist()
    return out


def control_for_run(run_dir: str | Path, window: int | None = None, tol: float = CONTROL_TOL):
    """:func:`control_table` of a run folder with a full trace (``logging.trace=true``), over its
    configuration phases (the first robot's; every robot of a schedule changes at the same steps)."""
    from curiotorch.analysis.runs import load_run as load_full

    run = load_full(run_dir)
    if "sensation" not in run.rows:
        raise ValueError(f"{run_dir}: the trace keeps no sensations (run with logging.trace=true)")
    names = run.actions
    w = int(window or run.metrics.get("window", 200))
    conf = run.rows["configuration"][:, 0]
    cut = (np.flatnonzero(conf[1:] != conf[:-1]) + 1).tolist()
    bounds = [0, *cut, len(conf)]
    spans = list(itertools.pairwise(bounds))
    cols = [i for i, lab in enumerate(run.slot_labels) if lab is not None]
    table = control_table(run.rows["action"], run.rows["sensation"][:, :, cols],
                          run.rows["present"][:, :, cols], [run.slot_labels[i] for i in cols], spans, w, tol)
    table["top_action"] = [names[i] if 0 <= i < len(names) else "" for i in table["top_action"]]
    return table




# --------------------------------------------------------------------------------------------- strain, faults
def limit_share(strain: np.ndarray, threshold: float = STRAIN_AT_LIMIT) -> np.ndarray:
    """Per robot ``[B]``: the share of the steps with a strain (``[T, B]`` in [0, 1], NaN where the robot has
    no strain label) whose strain exceeds ``threshold``; NaN for a robot that never had one."""
    x = np.asarray(strain, float)
    have = ~np.isnan(x)
    n = have.sum(0)
    hits = ((x > threshold) & have).sum(0)
    return np.where(n > 0, hits / np.maximum(n, 1), math.nan)


def strain_integral(strain: np.ndarray) -> np.ndarray:
    """Per robot ``[B]``: the sum of the strain over the steps (stall-torque × steps; NaN steps count 0)."""
    return np.nansum(np.asarray(strain, float), 0)


def action_share(actions: np.ndarray, slots: Sequence[int], s0: int, s1: int) -> float:
    """The share of the actions in ``[s0, s1)`` (``[T]``, -1 ignored) that are one of ``slots``."""
    a = np.asarray(actions, np.int64)[max(s0, 0) : max(s1, 0)]
    a = a[a >= 0]
    return float(np.isin(a, list(slots)).mean()) if a.size else math.nan


def refocus_time(actions: np.ndarray, step: int, window: int = 200, hold: int = REFOCUS_WINDOWS) -> float:
    """Steps from ``step`` to the first of ``hold`` consecutive windows after it with one focus, else NaN."""
    a = np.asarray(actions, np.int64)
    m = int(a.max(initial=0)) + 1
    starts = list(range(step, a.size - window + 1, window))
    focus = [int(window_focus(_counts(a[s0 : s0 + window], m))) for s0 in starts]
    for k in range(len(focus) - hold + 1):
        if focus[k] >= 0 and len(set(focus[k : k + hold])) == 1:
            return float(k * window)
    return math.nan


def fault_response(
    actions: np.ndarray, step: int, slots: Sequence[int] | None, window: int = 200, span: int = FAULT_SPAN
) -> dict[str, float]:
    """The attention response of one robot (``actions [T]``) to a fault at ``step`` (module docstring);
    ``slots``: the broken motor's action slots (None: a sensor)."""
    a = np.asarray(actions, np.int64)
    return {
        "fault_step": float(step),
        "fault_share_before": action_share(a, slots, step - span, step) if slots else math.nan,
        "fault_share_after": action_share(a, slots, step, step + span) if slots else math.nan,
        "fault_latency": focus_change_latency(a, step, window),
        "fault_refocus": refocus_time(a, step, window),
    }


def faults_of(meta: dict[str, Any], configuration: np.ndarray) -> list[tuple[int, str] | None]:
    """Per robot: (step, module) of its first fault, from the configuration names' ``[module kind ...]``
    suffix in ``meta["configurations"]`` (None: no fault)."""
    names = {int(k): str(v) for k, v in (meta.get("configurations") or {}).items()}
    conf = np.asarray(configuration, np.int64)
    out: list[tuple[int, str] | None] = []
    for r in range(conf.shape[1]):
        found = None
        col = conf[:, r]
        for s in [0, *(np.flatnonzero(col[1:] != col[:-1]) + 1).tolist()]:
            name = names.get(int(col[s]), "")
            if name.endswith("]") and " [" in name:
                found = (int(s), name.rsplit(" [", 1)[1].split(" ", 1)[0])
                break
        out.append(found)
    return out


def motor_slots(meta: dict[str, Any], module: str) -> list[int] | None:
    """The action slots of motor ``module`` named ``motorN``: 3 per motor in the arm's catalogue order
    (``motor1`` A1–A3, ``motor2`` A4–A6); None when ``module`` is not a motor (a sensor)."""
    if not module.startswith("motor") or not module[5:].isdigit():
        return None
    k = int(module[5:]) - 1
    return [3 * k, 3 * k + 1, 3 * k + 2]


def strain_series(run_dir: str | Path) -> np.ndarray | None:
    """``[T, B]`` the largest normalised ``strain*`` label per step and robot (NaN where absent), from a full
    trace (segments or ``trace.csv.gz``); None when the run has no strain label or kept no sensations."""
    run = Path(run_dir)
    meta = json.loads((run / "metrics.json").read_text())
    labels = meta.get("slot_labels") or []
    slots = [i for i, lab in enumerate(labels) if lab and str(lab).startswith("strain")]
    if not slots:
        return None
    seg_dir = run / "checkpoints" / "trace"
    segs = sorted(seg_dir.glob("seg-*-*.pt")) if seg_dir.is_dir() else []
    if segs:
        from curiotorch.runlog import torch_load

        parts = [torch_load(p) for p in segs]
        parts = [p for p in parts if p["end"] <= meta["steps"] and "sensation" in p["rows"]]
        if not parts:
            return None
        sens = np.concatenate([p["rows"]["sensation"][:, :, slots].numpy() for p in parts])
        pres = np.concatenate([p["rows"]["present"][:, :, slots].numpy() for p in parts])
        x = np.where(pres, sens, -np.inf).max(-1).astype(float)
        return np.where(np.isfinite(x), x, np.nan)
    trace = run / "trace.csv.gz"
    if not trace.is_file():
        return None
    import pandas as pd

    cols = [f"s/{meta['slot_labels'][i]}" for i in slots]
    df = pd.read_csv(trace, usecols=lambda c: c in ("step", "robot", *cols))
    if not all(c in df.columns for c in cols):
        return None
    t0, b = int(df["step"].min()), int(df["robot"].max() + 1)
    out = np.full((int(df["step"].max()) - t0 + 1, b), np.nan)
    out[df["step"].to_numpy() - t0, df["robot"].to_numpy()] = df[cols].to_numpy(float).max(1)  # NaN: absent
    return out


# ---------------------------------------------------------------------------------------------- run folders
def load_run(run_dir: str | Path) -> dict[str, Any]:
    """The arrays of a run folder: from its trace segments (``checkpoints/trace``) or ``trace.csv.gz``.

    Returns ``meta`` (metrics.json) and ``action``, ``configuration``, ``td_error`` (``[T, B]``) and ``q``
    (``[T, B, M]`` or None when the run kept only light trace columns).
    """
    run = Path(run_dir)
    meta_path = run / "metrics.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} not found: is {run} a finished curiotorch run folder?")
    meta = json.loads(meta_path.read_text())
    names = meta["actions"]
    seg_dir = run / "checkpoints" / "trace"
    segs = sorted(seg_dir.glob("seg-*-*.pt")) if seg_dir.is_dir() else []
    if segs:
        from curiotorch.runlog import torch_load

        parts = [torch_load(p) for p in segs]
        parts = [p for p in parts if p["end"] <= meta["steps"]]
        rows = {k: np.concatenate([p["rows"][k].numpy() for p in parts]) for k in parts[0]["rows"]}
        q = rows.get("q")
        q = q.astype(float) if q is not None else None
        return {"meta": meta, "action": rows["action"].astype(np.int64),
                "configuration": rows["configuration"].astype(np.int64),
                "td_error": rows["td_error"].astype(float), "q": q}
    trace = run / "trace.csv.gz"
    if not trace.is_file():
        raise FileNotFoundError(f"{run}: neither checkpoints/trace/seg-*.pt nor trace.csv.gz to read")
    import pandas as pd

    df = pd.read_csv(trace)
    t0, t, b = int(df["step"].min()), int(df["step"].max() - df["step"].min() + 1), int(df["robot"].max() + 1)
    idx = (df["step"].to_numpy() - t0, df["robot"].to_numpy())

    def grid(values, fill, dtype):
        out = np.full((t, b), fill, dtype)
        out[idx] = values
        return out

    index = {n: i for i, n in enumerate(names)}
    act = grid(df["action"].map(index).fillna(-1).to_numpy(np.int64), -1, np.int64)
    conf = grid(df["configuration"].to_numpy(np.int64), -1, np.int64)
    td = grid(df["td_error"].to_numpy(float), np.nan, float)
    qcols = [f"q/{n}" for n in names]
    q = None
    if all(c in df.columns for c in qcols):
        q = np.full((t, b, len(names)), np.nan)
        for j, c in enumerate(qcols):
            q[:, :, j][idx] = df[c].to_numpy(float)
    return {"meta": meta, "action": act, "configuration": conf, "td_error": td, "q": q}


def available_from_records(meta: dict[str, Any], t: int, b: int) -> np.ndarray | None:
    """``[T, B, M]`` availability from metrics.json's reconfiguration records (the actions available to
    any robot of the batch from each record's step on); None without records."""
    recs = sorted(meta.get("reconfigurations") or [], key=lambda r: r["step"])
    names = list(meta["actions"])
    if not recs or any(not isinstance(r.get("actions"), list) for r in recs):
        return None
    av = np.zeros((t, b, len(names)), bool)
    for i, r in enumerate(recs):
        s0 = max(int(r["step"]), 0)
        s1 = int(recs[i + 1]["step"]) if i + 1 < len(recs) else t
        idx = [names.index(a) for a in r["actions"] if a in names]
        av[s0:s1, :, idx] = True
    return av


def metrics_for_run(run_dir: str | Path, window: int | None = None):
    """One row per robot of a run folder with every metric (columns as in :func:`robot_metrics`)."""
    import pandas as pd

    data = load_run(run_dir)
    meta = data["meta"]
    w = int(window or meta.get("window", 200))
    t, b = data["action"].shape
    available = None if data["q"] is not None else available_from_records(meta, t, b)
    rows = robot_metrics(data["action"], data["configuration"], meta["actions"], w,
                         data["td_error"], data["q"], available)
    strain = strain_series(run_dir)  # the limitless arm's strain labels (paper §5.1)
    if strain is not None and strain.shape[1] == b:
        for row, share, total in zip(rows, limit_share(strain), strain_integral(strain), strict=True):
            row["limit_share"], row["strain_integral"] = float(share), float(total)
    for row, fault, r in zip(rows, faults_of(meta, data["configuration"]), range(b), strict=True):
        if fault is not None:  # a part broken while it stayed plugged in (curiotorch/envs/faults.py)
            row.update(fault_response(data["action"][:, r], fault[0], motor_slots(meta, fault[1]), w))
    df = pd.DataFrame(rows)
    df.insert(0, "run", meta.get("name", Path(run_dir).name))
    df.insert(2, "window", w)
    return df


def cached_metrics_for_run(run_dir: str | Path):
    """:func:`metrics_for_run` at the run's own window, read from the run's ``robot_metrics.csv`` when that is
    newer than its ``metrics.json`` and made at that window (an ablation job writes it as it finishes)."""
    import pandas as pd

    run = Path(run_dir)
    cache, meta = run / "robot_metrics.csv", run / "metrics.json"
    if cache.is_file() and meta.is_file() and cache.stat().st_mtime >= meta.stat().st_mtime:
        df = pd.read_csv(cache)
        w = int(json.loads(meta.read_text()).get("window", 200))
        if "window" in df.columns and len(df) and (df["window"] == w).all():
            return df
    return metrics_for_run(run)


SHOWN = ("robot", "entropy", "focus", "dwell_mean", "lz", "cycle_share", "td_abs", "q_range", "jsd_within")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m curiotorch.analysis.metrics",
        description="Behaviour metrics per robot and configuration phase of a run folder (docs/ablate.md).",
    )
    parser.add_argument("run", help="run folder, e.g. runs/<name>")
    parser.add_argument("--window", type=int, default=None, help="window in steps (default: the run's)")
    parser.add_argument("--no-write", action="store_true", help="print only; write no CSV into the folder")
    args = parser.parse_args(argv)
    if args.window is not None and args.window <= 0:
        parser.error(f"--window must be positive, got {args.window}")
    try:
        df = metrics_for_run(args.run, args.window)
        data = load_run(args.run)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    import pandas as pd

    shown = [c for c in SHOWN if c in df.columns]
    shown += [c for c in df.columns if c.startswith("fig6_")]
    with pd.option_context("display.max_columns", None, "display.width", 200):
        print(df[shown].to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    if not args.no_write:
        run = Path(args.run)
        from curiotorch.runlog import atomic_write_text

        w = int(args.window or data["meta"].get("window", 200))
        wt = window_table(data["action"], data["meta"]["actions"], w)
        print(atomic_write_text(run / "robot_metrics.csv", df.to_csv(index=False)))
        print(atomic_write_text(run / "window_shares.csv", wt.to_csv(index=False)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
