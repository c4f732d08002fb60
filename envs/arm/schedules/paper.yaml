# The paper's run (§4.1, Figure 5): 10 000 steps, modules added at about 2000, 4000 and 6000.
name: paper
steps: 10000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 2000, attach: accelerometer}
  - {step: 4000, attach: motor2}
  - {step: 6000, attach: touch}
