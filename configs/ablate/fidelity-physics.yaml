# The simulated arm's physics within what a LEGO NXT robot can be (docs/fidelity.md "Sensitivity"):
# motor speed and regulation, the crank's geometry and gearing, the control period, sensor noise, the
# compass's and accelerometer's resolution as the HiTechnic parts report them. Each is
# a variant of the gear-3 arm (envs/arm/variants/gear-3.yaml, the default before this study); gear-5 is
# today's default. The paper's agent throughout.
# Run: python -m curiotorch.ablate ablate=fidelity-physics seed=1
description: physical variants of the simulated NXT arm under the paper's agent
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, env.nthread=0,
            env.catalogue=envs/arm/variants/gear-3.yaml]
variants:
  gear-3: []                                                         # the reference: arm geared 3:1
  gear-5: [env.catalogue=envs/arm/catalogue.yaml]                    # the default: arm geared 5:1
  motor-fast: [env.catalogue=envs/arm/variants/motor-fast.yaml]      # setSpeed(360), both motors
  motor-slow: [env.catalogue=envs/arm/variants/motor-slow.yaml]      # setSpeed(90)
  motor-soft: [env.catalogue=envs/arm/variants/motor-soft.yaml]      # a fifth of the servo gains
  crank-small: [env.catalogue=envs/arm/variants/crank-small.yaml]    # arm swings +-15 degrees
  crank-large: [env.catalogue=envs/arm/variants/crank-large.yaml]    # arm swings +-50 degrees
  period-0.35: [env.control_period=0.35]                             # agent step 0.35 s
  period-1.4: [env.control_period=1.4]                               # agent step 1.4 s
  noise-0: [env.noise_scale=0]                                       # noiseless sensors
  noise-4: [env.noise_scale=4]                                       # 4x the sensor noise
  compass-2deg: [env.catalogue=envs/arm/variants/compass-2deg.yaml]  # heading/2 register: 2-degree counts
  accel-8bit: [env.catalogue=envs/arm/variants/accel-8bit.yaml]      # xa/ya/za: upper 8 bits (50/g)
