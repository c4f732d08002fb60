# Simulated NXT arm in MuJoCo (paper §4.1). Every other key is a keyword of the class (ArmEnv).
_target_: curiotorch.envs.arm.ArmEnv
name: arm
