"""Motivations (paper §2.2 "Curiosity", §5.1): the intrinsic reward R(t) computed from novelty.

Every motivation is an ``nn.Module`` called as ``motivation(novelty, error) -> reward``, all ``[B]``:
``novelty`` is N(t), the winner's efficacy before habituation (the novelty part, docs/agent.md), ``error``
the winner's quantisation error e(t) = ‖E(t) − w_c‖² before the SOM learns. State, if any, lives in buffers
(saved with the agent's state dict). Equations: docs/equations.md and docs/agent.md.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from curiotorch.curiosity import WundtCurve
from curiotorch.parts import check_number


class WundtMotivation(nn.Module):
    """The paper's reward: the Wundt curve of novelty (Saunders 2001; paper §2.2).

    R = F⁺max·sig(ρ⁺(sN − F⁺min)) − F⁻max·sig(ρ⁻(sN − F⁻min)), with s = ``novelty_scale``. The curve's
    folded tensors are :attr:`curve` (``slope``, ``offset``, ``height``: read by the native kernel).
    """

    def __init__(
        self,
        f_plus_max: float = 1.0,
        f_minus_max: float = 1.0,
        rho_plus: float = 10.0,
        rho_minus: float = 10.0,
        f_plus_min: float = 0.5,
        f_minus_min: float = 1.5,
        novelty_scale: float = 2.0,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        values = dict(
            f_plus_max=f_plus_max,
            f_minus_max=f_minus_max,
            rho_plus=rho_plus,
            rho_minus=rho_minus,
            f_plus_min=f_plus_min,
            f_minus_min=f_minus_min,
        )
        params = {k: check_number(k, v) for k, v in values.items()}
        params["novelty_scale"] = check_number("novelty_scale", novelty_scale, 0.0, lo_open=True)
        self.params = params
        self.curve = WundtCurve(**params, dtype=dtype)

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        return self.curve(novelty)


class NoveltyMotivation(nn.Module):
    """Raw novelty as reward: R(t) = ``scale`` · N(t)."""

    def __init__(self, scale: float = 1.0, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        self.scale = check_number("scale", scale)

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        return novelty * self.scale


class NoMotivation(nn.Module):
    """No intrinsic reward: R(t) = 0 (the agent is driven by its ε-exploration alone)."""

    def __init__(self, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        return torch.zeros_like(novelty)


class ProgressMotivation(nn.Module):
    """Learning progress (in the spirit of intelligent adaptive curiosity): reward the decrease of the
    novelty detector's recent quantisation error.

    With e(t) = ‖E(t) − w_c‖² the winner's quantisation error, two exponential averages::

        ē_fast(t) = ē_fast(t−1) + λ_fast (e(t) − ē_fast(t−1))
        ē_slow(t) = ē_slow(t−1) + λ_slow (e(t) − ē_slow(t−1))      (λ_slow < λ_fast)
        R(t) = scale · (ē_slow(t) − ē_fast(t))

    so R > 0 while the recent error is below the longer-run one (the SOM is getting better at the events
    it sees) and R < 0 when it rises (something new it cannot yet represent). Both averages start at a
    robot's first error, so its first reward is 0.
    """

    def __init__(
        self,
        fast: float = 0.2,
        slow: float = 0.02,
        scale: float = 10.0,
        batch_size: int = 1,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.fast = check_number("fast", fast, 0.0, 1.0, lo_open=True)
        self.slow = check_number("slow", slow, 0.0, 1.0, lo_open=True)
        if self.slow >= self.fast:
            raise ValueError(f"slow={slow!r}: expected a rate below fast={fast!r} (a longer average)")
        self.scale = check_number("scale", scale)
        self.register_buffer("error_fast", torch.zeros(batch_size, dtype=dtype))
        self.register_buffer("error_slow", torch.zeros(batch_size, dtype=dtype))
        self.register_buffer("started", torch.zeros(batch_size, dtype=torch.bool))

    def forward(self, novelty: Tensor, error: Tensor | None = None) -> Tensor:
        if error is None:
            raise ValueError("the progress motivation needs the novelty part's quantisation error")
        first = ~self.started
        fast = torch.where(first, error, self.error_fast + self.fast * (error - self.error_fast))
        slow = torch.where(first, error, self.error_slow + self.slow * (error - self.error_slow))
        self.error_fast.copy_(fast)
        self.error_slow.copy_(slow)
        self.started.fill_(True)
        return self.scale * (slow - fast)
