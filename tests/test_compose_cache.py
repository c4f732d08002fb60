"""The compose cache (curiotorch.config, docs/train.md "Start-up"): a composition read from the cache is the
one Hydra composes, and any change to the config files, the overrides or the cache itself is seen."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from omegaconf import DictConfig, ListConfig, OmegaConf

from curiotorch import config
from curiotorch.config import compose, config_dir


def _describe(node, path: str = "", out: list | None = None) -> list:
    """Every node of a config: its path, type, metadata (but the resolvers' cached values) and value."""
    out = [] if out is None else out
    meta = {k: repr(v) for k, v in vars(node._metadata).items() if k != "resolver_cache"}
    out.append((path, type(node).__name__, sorted(meta.items())))
    content = node.__dict__.get("_content")
    if isinstance(node, DictConfig) and isinstance(content, dict):
        out.append((path, list(content)))
        for k, v in content.items():
            assert v._get_parent() is node
            _describe(v, f"{path}.{k}", out)
    elif isinstance(node, ListConfig) and isinstance(content, list):
        for i, v in enumerate(content):
            _describe(v, f"{path}[{i}]", out)
    else:
        out.append((path, repr(getattr(node, "_val", content))))
    return out


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("CURIOTORCH_COMPOSE_CACHE", str(folder))
    return folder


def _no_hydra(monkeypatch) -> None:
    """From here on Hydra's compose fails: a config that still composes came from the cache."""
    import hydra

    def refuse(*args, **kwargs):
        raise AssertionError("Hydra composed: the cache was not used")

    monkeypatch.setattr(hydra, "compose", refuse)


@pytest.mark.parametrize("overrides", [
    [], ["steps=1", "logging=minimal"], ["network=dqn", "agent.epsilon=0.3"],
    ["env=nxt_twin", "schedule=rotate", "seed=3"], ["network._target_=curiotorch.networks.tabular.TabularQ"],
])
def test_a_cached_composition_is_the_composed_one(cache, monkeypatch, overrides):
    monkeypatch.setenv("CURIOTORCH_COMPOSE_CACHE", "0")
    fresh = compose(overrides)
    monkeypatch.setenv("CURIOTORCH_COMPOSE_CACHE", str(cache))
    first = compose(overrides)  # composed, and written to the cache
    assert len(list(cache.glob("*.pkl"))) == 1
    _no_hydra(monkeypatch)
    cached = compose(overrides)
    assert OmegaConf.to_yaml(cached) == OmegaConf.to_yaml(fresh)
    assert _describe(cached) == _describe(first) == _describe(fresh)
    assert OmegaConf.is_struct(cached) and not cached._metadata.resolver_cache


def test_other_overrides_are_other_entries(cache, monkeypatch):
    compose(["network=mlp"])
    compose(["network=dqn"])
    compose(["network=mlp", "seed=2"])  # value overrides are applied after the groups: the same entry
    assert len(list(cache.glob("*.pkl"))) == 2
    _no_hydra(monkeypatch)
    assert compose(["network=dqn"]).network._target_.endswith("DQN")


def test_a_changed_config_file_is_composed_again(cache, tmp_path, monkeypatch):
    mine = tmp_path / "configs"
    shutil.copytree(config_dir(), mine)
    monkeypatch.setenv("CURIOTORCH_CONFIGS", str(mine))
    assert compose(["logging=minimal"]).logging.window == 200
    minimal = mine / "logging" / "minimal.yaml"
    minimal.write_text(minimal.read_text().replace("window: 200", "window: 50"))
    assert compose(["logging=minimal"]).logging.window == 50
    (mine / "logging" / "other.yaml").write_text(minimal.read_text())  # a new file: a new key too
    assert compose(["logging=other"]).logging.window == 50
    assert len(list(cache.glob("*.pkl"))) == 3
    monkeypatch.delenv("CURIOTORCH_CONFIGS")  # another config folder: another entry
    assert compose(["logging=minimal"]).logging.window == 200
    assert len(list(cache.glob("*.pkl"))) == 4


@pytest.mark.parametrize("damage", [b"", b"not a pickle", b"\x80\x05N."])
def test_a_corrupt_entry_is_ignored_and_replaced(cache, damage):
    want = OmegaConf.to_yaml(compose(["network=tabular"]))
    (entry,) = cache.glob("*.pkl")
    entry.write_bytes(damage)
    assert OmegaConf.to_yaml(compose(["network=tabular"])) == want
    assert entry.read_bytes() != damage  # composed and written again


def test_no_cache_where_it_cannot_be_written_or_is_off(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("a file, not a folder")
    monkeypatch.setenv("CURIOTORCH_COMPOSE_CACHE", str(blocked / "cache"))
    assert compose(["steps=3"]).steps == 3
    monkeypatch.setenv("CURIOTORCH_COMPOSE_CACHE", "0")
    assert config.compose_cache_dir() is None and compose(["steps=4"]).steps == 4


def test_configs_registered_in_code_bypass_the_cache(cache):
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(name="curiotorch_test_schema", node={"x": 1})
    try:
        compose([])
        assert not list(cache.glob("*.pkl"))
    finally:
        del store.repo["curiotorch_test_schema.yaml"]


def test_the_cache_keeps_its_newest_entries(cache, monkeypatch):
    monkeypatch.setattr(config, "COMPOSE_CACHE_ENTRIES", 2)
    for network in ("mlp", "dqn", "tabular"):
        compose([f"network={network}"])
    assert len(list(cache.glob("*.pkl"))) == 2
