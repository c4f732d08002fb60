"""The sweep's progress bar, fed by the variants' checkpoints (works for any launcher)."""

from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import Any

from curiotorch.ablate.resume import variant_state

__all__ = ["Progress"]


class Progress:
    """A progress bar over the whole sweep, fed by the variants' checkpoints (works for any launcher)."""

    def __init__(self, p: dict[str, Any], enabled: bool = True, every: float = 1.0) -> None:
        from tqdm import tqdm

        self.p, self.every = p, every
        total = p["steps"] * p["seeds"] * len(p["variants"])
        self.bar = tqdm(total=total, unit="robot-step", unit_scale=True, disable=not enabled,
                        desc=Path(p["sweep_dir"]).name, dynamic_ncols=True, mininterval=0.5)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.finished: set[str] = set()
        self.started = False

    def done(self) -> int:
        n = 0
        for v in self.p["variants"]:
            state, steps = variant_state(Path(self.p["sweep_dir"]) / v, self.p["steps"])
            n += steps
            if state == "done" and v not in self.finished:
                self.finished.add(v)
                if self.bar.disable and self.started:  # no terminal: one line per finished variant
                    print(f"variant {v} finished ({len(self.finished)}/{len(self.p['variants'])})",
                          file=sys.stderr, flush=True)
        return n * self.p["seeds"]

    def _loop(self) -> None:
        while not self.stop.wait(self.every):
            self.update()

    def update(self) -> None:
        n = self.done()
        self.bar.update(n - self.bar.n)

    def __enter__(self) -> Progress:
        self.update()
        self.started = True
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()
        self.update()
        self.bar.close()
