"""Counter-based Gaussian sensor noise for B robots (the simulated arm's noisy sensors, docs/arm.md).

Robot b's stream is a pure function of its seed ``seeds[b]`` and a draw index ``n``: the uniforms ``U(c)``
are the counter-based SplitMix64 streams of :mod:`curiotorch.rng` (the agent's too), and normal ``n`` is the
Box–Muller transform of the uniforms at counters ``2n`` and ``2n + 1``:
``z = sqrt(-2 ln(1 − U(2n))) · cos(2π U(2n + 1))``.

Every call :meth:`NoiseStream.normal` ``(k)`` returns normals ``counter .. counter + k − 1`` of every robot
and advances ``counter`` by ``k``, so robot b of a batch gets exactly what a single stream with seed
``seeds[b]`` gets, and the whole state is ``(seeds, counter)`` (:meth:`state_dict`). Normals are computed
``block`` draws at a time for all robots (one vectorised hash, no loop over robots) and served as slices;
the values do not depend on the block size.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from curiotorch.rng import stream_key, uniforms

U64 = np.uint64
_TWO_PI = 2.0 * np.pi


def fresh_seed() -> int:
    """A seed from OS entropy (63 bits, so that ``seed + b`` stays a small positive int)."""
    return int(np.random.SeedSequence().generate_state(1, np.uint64)[0] >> U64(1))


def normals(keys: np.ndarray, start: int, n: int) -> np.ndarray:
    """Normals ``start .. start + n − 1`` of every stream, float64 ``[B, n]`` (Box–Muller, module doc)."""
    u = uniforms(keys, np.arange(2 * start, 2 * (start + n), dtype=U64)).reshape(keys.shape[0], n, 2)
    r = np.sqrt(-2.0 * np.log1p(-u[:, :, 0]))
    return r * np.cos(_TWO_PI * u[:, :, 1])


class NoiseStream:
    """Independent, seeded standard-normal streams for B robots; ``normal(k) -> [B, k]``.

    Args:
        seeds: one seed per robot (the arm uses ``seed + b``).
        block: draws per robot computed at once (a cache; results do not depend on it).
    """

    def __init__(self, seeds: Sequence[int], block: int = 512) -> None:
        if block < 1:
            raise ValueError(f"NoiseStream: block must be >= 1, got {block}")
        self.block = int(block)
        self.counter = 0
        self._set_seeds(seeds)

    def _set_seeds(self, seeds: Sequence[int]) -> None:
        self.seeds = [int(s) for s in seeds]
        self.keys = np.array([stream_key(s) for s in self.seeds], dtype=U64).reshape(-1, 1)
        self._start, self._cache = 0, np.zeros((len(self.seeds), 0))
        self._address = self._cache.ctypes.data

    def _take(self, k: int) -> int:
        """Advance the counter by ``k``; the column of the cache where those normals start."""
        i = self.counter - self._start
        if i < 0 or i + k > self._cache.shape[1]:
            self._start, i = self.counter, 0
            self._cache = np.ascontiguousarray(normals(self.keys, self.counter, max(self.block, k)))
            self._address = self._cache.ctypes.data
        self.counter += k
        return i

    def normal(self, k: int) -> np.ndarray:
        """The next ``k`` normals of every robot, ``[B, k]`` (a view of the cache: do not write to it)."""
        i = self._take(k)
        return self._cache[:, i : i + k]

    def normal_address(self, k: int) -> tuple[int, int]:
        """:meth:`normal` for a C reader: the address of robot 0's first value (float64) and the row
        stride in values (robot b's values start ``b * stride`` values further); valid until the next draw."""
        i = self._take(k)
        return self._address + 8 * i, self._cache.shape[1]

    def state_dict(self) -> dict[str, Any]:
        """The whole state: ``{"seeds": [int], "counter": int}`` (``weights_only`` loadable)."""
        return {"seeds": list(self.seeds), "counter": int(self.counter)}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` (same number of robots)."""
        seeds, counter = [int(s) for s in sd["seeds"]], int(sd["counter"])
        if len(seeds) != len(self.seeds):
            raise ValueError(f"noise state has {len(seeds)} seeds, this stream has {len(self.seeds)} robots")
        if counter < 0:
            raise ValueError(f"noise state counter must be >= 0, got {counter}")
        if seeds != self.seeds:
            self._set_seeds(seeds)
        self.counter = counter
