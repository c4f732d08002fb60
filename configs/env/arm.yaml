# Simulated NXT arm in MuJoCo (paper §4.1). Extra keys are passed to make_env("arm", ...).
name: arm
