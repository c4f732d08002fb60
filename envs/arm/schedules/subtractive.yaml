# The paper's run with a fault: the accelerometer is pulled out at 5000 (subtractive reconfiguration).
name: subtractive
steps: 10000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 2000, attach: accelerometer}
  - {step: 4000, attach: motor2}
  - {step: 5000, detach: accelerometer}
  - {step: 6000, attach: touch}
