"""The private Hydra names of curiotorch/hydracompat.py: still there, same signatures, same results.

A failure here means a hydra-core release changed a name that launching a sweep leans on: fix
curiotorch/hydracompat.py, nothing else.
"""

from __future__ import annotations

import dataclasses
import inspect

import pytest


def params(fn) -> list[str]:
    return list(inspect.signature(fn).parameters)


def test_the_private_names_exist_with_the_signatures_used():
    from hydra._internal.callbacks import Callbacks
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.plugins import Plugins
    from hydra.core.utils import JobReturn
    from hydra.types import HydraContext, RunMode

    assert params(Hydra.create_main_hydra2) == ["task_name", "config_search_path"]  # a classmethod
    assert {"config_name", "overrides", "run_mode", "with_log_configuration"} <= set(
        params(Hydra.compose_config)
    )
    assert params(create_config_search_path)[:1] == ["search_path_dir"]
    assert params(Callbacks.__init__)[:2] == ["self", "config"]
    assert {"config_loader", "callbacks"} <= set(params(HydraContext))
    assert {"hydra_context", "task_function", "config"} <= set(params(Plugins.instantiate_launcher))
    assert RunMode.MULTIRUN
    assert "_return_value" in {f.name for f in dataclasses.fields(JobReturn)}


def test_a_launcher_is_instantiated_and_runs_a_job(tmp_path):
    from hydra.core.global_hydra import GlobalHydra

    from curiotorch.config import config_dir
    from curiotorch.hydracompat import instantiate_launcher, job_exception
    from curiotorch.launch import Jobs

    def task(overrides):
        return overrides

    GlobalHydra.instance().clear()
    try:
        launcher = instantiate_launcher(str(config_dir()), "launch",
                                        ["hydra/launcher=basic", f"hydra.sweep.dir={tmp_path}"],
                                        Jobs([["a=1"]], task))
        (ret,) = launcher.launch([["job=0", "name=x"]], initial_job_idx=0)
    finally:
        GlobalHydra.instance().clear()
    assert ret.return_value == ["a=1"] and job_exception(ret) is None


def test_job_exception_is_the_failed_jobs_exception():
    from hydra.core.utils import JobReturn, JobStatus

    from curiotorch.hydracompat import job_exception

    exc = ValueError("boom")
    ret = JobReturn(status=JobStatus.FAILED, _return_value=exc)
    assert job_exception(ret) is exc
    with pytest.raises(ValueError, match="boom"):  # the public name re-raises: why the private one is read
        _ = ret.return_value
    assert job_exception(JobReturn(status=JobStatus.COMPLETED, _return_value=3)) is None


def test_the_names_of_config_composition_and_its_cache_exist():
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    from curiotorch import hydracompat

    assert params(ConfigLoaderImpl._apply_overrides_to_config)[:2] == ["overrides", "cfg"]  # a staticmethod
    assert isinstance(ConfigStore.instance().repo, dict)
    cfg = OmegaConf.create({"a": 1})
    assert isinstance(cfg._metadata.resolver_cache, dict)
    hydracompat.clear_resolver_cache(cfg)
    from curiotorch.config import _parse

    assert hydracompat.apply_value_overrides(_parse(["a=2"]), cfg) and cfg.a == 2
    store = ConfigStore.instance()
    saved = dict(store.repo)
    try:
        store.repo = {k: v for k, v in saved.items() if k in ("hydra", "_dummy_empty_config_.yaml")}
        assert not hydracompat.configs_registered_in_code()
        store.store(name="mine", node={"x": 1})
        assert hydracompat.configs_registered_in_code()
    finally:
        store.repo = saved
