"""The env registry is the one place a name becomes a factory (make_env, config checks, train)."""

import pytest

from curiotorch.envs import registry
from curiotorch.envs.registry import env_factory, env_params, factory_params, make_env, register


def test_unknown_name_lists_the_choices():
    with pytest.raises(ValueError, match=r"unknown env 'arn'; valid choices: \['arm', 'nxt', 'nxt_twin'"):
        env_factory("arn")
    with pytest.raises(ValueError, match="unknown env"):
        make_env("arn")


def test_dotted_paths_resolve_once_and_name_the_missing_attribute(monkeypatch):
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    register("toy", "toy_env:ToyEnv")
    factory = env_factory("toy")
    assert factory.__name__ == "ToyEnv" and registry._REGISTRY["toy"] is factory
    assert env_params("toy") == ["batch_size", "seed", "reconfigure_at", "total_steps"]
    register("broken", "toy_env:NoSuchEnv")
    with pytest.raises(ImportError, match="toy_env has no 'NoSuchEnv'"):
        env_factory("broken")


def test_factory_params_reads_classes_functions_and_kwargs():
    def f(a, b=1, *args, c=2):
        return a

    def g(a, **kw):
        return a

    assert factory_params(f) == ["a", "b", "c"] and factory_params(g) is None
    assert {"batch_size", "schedule", "seed", "total_steps"} <= set(env_params("arm"))


def test_config_checks_ask_the_registry(monkeypatch):
    from curiotorch.config import ConfigError, _env_factory_params

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    register("broken", "toy_env:NoSuchEnv")
    with pytest.raises(ConfigError, match="env 'broken' cannot be loaded: toy_env has no 'NoSuchEnv'"):
        _env_factory_params("broken")
    assert _env_factory_params("nope") == []
    assert _env_factory_params("nxt") is None  # make_nxt_env(**overrides): any key may be passed
