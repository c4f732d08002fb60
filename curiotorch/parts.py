"""The replaceable parts of the curious agent and how config builds them (docs/agent.md).

The agent (paper §2.2, Figure 2) is a composition of five parts, each a config group of its own:

* ``perception`` — how a sensation becomes the event(s) the novelty detector sees (curiotorch/perception.py);
* ``network`` — the Q-network of "Learning" (:class:`curiotorch.learning.QNetwork`);
* ``novelty`` — the novelty detector of "Curiosity" (:class:`curiotorch.curiosity.NoveltyDetector`: the
  habituated SOM);
* ``motivation`` — the reward from novelty (:class:`curiotorch.motivation.Motivation`: the Wundt curve and
  its alternatives);
* ``policy`` — "Activation", the choice of an action from the Q-values (:class:`curiotorch.policy.Policy`:
  ε-greedy).

A part is named by a *spec*: a mapping with Hydra's ``_target_`` (the class's import path) and the part's
own parameters. :func:`resolve` checks the keys against the class's signature and fills in its defaults;
:func:`build` instantiates it with ``hydra.utils.instantiate`` (``_partial_``: the agent adds the sizes it
alone knows, ``batch_size``, ``dtype`` and ``seeds``). The values themselves are checked by the class, in one
place, usually with :func:`check_number`.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Mapping
from typing import Any

GROUPS = ("network", "novelty", "motivation", "policy", "perception")

#: The parts curiotorch ships, by the name of their config file (``configs/<group>/<name>.yaml``).
REGISTRY: dict[str, dict[str, str]] = {
    "network": {
        "perceptron": "curiotorch.learning.GrowingPerceptronQ",
        "mlp": "curiotorch.networks.mlp.GrowingMLPQ",
        "dqn": "curiotorch.networks.dqn.DQN",
        "tabular": "curiotorch.networks.tabular.TabularQ",
        "random": "curiotorch.networks.uniform.RandomQ",
        "structure": "curiotorch.networks.structure.StructureQ",
    },
    "novelty": {"hsom": "curiotorch.curiosity.HabituatedSOM"},
    "motivation": {
        "wundt": "curiotorch.motivation.WundtMotivation",
        "novelty": "curiotorch.motivation.NoveltyMotivation",
        "none": "curiotorch.motivation.NoMotivation",
        "progress": "curiotorch.motivation.ProgressMotivation",
        "pain": "curiotorch.motivation.PainMotivation",
        "sum": "curiotorch.motivation.SumMotivation",
    },
    "policy": {"epsilon_greedy": "curiotorch.policy.EpsilonGreedy"},
    "perception": {
        "difference": "curiotorch.perception.Perception",
        "absolute": "curiotorch.perception.AbsoluteEvent",
        "largest": "curiotorch.perception.LargestEvent",
        "topk": "curiotorch.perception.TopKEvent",
        "per_label": "curiotorch.perception.PerLabelEvent",
    },
}

#: Constructor arguments the agent supplies itself (never config keys).
PROVIDED = ("batch_size", "dtype", "seeds")
#: Spec keys that are not constructor arguments.
RESERVED = ("_target_", "_partial_", "_convert_", "name")


def _bound(b: float) -> str:
    """A bound as it reads: an int exactly (16777216, not 1.67772e+07), a float in ``%g``."""
    return str(b) if isinstance(b, int) and not isinstance(b, bool) else f"{b:g}"


def check_number(
    key: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
) -> float:
    """``value`` as a float (int when ``integer``), finite and within the bounds, else ``ValueError``.

    The message names the key, the value as given and the valid range: ``alpha=-1: expected a number in
    (0, 1]``.
    """
    kind = "an integer" if integer else "a number"
    lo_s = "-inf" if lo is None else _bound(lo)
    hi_s = "inf" if hi is None else _bound(hi)
    span = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
    given = value
    bad = isinstance(value, bool) or not isinstance(value, int | float)
    if integer and isinstance(value, float) and value.is_integer():
        value = int(value)
    bad = bad or (integer and not isinstance(value, int)) or not math.isfinite(value)
    if not bad:
        bad = (lo is not None and (value < lo or (lo_open and value == lo))) or (
            hi is not None and (value > hi or (hi_open and value == hi))
        )
    if bad:
        raise ValueError(f"{key}={given!r}: expected {kind} in {span}")
    return int(value) if integer else float(value)


def check_sizes(key: str, value: Any, lo: int, hi: int, *, length: int | None = None,
                example: str = "[16]") -> list[int]:
    """``value`` as a list of integers in [lo, hi] (``length`` of them if given), else ``ValueError``
    showing the whole list as given: ``shape=[0, 6]: expected two integers in [1, 65536], e.g. [6, 6]``."""
    count = {None: "a list of", 1: "one", 2: "two", 3: "three"}.get(length, f"{length}")
    want = f"expected {count} integers in [{_bound(lo)}, {_bound(hi)}], e.g. {example}"
    listed = isinstance(value, list | tuple)
    if not listed or (length is not None and len(value) != length):
        raise ValueError(f"{key}={_plain(value)!r}: {want}")
    try:
        return [int(check_number(key, v, lo, hi, integer=True)) for v in value]
    except ValueError:
        raise ValueError(f"{key}={_plain(value)!r}: {want}") from None


def check_choice(key: str, value: Any, choices: tuple[str, ...] | list[str]) -> str:
    """``value`` if it is one of ``choices``, else ``ValueError`` listing them."""
    if value not in choices:
        raise ValueError(f"{key}={value!r}: valid choices: {', '.join(map(str, choices))}")
    return value


def locate(target: str) -> Any:
    """The object at import path ``target`` (``package.module.Class``), or ``ValueError`` saying why not."""
    import importlib

    names = str(target).split(".")
    error: Exception | None = None
    for i in range(len(names) - 1, 0, -1):
        module_name = ".".join(names[:i])
        try:
            obj: Any = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and not module_name.startswith(exc.name):
                error = exc  # the module exists but imports something missing
                break
            error = exc
            continue
        except Exception as exc:  # the module itself fails to import
            error = exc
            break
        try:
            for attr in names[i:]:
                obj = getattr(obj, attr)
        except AttributeError as exc:
            error = exc
            break
        return obj
    why = f"{type(error).__name__}: {error}" if error is not None else "not a dotted path"
    raise ValueError(f"_target_={target!r} cannot be imported ({why})")


def parameters(cls: Any) -> dict[str, Any] | None:
    """The config parameters of a part class and their defaults (``inspect.Parameter.empty`` when none).

    The agent-supplied arguments (:data:`PROVIDED`) are left out; None when the class takes ``**kwargs``.
    """
    target = cls.__init__ if inspect.isclass(cls) else cls
    params = list(inspect.signature(target).parameters.values())
    if inspect.isclass(cls):
        params = params[1:]  # self
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    return {
        p.name: p.default
        for p in params
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in PROVIDED
    }


def target_of(group: str, spec: Mapping[str, Any]) -> str:
    """The import path a spec names: its ``_target_``, else the registered class of its ``name``."""
    if spec.get("_target_"):
        return str(spec["_target_"])
    name = spec.get("name")
    if name in REGISTRY.get(group, {}):
        return REGISTRY[group][name]
    valid = ", ".join(REGISTRY.get(group, {}))
    raise ValueError(f"{group}: no _target_ and no known name {name!r}; valid names: {valid}")


def display_name(group: str, spec: Mapping[str, Any]) -> str:
    """A short name for run folders and logs: the registered name, else the class name."""
    target = target_of(group, spec)
    for name, path in REGISTRY.get(group, {}).items():
        if path == target:
            return name
    return target.rsplit(".", 1)[-1]


def as_spec(group: str, part: str | Mapping[str, Any] | Callable) -> dict[str, Any]:
    """A part given by registered name, spec mapping, class or ``functools.partial`` as a spec dict."""
    if isinstance(part, str):
        if part not in REGISTRY[group]:
            raise ValueError(f"{group}={part!r}: valid choices: {', '.join(REGISTRY[group])}")
        return {"_target_": REGISTRY[group][part], "name": part}
    if isinstance(part, Mapping):
        return {str(k): v for k, v in dict(part).items()}
    keywords: dict[str, Any] = {}
    if isinstance(part, functools.partial):
        keywords, part = dict(part.keywords), part.func
    return {"_target_": f"{part.__module__}.{part.__qualname__}", **keywords}


def resolve(group: str, spec: Mapping[str, Any]) -> dict[str, Any]:
    """The spec with its class's defaults filled in; an unknown key is an error naming the valid ones.

    Returns plain Python values (lists, not ListConfigs) with ``_target_`` and ``name`` first.
    """
    spec = _plain(spec)
    target = target_of(group, spec)
    cls = locate(target)
    params = parameters(cls)
    given = {k: v for k, v in spec.items() if k not in RESERVED}
    if params is not None:
        unknown = [k for k in given if k not in params]
        if unknown:
            raise ValueError(
                f"unknown {group} parameter(s) {unknown} for {target}; valid parameters: {list(params)}"
            )
        missing = [k for k, d in params.items() if d is inspect.Parameter.empty and k not in given]
        if missing:
            raise ValueError(f"{group} {target} needs parameter(s) {missing}")
        defaults = {k: _plain(d) for k, d in params.items() if d is not inspect.Parameter.empty}
        given = {**defaults, **given}
    out: dict[str, Any] = {"_target_": target, "name": display_name(group, {"_target_": target})}
    return {**out, **given}


def build(group: str, spec: Mapping[str, Any], **provided: Any) -> Any:
    """Instantiate a resolved spec with ``hydra.utils.instantiate``; ``provided`` are the agent's arguments.

    Only the provided arguments the class accepts are passed (``seeds`` is optional, for example).
    """
    from hydra.utils import instantiate

    spec = resolve(group, spec)
    params = {k: v for k, v in spec.items() if k not in RESERVED}
    # not recursive: a part's nested specs (a sum motivation's terms) are built by the part itself
    factory = instantiate(
        {"_target_": spec["_target_"], "_partial_": True, "_convert_": "all", "_recursive_": False, **params}
    )
    cls = locate(spec["_target_"])
    target = cls.__init__ if inspect.isclass(cls) else cls
    sig = inspect.signature(target).parameters
    takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.values())
    return factory(**{k: v for k, v in provided.items() if takes_any or k in sig})


def _plain(value: Any) -> Any:
    """OmegaConf containers and tuples as plain dicts/lists (for config.yaml and state dicts)."""
    try:
        from omegaconf import OmegaConf

        if OmegaConf.is_config(value):
            value = OmegaConf.to_container(value, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf ships with hydra, a dependency
        pass
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
