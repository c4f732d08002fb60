"""TorchRL spec pieces shared by the environments."""

from __future__ import annotations

from torchrl.data import Categorical


class LiveMaskCategorical(Categorical):
    """A masked ``Categorical`` whose clones share its mask tensor.

    The env updates the mask *in place* on every reconfiguration, so policies holding a clone of the action
    spec (TorchRL's ``RandomPolicy`` clones it, e.g. inside ``Collector``) sample only the actions available
    now, without being rebuilt.
    """

    def clone(self) -> LiveMaskCategorical:
        return self.__class__(
            n=self.space.n, shape=self.shape, device=self.device, dtype=self.dtype, mask=self.mask
        )
