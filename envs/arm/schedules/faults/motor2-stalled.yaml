# The paper's schedule (envs/arm/schedules/paper.yaml) with motor2 jammed (holds whatever it is commanded) from step 6000, when the
# touch sensor is added (docs/experiments.md "Faults"; configs/ablate/faults.yaml).
name: motor2-stalled
steps: 10000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 2000, attach: accelerometer}
  - {step: 4000, attach: motor2}
  - {step: 6000, attach: touch}
  - {step: 6000, fault: motor2, kind: stalled}
