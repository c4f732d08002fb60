# Structure-memory ablation: the second motor is added, removed, and added again.
name: revisit
steps: 10000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 2000, attach: accelerometer}
  - {step: 4000, attach: motor2}
  - {step: 6000, detach: motor2}
  - {step: 8000, attach: motor2}
