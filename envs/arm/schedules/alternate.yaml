# Structure-memory ablation with many returns: the second motor is added and removed every 1000 steps
# (paper §5.1: "robots that ... return often to old structures"); two structures, 19 changes.
name: alternate
steps: 20000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 0, attach: accelerometer}
  - {step: 1000, attach: motor2}
  - {step: 2000, detach: motor2}
  - {step: 3000, attach: motor2}
  - {step: 4000, detach: motor2}
  - {step: 5000, attach: motor2}
  - {step: 6000, detach: motor2}
  - {step: 7000, attach: motor2}
  - {step: 8000, detach: motor2}
  - {step: 9000, attach: motor2}
  - {step: 10000, detach: motor2}
  - {step: 11000, attach: motor2}
  - {step: 12000, detach: motor2}
  - {step: 13000, attach: motor2}
  - {step: 14000, detach: motor2}
  - {step: 15000, attach: motor2}
  - {step: 16000, detach: motor2}
  - {step: 17000, attach: motor2}
  - {step: 18000, detach: motor2}
  - {step: 19000, attach: motor2}
