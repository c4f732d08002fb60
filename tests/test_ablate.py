"""``python -m curiotorch.ablate``: plans, statistics, a tiny sweep through Hydra's launchers, resume."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from curiotorch import ablate
from curiotorch.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
TINY = ["ablate=tiny", "seeds=2", "steps=200"]


def _cli(args, cwd, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "curiotorch.ablate", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


# ---------------------------------------------------------------------------------------------- statistics
def test_t_quantiles_and_intervals():
    assert ablate.t975(1) == 12.706 and ablate.t975(30) == 2.042
    assert ablate.t975(31) == pytest.approx(2.0395, abs=2e-3)
    assert ablate.t975(120) == pytest.approx(1.980, abs=1e-3)
    m, h, n = ablate.mean_ci([1.0, 2.0, 3.0, float("nan")])
    assert (m, n) == (2.0, 3) and h == pytest.approx(4.303 / math.sqrt(3))
    assert math.isnan(ablate.mean_ci([5.0])[1]) and ablate.mean_ci([])[2] == 0
    p, lo, hi = ablate.wilson(5, 10)
    assert p == 0.5 and lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert ablate.wilson(0, 4)[1] == 0.0 and ablate.wilson(4, 4)[2] == pytest.approx(1.0)


# ---------------------------------------------------------------------------------------------- plans
def test_plan_composes_every_variant(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = ablate.plan([*TINY, "logging.checkpoint_every=50", "network.alpha=0.3", "name=s",
                     "hydra/launcher=basic"])
    assert list(p["variants"]) == ["paper", "greedy"] and p["launcher"] == ["hydra/launcher=basic"]
    job = p["variants"]["greedy"]
    assert "batch_size=2" in job and "steps=200" in job and "name=greedy" in job
    assert f"runs_dir={Path('runs') / 's'}" in job
    assert "policy.epsilon=0.0" in job and "network.alpha=0.3" in job
    assert "logging.checkpoint_every=50" in job and "logging.checkpoint_every=100" not in job  # wins
    quick = ablate.plan(["preset=quick", "ablate=tiny"])
    assert (quick["seeds"], quick["steps"]) == (4, 2000)
    assert ablate.plan(["preset=quick", "ablate=tiny", "seeds=3"])["seeds"] == 3
    assert list(tmp_path.iterdir()) == []  # a plan writes nothing


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["ablate=nope"], "valid choices: "),
        (["ablate=tiny", "seeds=0"], "seeds=0"),
        (["ablate=tiny", "steps=x"], "steps=x"),
        (["ablate=tiny", "preset=slow"], "no such preset"),
        (["ablate=tiny", "agent.epsilonn=0.1"], "variant 'paper': unknown key 'agent.epsilonn'"),
        (["ablate=tiny", "seeds=1,2"], "sweeps are variants"),
        (["ablate=tiny", "hydra.sweep.dir=x"], "hydra.* settings are fixed"),
        (["resume=runs/none"], "not an ablation sweep folder"),
        (["resume=runs/none", "seeds=3"], "keeps its plan"),
        (["ablate=tiny", "policy.epsilon=0.2"], "'policy.epsilon=0.2' changes what variant(s) greedy "
                                                "(policy.epsilon=0.0) set, so the sweep would mislabel them"),
        (["ablate=options", "policy.epsilon=0.2"], "variant(s) greedy (policy.epsilon=0.0), epsilon-0.3 "
                                                   "(policy.epsilon=0.3) set"),
        (["ablate=options", "schedule=paper"], "revisit (schedule=revisit), subtractive"),
        (["ablate=tiny", "~policy.epsilon"], "greedy (policy.epsilon=0.0)"),
    ],
)
def test_plan_errors_are_one_line(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as info:
        ablate.plan(args)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert ablate.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("config error: ") and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_an_override_that_agrees_with_every_variant_is_taken():
    """Only another value mislabels: an override that gives a key the value a variant sets anyway (0 for
    greedy's 0.0; the revisit variants' own schedule) applies to every variant."""
    p = ablate.plan(["ablate=tiny", "seeds=1", "steps=10", "policy.epsilon=0"])  # greedy's 0.0 == 0
    assert "policy.epsilon=0" in p["variants"]["paper"]
    p = ablate.plan(["ablate=default", "seeds=1", "steps=10", "schedule=revisit"])  # revisit variants agree
    assert "schedule=revisit" in p["variants"]["paper"]


@pytest.mark.parametrize("launcher", ["hydra/launcher=nonexistent", "hydra/launcher=ray",
                                      "hydra.launcher.n_jobs=abc"])
def test_a_bad_launcher_is_refused_before_anything_is_written(tmp_path, launcher, capsys):
    """The launcher is composed and instantiated before the sweep folder exists: nothing is left behind
    (a missing extra, `ray`, is named with its pip command)."""
    args = ["ablate=tiny", "seeds=1", "steps=10", "name=x", f"runs_dir={tmp_path / 'runs'}", launcher]
    assert ablate.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("config error: ") and err.count("\n") == 1
    if launcher.endswith("ray"):
        assert "curiotorch[ray]" in err and "valid choices: basic, joblib" in err
    assert list(tmp_path.iterdir()) == []


def test_summary_gives_the_n_of_each_cell():
    """A mean over fewer robots than the variant has says so; a statement's cell gives k/n over the robots
    that reached its span, and "–" where none did."""
    import pandas as pd

    df = pd.DataFrame({"variant": ["a"] * 4, "entropy": [1.0, 2.0, 3.0, 4.0],
                       "shift_latency_4000": [200.0, float("nan"), 400.0, float("nan")],
                       "fig6_phase1_shared": [True, False, True, True],
                       "fig6_phase2_prefers_A1": [None] * 4,
                       "fig6_shift_to_A2_at_4000": [True, None, False, None],
                       "loose_phase1_no_majority": [True, True, True, True]})
    text = ablate.summary_markdown(df, "t")
    row = next(line for line in text.splitlines() if line.startswith("| a | 4 |"))
    assert "| 2.5 ± 2.1 |" in row and "| 300 ± 1.3e+03 (n = 2) |" in row
    stated = [line for line in text.splitlines() if line.startswith("| a | ") and "%" in line]
    assert stated[0] == "| a | 75 % [30, 95] 3/4 | – | 50 % [9, 91] 1/2 |"
    assert stated[1] == "| a | 100 % [51, 100] 4/4 |"
    assert "| variant | phase1_no_majority |" in text and "Looser readings" in text


def test_default_sweep_files_name_the_fixed_overrides():
    default = ablate.load_sweep_file("default")
    assert default["seeds"] == 32 and default["steps"] == 10_000
    overrides = {o for v in default["variants"].values() for o in v}
    for net in ("perceptron", "mlp", "dqn", "tabular", "random"):
        assert f"network={net}" in overrides
    for mot in ("wundt", "novelty", "none", "progress"):
        assert f"motivation={mot}" in overrides
    assert {"agent.structure_memory=true", "schedule=revisit"} <= overrides
    assert ablate.DEFAULT_SWEEP == "default"
    ablate.plan([f"ablate={ablate.DEFAULT_SWEEP}", "seeds=1", "steps=10"])  # the default composes today


# ---------------------------------------------------------------------------------------------- sweeps
@pytest.fixture(scope="module")
def joblib_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ablate")
    proc = _cli([*TINY, "name=j"], cwd=tmp)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    return tmp, out


def test_tiny_sweep_through_joblib(joblib_sweep):
    import pandas as pd

    tmp, out = joblib_sweep
    sweep = tmp / "runs" / "j"
    assert sorted(p.name for p in tmp.iterdir()) == ["runs"]  # Hydra wrote nothing else
    for name in ("sweep.yaml", "results.csv", "summary.md", "bifurcation_grid.png", "metrics.png"):
        assert (sweep / name).is_file(), name
    df = pd.read_csv(sweep / "results.csv")
    assert len(df) == 4 and sorted(set(df["variant"])) == ["greedy", "paper"]
    assert df["seed"].tolist() == [0, 1, 0, 1] and (df["steps"] == 200).all()
    assert set(df.loc[df["variant"] == "greedy", "param.policy.epsilon"]) == {0.0}
    assert set(df.loc[df["variant"] == "paper", "param.policy.epsilon"]) == {0.1}
    assert (df["param.batch_size"] == 2).all() and "fig6_phase1_shared" in df.columns
    summary = (sweep / "summary.md").read_text()
    assert "| paper | 2 |" in summary and "| greedy | 2 |" in summary and "Wilson" in summary
    assert "| variant | n | entropy |" in summary and "summary: " in out
    for v in ("paper", "greedy"):
        assert any((sweep / "tensorboard" / v).glob("events.out.tfevents.*")), v
        assert json.loads((sweep / v / "metrics.json").read_text())["batch_size"] == 2


def test_results_read_the_metrics_the_jobs_wrote(joblib_sweep):
    """Each job writes its robots' metrics as it finishes; the aggregation reads them and gets what computing
    them again from the traces gives (and recomputes when the file is stale or made at another window)."""
    from pandas.testing import assert_frame_equal

    from curiotorch.analysis.metrics import cached_metrics_for_run, metrics_for_run

    run = joblib_sweep[0] / "runs" / "j" / "paper"
    assert (run / "robot_metrics.csv").is_file()
    fresh = metrics_for_run(run)
    assert_frame_equal(cached_metrics_for_run(run), fresh, check_dtype=False)
    stale = fresh.assign(entropy=-1.0, window=fresh["window"] + 1)
    (run / "robot_metrics.csv").write_text(stale.to_csv(index=False))
    assert_frame_equal(cached_metrics_for_run(run), fresh, check_dtype=False)  # other window: recomputed


def test_tensorboard_has_one_run_per_variant(joblib_sweep):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(joblib_sweep[0] / "runs" / "j" / "tensorboard" / "greedy"))
    ea.Reload()
    assert "attention/share/A1" in ea.Tags()["scalars"] and "ablate/entropy" in ea.Tags()["scalars"]
    assert "attention/bifurcation" in ea.Tags()["images"] and ea.PluginTagToContent("hparams")


def test_tensorboard_picture_is_the_runs_own_or_drawn(joblib_sweep, tmp_path):
    """The seed-averaged diagram in TensorBoard is the run's bifurcation.png (robots pooled), and is drawn
    again when that file is missing or unreadable."""
    import shutil

    from matplotlib.image import imread

    from curiotorch.ablate import _counts, _pooled_picture

    run = tmp_path / "greedy"
    shutil.copytree(joblib_sweep[0] / "runs" / "j" / "greedy", run)
    counts, meta = _counts(run)
    own = _pooled_picture(run, counts, meta)
    assert own.dtype == np.uint8 and own.shape[2] == 3
    assert np.array_equal(own, (imread(run / "bifurcation.png")[..., :3] * 255).round().astype(np.uint8))
    (run / "bifurcation.png").write_bytes(b"not a png")
    drawn = _pooled_picture(run, counts, meta)
    assert drawn.dtype == np.uint8 and drawn.shape[2] == 3 and drawn.std() > 0
    (run / "bifurcation.png").unlink()
    assert np.array_equal(_pooled_picture(run, counts, meta), drawn)


def test_tiny_sweep_through_submitit_local(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    proc = _cli(["ablate=tiny", "seeds=1", "steps=100", "name=s", "hydra/launcher=submitit_local",
                 "hydra.launcher.timeout_min=5"], cwd=tmp_path)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    sweep = tmp_path / "runs" / "s"
    assert any((sweep / ".submitit").glob("*/*_result.pkl"))  # real submitit jobs ran
    assert (sweep / "results.csv").read_text().count("\n") == 3  # header + 2 variants x 1 seed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_a_killed_sweep_resumes(tmp_path):
    """Kill the sweep while its second variant runs (after a checkpoint); resume: the finished variant is
    kept as it was, the half-finished one continues from its checkpoint."""
    args = ["ablate=tiny", "seeds=1", "steps=1500", "name=k", "hydra/launcher=basic"]
    proc = _cli(args, cwd=tmp_path, start_new_session=True)
    sweep = tmp_path / "runs" / "k"
    ckpts = sweep / "greedy" / "checkpoints"
    def past_start() -> bool:  # a checkpoint after step 0 (the run also saves one at its start)
        return any(p.name != "ckpt-000000000.pt" for p in ckpts.glob("ckpt-*.pt"))

    deadline = time.monotonic() + 1200
    while not past_start() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert past_start(), "no checkpoint of the second variant before the kill"
    assert not (sweep / "greedy" / "metrics.json").exists(), "the variant finished before the kill"
    first = (sweep / "paper" / "metrics.json").stat().st_mtime_ns
    resumed = _cli(["resume=runs/k"], cwd=tmp_path)
    out, err = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, err
    assert "1 finished already" in out
    assert (sweep / "paper" / "metrics.json").stat().st_mtime_ns == first  # not rerun
    m = json.loads((sweep / "greedy" / "metrics.json").read_text())
    assert m["steps"] == 1500
    assert m["timing"]["steps_this_session"] < 1500  # continued from its checkpoint
    assert (sweep / "results.csv").read_text().count("\n") == 3


def test_every_sweep_file_loads():
    from curiotorch.config import group_options

    for name in group_options("ablate"):
        sweep = ablate.load_sweep_file(name)
        assert sweep["variants"], name


def test_the_docs_ablate_commands_plan(tmp_path, monkeypatch):
    """Every `python -m curiotorch.ablate ...` line of the docs' bash blocks composes every variant (the
    README's example once gave a key another value than two variants set: refused now, so it fails here)."""
    import re
    import shlex

    lines = []
    for doc in (ROOT / "README.md", ROOT / "docs" / "ablate.md", ROOT / "docs" / "fidelity.md"):
        for block in re.findall(r"^```bash\n(.*?)^```", doc.read_text(), re.S | re.M):
            lines += [ln.split("#")[0] for ln in block.splitlines()
                      if ln.startswith("python -m curiotorch.ablate")]
    monkeypatch.chdir(tmp_path)
    checked = 0
    for line in lines:
        args = shlex.split(line)[3:]
        if any(a.startswith(("resume=", "-")) for a in args):
            continue
        ablate.plan(args)
        checked += 1
    assert checked >= 6
