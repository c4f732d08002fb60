"""The reconfigurable MuJoCo arm (paper §4.1; docs/arm.md): ``make_env("arm")`` builds an :class:`ArmEnv`.

Parts: :mod:`.layout` (catalogue + MJCF -> a compiled configuration), :mod:`.stepper` (physics and
reconfiguration), :mod:`.readout` (sensordata -> label values, numpy or C) and :mod:`.env` (the TorchRL
``EnvBase`` façade).
"""

from curiotorch.envs.arm.env import ARM_DIR, ArmEnv, LiveMaskCategorical

__all__ = ["ARM_DIR", "ArmEnv", "LiveMaskCategorical"]
