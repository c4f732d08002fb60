# The limitless arm (envs/arm/variants/limitless.yaml) behind an emulated NXT: the twin, with the strain
# label strain5 read from the brick (a powered motor whose encoder does not move; docs/nxt.md "Strain").
_target_: curiotorch.envs.nxt.twin.TwinEnv
name: nxt_twin
port_map: limitless_robot
arm:
  catalogue: envs/arm/variants/limitless.yaml
