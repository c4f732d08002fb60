"""Config composition and errors: unknown keys / bad values stop before anything is written."""

import pytest

from curiotorch.config import ConfigError, compose, expand_sweeps
from curiotorch.train import PAPER_STEPS, agent_kwargs, env_kwargs, main, run_length


def test_zero_argument_config_is_the_paper_experiment():
    cfg = compose([])
    assert (cfg.env.name, cfg.schedule.name, cfg.network.name) == ("arm", "paper", "perceptron")
    assert (cfg.steps, cfg.batch_size, cfg.seed) == (None, 1, 0)  # steps: the schedule's (10 000)
    assert cfg.logging.window == 200
    kw = agent_kwargs(cfg)
    assert kw["network"]["name"] == "perceptron" and kw["policy"]["epsilon"] == 0.1
    assert kw["novelty"]["shape"] == [6, 6] and kw["motivation"]["name"] == "wundt"
    assert (kw["dtype"], kw["backend"], kw["structure_memory"]) == ("float32", "auto", False)
    assert env_kwargs(cfg) == {"batch_size": 1, "seed": 0, "schedule": "paper"}


def test_overrides_compose():
    cfg = compose(["steps=20000", "seed=3", "batch_size=64", "schedule=subtractive", "network=perceptron",
                   "policy.epsilon=0.2", "novelty.lr=0.5"])
    assert (cfg.steps, cfg.seed, cfg.batch_size, cfg.schedule.name, cfg.policy.epsilon) == (20000, 3, 64,
                                                                                           "subtractive", 0.2)
    assert cfg.novelty.lr == 0.5


def test_old_agent_spellings_set_the_owning_part():
    cfg = compose(["agent.epsilon=0.3", "agent.som_lr=0.5", "agent.alpha=0.25", "agent.novelty_scale=1.5"])
    assert (cfg.policy.epsilon, cfg.novelty.lr, cfg.network.alpha, cfg.motivation.novelty_scale) == (
        0.3, 0.5, 0.25, 1.5)


def test_parts_are_selected_by_group_or_target():
    cfg = compose(["network=tabular", "motivation=novelty"])
    assert cfg.network._target_.endswith("TabularQ") and cfg.motivation.scale == 1.0
    # a retargeted part keeps only the keys its new class takes, and records its defaults
    cfg = compose(["network._target_=curiotorch.networks.uniform.RandomQ"])
    assert cfg.network.name == "random" and "alpha" not in cfg.network


def test_nxt_port_passes_through():
    cfg = compose(["env=nxt", "env.port=/dev/rfcomm0"])
    kw = env_kwargs(cfg)
    assert kw == {"batch_size": 1, "seed": 0, "port": "/dev/rfcomm0"} and cfg.env.name == "nxt"


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ("stepz=3", ["stepz", "steps", "seed", "batch_size"]),
        ("agent.epsilom=0.1", ["agent.epsilom", "dtype", "backend", "structure_memory"]),
        ("policy.epsilom=0.1", ["policy.epsilom", "epsilon"]),
        ("network.hidden=[8]", ["network.hidden", "alpha", "gamma"]),
        ("network._target_=nowhere.Net", ["network._target_", "nowhere"]),
        ("network.alpha=0", ["network.alpha", "(0, 1]"]),
        ("network.alpha=nan", ["network.alpha", "finite"]),
        ("novelty.lr=1.5", ["novelty.lr", "(0, 1]"]),
        ("novelty.tau=0", ["novelty.tau", "(0, inf)"]),
        ("motivation=nope", ["motivation", "wundt", "novelty", "none", "progress"]),
        ("agent.backend=cuda", ["agent.backend", "auto", "torch", "native"]),
        ("network=nope", ["network", "perceptron"]),
        ("schedule=nope", ["schedule", "paper", "subtractive", "revisit"]),
        ("env=nope", ["env", "arm", "nxt"]),
        ("logging.windw=3", ["logging.windw", "window"]),
        ("steps=abc", ["steps", "abc"]),
        ("batch_size=0", ["batch_size"]),
        ("agent.epsilon=2", ["policy.epsilon", "[0, 1]"]),
        ("policy.epsilon=2", ["policy.epsilon", "[0, 1]"]),
        ("network.activation=relu", ["network.activation", "linear", "sigmoid", "tanh"]),
        ("novelty.shape=[6]", ["novelty.shape"]),
        ("logging.tensorboard=maybe", ["logging.tensorboard", "true or false"]),
        ("+foo=1", ["foo"]),
        ("seed=1,2", ["-m"]),
        ("hydra.run.dir=x", ["hydra"]),
        ("steps=", ["steps"]),
    ],
)
def test_bad_config_is_named(override, names):
    with pytest.raises(ConfigError) as err:
        compose([override])
    for name in names:
        assert name in str(err.value), (name, str(err.value))


def test_cli_error_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    runs = tmp_path / "runs"
    for bad in (["stepz=1"], ["network=nope"], ["network.alpha=-1"], ["--frobnicate"]):
        assert main([*bad, f"runs_dir={runs}"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("config error:")
    assert list(tmp_path.iterdir()) == []  # no runs/, no outputs/, no .hydra


def test_multirun_expansion():
    jobs = expand_sweeps(["seed=0,1", "network=perceptron", "steps=range(100,300,100)"], multirun=True)
    assert jobs == [
        ["seed=0", "network=perceptron", "steps=100"],
        ["seed=0", "network=perceptron", "steps=200"],
        ["seed=1", "network=perceptron", "steps=100"],
        ["seed=1", "network=perceptron", "steps=200"],
    ]
    assert [compose(j).seed for j in jobs] == [0, 0, 1, 1]


def test_help_and_cfg(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "network: dqn, mlp, perceptron, random, structure, tabular" in out and "schedule:" in out
    assert "motivation: none, novelty, progress, wundt" in out
    assert main(["--cfg", "seed=5"]) == 0
    assert "seed: 5" in capsys.readouterr().out


def test_resume_errors(tmp_path, capsys):
    assert main([f"resume={tmp_path / 'nope'}"]) == 2
    assert "not a curiotorch run folder" in capsys.readouterr().err
    (tmp_path / "r").mkdir()
    from omegaconf import OmegaConf

    OmegaConf.save(compose(["steps=10", "logging=minimal"]), tmp_path / "r" / "config.yaml")
    (tmp_path / "r" / "checkpoints").mkdir()  # as a run killed while writing its first checkpoint leaves it
    (tmp_path / "r" / "checkpoints" / ".ckpt-000000000.pt.tmp").write_bytes(b"torn")
    assert main([f"resume={tmp_path / 'r'}"]) == 0  # nothing to resume from: the run starts again there
    assert "no checkpoint yet; the run starts again from step 0" in capsys.readouterr().err
    assert (tmp_path / "r" / "metrics.json").is_file()
    assert not list((tmp_path / "r" / "checkpoints").glob(".*.tmp"))


def test_one_run_length_the_schedules_unless_steps_is_given():
    class Scheduled:
        total_steps = 600

    assert run_length(compose([]), Scheduled()) == 600
    assert run_length(compose(["steps=50"]), Scheduled()) == 50
    assert run_length(compose([]), object()) == PAPER_STEPS == 10000  # no schedule (a real NXT)
    assert run_length(compose(["steps=70"]), object()) == 70
