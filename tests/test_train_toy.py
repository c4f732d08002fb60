"""Training loop, run folder and exact resume, driven by the toy env/agent (no MuJoCo, no real agent)."""

import gzip
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from toy_agent import ToyAgent
from toy_env import ToyEnv

from curiotorch.config import compose
from curiotorch.train import run

ROOT = Path(__file__).resolve().parents[1]


def _toy_run(tmp_path, name, steps=600, b=1, extra=()):
    cfg = compose([f"steps={steps}", f"batch_size={b}", "logging.log_every=100",
                   "logging.checkpoint_every=200", f"runs_dir={tmp_path}", f"name={name}",
                   "logging.progress=false", *extra])
    return run(cfg, env=ToyEnv(b, seed=2, reconfigure_at=250), agent=ToyAgent(b, seed=2))


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    return _toy_run(tmp_path_factory.mktemp("runs"), "toy", extra=["logging.trace_extra=[link_up,raw]"])


def test_run_folder_files(toy_run):
    from omegaconf import OmegaConf

    names = {p.name for p in toy_run.iterdir()}
    assert {"config.yaml", "trace.csv.gz", "metrics.json", "bifurcation.png", "checkpoints"} <= names
    assert any(n.startswith("events.out.tfevents") for n in names)
    assert OmegaConf.load(toy_run / "config.yaml").steps == 600
    assert (toy_run / "bifurcation.png").read_bytes()[:4] == b"\x89PNG"
    ckpts = sorted((toy_run / "checkpoints").glob("ckpt-*.pt"))
    assert ckpts[-1].name == "ckpt-000000600.pt" and len(ckpts) == 2  # keep_checkpoints=2
    assert not list(toy_run.rglob("*.tmp"))


def test_trace_loads_with_pandas(toy_run):
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(toy_run / "trace.csv.gz")
    base = ["step", "robot", "configuration", "action", "reward", "novelty", "td_error"]
    assert list(df.columns) == [*base, "s/pos", "s/vel", "s/extra", "q/A1", "q/A2", "q/A3", "q/A4",
                                *("raw/pos", "raw/vel", "raw/extra")]  # trace_extra: raw in the trace
    assert len(df) == 600 and df["step"].tolist() == list(range(600))
    assert df["s/extra"][:250].isna().all() and df["s/extra"][250:].notna().all()
    assert df["q/A4"][:250].isna().all() and df["td_error"].isna().sum() == 1
    assert set(df["action"]) <= {"A1", "A2", "A3", "A4"}


def test_metrics(toy_run):
    m = json.loads((toy_run / "metrics.json").read_text())
    assert m["steps"] == 600 and m["batch_size"] == 1 and m["window"] == 200
    assert m["reconfiguration_steps"] == [[250]]
    assert m["configurations"] == {"0": "base", "1": "base+extra"}
    h = m["windows"]["histograms"]
    assert len(h) == 1 and len(h[0]) == 3 and sum(map(sum, h[0])) == 600
    ph = m["phases"][0]
    assert [(p["start"], p["end"]) for p in ph] == [(0, 250), (250, 600)]
    assert abs(sum(ph[1]["shares"]) - 1) < 1e-5 and sum(ph[1]["counts"]) == 350


def test_tensorboard_events(toy_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(toy_run), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    ea.Reload()
    tags = ea.Tags()
    for tag in ("curiosity/reward", "curiosity/novelty", "learning/td_error", "learning/q_max",
                "attention/share/A1", "attention/share/A4", "attention/entropy", "env/labels", "env/actions"):
        assert tag in tags["scalars"], tag
    assert [e.step for e in ea.Scalars("curiosity/reward")] == list(range(100, 700, 100))
    assert "attention/bifurcation" in tags["images"]
    assert any("reconfiguration" in t for t in tags["tensors"])
    plugins = ea.PluginTagToContent("hparams")
    assert plugins, "hparams summary missing"


def test_batched_run_writes_per_robot_images(tmp_path):
    d = _toy_run(tmp_path, "b3", steps=300, b=3, extra=["logging.robot_images=2"])
    assert (d / "bifurcation.png").is_file() and (d / "bifurcation_r1.png").is_file()
    assert not (d / "bifurcation_r2.png").exists()
    m = json.loads((d / "metrics.json").read_text())
    assert m["batch_size"] == 3 and len(m["phases"]) == 3 and "population_phases" in m


SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, {tests!r})
    from toy_agent import ToyAgent
    from toy_env import ToyEnv
    from curiotorch.config import compose
    from curiotorch.train import run

    class Killed(ToyEnv):
        kill_at = None
        def _step(self, td):
            out = super()._step(td)
            if self.step_count == self.kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            return out

    env, agent = Killed(1, seed=2, reconfigure_at=250), ToyAgent(1, seed=2)
    mode, runs = sys.argv[1], sys.argv[2]
    if mode == "resume":
        ov = ["resume=" + runs + "/killed"]
        run(compose(ov), ov, env=env, agent=agent)
    else:
        env.kill_at = 530 if mode == "kill" else None
        ov = ["steps=900", "logging.log_every=100", "logging.checkpoint_every=200", "logging.progress=false",
              "runs_dir=" + runs, "name=" + ("killed" if mode == "kill" else "whole")]
        run(compose(ov), ov, env=env, agent=agent)
    """
)


def test_resume_after_sigkill_equals_uninterrupted(tmp_path):
    script = tmp_path / "job.py"
    script.write_text(SCRIPT.format(tests=str(Path(__file__).parent)))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def job(mode):
        return subprocess.run([sys.executable, str(script), mode, str(tmp_path)], env=env, cwd=tmp_path,
                              capture_output=True, text=True, timeout=240)

    killed = job("kill")
    assert killed.returncode == -9, killed.stderr
    assert not (tmp_path / "killed" / "trace.csv.gz").exists()
    assert (tmp_path / "killed" / "checkpoints" / "ckpt-000000400.pt").is_file()
    resumed = job("resume")
    assert resumed.returncode == 0, resumed.stderr
    whole = job("whole")
    assert whole.returncode == 0, whole.stderr
    a = gzip.decompress((tmp_path / "whole" / "trace.csv.gz").read_bytes())
    b = gzip.decompress((tmp_path / "killed" / "trace.csv.gz").read_bytes())
    assert a.count(b"\n") == 901 and a == b
    ma, mb = (json.loads((tmp_path / n / "metrics.json").read_text()) for n in ("whole", "killed"))
    for m in (ma, mb):
        m.pop("timing"), m.pop("name")
    assert ma == mb
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(tmp_path / "killed"))
    ea.Reload()
    steps = [e.step for e in ea.Scalars("curiosity/reward")]
    assert steps == list(range(100, 1000, 100))  # the killed run's events past step 400 were purged
    assert not (tmp_path / "outputs").exists()
