"""Every private TensorDict / TorchRL name curiotorch uses, in one place (docs/interfaces.md, "Fast paths").

The hot loops (the collector's, the arm's ``step``) run once per agent step, where a step of the whole
robot costs a few hundred µs and TensorDict's public API spends tens of µs validating what these loops
already know to be valid. Each function below is the public call it replaces, minus the checks; each says
which private name it uses, why, and the public equivalent. tests/test_tdcompat.py checks that the names
still exist with the signatures used here and that every function gives what its public equivalent gives,
so a tensordict/torchrl release that changes one fails there, loudly, and nowhere else.

Checked against tensordict 0.14 and torchrl 0.14.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

__all__ = ["entries", "env_outputs", "set_trusted", "step_trusted", "tensordict_trusted"]


def entries(td: TensorDictBase | Mapping[str, Any]) -> Mapping[str, Any]:
    """The top-level entries of ``td`` as a mapping, for key lookups in a hot loop.

    Private: ``TensorDict._tensordict``, the plain ``dict`` that holds a TensorDict's entries. A lookup
    there costs ~50 ns against ~1 µs for ``td.get(key)`` (key parsing, nested-key handling).
    Public equivalent: ``td`` itself (``td[key]``, ``key in td``), which any other TensorDictBase gets.
    """
    return td._tensordict if type(td) is TensorDict else td


def set_trusted(td: TensorDictBase, key: str, value: Any) -> None:
    """``td.set(key, value)`` for a value already known to fit ``td`` (right batch size and device).

    Private: ``TensorDict._set_str(key, value, validated=True, inplace=False)``, the method ``set`` ends in
    once it has parsed the key and validated the value (shape against the batch size, device; ~5 µs).
    Public equivalent: ``td.set(key, value)``, which other TensorDictBase types get.
    """
    if type(td) is TensorDict:
        td._set_str(key, value, validated=True, inplace=False)
    else:
        td.set(key, value)


def tensordict_trusted(source: dict[str, torch.Tensor], batch_size: torch.Size | Sequence[int]) -> TensorDict:
    """``TensorDict(source, batch_size=batch_size)`` for tensors known to have that leading shape.

    Private: ``TensorDict._new_unsafe``, the constructor without the per-entry shape checks (~10 µs for a
    dozen entries). Public equivalent: ``TensorDict(source, batch_size=batch_size)``. (``_new_unsafe``
    stores a list batch size as given, so it is made a ``torch.Size`` first, as the constructor does.)
    """
    if type(batch_size) is not torch.Size:
        batch_size = torch.Size(batch_size)
    return TensorDict._new_unsafe(source, batch_size=batch_size)


def env_outputs(env: Any, td: TensorDictBase) -> TensorDictBase:
    """The env's next observation (reward, done) for the action in ``td``: ``env.step(td)["next"]``.

    Private: ``EnvBase._step``, the method every ``EnvBase`` subclass implements (TorchRL documents it as
    such). ``env.step`` wraps it in ``_step_proc_data`` (reward/done reshaping and spec checks) and
    ``"next"`` bookkeeping; the envs of curiotorch emit complete outputs of the right shapes and never
    finish (done is always False), so that wrapping changes nothing but the time. Public equivalent:
    ``env.step(td).get("next")``.
    """
    return env._step(td)


def step_trusted(env: Any, td: TensorDictBase, public_step: Callable[[TensorDictBase], TensorDictBase]):
    """``EnvBase.step`` for an env whose ``_step`` outputs are complete: ``td`` with ``"next"`` set.

    Private: ``EnvBase._step`` (see :func:`env_outputs`), skipping ``EnvBase._step_proc_data``. Inputs with
    TorchRL's partial-step key ``"_step"``, a preset ``"next"`` or another batch size go through
    ``public_step`` (the env's ``EnvBase.step``), the public equivalent, unchanged.
    """
    keys = entries(td)
    if "_step" in keys or "next" in keys or td.batch_size != env.batch_size:
        return public_step(td)
    set_trusted(td, "next", env._step(td))
    return td
