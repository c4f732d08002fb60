"""``python -m curiotorch.train`` end to end on the MuJoCo arm with the real agent (issue 4 §8)."""

import gzip
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCHEDULE = """\
name: short
steps: 600
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 200, attach: accelerometer}
  - {step: 400, attach: motor2}
"""


def _cli(args, cwd, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "curiotorch.train", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "short.yaml").write_text(SCHEDULE)
    proc = _cli(["name=e2e", f"schedule.name={tmp / 'short.yaml'}"], cwd=tmp)  # 600 steps: the schedule's
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return tmp, out, err


def test_cli_run_folder(e2e):
    tmp, out, err = e2e
    run = tmp / "runs" / "e2e"
    assert f"Run folder: runs{os.sep}e2e" in out and "configuration phase(s)" in out
    assert "step/s" in err and "mean reward" in err  # the progress bar
    assert sorted(p.name for p in tmp.iterdir()) == ["runs", "short.yaml"]  # nothing else written
    for name in ("config.yaml", "trace.csv.gz", "metrics.json", "bifurcation.png"):
        assert (run / name).is_file(), name
    assert (run / "bifurcation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (run / "checkpoints" / "ckpt-000000600.pt").is_file()
    assert "\nsteps: 600\n" in (run / "config.yaml").read_text()  # the schedule's run length, recorded
    assert "Inspect: tensorboard --logdir" in out


def test_cli_trace_and_metrics(e2e):
    pd = pytest.importorskip("pandas")
    run = e2e[0] / "runs" / "e2e"
    df = pd.read_csv(run / "trace.csv.gz")
    assert len(df) == 600 and list(df.columns[:7]) == ["step", "robot", "configuration", "action", "reward",
                                                       "novelty", "td_error"]
    for col in ("s/degs", "s/speed4", "s/mov4", "s/xa", "q/A1", "q/A3", "q/A4", "q/A6"):
        assert col in df.columns, col
    assert df["s/xa"][:200].isna().all() and df["s/xa"][200:].notna().all()
    assert df["q/A4"][:400].isna().all() and df["q/A4"][400:].notna().all()
    assert df["s/degs"].between(0, 1).all() and df["reward"].notna().all()
    m = json.loads((run / "metrics.json").read_text())
    assert m["reconfiguration_steps"] == [[200, 400]] and len(m["phases"][0]) == 3
    assert m["actions"] == ["A1", "A2", "A3", "A4", "A5", "A6"] and m["window"] == 200
    from curiotorch import native  # the run says who computed its steps: native wherever it can be built

    assert m["timing"]["agent_backend"] == ("native" if native.library() is not None else "torch")


def test_cli_tensorboard(e2e):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(e2e[0] / "runs" / "e2e"), size_guidance={"scalars": 0, "images": 0})
    ea.Reload()
    scalars = ea.Tags()["scalars"]
    for tag in ("curiosity/reward", "curiosity/novelty", "learning/td_error", "learning/q_max",
                "attention/share/A1", "attention/share/A4", "attention/entropy", "env/labels", "env/actions"):
        assert tag in scalars, tag
    labels = [e.value for e in ea.Scalars("env/labels")]
    assert labels[0] == 3 and labels[-1] == 11  # degs speed4 mov4 (+ xa..zt, + speed5 mov5)
    assert "attention/bifurcation" in ea.Tags()["images"]
    assert ea.PluginTagToContent("hparams")


def test_cli_resume_after_kill_equals_uninterrupted(tmp_path):
    common = ["steps=1200", "logging.checkpoint_every=300", "logging.tensorboard=false",
              "logging.progress=false"]
    whole = _cli([*common, "name=whole"], cwd=tmp_path)
    killed = _cli([*common, "name=killed"], cwd=tmp_path)
    ckpts = tmp_path / "runs" / "killed" / "checkpoints"
    deadline = time.monotonic() + 240
    while not any(p.name >= "ckpt-000000300.pt" for p in ckpts.glob("ckpt-*.pt")) and killed.poll() is None \
            and time.monotonic() < deadline:  # ckpt-300 is pruned at 900: a busy host may miss it
        time.sleep(0.01)
    killed.send_signal(signal.SIGKILL)
    killed.communicate(timeout=60)
    assert killed.returncode == -signal.SIGKILL
    assert not (tmp_path / "runs" / "killed" / "trace.csv.gz").exists(), "run finished before the kill"
    resumed = _cli(["resume=runs/killed"], cwd=tmp_path)
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    _, err = whole.communicate(timeout=300)
    assert whole.returncode == 0, err
    a = gzip.decompress((tmp_path / "runs" / "whole" / "trace.csv.gz").read_bytes())
    b = gzip.decompress((tmp_path / "runs" / "killed" / "trace.csv.gz").read_bytes())
    assert a.count(b"\n") == 1201
    assert a == b


def test_multirun_sweep_and_extend(tmp_path, monkeypatch, capfd):
    from curiotorch.train import main

    monkeypatch.chdir(tmp_path)
    args = ["-m", "seed=0,1", "steps=40", "logging=minimal", "runs_dir=sweep", "network=perceptron"]
    assert main(args) == 0
    out = capfd.readouterr().out
    assert "tensorboard" not in out and "Picture: " in out  # logging=minimal writes no events
    runs = sorted((p.name for p in (tmp_path / "sweep").iterdir()), key=lambda n: n[-3:])  # parallel jobs
    assert len(runs) == 2 and runs[0].endswith("-s0") and runs[1].endswith("-s1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep"]
    for r in runs:
        m = json.loads((tmp_path / "sweep" / r / "metrics.json").read_text())
        assert m["steps"] == 40 and not (tmp_path / "sweep" / r / "trace.csv.gz").exists()
    first = tmp_path / "sweep" / runs[0]
    # A finished run can be extended from its final checkpoint; other overrides are refused.
    assert main([f"resume={first}", "steps=60"]) == 0
    assert json.loads((first / "metrics.json").read_text())["steps"] == 60
    capfd.readouterr()
    assert main([f"resume={first}", "seed=3"]) == 2
    assert "only steps" in capfd.readouterr().err
    assert main([f"resume={first}"]) == 0  # complete: nothing to do
    assert "the run is complete (steps=60)" in capfd.readouterr().out


def test_env_errors_stop_before_the_run_folder(tmp_path, monkeypatch, capsys):
    from curiotorch.train import main

    monkeypatch.chdir(tmp_path)
    assert main([f"schedule.name={tmp_path / 'nope.yaml'}", "runs_dir=r"]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    assert main(["env.noise_scle=0", "runs_dir=r"]) == 2
    err = capsys.readouterr().err
    assert "noise_scle" in err and "noise_scale" in err  # the arm's own parameters are listed
    assert list(tmp_path.iterdir()) == []


def test_a_fault_mid_run_keeps_the_checkpoints_and_resumes(tmp_path, monkeypatch, capsys):
    """A fault during a run (here: a diverged physics read-out) stops it with a resume hint; the periodic
    checkpoint survives and the run continues from it to the end."""
    from curiotorch import agent as agent_mod
    from curiotorch.train import main

    monkeypatch.chdir(tmp_path)
    real = {name: getattr(agent_mod.CuriousAgent, name) for name in ("step", "step_into")}

    def faulty(name):
        def step(self, values, *args):
            if self.t == 150:
                raise FloatingPointError("non-finite sensor values for labels ['degs'] (physics diverged?)")
            return real[name](self, values, *args)

        return step

    for name in real:  # the collector calls step_into (the TorchRL-style policy would call step)
        monkeypatch.setattr(agent_mod.CuriousAgent, name, faulty(name))
    args = ["steps=300", "name=fault", "logging=minimal", "logging.checkpoint_every=100",
            "logging.log_every=50"]
    assert main(args) == 2
    out, err = capsys.readouterr()
    assert err.startswith("error: FloatingPointError: non-finite sensor value") and err.count("\n") == 1
    assert "Stopped by FloatingPointError at step" in out and "resume=runs/fault" in out
    ckpts = sorted(p.name for p in (tmp_path / "runs" / "fault" / "checkpoints").glob("ckpt-*.pt"))
    assert ckpts and int(ckpts[-1].removeprefix("ckpt-").removesuffix(".pt")) == 100
    for name, fn in real.items():
        monkeypatch.setattr(agent_mod.CuriousAgent, name, fn)
    assert main(["resume=runs/fault"]) == 0
    assert json.loads((tmp_path / "runs" / "fault" / "metrics.json").read_text())["steps"] == 300


def test_only_the_command_line_settles_the_heap(monkeypatch, capsys):
    """``main()`` as the command line freezes the collector's objects (after torch is loaded and at the end;
    docs/train.md "Start-up"); ``main(args)`` from Python, as every test here, leaves it alone."""
    import gc

    from curiotorch.train import main

    calls = []
    monkeypatch.setattr(gc, "freeze", lambda: calls.append(1))
    assert main(["--cfg", "steps=1"]) == 0 and calls == []
    monkeypatch.setattr(sys, "argv", ["curiotorch-train", "--cfg", "steps=1"])
    assert main() == 0 and len(calls) == 2
    assert "steps: 1" in capsys.readouterr().out
