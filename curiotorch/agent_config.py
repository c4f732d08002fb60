"""What an agent is built from (docs/agent.md): :class:`AgentConfig` (what every composition shares), the
resolution of its five parts (:func:`compose_parts`, :func:`event_part`, the flat keywords of earlier
versions :data:`LEGACY_KEYS`) and :func:`agent_kwargs`, a config's agent as ``CuriousAgent`` keywords.

Plain data and checks: no agent is built here (``curiotorch.agent.build_agent`` builds one from a config),
so the config layer (curiotorch/config.py) reads these without importing the agent.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import torch

from curiotorch import parts
from curiotorch.perception import EVENT_KINDS
from curiotorch.structure_memory import check_init, memory_parts

DTYPES = {"float32": torch.float32, "float64": torch.float64}
BACKENDS = ("auto", "torch", "native", "compile")
DEFAULT_PARTS = {
    "network": "perceptron", "novelty": "hsom", "motivation": "wundt", "policy": "epsilon_greedy",
    "perception": "difference",
}
#: Flat keywords of earlier versions (``CuriousAgent(epsilon=0.2)``, ``agent.epsilon=0.2``): part, key.
LEGACY_KEYS: dict[str, tuple[str, str]] = {
    "epsilon": ("policy", "epsilon"),
    **{k: ("network", k) for k in ("alpha", "gamma", "activation", "derivative", "tolerance")},
    "som_shape": ("novelty", "shape"),
    "som_lr": ("novelty", "lr"),
    "som_sigma": ("novelty", "sigma"),
    **{k: ("novelty", k) for k in ("tau", "beta", "n0", "habituate_neighbours")},
    **{
        k: ("motivation", k)
        for k in ("f_plus_max", "f_minus_max", "rho_plus", "rho_minus", "f_plus_min", "f_minus_min")
    },
    "novelty_scale": ("motivation", "novelty_scale"),
}

Part = str | Mapping[str, Any] | Callable[..., Any]


@dataclass
class AgentConfig:
    """What is common to every composition (docs/agent.md); the parts carry their own parameters."""

    dtype: str = "float32"  # float32 | float64
    backend: str = "auto"  # auto | torch | native | compile (docs/native.md): who computes a step
    structure_memory: bool | str = False  # false | true = network | novelty | both: kept per structure (§5.1)
    structure_memory_init: str = "current"  # current | nearest: where a new structure starts
    max_labels: int = 4096  # growth bound: a step that would exceed it raises GrowthLimitError (guard.py)
    max_actions: int = 1024
    event: str = "difference"  # shorthand for the perception part of that name (perception.py)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> AgentConfig:
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in params if k not in valid]
        if unknown:
            raise ValueError(f"unknown agent parameter(s) {unknown}; valid parameters: {valid}")
        cfg = cls(**params)
        parts.check_choice("dtype", cfg.dtype, list(DTYPES))
        parts.check_choice("event", cfg.event, EVENT_KINDS)
        cfg.max_labels = parts.check_number("max_labels", cfg.max_labels, 1, integer=True)
        cfg.max_actions = parts.check_number("max_actions", cfg.max_actions, 1, integer=True)
        parts.check_choice("backend", cfg.backend, BACKENDS)
        memory_parts(cfg.structure_memory)
        check_init(cfg.structure_memory_init, cfg.structure_memory)
        return cfg


def compose_parts(given: Mapping[str, Part | None], params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Resolved specs of the five parts from the given ones (None: the paper's) and legacy flat keywords."""
    specs = {g: parts.as_spec(g, given.get(g) or DEFAULT_PARTS[g]) for g in parts.GROUPS}
    for key, value in params.items():
        if key not in LEGACY_KEYS:
            valid = [f.name for f in dataclasses.fields(AgentConfig)]
            raise ValueError(
                f"unknown agent parameter(s) {[key]}; valid parameters: {valid}, the parts "
                f"{list(parts.GROUPS)}, or one of the parts' parameters {sorted(LEGACY_KEYS)}"
            )
        group, name = LEGACY_KEYS[key]
        specs[group][name] = value
    return {g: parts.resolve(g, s) for g, s in specs.items()}


def event_part(specs: dict[str, dict[str, Any]], event: str) -> dict[str, dict[str, Any]]:
    """``specs`` with ``event`` (the agent key of earlier versions, ``agent.event=absolute``) applied: it
    names the perception part when that is left at the paper's ``difference``; a different one is an error."""
    if event == "difference":
        return specs
    want = parts.REGISTRY["perception"][event]
    have = specs["perception"]["_target_"]
    if have == parts.REGISTRY["perception"]["difference"]:
        return {**specs, "perception": parts.resolve("perception", {"_target_": want})}
    if have != want:
        raise ValueError(f"event={event!r} and perception {specs['perception']['name']!r} disagree: "
                         f"give one of them (perception={event} alone)")
    return specs


def agent_kwargs(cfg: Any) -> dict[str, Any]:
    """Keyword arguments for ``CuriousAgent`` from a composed config (curiotorch/config.py): the agent
    group's keys, ``batch_size``, ``seed`` and one resolved spec per part group present in ``cfg``."""
    from omegaconf import OmegaConf

    params = OmegaConf.to_container(cfg.agent, resolve=True)
    specs = {g: OmegaConf.to_container(cfg[g], resolve=True) for g in parts.GROUPS if g in cfg}
    return {"batch_size": cfg.batch_size, "seed": cfg.seed, **specs, **params}
