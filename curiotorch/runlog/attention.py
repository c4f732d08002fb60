"""The attention stream of a run (:class:`AttentionStream`): window histograms and configuration phases,
accumulated block by block of trace rows instead of over the whole ``[T, B]`` arrays (paper §3.1)."""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["AttentionStream"]


class _PhaseTrack:
    """Configuration phases of one configuration column, with the action counts of each (paper §3.1)."""

    def __init__(self) -> None:
        self.done: list[tuple[int, int, int, np.ndarray]] = []  # start, end, configuration, counts
        self.conf: int | None = None
        self.start = 0
        self.counts = np.zeros(0, dtype=np.int64)

    def update(self, conf: np.ndarray, act: np.ndarray, t0: int) -> None:
        n = conf.shape[0]
        if self.conf is None:
            self.conf, self.start = int(conf[0]), t0
        cuts = (np.flatnonzero(conf[1:] != conf[:-1]) + 1).tolist()
        for s, e in itertools.pairwise([0, *cuts, n]):
            c = int(conf[s])
            if c != self.conf:
                self.done.append((self.start, t0 + s, self.conf, self.counts))
                self.conf, self.start, self.counts = c, t0 + s, np.zeros(0, dtype=np.int64)
            a = act[s:e].reshape(-1)
            bc = np.bincount(a[a >= 0])
            if bc.size > self.counts.size:
                self.counts = np.concatenate([self.counts, np.zeros(bc.size - self.counts.size, np.int64)])
            self.counts[: bc.size] += bc

    def phases(self, t: int, m: int) -> list[dict]:
        from curiotorch.analysis.attention import entropy_bits, shares

        out = []
        rows = [*self.done, (self.start, t, self.conf, self.counts)] if self.conf is not None else []
        for start, end, conf, counts in rows:
            c = np.zeros(m, dtype=np.int64)
            c[: min(m, counts.size)] = counts[:m]
            out.append(
                {
                    "start": start,
                    "end": end,
                    "configuration": conf,
                    "counts": c.tolist(),
                    "shares": shares(c).round(6).tolist(),
                    "entropy": round(float(entropy_bits(c)), 6),
                    "focus": int(c.argmax()) if c.sum() else -1,
                }
            )
        return out


class AttentionStream:
    """Window histograms, configuration phases and mean reward of a run, accumulated block by block of rows.

    Gives what :mod:`curiotorch.analysis.attention`'s ``window_histograms``, ``phases`` and
    ``reconfiguration_steps`` give on the whole ``[T, B]`` arrays (paper §3.1) without keeping them: memory
    grows with the number of windows and phases, not of steps.
    """

    def __init__(self, window: int = 200) -> None:
        self.window = window
        self.t = 0
        self.b = 0
        self.counts = np.zeros((0, 0, 0), dtype=np.int64)  # [B, W, A] over action values 0..A-1 seen so far
        self.robots: list[_PhaseTrack] = []
        self.population = _PhaseTrack()  # robot 0's configuration, every robot's actions
        self.same_configuration = True  # every robot in the same configuration at every step so far
        self.reward_sum = 0.0

    def update(self, conf: np.ndarray, act: np.ndarray, reward: np.ndarray) -> None:
        n, b = act.shape
        if n == 0:
            return
        if self.t == 0:
            self.b, self.robots = b, [_PhaseTrack() for _ in range(b)]
            self.counts = np.zeros((b, 0, 0), dtype=np.int64)
        act, conf = act.astype(np.int64), conf.astype(np.int64)
        self.reward_sum += float(reward.astype(np.float64).sum())
        win = np.arange(self.t, self.t + n) // self.window
        w0, nw = int(win[0]), int(win[-1] - win[0] + 1)
        a_cap = max(self.counts.shape[2], int(act.max()) + 1)
        grow_w, grow_a = max(0, w0 + nw - self.counts.shape[1]), a_cap - self.counts.shape[2]
        if grow_w or grow_a:
            self.counts = np.pad(self.counts, ((0, 0), (0, grow_w), (0, grow_a)))
        valid = act >= 0
        rob = np.broadcast_to(np.arange(b)[None, :], act.shape)
        flat = ((rob * nw + (win - w0)[:, None]) * a_cap + act)[valid]
        self.counts[:, w0 : w0 + nw] += np.bincount(flat, minlength=b * nw * a_cap).reshape(b, nw, a_cap)
        for r, track in enumerate(self.robots):
            track.update(conf[:, r], act[:, r], self.t)
        if b > 1 and self.same_configuration:
            self.same_configuration = bool((conf == conf[:, :1]).all())
            self.population.update(conf[:, 0], act, self.t)
        self.t += n

    def histograms(self, m: int) -> np.ndarray:
        """``[B, W, m]`` counts with ``W = ceil(T / window)`` (as ``window_histograms``)."""
        w = -(-self.t // self.window)
        out = np.zeros((self.b, w, m), dtype=np.int64)
        k = min(m, self.counts.shape[2])
        out[:, :, :k] = self.counts[:, :w, :k]
        return out

    def phases(self, m: int) -> list[list[dict]]:
        return [track.phases(self.t, m) for track in self.robots]

    def population_phases(self, m: int) -> list[dict] | None:
        return self.population.phases(self.t, m) if self.b > 1 and self.same_configuration else None

    def mean_reward(self) -> float:
        return self.reward_sum / (self.t * self.b) if self.t else 0.0
