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
    assert kw["network"] == "perceptron" and kw["epsilon"] == 0.1 and kw["som_shape"] == [6, 6]
    assert env_kwargs(cfg) == {"batch_size": 1, "seed": 0, "schedule": "paper"}


def test_overrides_compose():
    cfg = compose(["steps=20000", "seed=3", "batch_size=64", "schedule=subtractive", "network=perceptron",
                   "agent.epsilon=0.2"])
    assert (cfg.steps, cfg.seed, cfg.batch_size, cfg.schedule.name, cfg.agent.epsilon) == (20000, 3, 64,
                                                                                          "subtractive", 0.2)


def test_nxt_port_passes_through():
    cfg = compose(["env=nxt", "env.port=/dev/rfcomm0"])
    kw = env_kwargs(cfg)
    assert kw == {"batch_size": 1, "seed": 0, "port": "/dev/rfcomm0"} and cfg.env.name == "nxt"


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ("stepz=3", ["stepz", "steps", "seed", "batch_size"]),
        ("agent.epsilom=0.1", ["agent.epsilom", "epsilon", "alpha"]),
        ("network=nope", ["network", "perceptron"]),
        ("schedule=nope", ["schedule", "paper", "subtractive", "revisit"]),
        ("env=nope", ["env", "arm", "nxt"]),
        ("logging.windw=3", ["logging.windw", "window"]),
        ("steps=abc", ["steps", "abc"]),
        ("batch_size=0", ["batch_size"]),
        ("agent.epsilon=2", ["agent.epsilon", "[0, 1]"]),
        ("agent.activation=relu", ["agent.activation", "linear", "sigmoid", "tanh"]),
        ("agent.som_shape=[6]", ["agent.som_shape"]),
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
    for bad in (["stepz=1"], ["network=nope"], ["agent.alpha=-1"], ["--frobnicate"]):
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
    assert "network: perceptron" in out and "schedule:" in out
    assert main(["--cfg", "seed=5"]) == 0
    assert "seed: 5" in capsys.readouterr().out


def test_resume_errors(tmp_path, capsys):
    assert main([f"resume={tmp_path / 'nope'}"]) == 2
    assert "not a curiotorch run folder" in capsys.readouterr().err
    (tmp_path / "r").mkdir()
    from omegaconf import OmegaConf

    OmegaConf.save(compose(["steps=10"]), tmp_path / "r" / "config.yaml")
    assert main([f"resume={tmp_path / 'r'}"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["config.yaml"]


def test_one_run_length_the_schedules_unless_steps_is_given():
    class Scheduled:
        total_steps = 600

    assert run_length(compose([]), Scheduled()) == 600
    assert run_length(compose(["steps=50"]), Scheduled()) == 50
    assert run_length(compose([]), object()) == PAPER_STEPS == 10000  # no schedule (a real NXT)
    assert run_length(compose(["steps=70"]), object()) == 70
