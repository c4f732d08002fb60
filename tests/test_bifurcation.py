"""Modified bifurcation diagram (paper §3.1): counts, normalisation, phases, the redraw command."""

import json

import numpy as np
import pytest

from curiotorch.analysis.attention import (
    entropy_bits,
    phases,
    reconfiguration_steps,
    shares,
    summary_paragraph,
    window_histograms,
)
from curiotorch.analysis.bifurcation import figure, main, normalised, read_trace_actions, save


def test_window_counts_hand_made_sequence():
    # 5 steps per window; 12 steps -> 3 windows, the last one partial.
    actions = np.array([0, 0, 1, 2, 0, 1, 1, 1, 1, 2, 2, -1])
    counts = window_histograms(actions, n_actions=3, window=5)
    assert counts.tolist() == [[3, 1, 1], [0, 4, 1], [0, 0, 1]]


def test_window_counts_batched_equals_per_robot():
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=(450, 3))
    batched = window_histograms(actions, 4, 200)
    assert batched.shape == (3, 3, 4)
    for r in range(3):
        assert (batched[r] == window_histograms(actions[:, r], 4, 200)).all()
    assert batched.sum() == 450 * 3


def test_window_must_be_positive():
    with pytest.raises(ValueError, match="window"):
        window_histograms(np.zeros(3, int), 2, 0)


def test_whole_image_normalised_to_largest_count():
    img = normalised(np.array([[2, 0], [8, 4]]))
    assert img.max() == 1.0
    assert img.tolist() == [[0.25, 0.0], [1.0, 0.5]]
    assert normalised(np.zeros((2, 2))).max() == 0.0


def test_shares_entropy_and_phases():
    conf = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    acts = np.array([0, 0, 0, 0, 1, 2, 1, 2])
    ph = phases(conf, acts, 3)
    assert [(p["start"], p["end"], p["configuration"]) for p in ph] == [(0, 4, 0), (4, 8, 1)]
    assert ph[0]["shares"] == [1.0, 0.0, 0.0] and ph[0]["entropy"] == 0.0 and ph[0]["focus"] == 0
    assert ph[1]["shares"] == [0.0, 0.5, 0.5] and ph[1]["entropy"] == pytest.approx(1.0)
    assert reconfiguration_steps(conf) == [4]
    assert entropy_bits(np.array([1, 1, 1, 1])) == pytest.approx(2.0)
    assert shares(np.array([0, 0])).tolist() == [0.0, 0.0]
    text = summary_paragraph(ph, ["A1", "A2", "A3"], {0: "base", 1: "base+x"})
    assert "2 configuration phase(s)" in text and "A1 100%" in text and "base+x" in text


def test_figure_png_and_labels(tmp_path):
    counts = window_histograms(np.repeat([0, 1, 2], 400), 3, 200)
    fig = figure(counts, ["A1", "A2", "A3"], 200, reconfigurations=[400, 800], title="t", total_steps=1200)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time (steps)" and ax.get_ylabel() == "action"
    assert "window = 200" in fig.get_suptitle()
    assert [t.get_text() for t in ax.get_yticklabels()] == ["A1", "A2", "A3"]
    assert len(ax.lines) >= 2  # reconfiguration markers
    img = ax.images[0].get_array()
    assert img.shape == (3, 6) and float(img.max()) == 1.0
    path = save(fig, tmp_path / "b.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_title_of_a_long_run_name_fits_the_picture():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    counts = window_histograms(np.repeat([0, 1, 2, 3, 4, 5], 200), 6, 200)[None]
    fig = figure(counts[0], [f"A{i}" for i in range(1, 7)], 200, [400], "Modified bifurcation diagram\n"
                 "20261213-011134-arm-perceptron-s0-with-a-longer-name", 1200)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = fig._suptitle.get_window_extent(canvas.get_renderer())
    width, height = fig.bbox.width, fig.bbox.height
    assert box.x0 >= 0 and box.x1 <= width and box.y0 >= 0 and box.y1 <= height


def test_redraw_command_from_run_folder(tmp_path, capsys):
    import gzip

    run = tmp_path / "run"
    run.mkdir()
    acts = np.array([[0, 1]] * 150 + [[2, 2]] * 150)  # 300 steps, B = 2
    conf = np.array([[0, 0]] * 150 + [[1, 1]] * 150)
    counts = window_histograms(acts, 3, 100)
    meta = {
        "name": "run", "steps": 300, "batch_size": 2, "window": 100, "actions": ["A1", "A2", "A3"],
        "windows": {"histograms": counts.tolist()},
        "reconfiguration_steps": [reconfiguration_steps(conf[:, r]) for r in range(2)],
    }
    (run / "metrics.json").write_text(json.dumps(meta))
    rows = ["step,robot,configuration,action"]
    rows += [f"{t},{r},{conf[t, r]},A{acts[t, r] + 1}" for t in range(300) for r in range(2)]
    (run / "trace.csv.gz").write_bytes(gzip.compress(("\n".join(rows) + "\n").encode()))
    a, c = read_trace_actions(run / "trace.csv.gz", ["A1", "A2", "A3"])
    assert (a == acts).all() and (c == conf).all()
    assert main([str(run)]) == 0
    out = capsys.readouterr().out
    for name in ("bifurcation.png", "bifurcation_r0.png", "bifurcation_r1.png"):
        assert name in out and (run / name).read_bytes()[:4] == b"\x89PNG"
    # A different window is recomputed from the trace, into its own file.
    assert main([str(run), "--window", "50"]) == 0
    assert (run / "bifurcation_w50.png").is_file() and (run / "bifurcation_w50_r1.png").is_file()
    assert main([str(tmp_path / "missing")]) == 2
    assert "metrics.json" in capsys.readouterr().err


def _request(run_dir):
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 50, size=(2, 6, 3))
    return dict(run=run_dir, counts=counts, names=["A1", "A2", "A3"], window=20, recon=[[40], [60]],
                steps=120, max_robots=2, title="worker test")


def test_the_worker_draws_the_bytes_an_in_process_run_draws(tmp_path):
    from curiotorch.analysis import bifurcation_worker
    from curiotorch.analysis.bifurcation import draw_run

    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    own = draw_run(**{**_request(here)})
    worker = bifurcation_worker.BifurcationWorker()
    assert worker.proc is not None
    drawn = worker.draw(**_request(there))
    assert [p.name for p in drawn] == [p.name for p in own] == ["bifurcation.png", "bifurcation_r0.png",
                                                                "bifurcation_r1.png"]
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(own, drawn, strict=True))
    assert worker.proc is None  # used once


def test_a_failing_worker_draws_in_this_process(tmp_path):
    import subprocess
    import sys

    from curiotorch.analysis import bifurcation_worker

    worker = bifurcation_worker.BifurcationWorker()
    worker.close()
    worker.proc = subprocess.Popen([sys.executable, "-c", "import sys; sys.exit(1)"], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    paths = worker.draw(**_request(tmp_path))
    assert paths[0].name == "bifurcation.png" and len(paths) == 3 and all(p.is_file() for p in paths)


def test_prestart_take_and_discard():
    from curiotorch.analysis import bifurcation_worker

    assert not bifurcation_worker.waiting() and bifurcation_worker.take() is None
    bifurcation_worker.prestart()
    assert bifurcation_worker.waiting()
    proc = bifurcation_worker._prestarted.proc
    bifurcation_worker.discard()
    assert not bifurcation_worker.waiting() and proc.poll() is not None  # the child is stopped


def test_read_rgb_is_what_matplotlibs_imread_gives(tmp_path):
    from matplotlib.image import imread

    from curiotorch.analysis import bifurcation_worker
    from curiotorch.analysis.bifurcation import draw_run

    path = draw_run(**_request(tmp_path))[0]
    rgb = bifurcation_worker.read_rgb(path)
    assert rgb.dtype == np.uint8 and np.array_equal(rgb, (imread(path)[..., :3] * 255).astype(np.uint8))
