# The paper's schedule (envs/arm/schedules/paper.yaml) and a control 'fault' on motor1 at step 6000 that
# changes nothing (weakened to its full torque), when the
# touch sensor is added (docs/experiments.md "Faults"; configs/ablate/faults.yaml).
name: control-motor1
steps: 10000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 2000, attach: accelerometer}
  - {step: 4000, attach: motor2}
  - {step: 6000, attach: touch}
  - {step: 6000, fault: motor1, kind: weakened, fraction: 1.0}
