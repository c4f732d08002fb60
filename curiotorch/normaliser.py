"""Per-label normalisation of raw device values to [0, 1] (paper §2.1; docs/equations.md).

One rule for every environment: a label with a declared range ``(low, high)`` maps to
``(v − low) · s`` with ``s = 1 / (high − low)``, clipped to [0, 1]; a label without one uses the running
min–max of the values seen so far (0.5 while min == max), and a warning is logged once. The arithmetic runs
in the normaliser's ``dtype``: the NXT env normalises in float64, the simulated arm in float32 (its whole
read-out is float32, and its C kernel, csrc/arm_readout.c, computes the same bits from the same
:meth:`Normaliser.table`). ``low`` and ``s`` are rounded to the dtype once (``s`` is computed in float64).

No range overflows: every finite input gives a finite result in [0, 1]. A declared range must fit the
dtype's arithmetic (``|low|``, ``|high|``, ``high − low`` and ``s`` at most half the dtype's largest
value), else :meth:`Normaliser.declare` refuses it; a value far outside it gives ±inf in the rule, clipped
to 0 or 1. A running range may grow from −max to +max of the dtype or be as narrow as two neighbouring
subnormals; where the rule could overflow there, the value is ``(v/2 − low/2) / (high/2 − low/2)`` (a wide
range) or ``(v − low) / (high − low)`` (a narrow one), in the dtype. Every other range keeps the rule
above, bit for bit. The C kernels have no running min–max (the arm declares every range), so this is the
only copy of it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["Normaliser", "normalise_rows"]


def normalise_rows(raw: np.ndarray, low: np.ndarray, scale: np.ndarray, clip: bool = True) -> np.ndarray:
    """``(raw − low) · scale``, clipped to [0, 1] when ``clip`` (a new array, in ``raw``'s dtype).

    ``low``/``scale`` come from :meth:`Normaliser.table` (0 and 0 where a slot has no label: 0 there). Pass
    ``clip=False`` only when every raw value lies within its declared range (the result is then the same).
    """
    norm = raw - low
    norm *= scale
    if clip:
        np.minimum(norm, 1.0, out=norm)
        np.maximum(norm, 0.0, out=norm)
    return norm


class Normaliser:
    """Declared ranges -> [0, 1], running min–max otherwise (module doc). A non-finite value raises
    ``ValueError`` naming the label.

    Args:
        ranges: declared ``label -> (low, high)``.
        dtype: the floating-point type of the arithmetic (float64 or float32). A running min–max label
            takes values the dtype can hold (float32: |v| ≤ 3.4e38); a larger one raises ``ValueError``.
    """

    def __init__(
        self, ranges: Mapping[str, tuple[float, float]] | None = None, dtype: type | np.dtype = np.float64
    ) -> None:
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"Normaliser: dtype must be float64 or float32, got {self.dtype}")
        self._max = float(np.finfo(self.dtype).max)
        self.ranges: dict[str, tuple[float, float]] = {}
        self.running: dict[str, list[float]] = {}
        for label, (lo, hi) in (ranges or {}).items():
            self.declare(label, lo, hi)

    def declare(self, label: str, low: float, high: float) -> None:
        """Declare ``label``'s range; it must be finite, ``high > low``, and fit the dtype (module doc)."""
        low, high = float(low), float(high)
        if not (math.isfinite(low) and math.isfinite(high)) or not high > low:
            raise ValueError(f"label {label!r}: range ({low}, {high}) must be finite with high > low")
        if not self._ordinary(low, high):
            raise ValueError(
                f"label {label!r}: range ({low}, {high}) does not fit {self.dtype} arithmetic: |low|, |high| "
                f"and high - low must be at most {self._max / 2:.3g}, and high - low at least "
                f"{2 / self._max:.3g}"
            )
        self.ranges[label] = (low, high)

    def _ordinary(self, lo: float, hi: float) -> bool:
        """Whether ``(v − lo) · (1 / (hi − lo))`` is safe in the dtype for v in [lo, hi] (2 to spare)."""
        half = 0.5 * self._max
        span = hi - lo  # float64; inf where it overflows
        return abs(lo) <= half and abs(hi) <= half and 2.0 / self._max <= span <= half

    def table(self, labels: Sequence[str | None]) -> tuple[np.ndarray, np.ndarray]:
        """``low`` and ``scale`` per slot (in the dtype) for the declared ``labels``; 0 and 0 for ``None``."""
        low, scale = np.zeros(len(labels)), np.zeros(len(labels))
        for i, label in enumerate(labels):
            if label is not None:
                lo, hi = self.ranges[label]
                low[i], scale[i] = lo, 1.0 / (hi - lo)
        return low.astype(self.dtype), scale.astype(self.dtype)

    def normalise(self, label: str, value: float) -> float:
        """``label``'s ``value`` in [0, 1]: its declared range, else the running min–max (module doc)."""
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"label {label!r}: non-finite sensor value {value!r}")
        t = self.dtype.type
        rng = self.ranges.get(label)
        if rng is None:
            if abs(value) > self._max:
                raise ValueError(f"label {label!r}: sensor value {value!r} is beyond the {self.dtype} range")
            mm = self.running.get(label)
            if mm is None:
                log.warning("label %r has no declared range: normalising with a running min-max", label)
                mm = self.running[label] = [value, value]
            mm[0], mm[1] = min(mm[0], value), max(mm[1], value)
            lo, hi = mm
            if hi <= lo:
                return 0.5
            if not self._ordinary(lo, hi):
                return self._extreme(value, lo, hi)
        else:
            lo, hi = rng  # declared, so ordinary (declare); more than a span outside, v − lo may overflow
            if not lo - (hi - lo) <= value <= hi + (hi - lo):
                with np.errstate(over="ignore"):  # ±inf there, clipped to 0 or 1: the same bits as ever
                    x = (t(value) - t(lo)) * t(1.0 / (hi - lo))
                return float(min(t(1.0), max(t(0.0), x)))
        x = (t(value) - t(lo)) * t(1.0 / (hi - lo))
        return float(min(t(1.0), max(t(0.0), x)))

    def _extreme(self, value: float, lo: float, hi: float) -> float:
        """A running range too wide or too narrow for the ordinary rule (module doc), in the dtype."""
        t = self.dtype.type
        v, lo_, hi_ = t(value), t(lo), t(hi)
        if hi - lo > 1.0:  # wide: halved, every term is finite (|v|, |lo|, |hi| ≤ max)
            h = t(0.5)
            x = (v * h - lo_ * h) / (hi_ * h - lo_ * h)
        else:  # narrow: the differences of nearby values are exact, the quotient finite
            span = hi_ - lo_
            if span == 0:  # distinct float64 values that the dtype rounds to one
                return 0.5
            x = (v - lo_) / span
        return float(min(t(1.0), max(t(0.0), x)))

    def __call__(self, sensation: Mapping[str, float]) -> dict[str, float]:
        """Normalise every pair of a sensation."""
        return {k: self.normalise(k, v) for k, v in sensation.items()}

    def state_dict(self) -> dict:
        return {"ranges": dict(self.ranges), "running": {k: list(v) for k, v in self.running.items()}}

    def load_state_dict(self, state: Mapping) -> None:
        self.ranges = {k: (float(a), float(b)) for k, (a, b) in state["ranges"].items()}
        self.running = {k: [float(a), float(b)] for k, (a, b) in state["running"].items()}
