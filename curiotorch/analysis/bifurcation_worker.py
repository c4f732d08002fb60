"""The run's bifurcation pictures (paper §3.1) drawn by a helper process that loads matplotlib early.

Importing matplotlib takes about half a second, as long as the rest of a one-step run's own work
(docs/train.md "Start-up"). The command line (``python -m curiotorch.train``) therefore starts this
module as a child process before it imports torch: the child loads matplotlib while the parent loads the
libraries, composes, builds and runs, then waits on its stdin for what to draw. At the end the parent sends
the histograms; the child draws them with :func:`curiotorch.analysis.bifurcation.draw_run`, the code an
in-process run uses, and answers with the files it wrote (the same bytes: the same code and matplotlib in
a fresh interpreter with the default settings).

Anything that goes wrong with the child (it could not start, died, answered nothing or an error) is no
error of the run: :meth:`BifurcationWorker.draw` then draws in the parent, as a run called in-process
(``curiotorch.train.run``, the tests) always does.

Protocol: one pickled ``dict`` of :func:`draw_run`'s arguments on stdin (then EOF); on stdout a JSON list of
the paths written, exit status 0; a failure is a traceback on stderr and exit status 1.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Seconds the parent waits for the child's pictures before drawing them itself.
TIMEOUT_S = 120.0

_prestarted: BifurcationWorker | None = None


class BifurcationWorker:
    """A child process that has loaded matplotlib and draws one run's pictures when asked (module doc)."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None
        try:
            if sys.executable:
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "curiotorch.analysis.bifurcation_worker"],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    env={**os.environ, "MPLBACKEND": "Agg"},
                )
        except OSError:  # no interpreter to start: the parent draws
            self.proc = None

    def draw(self, run: Path, counts: Any, names: Any, window: int, recon: Any, steps: int,
             max_robots: int, title: str, stem: str = "bifurcation") -> list[Path]:
        """:func:`curiotorch.analysis.bifurcation.draw_run` by the child, or in this process if it fails."""
        return self.request(run, counts, names, window, recon, steps, max_robots, title, stem)()

    def request(self, run: Path, counts: Any, names: Any, window: int, recon: Any, steps: int,
                max_robots: int, title: str, stem: str = "bifurcation") -> Callable[[], list[Path]]:
        """:meth:`draw`, sent now and answered later: the child draws while the caller goes on; the
        returned function waits for its paths (drawing in this process if the child fails)."""
        import numpy as np

        request = {"run": str(Path(run).resolve()), "counts": np.asarray(counts), "names": list(names),
                   "window": int(window), "recon": [list(map(int, r)) for r in recon], "steps": int(steps),
                   "max_robots": int(max_robots), "title": str(title), "stem": str(stem)}
        proc, self.proc = self.proc, None
        if proc is not None:
            try:  # the whole request, then EOF: the child starts drawing now
                proc.stdin.write(pickle.dumps(request))
                proc.stdin.close()
            except Exception:
                _stop(proc)
                proc = None
            else:
                proc.stdin = None  # closed: communicate() below only reads the answer

        def answer() -> list[Path]:
            if proc is not None:
                try:
                    out, _ = proc.communicate(timeout=TIMEOUT_S)
                    if proc.returncode == 0:
                        return [Path(p) for p in json.loads(out)]
                except Exception:
                    _stop(proc)
            from curiotorch.analysis.bifurcation import draw_run

            return draw_run(Path(run), counts, names, window, recon, steps, max_robots, title, stem)

        return answer

    def close(self) -> None:
        """Stop the child if it was never asked to draw (a run that failed or had nothing to write)."""
        proc, self.proc = self.proc, None
        if proc is not None:
            _stop(proc)


def _stop(proc: subprocess.Popen) -> None:
    try:
        proc.kill()
        proc.communicate(timeout=10)
    except Exception:
        pass


def prestart() -> None:
    """Start the worker a later :func:`take` hands out (the command line calls it first thing)."""
    global _prestarted
    if _prestarted is None:
        _prestarted = BifurcationWorker()


def waiting() -> bool:
    """True while a prestarted worker waits to be taken (the run then does not load matplotlib itself)."""
    return _prestarted is not None


def take() -> BifurcationWorker | None:
    """The prestarted worker (once), or None: a run called in-process draws in its own process."""
    global _prestarted
    worker, _prestarted = _prestarted, None
    return worker


def discard() -> None:
    """Stop a prestarted worker nobody took (the command failed before its run drew anything)."""
    worker = take()
    if worker is not None:
        worker.close()


def read_rgb(path: str | Path):
    """``[H, W, 3]`` uint8 of a PNG the pictures wrote, as ``matplotlib.image.imread(path)[..., :3] * 255``
    cast to uint8 gives it (float32 / 255, then × 255, truncated), read with Pillow alone."""
    import numpy as np
    from PIL import Image

    with Image.open(path) as im:
        a = np.asarray(im)
    f = np.divide(a, 255, dtype=np.float32)  # matplotlib's PNG reading: 8-bit values / (2**8 - 1)
    return (f[..., :3] * 255).astype(np.uint8)


def main() -> int:
    """The child: load matplotlib now, then draw what stdin asks for (module doc)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import numpy as np

    from curiotorch.analysis.bifurcation import draw_run, figure

    # one throwaway picture while the parent is still busy: fonts, text layout and the PNG writer ready
    # (the real picture's bytes are the same: tests/test_bifurcation.py)
    figure(np.eye(3), ["A1", "A2", "A3"], 1, [1], "warm-up", 3).savefig(io.BytesIO(), format="png")
    data = sys.stdin.buffer.read()
    if not data:  # the parent closed the pipe without a request: nothing to draw
        return 0
    r = pickle.loads(data)
    paths = draw_run(Path(r["run"]), r["counts"], r["names"], r["window"], r["recon"], r["steps"],
                     r["max_robots"], r["title"], r["stem"])
    sys.stdout.write(json.dumps([str(p) for p in paths]))
    return 0


if __name__ == "__main__":
    code = main()
    # the pictures are written and closed: end here, without the interpreter's teardown of matplotlib and
    # numpy (~0.2 s the parent would wait for, as it waits for this process to end)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
