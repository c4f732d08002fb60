# Faults that are not detaches (paper §5.2; docs/experiments.md "Faults"): on the paper's schedule, each
# fault kind at step 6000 (when the touch sensor is added, as in every variant) on motor 1, motor 2, the
# compass and the accelerometer (envs/arm/schedules/faults/), against controls whose fault changes nothing
# (a motor "weakened" to its full torque: the same physics, and the fault metrics at the same step).
# The paper's agent throughout. Run: python -m curiotorch.ablate ablate=faults
description: each fault kind at step 6000 on motor 1, motor 2, the compass and the accelerometer
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, logging.robot_images=0, env.nthread=0]
variants:
  control-motor1: [schedule.name=envs/arm/schedules/faults/control-motor1.yaml]
  control-motor2: [schedule.name=envs/arm/schedules/faults/control-motor2.yaml]
  motor2-weakened: [schedule.name=envs/arm/schedules/faults/motor2-weakened.yaml]
  motor2-stalled: [schedule.name=envs/arm/schedules/faults/motor2-stalled.yaml]
  motor2-dead: [schedule.name=envs/arm/schedules/faults/motor2-dead.yaml]
  motor2-reversed: [schedule.name=envs/arm/schedules/faults/motor2-reversed.yaml]
  motor1-weakened: [schedule.name=envs/arm/schedules/faults/motor1-weakened.yaml]
  motor1-stalled: [schedule.name=envs/arm/schedules/faults/motor1-stalled.yaml]
  motor1-dead: [schedule.name=envs/arm/schedules/faults/motor1-dead.yaml]
  motor1-reversed: [schedule.name=envs/arm/schedules/faults/motor1-reversed.yaml]
  compass-stuck: [schedule.name=envs/arm/schedules/faults/compass-stuck.yaml]
  compass-drifting: [schedule.name=envs/arm/schedules/faults/compass-drifting.yaml]
  compass-noisy: [schedule.name=envs/arm/schedules/faults/compass-noisy.yaml]
  compass-dead: [schedule.name=envs/arm/schedules/faults/compass-dead.yaml]
  accelerometer-stuck: [schedule.name=envs/arm/schedules/faults/accelerometer-stuck.yaml]
  accelerometer-drifting: [schedule.name=envs/arm/schedules/faults/accelerometer-drifting.yaml]
  accelerometer-noisy: [schedule.name=envs/arm/schedules/faults/accelerometer-noisy.yaml]
  accelerometer-dead: [schedule.name=envs/arm/schedules/faults/accelerometer-dead.yaml]
