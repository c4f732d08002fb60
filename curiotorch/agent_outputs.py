"""What an agent step gives back: :class:`StepOutput` (one step), :class:`OutputRows` (n steps written in
place, the collectors' fast path) and the TensorDict keys the agent writes as a TorchRL policy (:data:`KEYS`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

#: StepOutput field -> the TensorDict key the agent module writes it to (docs/interfaces.md, "The agent as
#: a TorchRL policy"). ``action`` is TorchRL's own key (the env reads it); the rest are nested under
#: ``"agent"``, apart from the env's ``reward``/``done`` and TorchRL's ``("next", ...)`` entries.
KEYS: dict[str, str | tuple[str, str]] = {
    "action": "action",
    "novelty": ("agent", "novelty"),
    "reward": ("agent", "reward"),
    "td_error": ("agent", "td_error"),
    "q": ("agent", "q"),
}


@dataclass
class StepOutput:
    """What one agent step produced, per robot (env slot order for ``action`` and ``q``)."""

    action: Tensor  # int64 [B]: index into the env's action slots; −1 when nothing is available
    novelty: Tensor  # [B] winner's efficacy before habituation
    reward: Tensor  # [B] Wundt(novelty)
    td_error: Tensor  # [B] X of the update of a(t−1); NaN on a robot's first step
    q: Tensor  # [B, M_env] Q(S(t), a) after the update; NaN where unavailable
    winner: Tensor = field(repr=False)  # int64 [B] best-matching SOM unit


class OutputRows:
    """Outputs of ``n`` steps of B robots, preallocated, filled row by row by ``CuriousAgent.step_into``.

    A collector that keeps every step's outputs anyway hands these to the agent instead of gathering n
    :class:`StepOutput` objects (at B = 1 the per-step tensors cost more than the native step itself).
    """

    def __init__(self, n: int, b: int, m: int, dtype: torch.dtype) -> None:
        self.f = torch.empty(n, 3, b, dtype=dtype)  # novelty, reward, td_error
        self.q = torch.empty(n, b, m, dtype=dtype)
        self.i = torch.empty(n, 2, b, dtype=torch.long)  # action, winner
        self.actions = self.i[:, 0].unbind(0)  # row j's action, made once: the env needs it every step
        self.filled = 0
        # row j's addresses for the native kernel: base + j * row bytes
        self.ptrs = (self.f.data_ptr(), self.q.data_ptr(), self.i.data_ptr())
        self.row_bytes = tuple(t.stride(0) * t.element_size() for t in (self.f, self.q, self.i))

    def tensors(self) -> dict[str, Tensor]:
        """The filled rows as ``[n, B]`` (``q``: ``[n, B, M]``) tensors, keyed as the StepOutput fields."""
        n, f, i = self.filled, self.f, self.i
        return {
            "action": i[:n, 0].contiguous(),
            "novelty": f[:n, 0].contiguous(),
            "reward": f[:n, 1].contiguous(),
            "td_error": f[:n, 2].contiguous(),
            "q": self.q[:n],
            "winner": i[:n, 1].contiguous(),
        }
