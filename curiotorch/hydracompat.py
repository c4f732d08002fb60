"""The Hydra names curiotorch uses beyond Hydra's public API, in one place.

:mod:`curiotorch.launch` runs a sweep's jobs through a Hydra launcher plugin without ``@hydra.main``: it
composes ``configs/launch.yaml`` and instantiates the launcher the way Hydra's own multirun does, which needs
``hydra._internal`` (``Hydra.create_main_hydra2``, ``create_config_search_path``, ``Callbacks``), and it
reads a failed job's exception from ``JobReturn._return_value`` (the public ``return_value`` re-raises it).
:mod:`curiotorch.config` applies value overrides to a composed config as Hydra's compose does
(``ConfigLoaderImpl._apply_overrides_to_config``), asks whether code registered configs in the
``ConfigStore`` (its ``repo``) and clears a cached config's resolver values (OmegaConf's
``_metadata.resolver_cache``) for its compose cache. It does all of these only through these functions;
``tests/test_hydracompat.py`` fails when a hydra-core or OmegaConf release renames or changes one of
these names.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["apply_value_overrides", "clear_resolver_cache", "configs_registered_in_code",
           "instantiate_launcher", "job_exception"]


def instantiate_launcher(
    config_dir: str, config_name: str, overrides: Sequence[str], task: Callable[..., Any]
) -> Any:
    """Compose ``<config_dir>/<config_name>.yaml`` in multirun mode with ``overrides`` and instantiate the
    ``hydra/launcher`` it selects, with ``task`` as its task function (nothing is written or launched).

    Hydra's errors (``MissingConfigException``, ``HydraException``, OmegaConf's) and an ImportError of a
    plugin pass through. The caller clears ``GlobalHydra`` afterwards.
    """
    from hydra._internal.callbacks import Callbacks
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.plugins import Plugins
    from hydra.types import HydraContext, RunMode

    hydra = Hydra.create_main_hydra2("curiotorch", create_config_search_path(config_dir))
    cfg = hydra.compose_config(config_name, list(overrides), run_mode=RunMode.MULTIRUN,
                               with_log_configuration=False)
    context = HydraContext(config_loader=hydra.config_loader, callbacks=Callbacks(cfg))
    return Plugins.instance().instantiate_launcher(hydra_context=context, task_function=task, config=cfg)


def job_exception(ret: Any) -> BaseException | None:
    """The exception a job raised (a ``JobReturn`` of status FAILED), else None."""
    from hydra.core.utils import JobStatus

    return ret._return_value if ret.status == JobStatus.FAILED else None


def apply_value_overrides(overrides: list, cfg: Any) -> bool:
    """Apply parsed value ``overrides`` to the composed ``cfg`` in place, as Hydra's compose applies them
    after composing the defaults list; False (nothing done) where this Hydra lacks that step.

    Hydra's and OmegaConf's errors pass through."""
    try:
        from hydra._internal.config_loader_impl import ConfigLoaderImpl

        apply = ConfigLoaderImpl._apply_overrides_to_config
    except (ImportError, AttributeError):
        return False
    apply(overrides, cfg)
    return True


def configs_registered_in_code() -> bool:
    """True when Hydra's ``ConfigStore`` holds configs beyond Hydra's own (a program registered some)."""
    from hydra.core.config_store import ConfigStore

    return bool(set(ConfigStore.instance().repo) - {"hydra", "_dummy_empty_config_.yaml"})


def clear_resolver_cache(cfg: Any) -> None:
    """Forget the values OmegaConf cached for ``cfg``'s resolvers (``${now:...}``): computed again on use."""
    cfg._metadata.resolver_cache.clear()
