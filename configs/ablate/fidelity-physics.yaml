# The simulated arm's physics within what a LEGO NXT robot can be (docs/fidelity.md "Sensitivity"):
# motor speed and regulation, the crank's geometry (the arm's swing), the control period, sensor noise.
# The paper's agent throughout. Run: python -m curiotorch.ablate ablate=fidelity-physics seed=1
description: physical variants of the simulated NXT arm under the paper's agent
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, env.nthread=0]
variants:
  default: []
  motor-fast: [env.catalogue=envs/arm/variants/motor-fast.yaml]      # setSpeed(360), both motors
  motor-slow: [env.catalogue=envs/arm/variants/motor-slow.yaml]      # setSpeed(90)
  motor-soft: [env.catalogue=envs/arm/variants/motor-soft.yaml]      # a fifth of the servo gains
  crank-small: [env.catalogue=envs/arm/variants/crank-small.yaml]    # arm swings +-15 degrees
  crank-large: [env.catalogue=envs/arm/variants/crank-large.yaml]    # arm swings +-50 degrees
  period-0.35: [env.control_period=0.35]                             # agent step 0.35 s
  period-1.4: [env.control_period=1.4]                               # agent step 1.4 s
  noise-0: [env.noise_scale=0]                                       # noiseless sensors
  noise-4: [env.noise_scale=4]                                       # 4x the sensor noise
