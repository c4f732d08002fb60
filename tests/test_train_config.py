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
        ("restart=true", ["restart=true", "resume=runs/<name>"]),
        ("restart=maybe", ["restart='maybe'", "true or false"]),
    ],
)
def test_bad_config_is_named(override, names):
    with pytest.raises(ConfigError) as err:
        compose([override])
    for name in names:
        assert name in str(err.value), (name, str(err.value))


@pytest.mark.parametrize(
    ("overrides", "shown"),
    [
        (["novelty.shape=[0,6]"], "novelty.shape=[0, 6]: expected two integers in [1, 65536]"),
        (["novelty.shape=[6,6,6]"], "novelty.shape=[6, 6, 6]: expected two integers"),
        (["novelty.shape=6"], "novelty.shape=6: expected two integers"),
        (["novelty.shape=[6.5,6]"], "novelty.shape=[6.5, 6]:"),
        (["network=mlp", "network.hidden=[16,0]"], "network.hidden=[16, 0]: expected a list of integers"),
        (["network=dqn", "network.hidden=[8,true]"], "network.hidden=[8, True]:"),
        (["network=dqn", "network.capacity=1e30"], "capacity=1e+30: expected an integer in [1, 16777216]"),
        (["network=tabular", "network.max_states=1"], "max_states=1: expected an integer in [2, 16777216]"),
        (["agent.max_labels=2.5"], "agent.max_labels=2.5: expected an integer in [1, inf)"),
    ],
)
def test_errors_show_the_value_as_given(overrides, shown):
    """The whole list, not the element that failed; the number given, not its int; exact integer bounds."""
    with pytest.raises(ConfigError) as err:
        compose(overrides)
    assert shown in str(err.value), str(err.value)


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
    assert "motivation: curiosity_pain, none, novelty, pain, progress, wundt" in out
    assert "resume=runs/<name> restart=true" in out and "set-aside-<n>" in out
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
    assert "restart" not in (tmp_path / "r" / "config.yaml").read_text()  # how one resume went: not recorded


def test_one_run_length_the_schedules_unless_steps_is_given():
    class Scheduled:
        total_steps = 600

    assert run_length(compose([]), Scheduled()) == 600
    assert run_length(compose(["steps=50"]), Scheduled()) == 50
    assert run_length(compose([]), object()) == PAPER_STEPS == 10000  # no schedule (a real NXT)
    assert run_length(compose(["steps=70"]), object()) == 70


def test_unknown_trace_extra_keys_are_refused_before_anything_is_written(tmp_path):
    import io

    from toy_env import ToyEnv

    from curiotorch.train import check_trace_extra, run

    ov = ["steps=20", "logging=minimal", f"runs_dir={tmp_path}", "logging.trace_extra=[raw,foo]"]
    with pytest.raises(ConfigError) as err:
        run(compose(ov), ov, env=ToyEnv(1, seed=1), out=io.StringIO())
    msg = str(err.value)
    assert "logging.trace_extra=['raw', 'foo']: unknown observation key(s) foo" in msg, msg
    assert "valid keys: link_up, raw, step_time" in msg and "emits raw" in msg
    assert list(tmp_path.iterdir()) == []
    # the default and every key of curiotorch's envs pass, whichever env runs (kept where it has them)
    check_trace_extra(compose(["logging.trace_extra=[link_up,raw,step_time]"]), ToyEnv(1))


def test_the_trace_extra_keys_are_those_of_curiotorchs_envs():
    from curiotorch.envs.registry import make_env
    from curiotorch.runlog import _KNOWN
    from curiotorch.train import TRACE_EXTRA_KEYS

    seen: set[str] = set()
    for name in ("arm", "nxt_twin"):
        env = make_env(name)
        try:
            seen |= {k for k in env.observation_spec.keys() if k not in _KNOWN}  # noqa: SIM118
        finally:
            env.close()
    assert seen == set(TRACE_EXTRA_KEYS)


def test_schedules_resolve_by_name_as_the_envs_files_do(tmp_path, monkeypatch):
    """schedule=<name> is any file of the env's schedules folder (envs/arm/schedules/), or a path."""
    from curiotorch.envs.arm.env import ARM_DIR

    names = sorted(p.stem for p in (ARM_DIR / "schedules").glob("*.yaml"))
    assert "full" in names
    for name in names:
        cfg = compose([f"schedule={name}"])
        assert cfg.schedule.name == name and env_kwargs(cfg)["schedule"] == name
        assert compose([f"schedule.name={name}"]) == cfg
    mine = tmp_path / "mine.yaml"
    mine.write_text((ARM_DIR / "schedules" / "full.yaml").read_text())
    assert compose([f"schedule={mine}"]).schedule.name == str(mine)
    for bad in ("schedule=fulll", "schedule.name=fulll", "env=nxt_twin schedule=fulll"):
        with pytest.raises(ConfigError) as err:
            compose(bad.split())
        assert f"valid names: {', '.join(names)}" in str(err.value), str(err.value)
    assert compose(["env=nxt", "schedule=fulll"]).env.schedule is None  # a real NXT takes no schedule
    # a robot of its own brings its own schedules/ beside its catalogue: those are its names
    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "schedules").mkdir()
    (tmp_path / "robot" / "schedules" / "mine.yaml").write_text(mine.read_text())
    cat = tmp_path / "robot" / "catalogue.yaml"
    cat.write_text((ARM_DIR / "catalogue.yaml").read_text())
    assert compose([f"env.catalogue={cat}", "schedule=mine"]).schedule.name == "mine"
    with pytest.raises(ConfigError, match=r"valid names: mine \("):
        compose([f"env.catalogue={cat}", "schedule=full"])


def test_a_registered_env_may_name_its_schedules_folder(tmp_path):
    from curiotorch.envs import registry

    (tmp_path / "a.yaml").write_text("name: a\n")
    registry.register("toy_scheduled", "toy_env:ToyEnv", schedules=lambda kwargs: tmp_path)
    try:
        assert compose(["env.name=toy_scheduled", "schedule=a"]).schedule.name == "a"
        with pytest.raises(ConfigError, match="valid names: a "):
            compose(["env.name=toy_scheduled", "schedule=b"])
        registry.register("toy_scheduled", "toy_env:ToyEnv")  # without: its schedule names are its own
        assert compose(["env.name=toy_scheduled", "schedule=b"]).schedule.name == "b"
    finally:
        registry._REGISTRY.pop("toy_scheduled", None)
        registry._SCHEDULES.pop("toy_scheduled", None)
